"""Cluster space control (paper Fig. 2): PID on (xc, yc, thc, p, q, beta) plus feed-forward, mapped by J^-1.

One cycle (ClusterController.update):
1. measured C = forward(R); the shape is checked against the singularity limits (refused: SingularConfigurationError);
2. per regulated variable: error e = desired - measured (wrapped for thc, and for beta when signed);
   command = desired rate (feed-forward) + kp e + integral + kd (desired rate - measured rate).
   The derivative acts on the measured rate (finite difference of the measurement, angle-aware); the setpoint's
   rate enters as the generator's analytic desired rate, never as a numerical derivative, so a setpoint step does
   not kick. The integral (ki e dt summed) is clamped to +-i_limit; i_limit = 0 switches the integral off.
   Anti-windup: while the speed limit scales the commands, an integral that would grow in magnitude is frozen.
3. Rdot = J^-1(measured C) Cdot; robot i's command is (xdot_i, ydot_i); phi_i are not regulated.
4. Speed limit: when the fastest robot exceeds robot_speed_limit_mps, all commands are scaled by one factor.

The hot path works on plain floats (no numpy), see station.cluster.position_rates_scalar.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from station.cluster import (
    DEFAULT_LIMITS,
    REGULATED_NAMES,
    SingularityLimits,
    check_shape,
    finite_vector,
    forward_scalar,
    handedness_scalar,
    position_rates_scalar,
    wrap_pi,
)

__all__ = ["ClusterController", "ControlOutput", "ControllerConfig", "PidGains", "create_cluster_controller"]

# Indices of the regulated variables in the 6-vectors (xc, yc, thc, p, q, beta).
_THC6, _BETA6 = 2, 5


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
    """Validated controller configuration; build it with create_cluster_controller."""

    gains: tuple[PidGains, PidGains, PidGains, PidGains, PidGains, PidGains]
    robot_speed_limit_mps: float
    signed_beta: bool = False
    limits: SingularityLimits = DEFAULT_LIMITS


@dataclass(frozen=True)
class ControlOutput:
    """One cycle's result. Arrays are fresh (views into one array owned by this result); the 6-vectors are ordered
    (xc, yc, thc, p, q, beta).

    robot_velocities: 3x2 commanded (xdot_i, ydot_i) in m/s, after the speed limit.
    measured_c: the measured C (9). errors: desired - measured (6, angles wrapped).
    cluster_command: commanded cluster rates before the speed limit (6). scale: the speed-limit factor in (0, 1].
    """

    robot_velocities: np.ndarray
    measured_c: np.ndarray
    errors: np.ndarray
    cluster_command: np.ndarray
    scale: float


def create_cluster_controller(
    gains: Mapping[str, PidGains | Mapping[str, float]],
    robot_speed_limit_mps: float,
    *,
    signed_beta: bool = False,
    limits: SingularityLimits = DEFAULT_LIMITS,
) -> ClusterController:
    """Validate the gains once and return a controller.

    gains: one entry per regulated variable, keys exactly "xc", "yc", "thc", "p", "q", "beta"; each a PidGains or
    a mapping with kp (required), ki, kd, i_limit. robot_speed_limit_mps > 0. ValueError names the bad field.
    """
    if not isinstance(gains, Mapping):
        raise ValueError(f"gains: must be a mapping with keys {', '.join(REGULATED_NAMES)}")
    missing = [n for n in REGULATED_NAMES if n not in gains]
    unknown = sorted(set(gains) - set(REGULATED_NAMES))
    if missing or unknown:
        raise ValueError(f"gains: missing {missing or 'nothing'}, unknown {unknown or 'nothing'}")
    parsed = []
    for name in REGULATED_NAMES:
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
    cfg = ControllerConfig(gains=tuple(parsed), robot_speed_limit_mps=speed, signed_beta=bool(signed_beta),
                           limits=limits)  # type: ignore[arg-type]
    return ClusterController(cfg)


class ClusterController:
    """Cluster PID with feed-forward and J^-1 mapping; holds the integrals and the previous measurement."""

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        g = config.gains
        self._kp = [x.kp for x in g]
        self._ki = [x.ki for x in g]
        self._kd = [x.kd for x in g]
        self._ilim = [x.i_limit for x in g]
        self._angle = [False, False, True, False, False, config.signed_beta]
        self._integral = [0.0] * 6
        self._prev: list[float] | None = None

    def reset(self) -> None:
        """Clear the integrals and forget the previous measurement (the next derivative term is 0)."""
        self._integral = [0.0] * 6
        self._prev = None

    @property
    def integrals(self) -> tuple[float, ...]:
        """The six integral terms (m/s or rad/s)."""
        return tuple(self._integral)

    def update(self, dt_s: float, robots: object, desired: object, desired_rate: object) -> ControlOutput:
        """Run one control cycle.

        dt_s > 0: time since the previous cycle. robots: R (9) or a 3x3 array of (x, y, th) rows.
        desired, desired_rate: the 6 regulated values (xc, yc, thc, p, q, beta) and their rates.
        Raises ValueError for bad input and SingularConfigurationError when the measured shape is singular (the
        controller state is then unchanged).
        """
        if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s: must be a finite number > 0, got {dt_s!r}")
        return self._update(float(dt_s), finite_vector(robots, 9, "robots"), finite_vector(desired, 6, "desired"),
                            finite_vector(desired_rate, 6, "desired_rate"))

    def _update(self, dt_s: float, r: list[float], c_des: list[float], rate_des: list[float]) -> ControlOutput:
        """update() on inputs already checked (dt_s > 0, lists of 9, 6 and 6 finite floats): station.cycle's path."""
        cfg = self.config
        c = forward_scalar(*r, signed_beta=cfg.signed_beta)
        check_shape(c[6], c[7], c[8], signed_beta=cfg.signed_beta, limits=cfg.limits)
        hand = 1 if cfg.signed_beta else handedness_scalar(r[0], r[1], r[3], r[4], r[6], r[7])
        meas = (c[0], c[1], c[2], c[6], c[7], c[8])
        prev = self._prev
        errors = [0.0] * 6
        command = [0.0] * 6
        candidate = [0.0] * 6
        angle, ilim, kp, ki, kd, integral = self._angle, self._ilim, self._kp, self._ki, self._kd, self._integral
        for k in range(6):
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
        rates = position_rates_scalar(c[2], c[6], c[7], c[8], *command, hand=hand)
        fastest = max(math.hypot(rates[0], rates[1]), math.hypot(rates[2], rates[3]), math.hypot(rates[4], rates[5]))
        scale = 1.0
        if fastest > cfg.robot_speed_limit_mps:
            scale = cfg.robot_speed_limit_mps / fastest
        for k in range(6):
            grows = abs(candidate[k]) > abs(self._integral[k])
            if scale == 1.0 or not grows:
                self._integral[k] = candidate[k]
        self._prev = list(meas)
        # One array for all four results (each np.array call costs about as much as the whole PID), cut into views.
        out = np.array([v * scale for v in rates] + list(c) + errors + command)
        return ControlOutput(
            robot_velocities=out[:6].reshape(3, 2),
            measured_c=out[6:15],
            errors=out[15:21],
            cluster_command=out[21:27],
            scale=scale,
        )

