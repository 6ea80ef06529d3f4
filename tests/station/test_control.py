"""Cluster PID: feed-forward, mapping through J^-1, speed limit, anti-windup, derivative, gain validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station.cluster import SingularConfigurationError, SingularityLimits, forward, inverse, inverse_jacobian
from station.control import PidGains, create_cluster_controller

C0 = np.array([1.0, -2.0, 0.4, 0.0, 0.0, 0.0, 2.0, 2.5, 1.1])
REG = [0, 1, 2, 6, 7, 8]


def gains(kp: float = 1.0, ki: float = 0.0, kd: float = 0.0, i_limit: float = 0.0) -> dict[str, PidGains]:
    return {n: PidGains(kp, ki, kd, i_limit) for n in ("xc", "yc", "thc", "p", "q", "beta")}


def test_command_is_feed_forward_plus_proportional_mapped_by_the_inverse_jacobian() -> None:
    ctl = create_cluster_controller(gains(kp=0.7), 100.0)
    r = inverse(C0)
    desired = C0[REG] + np.array([0.1, -0.2, 0.05, 0.1, -0.1, 0.02])
    rate = np.array([0.1, 0.05, 0.01, 0.0, 0.02, -0.01])
    out = ctl.update(0.05, r, desired, rate)
    cdot = np.zeros(9)
    cdot[REG] = rate + 0.7 * (desired - C0[REG])
    expected = (inverse_jacobian(C0) @ cdot)[[0, 1, 3, 4, 6, 7]].reshape(3, 2)
    np.testing.assert_allclose(out.robot_velocities, expected, atol=1e-12)
    np.testing.assert_allclose(out.errors, desired - C0[REG], atol=1e-12)


def test_thc_error_is_wrapped_the_short_way_round() -> None:
    c = C0.copy()
    c[2] = math.pi - 0.05
    ctl = create_cluster_controller(gains(), 100.0)
    desired = c[REG].copy()
    desired[2] = -math.pi + 0.05
    out = ctl.update(0.05, inverse(c), desired, np.zeros(6))
    assert out.errors[2] == pytest.approx(0.1)
    desired[[0, 1, 3, 4]] += (4.0, -5.0, 3.5, 4.0)  # metres are never wrapped, however far
    assert ctl.update(0.05, inverse(c), desired, np.zeros(6)).errors[[0, 1, 3, 4]] == pytest.approx((4, -5, 3.5, 4))


def test_speed_limit_scales_all_robots_by_one_factor_keeping_the_cluster_direction() -> None:
    ctl = create_cluster_controller(gains(kp=1.0), 0.3)
    desired = C0[REG] + np.array([5.0, 3.0, 0.5, 1.0, 0.0, 0.2])
    out = ctl.update(0.05, inverse(C0), desired, np.zeros(6))
    free = create_cluster_controller(gains(kp=1.0), 1e6).update(0.05, inverse(C0), desired, np.zeros(6))
    speeds = np.hypot(*out.robot_velocities.T)
    assert speeds.max() == pytest.approx(0.3) and out.scale < 1.0
    np.testing.assert_allclose(out.robot_velocities, free.robot_velocities * out.scale, atol=1e-12)


def test_integral_is_clamped_and_frozen_while_saturated() -> None:
    ctl = create_cluster_controller(gains(kp=0.1, ki=1.0, i_limit=0.2), 0.05)
    desired = C0[REG] + 1.0
    for _ in range(100):
        out = ctl.update(0.05, inverse(C0), desired, np.zeros(6))
        assert out.scale < 1.0
    assert max(abs(i) for i in ctl.integrals) <= 0.05 + 1e-12  # frozen after the first saturated cycle
    roomy = create_cluster_controller(gains(kp=0.1, ki=1.0, i_limit=0.2), 1e6)
    for _ in range(100):
        roomy.update(0.05, inverse(C0), desired, np.zeros(6))
    assert np.allclose(roomy.integrals, 0.2)  # clamped at i_limit


def test_derivative_acts_on_the_measured_rate_not_on_setpoint_steps() -> None:
    ctl = create_cluster_controller(gains(kp=0.0, kd=0.5), 1e6)
    r = inverse(C0)
    ctl.update(0.05, r, C0[REG], np.zeros(6))
    jumped = C0[REG] + 1.0  # setpoint step, robots still: no derivative kick
    out = ctl.update(0.05, r, jumped, np.zeros(6))
    assert np.allclose(out.cluster_command, 0.0)
    moved = C0.copy()
    moved[0] += 0.01  # measured xc moves at 0.2 m/s: derivative opposes it
    out = ctl.update(0.05, inverse(moved), jumped, np.zeros(6))
    assert out.cluster_command[0] == pytest.approx(-0.5 * 0.2)


def test_mirror_formation_under_unsigned_beta_is_commanded_with_its_own_jacobian() -> None:
    ctl = create_cluster_controller(gains(kp=1.0), 1e6)
    r = inverse(C0, handedness=-1)
    desired = C0[REG] + np.array([0.0, 0.0, 0.0, 0.1, 0.0, 0.05])
    out = ctl.update(0.05, r, desired, np.zeros(6))
    moved = r.copy()
    moved[[0, 1, 3, 4, 6, 7]] += out.robot_velocities.reshape(-1) * 1e-4
    dc = (forward(moved) - forward(r))[REG] / 1e-4
    np.testing.assert_allclose(dc, out.cluster_command, atol=1e-3)


def test_singular_measurement_raises_and_leaves_the_state_alone() -> None:
    ctl = create_cluster_controller(gains(ki=1.0, i_limit=1.0), 1.0)
    ctl.update(0.05, inverse(C0), C0[REG] + 0.1, np.zeros(6))
    before = ctl.integrals
    collinear = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.001, 0.0])
    with pytest.raises(SingularConfigurationError):
        ctl.update(0.05, collinear, C0[REG], np.zeros(6))
    assert ctl.integrals == before


@pytest.mark.parametrize(
    ("gain_map", "speed", "words"),
    [
        ({**gains(), "p": PidGains(kp=-1.0)}, 1.0, "gains.p.kp"),
        ({**gains(), "beta": {"kp": 1.0, "kx": 2.0}}, 1.0, "gains.beta"),
        ({k: v for k, v in gains().items() if k != "q"}, 1.0, "^gains: missing \\['q'\\], unknown nothing$"),
        ({**gains(), "r": PidGains(kp=1.0)}, 1.0, "^gains: missing nothing, unknown \\['r'\\]$"),
        ({**gains(), "thc": PidGains(kp=1.0, i_limit=math.inf)}, 1.0, "gains.thc.i_limit"),
        (gains(), 0.0, "robot_speed_limit_mps"),
    ],
)
def test_factory_rejects_bad_gains_naming_the_field(gain_map: dict, speed: float, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        create_cluster_controller(gain_map, speed)


def test_update_rejects_a_non_positive_time_step() -> None:
    ctl = create_cluster_controller(gains(), 1.0)
    with pytest.raises(ValueError, match="dt_s"):
        ctl.update(0.0, inverse(C0), C0[REG], np.zeros(6))


@pytest.mark.parametrize(
    ("robots", "desired", "rate", "message"),
    [
        (inverse(C0)[:8], C0[REG], np.zeros(6), "^robots: must hold 9 numbers"),
        ([math.nan] * 9, C0[REG], np.zeros(6), "^robots: must be finite"),
        (inverse(C0), C0[REG][:5], np.zeros(6), "^desired: must hold 6 numbers"),
        (inverse(C0), [math.inf] * 6, np.zeros(6), "^desired: must be finite"),
        (inverse(C0), C0[REG], np.zeros(7), "^desired_rate: must hold 6 numbers"),
        (inverse(C0), C0[REG], [0.0] * 5 + [math.nan], "^desired_rate: must be finite"),
    ],
)
def test_update_names_the_bad_argument_and_keeps_its_state(robots: object, desired: object, rate: object,
                                                           message: str) -> None:
    ctl = create_cluster_controller(gains(ki=1.0, i_limit=1.0), 1.0)
    ctl.update(0.05, inverse(C0), C0[REG] + 0.1, np.zeros(6))
    before = ctl.integrals
    with pytest.raises(ValueError, match=message):
        ctl.update(0.05, robots, desired, rate)
    assert ctl.integrals == before


def test_reset_makes_the_controller_answer_as_a_fresh_one() -> None:
    """After reset() the integrals are zero and the next cycle has no derivative term: the same output as a new
    controller's, though the old one had integrated and remembered a different measurement."""
    g = gains(kp=0.5, ki=2.0, kd=0.3, i_limit=0.5)
    used = create_cluster_controller(g, 1e6)
    moved = C0.copy()
    moved[[0, 1, 6]] += (0.2, -0.1, 0.3)
    for _ in range(5):
        used.update(0.05, inverse(moved), C0[REG] + 0.2, np.zeros(6))
    assert max(map(abs, used.integrals)) > 0.1
    used.reset()
    assert used.integrals == (0.0,) * 6
    desired = C0[REG] + np.array([0.1, -0.2, 0.05, 0.1, -0.1, 0.02])
    after = used.update(0.05, inverse(C0), desired, np.zeros(6))
    fresh = create_cluster_controller(g, 1e6).update(0.05, inverse(C0), desired, np.zeros(6))
    np.testing.assert_allclose(after.cluster_command, fresh.cluster_command, atol=1e-12)
    np.testing.assert_allclose(after.robot_velocities, fresh.robot_velocities, atol=1e-12)
    np.testing.assert_allclose(used.integrals, 2.0 * 0.05 * (desired - C0[REG]), atol=1e-12)


def test_the_measured_shape_is_judged_by_the_controllers_own_limits() -> None:
    """p = 0.5 m measured: a 1 m minimum side refuses it (p, not q, named); the default limits fly it."""
    c = C0.copy()
    c[6] = 0.5
    strict = create_cluster_controller(gains(), 1.0, limits=SingularityLimits(min_side_m=1.0))
    with pytest.raises(SingularConfigurationError, match="^p = 0.5 m is below 1 m"):
        strict.update(0.05, inverse(c), c[REG], np.zeros(6))
    create_cluster_controller(gains(), 1.0).update(0.05, inverse(c), c[REG], np.zeros(6))



def test_a_saturated_integral_may_swing_from_one_limit_to_the_other() -> None:
    """Anti-windup freezes only growth: an integral at +i_limit whose error turns over swings to -i_limit (no larger
    in size) while the command is saturated. Only xc errs: the robots translate at its command (0.201 m/s, under
    the 0.25 m/s limit, then 0.3 m/s, over it). A controller without avoidance reports no avoiding pairs."""
    ctl = create_cluster_controller(gains(kp=0.1, ki=40.0, i_limit=0.2), 0.25)
    offset = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(12):
        out = ctl.update(0.05, inverse(C0), C0[REG] + offset, np.zeros(6))
        assert out.scale == 1.0 and out.avoiding_pairs == 0
    assert ctl.integrals == pytest.approx((0.2, 0.0, 0.0, 0.0, 0.0, 0.0), abs=1e-9)  # clamped at i_limit
    out = ctl.update(0.05, inverse(C0), C0[REG] - 100 * offset, np.zeros(6))
    assert out.scale == pytest.approx(0.25 / 0.3)
    assert ctl.integrals == pytest.approx((-0.2, 0.0, 0.0, 0.0, 0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize("kd", [0.3, 1.0])
def test_the_derivative_term_adds_to_feed_forward_proportional_and_integral(kd: float) -> None:
    ctl = create_cluster_controller(gains(kp=0.7, ki=2.0, kd=kd, i_limit=1.0), 1e6)
    rate = np.array([0.1, 0.05, 0.01, 0.0, 0.02, -0.01])
    desired = C0[REG] + np.array([0.1, -0.2, 0.05, 0.1, -0.1, 0.02])
    ctl.update(0.05, inverse(C0), desired, rate)
    moved = C0.copy()
    moved[[0, 1, 7]] += (0.01, -0.005, 0.002)
    out = ctl.update(0.05, inverse(moved), desired, rate)
    e = desired - moved[REG]
    integral = 2.0 * 0.05 * ((desired - C0[REG]) + e)
    measured_rate = (moved[REG] - C0[REG]) / 0.05
    want = rate + 0.7 * e + integral + kd * (rate - measured_rate)
    np.testing.assert_allclose(out.cluster_command, want, atol=1e-9)


@pytest.mark.parametrize("bad", [True, "0.5", math.nan, -1.0])
def test_a_gain_or_speed_limit_that_is_no_finite_number_is_refused_naming_it(bad: object) -> None:
    with pytest.raises(ValueError, match="^robot_speed_limit_mps"):
        create_cluster_controller(gains(), bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="^gains.q.kp"):
        create_cluster_controller({**gains(), "q": PidGains(kp=bad)}, 1.0)  # type: ignore[arg-type]


def test_signed_beta_errors_are_wrapped_the_short_way_round() -> None:
    c = C0.copy()
    c[8] = math.pi - 0.05
    ctl = create_cluster_controller(gains(), 100.0, signed_beta=True)
    desired = c[REG].copy()
    desired[5] = -math.pi + 0.05
    assert ctl.update(0.05, inverse(c, signed_beta=True), desired, np.zeros(6)).errors[5] == pytest.approx(0.1)


def test_gains_as_plain_mappings_are_the_same_controller_and_a_bad_avoidance_is_named() -> None:
    as_maps = {name: {"kp": 0.7, "ki": 0.5, "kd": 0.1, "i_limit": 0.3} for name in gains()}
    a = create_cluster_controller(as_maps, 1.0)
    b = create_cluster_controller(gains(kp=0.7, ki=0.5, kd=0.1, i_limit=0.3), 1.0)
    assert a.config == b.config
    with pytest.raises(ValueError, match="^avoidance: must be a RobotAvoidance or None, got str$"):
        create_cluster_controller(gains(), 1.0, avoidance="on")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="^gains.q: must be PidGains or a mapping, got float$"):
        create_cluster_controller({**gains(), "q": 1.0}, 1.0)  # type: ignore[dict-item]
