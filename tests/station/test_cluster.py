"""Exact cluster kinematics: round trips, Jacobian identities, finite differences, singular cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station import cluster
from station.cluster import (
    SingularConfigurationError,
    SingularityLimits,
    check_shape,
    condition_number,
    forward,
    handedness,
    inverse,
    inverse_jacobian,
    jacobian,
    position_rates_scalar,
)

N_RANDOM = 3000
ANGLES_R = (2, 5, 8)
ANGLES_C = (2, 3, 4, 5, 8)


def angle_aware_diff(a: np.ndarray, b: np.ndarray, angle_idx: tuple[int, ...]) -> np.ndarray:
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    for i in angle_idx:
        d[i] = (d[i] + math.pi) % (2 * math.pi) - math.pi
    return d


def random_robots(rng: np.random.Generator, min_spacing_m: float = 0.3, min_sin_beta: float = 0.0) -> np.ndarray:
    """Random r in a 10 m square with p, q and sqrt(kappa) at least min_spacing_m and |sin beta| at least
    min_sin_beta (away from singularities)."""
    while True:
        r = np.empty(9)
        r[[0, 1, 3, 4, 6, 7]] = rng.uniform(-5.0, 5.0, 6)
        r[[2, 5, 8]] = rng.uniform(-math.pi, math.pi, 3)
        c = cluster.forward_scalar(*r.tolist(), signed_beta=True)
        spacing_ok = min(c[6], c[7], 3.0 * math.hypot(r[0] - c[0], r[1] - c[1])) >= min_spacing_m
        if spacing_ok and abs(math.sin(c[8])) >= min_sin_beta:
            return r


def random_clusters(rng: np.random.Generator, signed: bool) -> np.ndarray:
    lo = -math.pi + 0.05 if signed else 0.05
    c = np.empty(9)
    c[0:2] = rng.uniform(-5.0, 5.0, 2)
    c[2:6] = rng.uniform(-math.pi, math.pi, 4)
    c[6:8] = rng.uniform(0.3, 5.0, 2)
    c[8] = rng.uniform(lo, math.pi - 0.05)
    return c


@pytest.mark.parametrize("signed", [False, True])
def test_inverse_of_forward_returns_the_robots_for_thousands_of_random_formations(signed: bool) -> None:
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(N_RANDOM):
        r = random_robots(rng, min_sin_beta=0.0 if signed else 0.1)
        hand = 1 if signed else handedness(r)
        back = inverse(forward(r, signed_beta=signed), signed_beta=signed, handedness=hand)
        worst = max(worst, float(np.max(np.abs(angle_aware_diff(back, r, ANGLES_R)))))
    assert worst < 1e-9


@pytest.mark.parametrize("signed", [False, True])
def test_forward_of_inverse_returns_the_cluster_for_thousands_of_random_clusters(signed: bool) -> None:
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(N_RANDOM):
        c = random_clusters(rng, signed)
        back = forward(inverse(c, signed_beta=signed), signed_beta=signed)
        worst = max(worst, float(np.max(np.abs(angle_aware_diff(back, c, ANGLES_C)))))
    assert worst < 1e-9


def test_unsigned_inverse_numbers_robots_counter_clockwise_and_mirror_on_request() -> None:
    c = np.array([1.0, 2.0, 0.3, 0.0, 0.0, 0.0, 2.0, 3.0, 1.0])
    assert handedness(inverse(c)) == 1
    mirrored = inverse(c, handedness=-1)
    assert handedness(mirrored) == -1
    np.testing.assert_allclose(forward(mirrored), c, atol=1e-12)


def test_signed_beta_tells_a_formation_from_its_mirror_image() -> None:
    r = inverse(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 3.0, 1.0]))
    mirror = r.copy()
    mirror[[0, 3, 6]] = -mirror[[0, 3, 6]]  # reflect x -> -x
    c_signed, c_mirror_signed = forward(r, signed_beta=True), forward(mirror, signed_beta=True)
    assert c_signed[8] == pytest.approx(1.0) and c_mirror_signed[8] == pytest.approx(-1.0)
    c_unsigned, c_mirror_unsigned = forward(r), forward(mirror)
    assert c_unsigned[8] == pytest.approx(c_mirror_unsigned[8])  # the paper's beta cannot tell them apart


def test_forward_matches_the_paper_equations_3_to_11() -> None:
    r = np.array([0.4, 2.1, 0.2, -1.3, -0.5, 1.0, 1.7, -0.9, -2.0])
    x1, y1, th1, x2, y2, th2, x3, y3, th3 = r
    c = forward(r)
    thc = math.atan2(2 * x1 - x2 - x3, 2 * y1 - y2 - y3)
    p, q = math.hypot(x1 - x2, y1 - y2), math.hypot(x1 - x3, y1 - y3)
    beta = math.acos((p * p + q * q - (x3 - x2) ** 2 - (y3 - y2) ** 2) / (2 * p * q))
    expected = [(x1 + x2 + x3) / 3, (y1 + y2 + y3) / 3, thc, th1 + thc, th2 + thc, th3 + thc, p, q, beta]
    np.testing.assert_allclose(angle_aware_diff(c, expected, ANGLES_C), 0.0, atol=1e-12)


def test_unequal_sides_are_not_placed_symmetrically_about_the_median() -> None:
    # The +-beta/2 shortcut of one public implementation is exact only for p = q.
    c = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 3.0, math.pi / 2])
    r = inverse(c)
    np.testing.assert_allclose(r[[0, 1, 3, 4, 6, 7]].reshape(3, 2).mean(axis=0), [0.0, 0.0], atol=1e-12)
    d2 = r[3:5] - r[0:2]
    median = -r[0:2]
    ang = lambda a, b: math.acos(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b))  # noqa: E731
    assert ang(d2, median) == pytest.approx(math.atan2(3.0, 1.0), abs=1e-12)
    assert abs(ang(d2, median) - math.pi / 4) > 0.4


@pytest.mark.parametrize("signed", [False, True])
def test_jacobian_times_inverse_jacobian_is_identity(signed: bool) -> None:
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(N_RANDOM):
        r = random_robots(rng, min_sin_beta=0.0 if signed else 0.1)
        c = forward(r, signed_beta=signed)
        hand = 1 if signed else handedness(r)
        prod = jacobian(r, signed_beta=signed) @ inverse_jacobian(c, signed_beta=signed, handedness=hand)
        worst = max(worst, float(np.max(np.abs(prod - np.eye(9)))))
    assert worst < 1e-9


def central_difference(fun, x: np.ndarray, angle_idx: tuple[int, ...], h: float = 1e-6) -> np.ndarray:
    cols = []
    for j in range(9):
        e = np.zeros(9)
        e[j] = h
        cols.append(angle_aware_diff(fun(x + e), fun(x - e), angle_idx) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("signed", [False, True])
def test_jacobians_agree_with_finite_differences(signed: bool) -> None:
    rng = np.random.default_rng(4)
    for _ in range(200):
        r = random_robots(rng, min_spacing_m=0.5, min_sin_beta=0.0 if signed else 0.1)
        c = forward(r, signed_beta=signed)
        hand = 1 if signed else handedness(r)
        fd_j = central_difference(lambda x: forward(x, signed_beta=signed), r, ANGLES_C)
        np.testing.assert_allclose(jacobian(r, signed_beta=signed), fd_j, atol=2e-6, rtol=1e-6)
        fd_inv = central_difference(lambda x, h=hand: inverse(x, signed_beta=signed, handedness=h), c, ANGLES_R)
        np.testing.assert_allclose(inverse_jacobian(c, signed_beta=signed, handedness=hand), fd_inv, atol=2e-6,
                                   rtol=1e-6)


@pytest.mark.parametrize("hand", [1, -1])
def test_scalar_position_rates_equal_the_numpy_inverse_jacobian(hand: int) -> None:
    rng = np.random.default_rng(5)
    for _ in range(500):
        c = random_clusters(rng, signed=False)
        cdot = rng.normal(size=9)
        full = inverse_jacobian(c, handedness=hand) @ cdot
        fast = position_rates_scalar(c[2], c[6], c[7], c[8], *cdot[[0, 1, 2, 6, 7, 8]].tolist(), hand=hand)
        np.testing.assert_allclose(fast, full[[0, 1, 3, 4, 6, 7]], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("shape", "signed", "words"),
    [
        ((0.0, 2.0, 1.0), False, "p = 0"),
        ((0.01, 2.0, 1.0), True, "robots 1 and 2 coincide"),
        ((2.0, 1e-4, 1.0), False, "robots 1 and 3 coincide"),
        ((2.0, 2.0, math.pi - 1e-3), False, "nearly collinear"),
        ((2.0, 2.0, 1e-3), False, "nearly collinear"),
        ((2.0, 2.0, 0.0), False, "outside (0, pi)"),
        ((2.0, 2.0, -1.0), False, "outside (0, pi)"),
        ((2.0, 2.0, math.pi), True, "robot 1 on the centroid"),
        ((2.0, 2.0, math.pi - 1e-3), True, "robot 1 on the centroid"),
    ],
)
def test_singular_shapes_are_refused_with_a_message_naming_the_cause(
    shape: tuple[float, float, float], signed: bool, words: str
) -> None:
    c = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0, *shape])
    for fun in (inverse, inverse_jacobian):
        with pytest.raises(SingularConfigurationError, match=words.replace("(", r"\(").replace(")", r"\)")):
            fun(c, signed_beta=signed)


def test_signed_beta_answers_collinear_formations_that_unsigned_beta_refuses() -> None:
    for beta in (0.0, 1e-3, -1e-3, math.pi):
        c = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 2.0, 3.0, beta])
        r = inverse(c, signed_beta=True)
        jac = jacobian(r, signed_beta=True)
        assert np.all(np.isfinite(jac))
        np.testing.assert_allclose(jac @ inverse_jacobian(c, signed_beta=True), np.eye(9), atol=1e-9)
        with pytest.raises(SingularConfigurationError):
            jacobian(r, signed_beta=False)


def test_forward_refuses_coincident_robots_and_robot_one_on_the_centroid() -> None:
    with pytest.raises(SingularConfigurationError, match="robots 1 and 2 coincide"):
        forward(np.array([1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 3.0, 0.0, 0.0]))
    with pytest.raises(SingularConfigurationError, match="centroid"):
        forward(np.array([0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0]))


def test_singular_answers_are_never_nan() -> None:
    for r in (np.zeros(9), np.array([0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0])):
        for fun in (forward, jacobian):
            with pytest.raises(SingularConfigurationError):
                fun(r)
    assert condition_number(np.array([0, 0, 0, 0, 0, 0, 0.0, 1.0, 1.0])) == math.inf


def test_condition_number_grows_without_bound_towards_p_and_kappa_singularities() -> None:
    base = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    far = condition_number(np.array([*base, 2.0, 2.0, 1.0]))
    near_p = condition_number(np.array([*base, 1e-3, 2.0, 1.0]))
    near_kappa = condition_number(np.array([*base, 2.0, 2.0, math.pi - 1e-4]), signed_beta=True)
    assert far < 50.0 and near_p > 100 * far and near_kappa > 100 * far


@pytest.mark.parametrize(
    ("value", "why"),
    [
        (np.zeros(8), "shape"),
        (np.array([0, 0, 0, 0, 0, 0, 1, 1, math.nan]), "finite"),
        ("abc", "numbers"),
    ],
)
def test_malformed_vectors_are_rejected_with_a_clear_message(value: object, why: str) -> None:
    with pytest.raises(ValueError, match=why):
        inverse(value)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=why):
        forward(value)  # type: ignore[arg-type]


def test_bad_limits_and_handedness_are_rejected() -> None:
    with pytest.raises(ValueError, match="min_side_m"):
        SingularityLimits(min_side_m=-1.0)
    with pytest.raises(ValueError, match="handedness"):
        inverse(np.array([0, 0, 0, 0, 0, 0, 1.0, 1.0, 1.0]), handedness=0)
    with pytest.raises(ValueError, match="^handedness: with signed beta the sign of beta is the handedness"):
        inverse(np.array([0, 0, 0, 0, 0, 0, 1.0, 1.0, 1.0]), signed_beta=True, handedness=-1)


def test_condition_number_is_that_of_the_inverse_jacobian_and_inf_at_a_degenerate_shape() -> None:
    """Against numpy's own cond of J^-1 built with limits that refuse nothing: signed and unsigned beta, both
    numberings; inf where the shape is degenerate; bad input named."""
    tiny = SingularityLimits(min_side_m=1e-300, min_median_m=1e-300, min_sin_beta=1e-300)
    rng = np.random.default_rng(12)
    for _ in range(20):
        c = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-3, 3), *rng.uniform(-1, 1, 2), rng.uniform(-3, 3),
                      rng.uniform(0.5, 3.0), rng.uniform(0.5, 3.0), rng.uniform(0.3, 2.8)])
        for signed in (False, True):
            for hand in ((1, -1) if not signed else (1,)):
                want = np.linalg.cond(inverse_jacobian(c, signed_beta=signed, handedness=hand, limits=tiny))
                assert condition_number(c, signed_beta=signed, handedness=hand) == pytest.approx(want, rel=1e-12)
    assert condition_number(c) == condition_number(c, signed_beta=False)  # unsigned is the default
    degenerate = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 1.0])  # p = 0
    assert condition_number(degenerate) == math.inf
    assert condition_number(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 0.0])) == math.inf  # unsigned beta 0
    with pytest.raises(ValueError, match="C"):
        condition_number(np.zeros(8))


def test_handedness_names_its_argument_when_the_input_is_bad() -> None:
    with pytest.raises(ValueError, match=r"\bR\b"):
        handedness(np.zeros(8))
    with pytest.raises(ValueError, match=r"\bR\b"):
        handedness([math.nan] * 9)
    assert handedness(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0])) == 1  # collinear counts as +1


@pytest.mark.parametrize(
    ("shape", "signed"),
    [
        ((1e-3, 2.0, 1.0), False),  # p below the default min_side_m
        ((2.0, 1e-3, 1.0), False),  # q below it
        ((2.0, 3.0, 0.01), False),  # sin(beta) below the default min_sin_beta
        ((2.0, 2.0, math.pi - 1e-3), True),  # robot 1 near the midpoint of 2 and 3: the median below min_median_m
    ],
)
def test_condition_number_is_finite_next_to_a_singularity_the_default_limits_refuse(
        shape: tuple[float, float, float], signed: bool) -> None:
    """A diagnostic refuses nothing but the singularity itself: where inverse() stops at the default limits, the
    condition number is still numpy's cond of J^-1 (large, finite)."""
    c = np.array([0.5, -1.0, 0.3, 0.1, -0.2, 0.4, *shape])
    with pytest.raises(SingularConfigurationError):
        inverse_jacobian(c, signed_beta=signed)
    tiny = SingularityLimits(min_side_m=1e-300, min_median_m=1e-300, min_sin_beta=1e-300)
    want = np.linalg.cond(inverse_jacobian(c, signed_beta=signed, limits=tiny))
    assert math.isfinite(want)
    assert condition_number(c, signed_beta=signed) == pytest.approx(want, rel=1e-12)


def test_condition_number_with_signed_beta_uses_the_signed_jacobian() -> None:
    """beta < 0 is a formation under signed beta and no unsigned one: finite signed, inf unsigned."""
    c = np.array([0.5, -1.0, 0.3, 0.1, -0.2, 0.4, 2.0, 3.0, -1.0])
    want = np.linalg.cond(inverse_jacobian(c, signed_beta=True))
    assert math.isfinite(want)
    assert condition_number(c, signed_beta=True) == pytest.approx(want, rel=1e-12)
    assert condition_number(c) == math.inf


def test_condition_number_checks_its_arguments_naming_them() -> None:
    c = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="^handedness"):
        condition_number(c, handedness=0)
    with pytest.raises(ValueError, match="^C: must be finite"):
        condition_number([*c[:8], math.nan])
    with pytest.raises(ValueError, match="^C: must hold 3N numbers"):
        condition_number(c[:8])


def test_condition_number_of_a_four_robot_cluster_and_its_conventions() -> None:
    r = np.array([0.0, 0.0, 0.1, 2.0, 0.0, 0.2, 2.0, 1.5, -0.3, 0.0, 1.5, 0.4])
    c = forward(r)
    tiny = SingularityLimits(min_side_m=1e-300, min_median_m=1e-300, min_sin_beta=1e-300)
    want = np.linalg.cond(inverse_jacobian(c, signed_beta=True, limits=tiny))
    assert math.isfinite(want) and want > 1.0
    assert condition_number(c, signed_beta=True) == pytest.approx(want, rel=1e-12)
    assert condition_number(c) == pytest.approx(want, rel=1e-12)  # N >= 4: signed skew angles by default
    with pytest.raises(ValueError, match="^signed_beta: a cluster of 4 robots"):
        condition_number(c, signed_beta=False)
    with pytest.raises(ValueError, match="^handedness: a cluster of 4 robots"):
        condition_number(c, handedness=-1)
    with pytest.raises(ValueError, match="^C: must be finite"):
        condition_number([*c[:11], math.inf])


def test_jacobians_name_their_argument_and_keep_the_n_robot_conventions() -> None:
    r = inverse(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 1.0]))
    for bad, why in ((r[:8], "^R: must hold 3N numbers"), ([*r[:8], math.nan], "^R: must be finite")):
        with pytest.raises(ValueError, match=why):
            jacobian(bad)
    c = forward(r)
    for fun in (inverse_jacobian, inverse):
        for bad, why in ((c[:8], "^C: must hold 3N numbers"), ([*c[:8], math.inf], "^C: must be finite")):
            with pytest.raises(ValueError, match=why):
                fun(bad)
    for bad, why in ((r[:8], "^R: must hold 3N numbers"), ([*r[:8], math.nan], "^R: must be finite")):
        with pytest.raises(ValueError, match=why):
            forward(bad)
    r4 = np.array([0.0, 0.0, 0.1, 2.0, 0.0, 0.2, 2.0, 1.5, -0.3, 0.0, 1.5, 0.4])
    for fun, arg in ((jacobian, r4), (forward, r4), (inverse_jacobian, forward(r4)), (inverse, forward(r4))):
        with pytest.raises(ValueError, match="^signed_beta: a cluster of 4 robots"):
            fun(arg, signed_beta=False)
    for fun in (inverse_jacobian, inverse):
        with pytest.raises(ValueError, match="^handedness: a cluster of 4 robots"):
            fun(forward(r4), handedness=-1)


def test_jacobian_refuses_by_the_limits_it_is_given() -> None:
    """p = 0.5 m: usable at the default limits, refused under a 1 m minimum side; p = 0.03 m the other way round."""
    wide = inverse(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 2.0, 1.0]))
    jacobian(wide)
    with pytest.raises(SingularConfigurationError, match="p = 0.5 m"):
        jacobian(wide, limits=SingularityLimits(min_side_m=1.0))
    small = SingularityLimits(min_side_m=0.01)
    narrow = inverse(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.03, 2.0, 1.0]), limits=small)
    with pytest.raises(SingularConfigurationError, match="p = 0.03 m"):
        jacobian(narrow)
    for signed in (False, True):
        with pytest.raises(SingularConfigurationError, match="p = 0.03 m"):
            forward(narrow, signed_beta=signed)
        assert forward(narrow, signed_beta=signed, limits=small)[6] == pytest.approx(0.03)
    fine = jacobian(narrow, limits=small)
    np.testing.assert_allclose(fine @ inverse_jacobian(forward(narrow, limits=small), limits=small), np.eye(9),
                               atol=1e-9)


def test_forward_scalar_defaults_to_unsigned_beta_as_forward_does() -> None:
    r = inverse(np.array([0.3, -0.2, 0.4, 0.0, 0.0, 0.0, 2.0, 2.5, 1.1]), handedness=-1)  # mirror: signed beta < 0
    assert cluster.forward_scalar(*r) == pytest.approx(tuple(forward(r)), abs=1e-12)
    assert cluster.forward_scalar(*r, signed_beta=True)[8] == pytest.approx(-1.1)


def test_check_shape_refuses_below_the_limits_not_at_them_and_defaults_to_unsigned_beta() -> None:
    limits = SingularityLimits(min_side_m=0.5, min_median_m=0.05, min_sin_beta=0.05)
    check_shape(0.5, 0.5, 1.0, limits=limits)  # exactly the minimum side: usable
    for p, q in ((0.4999, 0.5), (0.5, 0.4999)):
        with pytest.raises(SingularConfigurationError, match="below 0.5 m"):
            check_shape(p, q, 1.0, limits=limits)
    check_shape(2.0, 2.0, -1.0, signed_beta=True)
    with pytest.raises(SingularConfigurationError, match="outside \\(0, pi\\)"):
        check_shape(2.0, 2.0, -1.0)  # unsigned unless told


def test_check_shape_at_the_edges_of_unsigned_beta_and_of_the_median() -> None:
    tiny = SingularityLimits(min_side_m=1e-300, min_median_m=1e-300, min_sin_beta=1e-300)
    for beta in (0.0, math.pi):  # sin(pi) is 1.2e-16, above the tiny limit: refused for the interval, not the sine
        with pytest.raises(SingularConfigurationError, match=r"outside \(0, pi\) \(unsigned skew angle\)$"):
            check_shape(2.0, 3.0, beta, limits=tiny)
    check_shape(2.0, 3.0, math.pi - 1e-9, limits=tiny)
    at_sine = SingularityLimits(min_sin_beta=math.sin(1.0))
    check_shape(2.0, 3.0, 1.0, limits=at_sine)  # sin(beta) exactly at the limit: usable
    with pytest.raises(SingularConfigurationError, match=r"sin\(beta\) is below .* \(robots nearly collinear\)$"):
        check_shape(2.0, 3.0, 0.999, limits=at_sine)
    at_median = SingularityLimits(min_median_m=5.0)  # p = 3, q = 4, beta = pi/2: sqrt(kappa) = 5 m
    check_shape(3.0, 4.0, math.pi / 2, limits=at_median)
    centroid = r"sqrt\(kappa\) = .* below 5 m \(robot 1 on the centroid, cluster orientation undefined\)$"
    with pytest.raises(SingularConfigurationError, match=centroid):
        check_shape(3.0, 4.0, math.pi / 2 + 0.01, limits=at_median)


def test_position_rates_scalar_defaults_to_the_counter_clockwise_numbering() -> None:
    c = np.array([0.3, -0.2, 0.4, 0.0, 0.0, 0.0, 2.0, 2.5, 1.1])
    cdot = np.array([0.1, -0.05, 0.02, 0.0, 0.0, 0.0, 0.03, -0.04, 0.05])
    want = (inverse_jacobian(c) @ cdot)[[0, 1, 3, 4, 6, 7]]
    got = position_rates_scalar(0.4, 2.0, 2.5, 1.1, 0.1, -0.05, 0.02, 0.03, -0.04, 0.05)
    np.testing.assert_allclose(got, want, atol=1e-12)
