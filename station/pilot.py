"""Cluster-space piloting: an operator drives the cluster's velocity and shape instead of the mission's reference.

A PilotSource is a reference source of the trajectory layer (station.cycle.ReferenceSource): the operator's
command is five normalised axes in [-1, 1], ``(vx, vy, turn, size, skew)``, scaled by the mission's trajectory
limits to rates of (xc, yc) in the world frame (m/s, +y north), thc (rad/s), the formation's size (p and q together,
m/s, keeping their ratio) and its skew beta (rad/s). The source integrates them into a reference that the station
follows like any mission's (rate- and acceleration-limited trajectory, cluster PID, J^-1, the robots' own obstacle
avoidance still on). A command older than ``command_timeout_s`` counts as zero (a dead man's switch: a console
that stops sending stops the cluster). The shape stays within ``ShapeBounds`` (robots never closer than the
mission's minimum spacing, beta away from its singularities); an axis pushing against a bound stops there.

    pilot = PilotSource(mission, start=(xc, yc, thc, p, q, beta), t_s=now)
    station.set_reference(pilot)
    pilot.command(now, (0.0, 1.0, 0.0, 0.0, 0.0))      # north at the mission's centroid speed limit
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from station.cluster import finite_vector, wrap_pi
from station.missions import MIN_ROBOT_SPACING_M, Mission
from station.tracker import TargetEstimate

__all__ = ["AXES", "PilotSource", "ShapeBounds", "shape_bounds"]

AXES = ("vx", "vy", "turn", "size", "skew")
DEFAULT_COMMAND_TIMEOUT_S = 0.5
MIN_BETA_RAD = math.radians(25.0)
SIZE_RANGE = (0.5, 2.0)  # the piloted formation's sides stay within these multiples of the mission's


@dataclass(frozen=True)
class ShapeBounds:
    """Allowed shape while piloting: each of p, q in [side_min_m, side_max_m], |beta| in [beta_min_rad,
    beta_max_rad], and the third side (robots 2-3) at least spacing_m."""

    side_min_m: float
    side_max_m: float
    beta_min_rad: float
    beta_max_rad: float
    spacing_m: float

    def contains(self, p: float, q: float, beta: float) -> bool:
        third = math.sqrt(max(p * p + q * q - 2.0 * p * q * math.cos(beta), 0.0))
        return (self.side_min_m <= p <= self.side_max_m and self.side_min_m <= q <= self.side_max_m
                and self.beta_min_rad <= abs(beta) <= self.beta_max_rad and third >= self.spacing_m)


def shape_bounds(mission: Mission) -> ShapeBounds:
    """The bounds for piloting a mission's formation: sides from half to twice the mission's (never below the
    robots' spacing), beta at least 25 degrees from 0 and from pi."""
    s = mission.shape
    small, large = min(s.p_m, s.q_m), max(s.p_m, s.q_m)
    return ShapeBounds(side_min_m=max(MIN_ROBOT_SPACING_M, SIZE_RANGE[0] * small), side_max_m=SIZE_RANGE[1] * large,
                       beta_min_rad=MIN_BETA_RAD, beta_max_rad=math.pi - MIN_BETA_RAD, spacing_m=MIN_ROBOT_SPACING_M)


class PilotSource:
    """The operator's reference (see the module docstring). Raises ValueError for a bad start or command."""

    def __init__(self, mission: Mission, start: Sequence[float], t_s: float, *,
                 command_timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S) -> None:
        lim = mission.trajectory
        self.max_rates = (lim.centroid_speed_mps, lim.centroid_speed_mps, lim.turn_rate_radps, lim.shape_rate_mps,
                          lim.beta_rate_radps)
        self.bounds = shape_bounds(mission)
        self.command_timeout_s = command_timeout_s
        ref = finite_vector(start, 6, "start")
        ref[2] = wrap_pi(ref[2])
        ref[3], ref[4], ref[5] = self._clamp_shape(ref[3], ref[4], ref[5])
        self._ref = ref
        self._t = float(t_s)
        self._axes = (0.0,) * 5
        self._command_t = -math.inf

    @property
    def axes(self) -> tuple[float, ...]:
        """The last command (normalised axes)."""
        return self._axes

    def command(self, t_s: float, axes: Sequence[float]) -> None:
        """Take the operator's axes (vx, vy, turn, size, skew), each clipped to [-1, 1], at time t_s."""
        values = finite_vector(axes, 5, "axes")
        self._axes = tuple(min(max(v, -1.0), 1.0) for v in values)
        self._command_t = float(t_s)

    def rates(self, t_s: float) -> list[float]:
        """The commanded rates (xc, yc, thc, p, q, beta) at t_s (zeros once the command is stale)."""
        if t_s - self._command_t > self.command_timeout_s:
            return [0.0] * 6
        vx, vy, turn, size, skew = (a * m for a, m in zip(self._axes, self.max_rates, strict=True))
        speed = math.hypot(vx, vy)
        if speed > self.max_rates[0]:  # diagonal keys: the centroid speed limit holds as a vector
            vx, vy = vx * self.max_rates[0] / speed, vy * self.max_rates[0] / speed
        p, q = self._ref[3], self._ref[4]
        side = max(p, q)
        return [vx, vy, turn, size * p / side, size * q / side, skew]

    def reference(self, t_s: float, target: TargetEstimate, formed: bool) -> tuple[list[float], list[float]]:
        """The piloted reference and its rate at t_s, integrated from the last call (target and formed unused:
        the operator, not the target, places the cluster)."""
        rate = self.rates(t_s)
        dt = max(0.0, t_s - self._t)
        self._t = t_s
        ref = self._ref
        ref[0] += rate[0] * dt
        ref[1] += rate[1] * dt
        ref[2] = wrap_pi(ref[2] + rate[2] * dt)
        p, q, beta = ref[3] + rate[3] * dt, ref[4] + rate[4] * dt, ref[5] + rate[5] * dt
        if self.bounds.contains(p, q, beta):
            ref[3], ref[4], ref[5] = p, q, beta
        else:  # against a bound: that part of the shape stops where it is
            rate[3] = rate[4] = rate[5] = 0.0
        return list(ref), rate

    def _clamp_shape(self, p: float, q: float, beta: float) -> tuple[float, float, float]:
        b = self.bounds
        p = min(max(p, b.side_min_m), b.side_max_m)
        q = min(max(q, b.side_min_m), b.side_max_m)
        sign = -1.0 if beta < 0 else 1.0
        return p, q, sign * min(max(abs(beta), b.beta_min_rad), b.beta_max_rad)
