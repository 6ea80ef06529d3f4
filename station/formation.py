"""Formation shapes of N-robot clusters and their geometry: regular polygons, robot spacing, and the entrapment's
escape-window check (the target inside the polygon of the robots taken in their numbering order).

A Formation is the shape part of C: sides_m = (p2..pN) and betas_rad = (beta3..betaN), signed skew angles
(station.cluster_n). Pure functions and frozen data; numpy for the vectorized checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from station.cluster_n import MAX_CLUSTER_ROBOTS, MIN_CLUSTER_ROBOTS, check_formation, inverse_values

__all__ = ["Formation", "closest_pair", "inside_polygon", "polygon_crossing", "positions", "regular_formation"]


@dataclass(frozen=True)
class Formation:
    """The shape of an N-robot cluster: sides_m = (p2..pN) in metres, betas_rad = (beta3..betaN) in radians."""

    sides_m: tuple[float, ...]
    betas_rad: tuple[float, ...]

    def __post_init__(self) -> None:
        if not MIN_CLUSTER_ROBOTS - 1 <= len(self.sides_m) <= MAX_CLUSTER_ROBOTS - 1:
            raise ValueError(f"sides_m: must hold N - 1 sides for N = {MIN_CLUSTER_ROBOTS}..{MAX_CLUSTER_ROBOTS} "
                             f"robots, got {len(self.sides_m)}")
        if len(self.betas_rad) != len(self.sides_m) - 1:
            raise ValueError(f"betas_rad: must hold N - 2 = {len(self.sides_m) - 1} angles, got {len(self.betas_rad)}")

    @property
    def robot_count(self) -> int:
        return len(self.sides_m) + 1

    @property
    def values(self) -> tuple[float, ...]:
        """(p2..pN, beta3..betaN): the shape part of the regulated variables."""
        return (*self.sides_m, *self.betas_rad)


def regular_formation(robot_count: int, radius_m: float) -> Formation:
    """N robots evenly on a circle of radius_m about the centroid, numbered counter-clockwise (robot 1 where thc
    points): p_k = 2 radius sin(pi (k - 1) / N) (the chords) and beta_k = pi (k - 2) / N (inscribed angles)."""
    n = robot_count
    sides = tuple(2.0 * radius_m * math.sin(math.pi * (k - 1) / n) for k in range(2, n + 1))
    betas = tuple(math.pi * (k - 2) / n for k in range(3, n + 1))
    return Formation(sides, betas)


def positions(formation: Formation, thc_rad: float = 0.0) -> np.ndarray:
    """Robot positions (N x 2) of the formation with its centroid at the origin and orientation thc_rad.
    Raises SingularConfigurationError for a singular shape (station.cluster_n.check_formation)."""
    n = formation.robot_count
    terms = check_formation(list(formation.sides_m), list(formation.betas_rad))
    r = inverse_values([0.0, 0.0, thc_rad, *([0.0] * n), *formation.values], n, terms)
    return np.array(r).reshape(n, 3)[:, 0:2]


def closest_pair(xy: np.ndarray) -> tuple[float, int, int]:
    """(distance, i, j) of the two closest points of xy (N x 2), i < j, 0-based."""
    pts = np.asarray(xy, dtype=float)
    d = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
    d[np.tril_indices(len(pts))] = np.inf
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    return float(d[i, j]), int(i), int(j)


def inside_polygon(xy: np.ndarray, point: np.ndarray) -> np.ndarray:
    """For each sample: True when point (..., 2) lies strictly inside the polygon of xy (..., N, 2), the robots in
    their numbering order (edges 1-2, 2-3, ..., N-1); nonzero winding number, so a crossed polygon counts what it
    winds around. Fewer than 3 robots enclose nothing (all False). A point on an edge counts as inside."""
    pts = np.asarray(xy, dtype=float)
    p = np.asarray(point, dtype=float)
    if pts.shape[-2] < 3:
        return np.zeros(pts.shape[:-2], dtype=bool)
    a = pts - p[..., None, :]
    b = np.roll(a, -1, axis=-2)
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    on_edge = (np.abs(cross) <= 1e-12 * (1.0 + np.abs(dot))) & (dot <= 0.0)
    winding = np.sum(np.arctan2(cross, dot), axis=-1) / (2.0 * math.pi)
    return (np.abs(winding) > 0.5) | np.any(on_edge, axis=-1)


def polygon_crossing(xy: np.ndarray) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges (a, b) of the polygon xy (N x 2, numbering order) that cross, edge a
    joining robots a+1 and a+2 (1-based, wrapping): None for a simple polygon."""
    pts = np.asarray(xy, dtype=float)
    n = len(pts)

    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    for a in range(n):
        p1, p2 = pts[a], pts[(a + 1) % n]
        for b in range(a + 2, n):
            if (b + 1) % n == a:
                continue  # adjacent through the wrap
            q1, q2 = pts[b], pts[(b + 1) % n]
            if orient(p1, p2, q1) * orient(p1, p2, q2) < 0 and orient(q1, q2, p1) * orient(q1, q2, p2) < 0:
                return a, b
    return None
