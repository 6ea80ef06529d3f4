"""Desired cluster trajectory: rate- and acceleration-limited approach from any start to a moving reference.

The generator holds a desired state (xc, yc, thc, p, q, beta) and its rate (for N robots the 2N regulated variables
(xc, yc, thc, p2..pN, beta3..betaN): every p_k has the shape limits, every beta_k the beta limits). Each step it
steers that state towards the mission reference: the wanted rate is the reference rate plus an approach rate toward
the reference (min of the rate limit, the braking profile sqrt(2 a d) and settle_gain_per_s * d), and the actual rate
moves toward the wanted one by at most accel * dt. The centroid is limited as a 2-D vector (straight approach);
thc takes the shortest way round; beta moves without wrapping (with signed beta from negative to positive it
passes through 0, never through pi where kappa vanishes for p = q).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from station.cluster import finite_vector, wrap_pi

__all__ = ["FORMED_HYSTERESIS", "TrajectoryGenerator", "TrajectoryLimits"]

# Once formed, the generator counts as formed until it is this many times the formed tolerances away.
FORMED_HYSTERESIS = 4.0


@dataclass(frozen=True)
class TrajectoryLimits:
    """Rate and acceleration limits of the desired cluster trajectory (all > 0)."""

    centroid_speed_mps: float = 0.4
    centroid_accel_mps2: float = 0.2
    turn_rate_radps: float = 0.4
    turn_accel_radps2: float = 0.2
    shape_rate_mps: float = 0.3
    shape_accel_mps2: float = 0.2
    beta_rate_radps: float = 0.3
    beta_accel_radps2: float = 0.2
    settle_gain_per_s: float = 1.0
    formed_position_m: float = 0.05
    formed_angle_rad: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"{f.name}: must be a finite number > 0, got {value!r}")


def _approach(distance: float, rate_max: float, accel_max: float, gain: float) -> float:
    """Approach speed toward a reference `distance` away (>= 0): linear near it, braking-limited, capped."""
    return min(rate_max, math.sqrt(2.0 * accel_max * distance), gain * distance)


def _toward(current: float, wanted: float, step_max: float) -> float:
    return current + min(max(wanted - current, -step_max), step_max)


class TrajectoryGenerator:
    """Rate- and acceleration-limited desired cluster trajectory; call reset() with the measured start.

    robot_count: N (2..64; default the paper's 3): the state has 2N values (xc, yc, thc, p2..pN, beta3..betaN).
    """

    def __init__(self, limits: TrajectoryLimits, robot_count: int = 3) -> None:
        if isinstance(robot_count, bool) or not isinstance(robot_count, int) or not 2 <= robot_count <= 64:
            raise ValueError(f"robot_count: must be an integer in 2..64, got {robot_count!r}")
        self.limits = limits
        self.size = 2 * robot_count
        n_sides = robot_count - 1
        # (index, rate limit, acceleration limit) of each variable after the centroid; positions, then angles.
        self._scalar = (
            (2, limits.turn_rate_radps, limits.turn_accel_radps2),
            *((3 + k, limits.shape_rate_mps, limits.shape_accel_mps2) for k in range(n_sides)),
            *((3 + n_sides + k, limits.beta_rate_radps, limits.beta_accel_radps2) for k in range(robot_count - 2)),
        )
        self._positions = range(3, 3 + n_sides)
        self._angles = (2, *range(3 + n_sides, self.size))
        self._c: list[float] | None = None
        self._v = [0.0] * self.size
        self._formed = False

    @property
    def started(self) -> bool:
        """True once reset() has set a start state."""
        return self._c is not None

    def reset(self, start: object) -> None:
        """Start from `start` (the 2N regulated values, e.g. the measured cluster) at rest."""
        c = finite_vector(start, self.size, "start")
        c[2] = wrap_pi(c[2])
        self._c = c
        self._v = [0.0] * self.size
        self._formed = False

    def step(self, dt_s: float, reference: object, reference_rate: object) -> tuple[list[float], list[float], bool]:
        """Advance by dt_s (> 0) toward the reference (2N values) moving at reference_rate (2N values).

        Returns (desired, desired_rate, formed): formed becomes True when the desired state comes within the
        formed tolerances of the reference (position and shape in metres, angles in radians) and stays True until
        it is more than FORMED_HYSTERESIS times as far (so a noisy target estimate does not make it flicker).
        Raises ValueError for bad input or when reset() was never called.
        """
        if self._c is None:
            raise ValueError("TrajectoryGenerator.step: call reset() with the start state first")
        if isinstance(dt_s, bool) or not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s: must be a finite number > 0, got {dt_s!r}")
        return self._step(float(dt_s), finite_vector(reference, self.size, "reference"),
                          finite_vector(reference_rate, self.size, "reference_rate"))

    def _step(self, dt_s: float, ref: list[float], ref_rate: list[float]) -> tuple[list[float], list[float], bool]:
        """step() on inputs already checked (started, dt_s > 0, two lists of 2N finite floats): station.cycle's
        path."""
        lim = self.limits
        c, v = self._c, self._v
        if c is None:
            raise ValueError("TrajectoryGenerator.step: call reset() with the start state first")
        # Centroid as a vector.
        ex, ey = ref[0] - c[0], ref[1] - c[1]
        dist = math.hypot(ex, ey)
        speed = _approach(dist, lim.centroid_speed_mps, lim.centroid_accel_mps2, lim.settle_gain_per_s)
        wx, wy = ref_rate[0], ref_rate[1]
        if dist > 0.0:
            wx += speed * ex / dist
            wy += speed * ey / dist
        wanted_norm = math.hypot(wx, wy)
        if wanted_norm > lim.centroid_speed_mps:
            wx, wy = wx * lim.centroid_speed_mps / wanted_norm, wy * lim.centroid_speed_mps / wanted_norm
        dvx, dvy = wx - v[0], wy - v[1]
        dv = math.hypot(dvx, dvy)
        dv_max = lim.centroid_accel_mps2 * dt_s
        if dv > dv_max:
            dvx, dvy = dvx * dv_max / dv, dvy * dv_max / dv
        v[0] += dvx
        v[1] += dvy
        errors = [0.0] * self.size
        errors[0] = dist
        for k, rate_max, accel_max in self._scalar:
            e = ref[k] - c[k]
            if k == 2:
                e = wrap_pi(e)
            errors[k] = abs(e)
            wanted = ref_rate[k] + math.copysign(_approach(abs(e), rate_max, accel_max, lim.settle_gain_per_s), e)
            wanted = min(max(wanted, -rate_max), rate_max)
            v[k] = _toward(v[k], wanted, accel_max * dt_s)
        for k in range(self.size):
            c[k] += v[k] * dt_s
        c[2] = wrap_pi(c[2])
        factor = FORMED_HYSTERESIS if self._formed else 1.0
        self._formed = (
            max(errors[0], *(errors[k] for k in self._positions)) <= factor * lim.formed_position_m
            and max(errors[k] for k in self._angles) <= factor * lim.formed_angle_rad
        )
        return list(c), list(v), self._formed
