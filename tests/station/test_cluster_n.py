"""N-robot cluster kinematics (N = 2..12 and beyond): round trips, J J^-1 = I, finite differences, the O(N) hot-path
forms, the 3-robot special case against the paper's code path, conventions, singularities and malformed input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station import cluster, cluster_n
from station.cluster import (
    SingularConfigurationError,
    condition_number,
    forward,
    inverse,
    inverse_jacobian,
    jacobian,
    position_rates_scalar,
)
from station.cluster_common import DEFAULT_LIMITS
from station.formation import regular_formation

SIZES = range(2, 13)


def angle_idx_r(n: int) -> list[int]:
    return list(range(2, 3 * n, 3))


def angle_idx_c(n: int) -> list[int]:
    return [2, *range(3, 3 + n), *range(2 * n + 2, 3 * n)]


def wrapped_diff(a: np.ndarray, b: np.ndarray, angles: list[int]) -> np.ndarray:
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[angles] = (d[angles] + math.pi) % (2 * math.pi) - math.pi
    return d


def random_robots(rng: np.random.Generator, n: int, min_spacing_m: float = 0.3) -> np.ndarray:
    """Random R in a 10 m square with every p_k and N |r1 - c| at least min_spacing_m."""
    while True:
        r = np.empty(3 * n)
        r[0::3], r[1::3] = rng.uniform(-5.0, 5.0, n), rng.uniform(-5.0, 5.0, n)
        r[2::3] = rng.uniform(-math.pi, math.pi, n)
        d = r.reshape(n, 3)[1:, 0:2] - r[0:2]
        if np.hypot(d[:, 0], d[:, 1]).min() >= min_spacing_m and np.hypot(*d.sum(axis=0)) >= min_spacing_m:
            return r


def random_cluster(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random C with sides in [0.3, 5] m, signed skew angles and N |r1 - c| >= 0.3 m."""
    while True:
        c = np.empty(3 * n)
        c[0:2] = rng.uniform(-5.0, 5.0, 2)
        c[2:3 + n] = rng.uniform(-math.pi, math.pi, n + 1)
        c[3 + n:2 * n + 2] = rng.uniform(0.3, 5.0, n - 1)
        c[2 * n + 2:] = rng.uniform(-math.pi + 1e-3, math.pi, n - 2)
        if cluster_n.shape_terms(*cluster_n.split(c.tolist(), n))[4] >= 0.3:
            return c


@pytest.mark.parametrize("n", SIZES)
def test_inverse_of_forward_returns_the_robots_and_forward_of_inverse_the_cluster(n: int) -> None:
    rng = np.random.default_rng(n)
    worst_r = worst_c = 0.0
    for _ in range(300):
        r = random_robots(rng, n)
        worst_r = max(worst_r, float(np.abs(wrapped_diff(
            inverse(forward(r, signed_beta=True), signed_beta=True), r, angle_idx_r(n))).max()))
        c = random_cluster(rng, n)
        worst_c = max(worst_c, float(np.abs(wrapped_diff(
            forward(inverse(c, signed_beta=True), signed_beta=True), c, angle_idx_c(n))).max()))
    assert worst_r < 1e-9 and worst_c < 1e-9


@pytest.mark.parametrize("n", SIZES)
def test_jacobian_times_inverse_jacobian_is_identity(n: int) -> None:
    rng = np.random.default_rng(200 + n)
    worst = 0.0
    for _ in range(200):
        r = random_robots(rng, n)
        c = forward(r, signed_beta=True)
        prod = jacobian(r, signed_beta=True) @ inverse_jacobian(c, signed_beta=True)
        worst = max(worst, float(np.abs(prod - np.eye(3 * n)).max()))
    assert worst < 1e-9


def central_difference(fun, x: np.ndarray, angles: list[int], h: float = 1e-6) -> np.ndarray:
    cols = []
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        cols.append(wrapped_diff(fun(x + e), fun(x - e), angles) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("n", SIZES)
def test_analytic_jacobians_agree_with_finite_differences(n: int) -> None:
    rng = np.random.default_rng(300 + n)
    for _ in range(15):
        r = random_robots(rng, n, min_spacing_m=0.5)
        c = forward(r, signed_beta=True)
        fd_j = central_difference(lambda x: forward(x, signed_beta=True), r, angle_idx_c(n))
        np.testing.assert_allclose(jacobian(r, signed_beta=True), fd_j, atol=2e-6, rtol=1e-6)
        fd_inv = central_difference(lambda x: inverse(x, signed_beta=True), c, angle_idx_r(n))
        np.testing.assert_allclose(inverse_jacobian(c, signed_beta=True), fd_inv, atol=2e-6, rtol=1e-6)


@pytest.mark.parametrize("n", SIZES)
def test_hot_path_rates_equal_the_numpy_jacobians(n: int) -> None:
    rng = np.random.default_rng(400 + n)
    positions = [i for i in range(3 * n) if i % 3 != 2]
    regulated = list(cluster_n.regulated_indices(n))
    for _ in range(100):
        c = random_cluster(rng, n)
        cdot = rng.normal(size=3 * n)
        sides, betas = cluster_n.split(c.tolist(), n)
        terms = cluster_n.shape_terms(sides, betas)
        fast = cluster_n.position_rates_values(c[2], n, sides, betas, terms, cdot[regulated].tolist())
        np.testing.assert_allclose(fast, (inverse_jacobian(c, signed_beta=True) @ cdot)[positions], atol=1e-11)
        r = inverse(c, signed_beta=True)
        rdot = np.zeros(3 * n)
        rdot[positions] = rng.normal(size=2 * n)
        shape_rates = cluster_n.shape_rates_values(r.tolist(), n, rdot[positions].tolist())
        np.testing.assert_allclose(shape_rates, (jacobian(r, signed_beta=True) @ rdot)[3 + n:], atol=1e-11)


def test_three_robots_on_the_n_robot_path_match_the_paper_path() -> None:
    """Where the conventions coincide (signed beta; unsigned beta of a counter-clockwise formation) the N-robot
    code gives the 3-robot code's values: forward kinematics and J bit for bit; the inverse and J^-1 to rounding
    (the N-robot closed form takes m = |s| with hypot where the 3-robot formula takes sqrt(kappa))."""
    rng = np.random.default_rng(7)
    checked_unsigned = 0
    for _ in range(2000):
        r = random_robots(rng, 3)
        rv = r.tolist()
        c3 = forward(r, signed_beta=True)
        assert np.array_equal(cluster_n.forward(rv, 3, DEFAULT_LIMITS), c3)
        assert np.array_equal(cluster_n.jacobian(rv, 3, DEFAULT_LIMITS), jacobian(r, signed_beta=True))
        np.testing.assert_allclose(cluster_n.inverse(c3.tolist(), 3, DEFAULT_LIMITS), inverse(c3, signed_beta=True),
                                   rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(cluster_n.inverse_jacobian(c3.tolist(), 3, DEFAULT_LIMITS),
                                   inverse_jacobian(c3, signed_beta=True), rtol=1e-9, atol=1e-10)
        sides, betas = cluster_n.split(c3.tolist(), 3)
        rate = rng.normal(size=6).tolist()
        np.testing.assert_allclose(
            cluster_n.position_rates_values(c3[2], 3, sides, betas, cluster_n.shape_terms(sides, betas), rate),
            position_rates_scalar(c3[2], c3[6], c3[7], c3[8], *rate), rtol=1e-9, atol=1e-10)
        if c3[8] > 0.0 and math.sin(c3[8]) >= DEFAULT_LIMITS.min_sin_beta:  # counter-clockwise: unsigned = signed
            checked_unsigned += 1
            assert np.array_equal(forward(r), c3) and np.array_equal(jacobian(r), jacobian(r, signed_beta=True))
    assert checked_unsigned > 500


def test_three_robots_keep_the_unsigned_default_and_the_mirror_formation() -> None:
    c = np.array([1.0, 2.0, 0.3, 0.0, 0.0, 0.0, 2.0, 3.0, 1.0])
    mirrored = inverse(c, handedness=-1)  # only the 3-robot cluster has handedness
    assert cluster.handedness(mirrored) == -1
    np.testing.assert_allclose(forward(mirrored), c, atol=1e-12)
    assert forward(mirrored, signed_beta=True)[8] == pytest.approx(-1.0)


def test_regular_shape_puts_the_robots_evenly_on_a_circle_counter_clockwise_from_robot_one() -> None:
    for n in (2, 4, 5, 12):
        shape = regular_formation(n, 1.5)
        c = np.array([1.0, -2.0, 0.4, *([0.0] * n), *shape.values])
        xy = inverse(c).reshape(n, 3)[:, 0:2] - [1.0, -2.0]
        np.testing.assert_allclose(np.hypot(xy[:, 0], xy[:, 1]), 1.5, atol=1e-12)
        np.testing.assert_allclose(xy[0], [1.5 * math.sin(0.4), 1.5 * math.cos(0.4)], atol=1e-12)
        steps = np.diff(np.arctan2(xy[:, 1], xy[:, 0])) - 2 * math.pi / n
        np.testing.assert_allclose((steps + math.pi) % (2 * math.pi) - math.pi, 0.0, atol=1e-12)


@pytest.mark.parametrize("n", [4, 7, 12])
def test_unsigned_beta_is_refused_for_four_robots_or_more(n: int) -> None:
    r = np.zeros(3 * n)
    with pytest.raises(ValueError, match="signed_beta"):
        forward(r, signed_beta=False)
    with pytest.raises(ValueError, match="signed_beta"):
        inverse_jacobian(np.ones(3 * n), signed_beta=False)
    with pytest.raises(ValueError, match="handedness"):
        inverse(np.ones(3 * n), handedness=-1)


def test_two_robots_have_no_skew_angle_and_either_convention() -> None:
    c = np.array([0.0, 0.0, 0.5, 0.1, 0.2, 2.0])
    np.testing.assert_array_equal(inverse(c, signed_beta=False), inverse(c))
    r = inverse(c)
    assert math.hypot(r[0] - r[3], r[1] - r[4]) == pytest.approx(2.0)


@pytest.mark.parametrize("n", [2, 5, 10])
def test_singular_shapes_are_refused_naming_the_cause(n: int) -> None:
    shape = list(regular_formation(n, 1.5).values)
    k = n - 1  # the last robot onto robot 1
    near = [0.0, 0.0, 0.3, *([0.0] * n), *shape]
    near[3 + n + k - 1] = 1e-3
    for fun in (inverse, inverse_jacobian):
        with pytest.raises(SingularConfigurationError, match=f"robots 1 and {n} coincide"):
            fun(np.array(near))
    if n == 2:
        return  # two robots: robot 1 on the centroid is robot 1 on robot 2
    robots = inverse(np.array([0.0, 0.0, 0.3, *([0.0] * n), *shape])).reshape(n, 3)
    robots[0, 0:2] = robots[1:, 0:2].mean(axis=0)  # robot 1 on the centroid of the others, hence of all
    for fun in (forward, jacobian):
        with pytest.raises(SingularConfigurationError, match="centroid"):
            fun(robots)


def test_condition_number_grows_toward_the_singularities() -> None:
    shape = list(regular_formation(6, 1.5).values)
    base = [0.0, 0.0, 0.0, *([0.0] * 6)]
    far = condition_number(np.array([*base, *shape]))
    near = list(shape)
    near[2] = 1e-3
    assert far < 100.0 and condition_number(np.array([*base, *near])) > 100 * far
    near[2] = 0.0
    assert condition_number(np.array([*base, *near])) == math.inf


@pytest.mark.parametrize(
    ("value", "why"),
    [
        (np.zeros(10), "shape"),
        (np.zeros(3), "N = 2"),
        (np.zeros(3 * 65), "N = 2..64"),
        (np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, math.inf]), "finite"),
        ([[1.0, 2.0], [3.0]], "3N numbers"),
    ],
)
def test_malformed_vectors_are_rejected_with_a_clear_message(value: object, why: str) -> None:
    for fun in (forward, inverse, jacobian, inverse_jacobian):
        with pytest.raises(ValueError, match=why):
            fun(value)  # type: ignore[arg-type]


def test_rows_and_columns_of_twelve_robots_are_laid_out_as_documented() -> None:
    n = 12
    assert cluster_n.regulated_names(n)[:5] == ("xc", "yc", "thc", "p2", "p3")
    assert cluster_n.regulated_names(n)[-1] == "beta12" and len(cluster_n.regulated_names(n)) == 24
    assert cluster_n.regulated_names(3) == cluster.REGULATED_NAMES
    assert cluster_n.regulated_indices(3) == cluster.REGULATED
    r = random_robots(np.random.default_rng(9), n)
    c = forward(r)
    np.testing.assert_allclose(c[0:2], r.reshape(n, 3)[:, 0:2].mean(axis=0), atol=1e-12)
    d = r.reshape(n, 3)[:, 0:2] - r[0:2]
    np.testing.assert_allclose(c[3 + n:2 * n + 2], np.hypot(d[1:, 0], d[1:, 1]), atol=1e-12)
    beta5 = math.atan2(d[1, 0] * d[4, 1] - d[1, 1] * d[4, 0], d[1] @ d[4])
    assert c[2 * n + 2 + 2] == pytest.approx(beta5, abs=1e-12)
