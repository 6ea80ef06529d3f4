"""Robot-robot collision avoidance in cluster space, in the station: robots closing in on each other are pushed
apart by shape commands, whatever their number and wherever they start.

Every pair of robots (i, j) closer than the influence radius R carries the paper's potential (eq. 27-28, a circle:
nu = xi = 1) on their distance d:
    V = (min{0, (d^2 - R^2)/(d^2 - r^2)})^2,
    for r < d < R:  dV/dr_i = 4 (R^2 - r^2)(d^2 - R^2)(r_i - r_j) / (d^2 - r^2)^3
(the gradient of firmware/core/avoidance.h, pointing toward robot j). As in the firmware's obstacle avoidance,
each pair's gradient is saturated to gradient_limit = max_speed_mps / gain_m2ps, a pair at d <= r (an emergency)
contributes the full limit along the line between them, and each robot's sum is saturated again; robot i's
repulsive velocity is v_i = -gain grad_i. The default limit (10 m/s, far above any robot's speed) keeps the barrier
steep: near r the repulsion outweighs the PID's pull, whatever the formation's size, and the speed limit below
then slows the whole cluster while a pair is that close.
Those velocities enter the cluster space, not the robots: the station adds
    Cdot_shape = (shape rows of J(R)) v
to the PID's commands of the shape variables (p_k, beta_k), and J^-1 maps the sum, so the one-factor speed limit
keeps the direction of the whole cluster command, avoidance included. Only the centroid and orientation rows of
J(R) v are left out: they are a rigid motion of the whole formation (a translation and a turn about the centroid),
which changes no distance between robots. So every pairwise distance changes exactly as the robot-level potential
field would make it, while the cluster's position and orientation stay the mission's (the centroid keeps on the
target). This is the cluster-space collision avoidance of Kitts, Stanhouse and Chindaphorn (IROS 2009, the paper's
reference [15]), written for any number of robots.

Stateless: RobotAvoidance holds its validated configuration only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from station.cluster_n import shape_rates_values

__all__ = ["RobotAvoidance", "RobotAvoidanceConfig"]


@dataclass(frozen=True)
class RobotAvoidanceConfig:
    """influence_radius_m (R) > collision_radius_m (r) > 0, between robot centres; gain_m2ps (k) > 0;
    max_speed_mps > 0: the largest repulsive speed one robot gets (k times the gradient limit)."""

    influence_radius_m: float = 1.0
    collision_radius_m: float = 0.6
    gain_m2ps: float = 0.05
    max_speed_mps: float = 10.0

    def __post_init__(self) -> None:
        for name in ("influence_radius_m", "collision_radius_m", "gain_m2ps", "max_speed_mps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
        if not self.collision_radius_m < self.influence_radius_m:
            raise ValueError(f"collision_radius_m: must be below influence_radius_m ({self.influence_radius_m:g}), "
                             f"got {self.collision_radius_m:g}")


class RobotAvoidance:
    """The pairwise potential field of the module docstring, for robots given as R (x, y, th per robot)."""

    def __init__(self, config: RobotAvoidanceConfig) -> None:
        self.config = config
        self._big2 = config.influence_radius_m ** 2
        self._small2 = config.collision_radius_m ** 2
        self._limit = config.max_speed_mps / config.gain_m2ps

    def velocities(self, r: list[float], n: int) -> tuple[list[float], int]:
        """Each robot's repulsive velocity (xdot1, ydot1, ..., 2n floats, m/s) and the number of pairs closer
        than R. r: 3n finite floats (x, y, th per robot). All zeros when no pair is within R."""
        big2, small2, limit = self._big2, self._small2, self._limit
        grad = [0.0] * (2 * n)
        pairs = 0
        for i in range(n - 1):
            xi, yi = r[3 * i], r[3 * i + 1]
            for j in range(i + 1, n):
                dx, dy = xi - r[3 * j], yi - r[3 * j + 1]
                d2 = dx * dx + dy * dy
                if d2 >= big2:
                    continue
                pairs += 1
                if d2 <= small2:  # emergency: the full limit along the line between them (a fixed one if they meet)
                    d = math.sqrt(d2)
                    gx, gy = (-limit * dx / d, -limit * dy / d) if d > 0.0 else (-limit, 0.0)
                else:
                    f = 4.0 * (big2 - small2) * (d2 - big2) / (d2 - small2) ** 3
                    gx, gy = f * dx, f * dy  # points from robot i toward robot j
                    size = math.hypot(gx, gy)
                    if size > limit:
                        gx, gy = gx * limit / size, gy * limit / size
                grad[2 * i] += gx
                grad[2 * i + 1] += gy
                grad[2 * j] -= gx
                grad[2 * j + 1] -= gy
        k = self.config.gain_m2ps
        out = [0.0] * (2 * n)
        if pairs:
            for i in range(n):
                gx, gy = grad[2 * i], grad[2 * i + 1]
                size = math.hypot(gx, gy)
                scale = k * (limit / size if size > limit else 1.0)
                out[2 * i], out[2 * i + 1] = -scale * gx, -scale * gy
        return out, pairs

    def add_shape_rates(self, r: list[float], n: int, command: list[float], *, beta_sign: int = 1) -> int:
        """Add the avoidance's shape rates to command (the 2n regulated rates, xc, yc, thc first: those three are
        left alone) and return the number of pairs closer than R (0: command unchanged).

        r: 3n finite floats whose shape has been checked (no p_k of 0). beta_sign: -1 for the 3-robot cluster's
        unsigned beta of a clockwise-numbered formation (its beta is minus the signed angle), else +1.
        """
        v, pairs = self.velocities(r, n)
        if pairs:
            rates = shape_rates_values(r, n, v)
            sides = n - 1
            for k, rate in enumerate(rates):
                command[3 + k] += rate if k < sides else beta_sign * rate
        return pairs
