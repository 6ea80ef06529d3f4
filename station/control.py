"""Cluster space control (paper Fig. 2): PID on (xc, yc, thc, p, q, beta) plus feed-forward, mapped by J^-1.

For N robots (robot_count) the same on the 2N regulated variables (xc, yc, thc, p2..pN, beta3..betaN):
3 + (N - 1) + (N - 2) of them, the phi_i unregulated; 3 robots are the paper's cluster, computed as before.

One cycle (ClusterController.update):
1. measured C = forward(R); the shape is checked against the singularity limits (refused: SingularConfigurationError);
2. per regulated variable: error e = desired - measured (wrapped for thc, and for beta when signed);
   command = desired rate (feed-forward) + kp e + integral + kd (desired rate - measured rate).
   The derivative acts on the measured rate (finite difference of the measurement, angle-aware); the setpoint's
   rate enters as the generator's analytic desired rate, never as a numerical derivative, so a setpoint step does
   not kick. The integral (ki e dt summed) is clamped to +-i_limit; i_limit = 0 switches the integral off.
   Anti-windup: while the speed limit scales the commands, an integral that would grow in magnitude is frozen.
3. Robot-robot avoidance (optional, station.avoidance): shape rates that push robots closer than its influence
   radius apart are added to the shape variables' commands (the cluster's position and orientation untouched).
4. Rdot = J^-1(measured C) Cdot; robot i's command is (xdot_i, ydot_i); phi_i are not regulated.
5. Speed limit: when the fastest robot exceeds robot_speed_limit_mps, all commands are scaled by one factor.

The hot path works on plain floats (no numpy), see station.cluster.position_rates_scalar and
station.cluster_n.position_rates_values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from station.avoidance import RobotAvoidance
from station.cluster import (
    DEFAULT_LIMITS,
    SingularityLimits,
    check_shape,
    finite_vector,
    forward_scalar,
    handedness_scalar,
    position_rates_scalar,
    wrap_pi,
)
from station.cluster_n import (
    MAX_CLUSTER_ROBOTS,
    check_formation,
    forward_values,
    position_rates_values,
    regulated_names,
    split,
)

__all__ = ["ClusterController", "ControlOutput", "ControllerConfig", "PidGains", "create_cluster_controller"]


def _finite_number(value: object, name: str, minimum: float = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < minimum:
        raise ValueError(f"{name}: must be a finite number >= {minimum:g}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class PidGains:
    """Gains of one regulated variable. kp (1/s), ki (1/s^2), kd (dimensionless) are >= 0.

    i_limit bounds the integral term in the variable's rate units (m/s or rad/s); 0 switches the integral off.
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    i_limit: float = 0.0

    def validated(self, name: str) -> PidGains:
        """Return self after checking every field; ValueError names the field (prefixed by name)."""
        for field in ("kp", "ki", "kd", "i_limit"):
            _finite_number(getattr(self, field), f"{name}.{field}")
        return self


@dataclass(frozen=True)
class ControllerConfig:
    """Validated controller configuration; build it with create_cluster_controller. gains: one per regulated
    variable, in the order of station.cluster_n.regulated_names(robot_count)."""

    gains: tuple[PidGains, ...]
    robot_speed_limit_mps: float
    signed_beta: bool = False
    limits: SingularityLimits = DEFAULT_LIMITS
    robot_count: int = 3
    avoidance: RobotAvoidance | None = None


@dataclass(frozen=True)
class ControlOutput:
    """One cycle's result. Arrays are fresh (views into one array owned by this result); the 6-vectors are ordered
    (xc, yc, thc, p, q, beta) (for N robots 2N-vectors, regulated_names order).

    robot_velocities: 3x2 (Nx2) commanded (xdot_i, ydot_i) in m/s, after the speed limit.
    measured_c: the measured C (9; 3N). errors: desired - measured (6; 2N, angles wrapped).
    cluster_command: commanded cluster rates before the speed limit (6; 2N), robot-robot avoidance included.
    scale: the speed-limit factor in (0, 1]. avoiding_pairs: pairs of robots within the robot-robot avoidance's
    influence radius this cycle (0 without avoidance).
    """

    robot_velocities: np.ndarray
    measured_c: np.ndarray
    errors: np.ndarray
    cluster_command: np.ndarray
    scale: float
    avoiding_pairs: int = 0


def create_cluster_controller(
    gains: Mapping[str, PidGains | Mapping[str, float]],
    robot_speed_limit_mps: float,
    *,
    signed_beta: bool | None = None,
    limits: SingularityLimits = DEFAULT_LIMITS,
    robot_count: int = 3,
    avoidance: RobotAvoidance | None = None,
) -> ClusterController:
    """Validate the gains once and return a controller.

    gains: one entry per regulated variable, keys exactly "xc", "yc", "thc", "p", "q", "beta" (for N robots those of
    station.cluster_n.regulated_names(N): "xc", "yc", "thc", "p2".."pN", "beta3".."betaN"); each a PidGains or a
    mapping with kp (required), ki, kd, i_limit. robot_speed_limit_mps > 0. robot_count: N in 2..64 (default 3).
    signed_beta: None means unsigned for 3 robots and signed for any other N; False is refused for N >= 4.
    avoidance: robot-robot avoidance added to the shape commands, or None. ValueError names the bad field.
    """
    if isinstance(robot_count, bool) or not isinstance(robot_count, int) or not (
            2 <= robot_count <= MAX_CLUSTER_ROBOTS):
        raise ValueError(f"robot_count: must be an integer in 2..{MAX_CLUSTER_ROBOTS}, got {robot_count!r}")
    if signed_beta is False and robot_count >= 4:
        raise ValueError(f"signed_beta: a cluster of {robot_count} robots has signed skew angles")
    signed = robot_count != 3 if signed_beta is None else bool(signed_beta)
    names = regulated_names(robot_count)
    if not isinstance(gains, Mapping):
        raise ValueError(f"gains: must be a mapping with keys {', '.join(names)}")
    missing = [n for n in names if n not in gains]
    unknown = sorted(set(gains) - set(names))
    if missing or unknown:
        raise ValueError(f"gains: missing {missing or 'nothing'}, unknown {unknown or 'nothing'}")
    if avoidance is not None and not isinstance(avoidance, RobotAvoidance):
        raise ValueError(f"avoidance: must be a RobotAvoidance or None, got {type(avoidance).__name__}")
    parsed = []
    for name in names:
        g = gains[name]
        if isinstance(g, Mapping):
            extra = sorted(set(g) - {"kp", "ki", "kd", "i_limit"})
            if extra or "kp" not in g:
                raise ValueError(f"gains.{name}: needs kp, may have ki, kd, i_limit; unknown keys {extra}")
            g = PidGains(**g)
        if not isinstance(g, PidGains):
            raise ValueError(f"gains.{name}: must be PidGains or a mapping, got {type(g).__name__}")
        parsed.append(g.validated(f"gains.{name}"))
    speed = _finite_number(robot_speed_limit_mps, "robot_speed_limit_mps")
    if speed <= 0.0:
        raise ValueError(f"robot_speed_limit_mps: must be > 0, got {robot_speed_limit_mps!r}")
    cfg = ControllerConfig(gains=tuple(parsed), robot_speed_limit_mps=speed, signed_beta=signed, limits=limits,
                           robot_count=robot_count, avoidance=avoidance)
    return ClusterController(cfg)


class ClusterController:
    """Cluster PID with feed-forward and J^-1 mapping; holds the integrals and the previous measurement."""

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        n = config.robot_count
        self.robot_count = n
        self.size = 2 * n  # regulated variables
        g = config.gains
        self._kp = [x.kp for x in g]
        self._ki = [x.ki for x in g]
        self._kd = [x.kd for x in g]
        self._ilim = [x.i_limit for x in g]
        # Angles are wrapped: thc, and the skew angles when signed (unsigned beta lives in (0, pi)).
        self._angle = [False, False, True] + [False] * (n - 1) + [config.signed_beta] * (n - 2)
        self._integral = [0.0] * self.size
        self._prev: list[float] | None = None

    def reset(self) -> None:
        """Clear the integrals and forget the previous measurement (the next derivative term is 0)."""
        self._integral = [0.0] * self.size
        self._prev = None

    @property
    def integrals(self) -> tuple[float, ...]:
        """The integral terms, one per regulated variable (m/s or rad/s)."""
        return tuple(self._integral)

    def update(self, dt_s: float, robots: object, desired: object, desired_rate: object) -> ControlOutput:
        """Run one control cycle.

        dt_s > 0: time since the previous cycle. robots: R (9; 3N) or a 3x3 (Nx3) array of (x, y, th) rows.
        desired, desired_rate: the 6 (2N) regulated values (xc, yc, thc, p, q, beta) and their rates.
        Raises ValueError for bad input and SingularConfigurationError when the measured shape is singular (the
        controller state is then unchanged).
        """
        if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s: must be a finite number > 0, got {dt_s!r}")
        return self._update(float(dt_s), finite_vector(robots, 3 * self.robot_count, "robots"),
                            finite_vector(desired, self.size, "desired"),
                            finite_vector(desired_rate, self.size, "desired_rate"))

    def _update(self, dt_s: float, r: list[float], c_des: list[float], rate_des: list[float]) -> ControlOutput:
        """update() on inputs already checked (dt_s > 0, lists of 3N, 2N and 2N finite floats): station.cycle's
        path."""
        cfg = self.config
        n = self.robot_count
        if n == 3:
            c = forward_scalar(*r, signed_beta=cfg.signed_beta)
            check_shape(c[6], c[7], c[8], signed_beta=cfg.signed_beta, limits=cfg.limits)
            hand = 1 if cfg.signed_beta else handedness_scalar(r[0], r[1], r[3], r[4], r[6], r[7])
            meas = [c[0], c[1], c[2], c[6], c[7], c[8]]
        else:
            c = forward_values(r, n)
            sides, betas = split(c, n)
            terms = check_formation(sides, betas, cfg.limits)
            hand = 1
            meas = c[0:3] + c[3 + n:]
        errors, command, candidate = self._pid(dt_s, meas, c_des, rate_des)
        pairs = 0
        if cfg.avoidance is not None:
            pairs = cfg.avoidance.add_shape_rates(r, n, command, beta_sign=hand)
        if n == 3:
            rates: tuple[float, ...] | list[float] = position_rates_scalar(c[2], c[6], c[7], c[8], *command, hand=hand)
        else:
            rates = position_rates_values(c[2], n, sides, betas, terms, command)
        fastest = max(map(math.hypot, rates[0::2], rates[1::2]))
        scale = 1.0
        if fastest > cfg.robot_speed_limit_mps:
            scale = cfg.robot_speed_limit_mps / fastest
        for k in range(self.size):
            grows = abs(candidate[k]) > abs(self._integral[k])
            if scale == 1.0 or not grows:
                self._integral[k] = candidate[k]
        self._prev = meas
        # One array for all four results (each np.array call costs about as much as the whole PID), cut into views.
        out = np.array([v * scale for v in rates] + list(c) + errors + command)
        size, n3 = self.size, 3 * n
        return ControlOutput(
            robot_velocities=out[:size].reshape(n, 2),
            measured_c=out[size:size + n3],
            errors=out[size + n3:2 * size + n3],
            cluster_command=out[2 * size + n3:],
            scale=scale,
            avoiding_pairs=pairs,
        )

    def _pid(self, dt_s: float, meas: list[float], c_des: list[float],
             rate_des: list[float]) -> tuple[list[float], list[float], list[float]]:
        """Errors, commands and candidate integrals of every regulated variable (integrals not yet stored)."""
        prev = self._prev
        size = self.size
        errors = [0.0] * size
        command = [0.0] * size
        candidate = [0.0] * size
        angle, ilim, kp, ki, kd, integral = self._angle, self._ilim, self._kp, self._ki, self._kd, self._integral
        for k in range(size):
            e = c_des[k] - meas[k]
            if angle[k]:
                e = wrap_pi(e)
            errors[k] = e
            integ = integral[k]
            lim = ilim[k]
            if lim > 0.0:
                new = integ + ki[k] * e * dt_s
                if math.isfinite(new):
                    integ = min(max(new, -lim), lim)
            candidate[k] = integ
            u = rate_des[k] + kp[k] * e + integ
            if prev is not None and kd[k] != 0.0:
                d = meas[k] - prev[k]
                if angle[k]:
                    d = wrap_pi(d)
                u += kd[k] * (rate_des[k] - d / dt_s)
            command[k] = u
        return errors, command, candidate

