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
