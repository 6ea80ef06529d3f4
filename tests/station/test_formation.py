"""Formation geometry: regular polygons, robot positions of a shape, closest pairs, the target-inside-the-polygon
check (vectorized over samples, as a run's report needs it) and crossed polygons."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station.cluster_common import SingularConfigurationError
from station.formation import Formation, closest_pair, inside_polygon, polygon_crossing, positions, regular_formation


def test_regular_formation_is_the_chords_and_inscribed_angles_of_the_circle() -> None:
    hexagon = regular_formation(6, 2.0)
    np.testing.assert_allclose(hexagon.sides_m, [2.0, 2.0 * math.sqrt(3.0), 4.0, 2.0 * math.sqrt(3.0), 2.0])
    np.testing.assert_allclose(hexagon.betas_rad, np.radians([30.0, 60.0, 90.0, 120.0]))
    xy = positions(hexagon, thc_rad=0.3)
    np.testing.assert_allclose(np.hypot(xy[:, 0], xy[:, 1]), 2.0, atol=1e-12)
    np.testing.assert_allclose(xy.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(xy[0], [2.0 * math.sin(0.3), 2.0 * math.cos(0.3)], atol=1e-12)
    assert closest_pair(xy)[0] == pytest.approx(2.0)  # neighbours, all equally far
    assert regular_formation(2, 1.0) == Formation((2.0,), ())


def test_formation_sizes_are_checked() -> None:
    with pytest.raises(ValueError, match="betas_rad"):
        Formation((1.0, 1.0), ())
    with pytest.raises(ValueError, match="sides_m"):
        Formation((), ())
    with pytest.raises(SingularConfigurationError, match="centroid"):
        positions(Formation((2.0, 2.0, 2.0), (2 * math.pi / 3, -2 * math.pi / 3)))


def inside_triangle(robots_xy: np.ndarray, point_xy: np.ndarray) -> np.ndarray:
    """The plain reference: inside (or on) the triangle when the point is on one side of all three edges."""
    signs = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        e = robots_xy[:, j] - robots_xy[:, i]
        w = point_xy - robots_xy[:, i]
        signs.append(e[:, 0] * w[:, 1] - e[:, 1] * w[:, 0])
    s = np.column_stack(signs)
    return np.all(s >= 0, axis=1) | np.all(s <= 0, axis=1)


def test_inside_polygon_agrees_with_the_triangle_test_for_three_robots() -> None:
    rng = np.random.default_rng(1)
    robots = rng.uniform(-3.0, 3.0, (5000, 3, 2))
    points = rng.uniform(-3.0, 3.0, (5000, 2))
    np.testing.assert_array_equal(inside_polygon(robots, points), inside_triangle(robots, points))


def test_inside_polygon_of_n_robots_over_samples() -> None:
    square = np.array([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])
    samples = np.stack([square, square[::-1], square + [2.0, 0.0]])
    assert inside_polygon(samples, np.zeros((3, 2))).tolist() == [True, True, False]  # either numbering
    notch = np.array([[-2.0, 0.0], [-1.0, 1.5], [0.0, 0.3], [1.0, 1.5], [2.0, 0.0]])
    assert not inside_polygon(notch, notch.mean(axis=0)) and inside_polygon(notch, [0.0, 0.1])
    assert inside_polygon(square, [0.5, 0.5])  # on an edge counts as inside
    assert not inside_polygon(np.zeros((4, 2, 2)), np.zeros((4, 2))).any()  # two robots enclose nothing


def test_polygon_crossing_names_the_first_pair_of_crossing_edges() -> None:
    square = np.array([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])
    assert polygon_crossing(square) is None
    bow_tie = square[[0, 2, 1, 3]]
    assert polygon_crossing(bow_tie) == (0, 2)  # edges 1-2 and 3-4 of the bow tie cross


def _segments_cross(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    """Proper crossing of two segments, solved as p1 + s (p2 - p1) = q1 + u (q2 - q1) with 0 < s, u < 1."""
    d = np.array([p2 - p1, q1 - q2]).T
    if abs(np.linalg.det(d)) < 1e-12:
        return False
    s, u = np.linalg.solve(d, q1 - p1)
    return bool(0.0 < s < 1.0 and 0.0 < u < 1.0)


def _even_odd_inside(poly: np.ndarray, point: np.ndarray) -> bool:
    """Ray casting to +x (for simple polygons it agrees with the winding number)."""
    inside = False
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        if (a[1] > point[1]) != (b[1] > point[1]):
            x = a[0] + (point[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            inside ^= bool(point[0] < x)
    return inside


def test_polygon_crossing_and_inside_polygon_agree_with_independent_geometry_on_random_polygons() -> None:
    rng = np.random.default_rng(21)
    crossed = simple = 0
    for _ in range(300):
        n = int(rng.integers(4, 8))
        poly = rng.uniform(-2.0, 2.0, (n, 2))
        pairs = [(a, b) for a in range(n) for b in range(a + 2, n) if (b + 1) % n != a
                 and _segments_cross(poly[a], poly[(a + 1) % n], poly[b], poly[(b + 1) % n])]
        assert polygon_crossing(poly) == (pairs[0] if pairs else None), poly
        if pairs:
            crossed += 1
            continue
        simple += 1
        points = rng.uniform(-2.5, 2.5, (40, 2))
        expected = [_even_odd_inside(poly, p) for p in points]
        got = inside_polygon(np.repeat(poly[None], len(points), axis=0), points)
        assert got.tolist() == expected, poly
    assert crossed > 50 and simple > 50  # both kinds were tried
