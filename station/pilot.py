"""Cluster-space piloting: an operator drives the cluster's velocity and shape instead of the mission's reference.

A PilotSource is a reference source of the trajectory layer (station.cycle.ReferenceSource): the operator's
command is five normalised axes in [-1, 1], ``(vx, vy, turn, size, skew)``, scaled by the mission's trajectory
limits to rates of (xc, yc) in the world frame (m/s, +y north), thc (rad/s), the formation's size (every side
p2..pN together, m/s for the longest, keeping their ratios) and its skew (every angle beta3..betaN together, rad/s
for the widest, keeping their ratios; a cluster of two robots has none). The source integrates them into a
reference of the 2N regulated variables (xc, yc, thc, p2..pN, beta3..betaN) that the station follows like any
mission's (rate- and acceleration-limited trajectory, cluster PID, J^-1, the robots' own obstacle avoidance still
on). A command older than ``command_timeout_s`` counts as zero (a dead man's switch: a console that stops sending
stops the cluster). The shape stays within ``ShapeBounds`` (robots never closer than the mission's minimum spacing,
the skew angles away from 0 and pi); a shape axis pushing against a bound stops there.

    pilot = PilotSource(mission, start=(xc, yc, thc, p2, .., pN, beta3, .., betaN), t_s=now)
    station.set_reference(pilot)
    pilot.command(now, (0.0, 1.0, 0.0, 0.0, 0.0))      # north at the mission's centroid speed limit
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from station.cluster import SingularConfigurationError, finite_vector, wrap_pi
from station.formation import Formation, closest_pair, positions
from station.missions import MIN_ROBOT_SPACING_M, Mission
from station.tracker import TargetEstimate

__all__ = ["AXES", "PilotSource", "ShapeBounds", "shape_bounds"]

AXES = ("vx", "vy", "turn", "size", "skew")
DEFAULT_COMMAND_TIMEOUT_S = 0.5
MIN_BETA_RAD = math.radians(25.0)
SIZE_RANGE = (0.5, 2.0)  # the piloted formation's sides stay within these multiples of the mission's


@dataclass(frozen=True)
class ShapeBounds:
    """Allowed shape while piloting: every side p_k in [side_min_m, side_max_m], every |beta_k| in [beta_min_rad,
    beta_max_rad], no two robots closer than spacing_m, and no singular formation."""

    side_min_m: float
    side_max_m: float
    beta_min_rad: float
    beta_max_rad: float
    spacing_m: float

    def contains(self, sides: Sequence[float], betas: Sequence[float]) -> bool:
        if not all(self.side_min_m <= p <= self.side_max_m for p in sides):
            return False
        if not all(self.beta_min_rad <= abs(b) <= self.beta_max_rad for b in betas):
            return False
        try:
            xy = positions(Formation(tuple(sides), tuple(betas)))
        except (SingularConfigurationError, ValueError):
            return False
        return closest_pair(xy)[0] >= self.spacing_m


def shape_bounds(mission: Mission) -> ShapeBounds:
    """The bounds for piloting a mission's formation: sides from half the shortest to twice the longest of the
    mission's (never below the robots' spacing); skew angles at most pi - 25 degrees and at least 25 degrees, or
    half the mission's narrowest when that is narrower (a cluster of many robots)."""
    f = mission.formation
    narrowest = min((abs(b) for b in f.betas_rad), default=MIN_BETA_RAD)
    return ShapeBounds(side_min_m=max(MIN_ROBOT_SPACING_M, SIZE_RANGE[0] * min(f.sides_m)),
                       side_max_m=SIZE_RANGE[1] * max(f.sides_m), beta_min_rad=min(MIN_BETA_RAD, 0.5 * narrowest),
                       beta_max_rad=math.pi - MIN_BETA_RAD, spacing_m=MIN_ROBOT_SPACING_M)


class PilotSource:
    """The operator's reference (see the module docstring). Raises ValueError for a bad start or command."""

    def __init__(self, mission: Mission, start: Sequence[float], t_s: float, *,
                 command_timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S) -> None:
        n = mission.robot_count
        lim = mission.trajectory
        self.max_rates = (lim.centroid_speed_mps, lim.centroid_speed_mps, lim.turn_rate_radps, lim.shape_rate_mps,
                          lim.beta_rate_radps)
        self.bounds = shape_bounds(mission)
        self.command_timeout_s = command_timeout_s
        ref = finite_vector(start, 2 * n, "start")
        ref[2] = wrap_pi(ref[2])
        self._sides = slice(3, 2 + n)
        self._betas = slice(2 + n, 2 * n)
        if not self.bounds.contains(ref[self._sides], ref[self._betas]):
            ref[3:] = mission.formation.values  # a start outside the bounds: from the mission's own shape
        self._ref = ref
        self._t = float(t_s)
        self._axes = (0.0,) * len(AXES)
        self._command_t = -math.inf

    @property
    def axes(self) -> tuple[float, ...]:
        """The last command (normalised axes)."""
        return self._axes

    def command(self, t_s: float, axes: Sequence[float]) -> None:
        """Take the operator's axes (vx, vy, turn, size, skew), each clipped to [-1, 1], at time t_s."""
        values = finite_vector(axes, len(AXES), "axes")
        self._axes = tuple(min(max(v, -1.0), 1.0) for v in values)
        self._command_t = float(t_s)

    def rates(self, t_s: float) -> list[float]:
        """The commanded rates of the 2N regulated variables at t_s (zeros once the command is stale)."""
        if t_s - self._command_t > self.command_timeout_s:
            return [0.0] * len(self._ref)
        vx, vy, turn, size, skew = (a * m for a, m in zip(self._axes, self.max_rates, strict=True))
        speed = math.hypot(vx, vy)
        if speed > self.max_rates[0]:  # diagonal keys: the centroid speed limit holds as a vector
            vx, vy = vx * self.max_rates[0] / speed, vy * self.max_rates[0] / speed
        sides, betas = self._ref[self._sides], self._ref[self._betas]
        longest = max(sides)
        widest = max((abs(b) for b in betas), default=1.0)
        return [vx, vy, turn, *(size * p / longest for p in sides), *(skew * b / widest for b in betas)]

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
        for part in (self._sides, self._betas):  # size, then skew: each stops at its own bound
            if not any(rate[part]):
                continue
            shape = list(ref)
            shape[part] = [v + r * dt for v, r in zip(ref[part], rate[part], strict=True)]
            if self.bounds.contains(shape[self._sides], shape[self._betas]):
                ref[part] = shape[part]
            else:  # against a bound: this part of the shape stops where it is
                rate[part] = [0.0] * (part.stop - part.start)
        return list(ref), rate
