"""Cluster PID for N robots: the 2N regulated variables mapped by J^-1, one-factor speed limit, gains by name; and the
station's robot-robot avoidance in cluster space (shape only, pairwise distances as the potential field's)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station.avoidance import RobotAvoidance, RobotAvoidanceConfig
from station.cluster import SingularConfigurationError, SingularityLimits, forward, inverse, inverse_jacobian, jacobian
from station.cluster_n import MAX_CLUSTER_ROBOTS, regulated_indices, regulated_names
from station.control import PidGains, create_cluster_controller
from station.formation import regular_formation


def cluster_of(n: int, radius_m: float = 1.5) -> np.ndarray:
    return np.array([1.0, -2.0, 0.4, *([0.0] * n), *regular_formation(n, radius_m).values])


def gains(n: int, kp: float = 1.0, **extra: float) -> dict[str, PidGains]:
    return {name: PidGains(kp, **extra) for name in regulated_names(n)}


@pytest.mark.parametrize("n", [2, 4, 6, 12])
def test_command_is_feed_forward_plus_proportional_mapped_by_the_inverse_jacobian(n: int) -> None:
    c0 = cluster_of(n)
    reg = list(regulated_indices(n))
    ctl = create_cluster_controller(gains(n, kp=0.7), 100.0, robot_count=n)
    rng = np.random.default_rng(n)
    desired = c0[reg] + rng.normal(0.0, 0.05, 2 * n)
    rate = rng.normal(0.0, 0.05, 2 * n)
    out = ctl.update(0.05, inverse(c0), desired, rate)
    cdot = np.zeros(3 * n)
    cdot[reg] = rate + 0.7 * (desired - c0[reg])
    positions = [i for i in range(3 * n) if i % 3 != 2]
    expected = (inverse_jacobian(c0) @ cdot)[positions].reshape(n, 2)
    np.testing.assert_allclose(out.robot_velocities, expected, atol=1e-12)
    np.testing.assert_allclose(out.errors, desired - c0[reg], atol=1e-12)
    np.testing.assert_allclose(out.measured_c, c0, atol=1e-12)
    assert out.robot_velocities.shape == (n, 2) and out.cluster_command.shape == (2 * n,)


def test_skew_angle_errors_are_wrapped_the_short_way_round() -> None:
    n = 5
    c0 = cluster_of(n)
    c0[-1] = math.pi - 0.05
    desired = c0[list(regulated_indices(n))]
    desired[-1] = -math.pi + 0.05
    out = create_cluster_controller(gains(n), 100.0, robot_count=n).update(0.05, inverse(c0), desired,
                                                                           np.zeros(2 * n))
    assert out.errors[-1] == pytest.approx(0.1)


@pytest.mark.parametrize("n", [2, 8])
def test_speed_limit_scales_every_robot_by_one_factor_keeping_the_cluster_direction(n: int) -> None:
    c0 = cluster_of(n)
    desired = c0[list(regulated_indices(n))] + 0.5
    free = create_cluster_controller(gains(n), 1e6, robot_count=n).update(0.05, inverse(c0), desired,
                                                                          np.zeros(2 * n))
    out = create_cluster_controller(gains(n), 0.3, robot_count=n).update(0.05, inverse(c0), desired, np.zeros(2 * n))
    assert np.hypot(*out.robot_velocities.T).max() == pytest.approx(0.3) and out.scale < 1.0
    np.testing.assert_allclose(out.robot_velocities, free.robot_velocities * out.scale, atol=1e-12)
    # The scaled robot velocities are the same cluster rates, scaled: J v = scale * command (position rows).
    rdot = np.zeros(3 * n)
    rdot[[i for i in range(3 * n) if i % 3 != 2]] = out.robot_velocities.reshape(-1)
    np.testing.assert_allclose((jacobian(inverse(c0)) @ rdot)[list(regulated_indices(n))],
                               out.scale * out.cluster_command, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"robot_count": 4, "gain_map": gains(3)}, r"missing \['p2'"),
        ({"robot_count": 5, "gain_map": {**gains(5), "q": PidGains(1.0)}}, r"unknown \['q'\]"),
        ({"robot_count": 4, "gain_map": gains(4), "signed_beta": False}, "signed_beta"),
        ({"robot_count": 1, "gain_map": gains(3)}, "robot_count"),
        ({"robot_count": 65, "gain_map": gains(3)}, "robot_count"),
        ({"robot_count": True, "gain_map": gains(3)}, "robot_count"),
        ({"robot_count": 4, "gain_map": {**gains(4), "beta3": PidGains(-1.0)}}, "gains.beta3.kp"),
    ],
)
def test_factory_rejects_bad_sizes_and_gains_naming_the_field(kwargs: dict, words: str) -> None:
    kwargs = dict(kwargs)  # the parameter is shared by reruns of the test in one process: do not change it
    gain_map = kwargs.pop("gain_map")
    with pytest.raises(ValueError, match=words):
        create_cluster_controller(gain_map, 1.0, **kwargs)


def test_update_rejects_poses_of_another_cluster_size() -> None:
    ctl = create_cluster_controller(gains(4), 1.0, robot_count=4)
    with pytest.raises(ValueError, match="robots"):
        ctl.update(0.05, inverse(cluster_of(5)), np.zeros(8), np.zeros(8))


def close_pair_robots(n: int) -> np.ndarray:
    """A regular formation with robot 3 moved to 0.8 m from robot 2 (inside the default 1 m influence radius)."""
    r = inverse(cluster_of(n, 2.0)).reshape(n, 3)
    r[2, 0:2] = r[1, 0:2] + 0.8 * (r[2, 0:2] - r[1, 0:2]) / np.linalg.norm(r[2, 0:2] - r[1, 0:2])
    return r


@pytest.mark.parametrize("n", [3, 4, 9])
def test_avoidance_pushes_close_robots_apart_through_the_shape_only(n: int) -> None:
    r = close_pair_robots(n)
    c = forward(r.reshape(-1), signed_beta=True)
    desired = c[list(regulated_indices(n))]  # on the reference: the PID asks for nothing
    avoidance = RobotAvoidance(RobotAvoidanceConfig())
    ctl = create_cluster_controller(gains(n), 100.0, robot_count=n, signed_beta=True, avoidance=avoidance)
    out = ctl.update(0.05, r, desired, np.zeros(2 * n))
    assert out.avoiding_pairs == 1
    assert np.allclose(out.cluster_command[:3], 0.0) and np.abs(out.cluster_command[3:]).max() > 0.01
    v = out.robot_velocities
    rdot = np.zeros(3 * n)
    rdot[[i for i in range(3 * n) if i % 3 != 2]] = v.reshape(-1)
    np.testing.assert_allclose((jacobian(r.reshape(-1), signed_beta=True) @ rdot)[0:3], 0.0, atol=1e-12)
    # Every pairwise distance changes as under the robot-space potential field itself.
    field, pairs = avoidance.velocities(r.reshape(-1).tolist(), n)
    field = np.array(field).reshape(n, 2)
    assert pairs == 1
    for i in range(n):
        for j in range(i + 1, n):
            u = (r[i, 0:2] - r[j, 0:2]) / np.linalg.norm(r[i, 0:2] - r[j, 0:2])
            assert (v[i] - v[j]) @ u == pytest.approx((field[i] - field[j]) @ u, abs=1e-12)
    u23 = (r[2, 0:2] - r[1, 0:2]) / 0.8
    assert (v[2] - v[1]) @ u23 > 0.0  # robots 2 and 3 move apart


def test_three_robot_unsigned_controller_pushes_a_mirror_formation_apart_too() -> None:
    r = close_pair_robots(3)
    r[:, 0] = -r[:, 0]  # clockwise numbering: unsigned beta = minus the signed angle
    c = forward(r.reshape(-1))
    out = create_cluster_controller(gains(3), 100.0, avoidance=RobotAvoidance(RobotAvoidanceConfig())).update(
        0.05, r, c[[0, 1, 2, 6, 7, 8]], np.zeros(6))
    u23 = (r[2, 0:2] - r[1, 0:2]) / 0.8
    assert (out.robot_velocities[2] - out.robot_velocities[1]) @ u23 > 0.05


def test_avoidance_field_is_the_papers_gradient_saturated_with_an_emergency_inside_r() -> None:
    cfg = RobotAvoidanceConfig(influence_radius_m=1.0, collision_radius_m=0.6, gain_m2ps=0.05, max_speed_mps=10.0)
    av = RobotAvoidance(cfg)
    for d in (0.75, 0.9, 0.99):
        v, pairs = av.velocities([0.0, 0.0, 0.0, d, 0.0, 0.0], 2)
        big2, small2 = 1.0, 0.36
        grad = 4 * (big2 - small2) * (d * d - big2) * (0.0 - d) / (d * d - small2) ** 3  # robot 1, toward robot 2
        assert grad > 0.0 and pairs == 1 and v[0] == pytest.approx(-min(0.05 * grad, 10.0))
        assert v[2] == pytest.approx(-v[0]) and v[1] == v[3] == 0.0
    v, _ = av.velocities([0.0, 0.0, 0.0, 0.65, 0.0, 0.0], 2)
    assert abs(v[0]) == pytest.approx(10.0)  # saturated
    v, _ = av.velocities([0.0, 0.0, 0.0, 0.3, 0.4, 0.0], 2)  # d = 0.5 <= r: emergency, full speed apart
    assert math.hypot(v[0], v[1]) == pytest.approx(10.0) and v[0] < 0 and v[1] < 0
    v, pairs = av.velocities([0.0, 0.0, 0.0, 1.0, 0.0, 0.0], 2)
    assert pairs == 0 and v == [0.0] * 4


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"collision_radius_m": 1.0}, "collision_radius_m: must be below"),
        ({"gain_m2ps": 0.0}, "gain_m2ps"),
        ({"max_speed_mps": math.nan}, "max_speed_mps"),
        ({"influence_radius_m": True}, "influence_radius_m"),
    ],
)
def test_avoidance_config_is_validated(kwargs: dict, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        RobotAvoidanceConfig(**kwargs)


def test_a_cluster_of_n_is_judged_by_the_controllers_own_limits() -> None:
    """Four robots 1.5 m from the centroid (sides of about 2.1 m): a 3 m minimum side refuses them."""
    c0 = cluster_of(4)
    reg = list(regulated_indices(4))
    strict = create_cluster_controller(gains(4), 1.0, robot_count=4, limits=SingularityLimits(min_side_m=3.0))
    with pytest.raises(SingularConfigurationError):
        strict.update(0.05, inverse(c0), c0[reg], np.zeros(8))
    assert strict.integrals == (0.0,) * 8
    create_cluster_controller(gains(4), 1.0, robot_count=4).update(0.05, inverse(c0), c0[reg], np.zeros(8))


def test_the_factory_takes_every_cluster_size_from_2_to_the_largest_and_nothing_else() -> None:
    for n in (2, MAX_CLUSTER_ROBOTS):
        assert create_cluster_controller(gains(n), 1.0, robot_count=n).size == 2 * n
    for bad in (1, MAX_CLUSTER_ROBOTS + 1, 3.0, True, "3"):
        with pytest.raises(ValueError, match="^robot_count: must be an integer in 2"):
            create_cluster_controller(gains(3), 1.0, robot_count=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="^gains: must be a mapping with keys xc, yc, thc, p2, p3, p4, beta3, beta4$"):
        create_cluster_controller([1.0] * 8, 1.0, robot_count=4)  # type: ignore[arg-type]
