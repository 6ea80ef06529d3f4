"""station.trajectory.TrajectoryGenerator directly: it must be started, checks its input, respects every rate and
acceleration limit on the way to a reference, settles on it, follows a moving one, and reports "formed" with
hysteresis; 3 and 5 robots."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from station.trajectory import FORMED_HYSTERESIS, TrajectoryGenerator, TrajectoryLimits

DT = 0.05


def test_step_needs_a_start_and_checks_its_input() -> None:
    gen = TrajectoryGenerator(TrajectoryLimits())
    assert not gen.started
    with pytest.raises(ValueError, match=r"^TrajectoryGenerator\.step: call reset\(\) with the start state first$"):
        gen.step(DT, np.zeros(6), np.zeros(6))
    gen.reset(np.zeros(6))
    assert gen.started
    for bad in (0.0, -0.1, math.nan, math.inf, True, "0.05"):
        with pytest.raises(ValueError, match="dt_s"):
            gen.step(bad, np.zeros(6), np.zeros(6))  # type: ignore[arg-type]
    # Each message starts with the argument's own name (not merely contains it).
    with pytest.raises(ValueError, match="^reference: must hold 6 numbers"):
        gen.step(DT, np.zeros(5), np.zeros(6))
    with pytest.raises(ValueError, match="^reference: must be finite"):
        gen.step(DT, [math.inf] * 6, np.zeros(6))
    with pytest.raises(ValueError, match="^reference_rate: must be finite"):
        gen.step(DT, np.zeros(6), [math.nan] * 6)
    for bad_n in (1, 65, 2.0, True):
        with pytest.raises(ValueError, match="robot_count"):
            TrajectoryGenerator(TrajectoryLimits(), bad_n)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="centroid_speed_mps"):
        TrajectoryLimits(centroid_speed_mps=0.0)
    for bad_n in (1, 65, 2.0, True):
        with pytest.raises(ValueError, match=f"^robot_count: must be an integer in 2..64, got {bad_n!r}$"):
            TrajectoryGenerator(TrajectoryLimits(), bad_n)  # type: ignore[arg-type]
    for n in (2, 64):
        assert TrajectoryGenerator(TrajectoryLimits(), n).size == 2 * n
    with pytest.raises(ValueError, match="^start: must hold 6 numbers"):
        gen.reset(np.zeros(5))


@pytest.mark.parametrize("name", [f.name for f in dataclasses.fields(TrajectoryLimits)])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan, True, "1"])
def test_every_trajectory_limit_must_be_a_finite_number_above_zero(name: str, bad: object) -> None:
    with pytest.raises(ValueError, match=f"^{name}: must be a finite number > 0, got "):
        TrajectoryLimits(**{name: bad})


@pytest.mark.parametrize("robots", [3, 5])
def test_every_limit_holds_on_the_way_and_the_reference_is_reached(robots: int) -> None:
    lim = TrajectoryLimits()
    gen = TrajectoryGenerator(lim, robots)
    size = 2 * robots
    start = np.zeros(size)
    start[3:3 + robots - 1] = 1.0  # sides of 1 m
    start[3 + robots - 1:] = 1.0  # skew angles
    gen.reset(start)
    ref = start.copy()
    ref[0], ref[1], ref[2] = 3.0, -2.0, 2.5
    ref[3:3 + robots - 1] = 2.0
    ref[3 + robots - 1:] = 0.4
    sides, angles = range(3, 3 + robots - 1), range(3 + robots - 1, size)
    prev_c, prev_v = start.copy(), np.zeros(size)
    formed_at = None
    for k in range(1200):  # 60 s
        c, v, formed = gen.step(DT, ref, np.zeros(size))
        c, v = np.array(c), np.array(v)
        assert np.hypot(v[0], v[1]) <= lim.centroid_speed_mps + 1e-12
        assert np.hypot(*(v[:2] - prev_v[:2])) <= lim.centroid_accel_mps2 * DT + 1e-12
        for i, rate, accel in ((2, lim.turn_rate_radps, lim.turn_accel_radps2),
                               *((i, lim.shape_rate_mps, lim.shape_accel_mps2) for i in sides),
                               *((i, lim.beta_rate_radps, lim.beta_accel_radps2) for i in angles)):
            assert abs(v[i]) <= rate + 1e-12 and abs(v[i] - prev_v[i]) <= accel * DT + 1e-12, (k, i)
        step = c - prev_c
        step[2] = (step[2] + math.pi) % (2 * math.pi) - math.pi
        np.testing.assert_allclose(step, v * DT, atol=1e-12)  # the state integrates its rate
        if formed and formed_at is None:
            formed_at = k
        prev_c, prev_v = c, v
    assert formed_at is not None and formed
    np.testing.assert_allclose(prev_c, ref, atol=1e-3)
    np.testing.assert_allclose(prev_v, 0.0, atol=1e-3)
    err = np.abs(prev_c - ref)
    assert max(err[0], err[1], *err[sides]) <= lim.formed_position_m


def test_a_moving_reference_is_followed_at_its_own_rate() -> None:
    gen = TrajectoryGenerator(TrajectoryLimits())
    c0 = np.array([0.0, 0.0, 0.0, 2.0, 2.0, 1.0])
    gen.reset(c0)
    rate = np.array([0.1, 0.05, 0.0, 0.0, 0.0, 0.0])
    for k in range(1, 801):
        c, v, formed = gen.step(DT, c0 + rate * k * DT, rate)
    np.testing.assert_allclose(v, rate, atol=1e-6)
    np.testing.assert_allclose(c, c0 + rate * 800 * DT, atol=0.01)  # within one step's travel of it
    assert formed


def test_formed_has_hysteresis() -> None:
    lim = TrajectoryLimits()
    gen = TrajectoryGenerator(lim)
    c0 = np.array([0.0, 0.0, 0.0, 2.0, 2.0, 1.0])
    gen.reset(c0)
    _, _, formed = gen.step(DT, c0, np.zeros(6))
    assert formed  # at the reference
    away = c0.copy()
    away[0] += 2.0 * lim.formed_position_m  # farther than the tolerance, within the hysteresis
    gen.reset(c0)
    gen.step(DT, c0, np.zeros(6))
    _, _, formed = gen.step(DT, away, np.zeros(6))
    assert formed
    far = c0.copy()
    far[0] += 2.0 * FORMED_HYSTERESIS * lim.formed_position_m
    _, _, formed = gen.step(DT, far, np.zeros(6))
    assert not formed
    fresh = TrajectoryGenerator(lim)
    fresh.reset(c0)
    _, _, formed = fresh.step(DT, away, np.zeros(6))
    assert not formed  # not formed yet: the tight tolerance applies
    angled = c0.copy()
    angled[2] += 2.0 * lim.formed_angle_rad
    fresh.reset(c0)
    _, _, formed = fresh.step(DT, angled, np.zeros(6))
    assert not formed  # angles count too


def test_it_brakes_in_time_under_a_low_acceleration_limit() -> None:
    """0.05 m/s^2 and a stiff settle gain (10/s): the approach speed is bounded by sqrt(2 a d), so a side 2 m short
    arrives with little overshoot (measured 0.0075 m; braking only at the settle gain's line overshoots 0.86 m)."""
    gen = TrajectoryGenerator(TrajectoryLimits(shape_accel_mps2=0.05, settle_gain_per_s=10.0))
    c0 = np.array([0.0, 0.0, 0.0, 1.0, 2.0, 1.0])
    gen.reset(c0)
    ref = c0.copy()
    ref[3] = 3.0
    overshoot = 0.0
    for _ in range(2000):
        c, _, _ = gen.step(DT, ref, np.zeros(6))
        overshoot = max(overshoot, c[3] - 3.0)
    assert overshoot <= 0.011 and c[3] == pytest.approx(3.0, abs=1e-6)


def test_the_centroid_reaches_a_reference_straight_along_y_and_its_speed_is_a_norm() -> None:
    gen = TrajectoryGenerator(TrajectoryLimits())
    c0 = np.array([1.0, 0.0, 0.0, 2.0, 2.0, 1.0])
    gen.reset(c0)
    ref = c0.copy()
    ref[1] = 2.0  # no x error at all
    for _ in range(600):
        c, _, _ = gen.step(DT, ref, np.zeros(6))
    assert c[:2] == pytest.approx((1.0, 2.0), abs=1e-3)
    gen.reset(c0)
    for k in range(1, 201):  # a reference running diagonally at 0.71 m/s, faster than the 0.4 m/s limit
        _, v, _ = gen.step(DT, c0 + np.array([0.5, 0.5, 0, 0, 0, 0]) * k * DT, np.array([0.5, 0.5, 0, 0, 0, 0]))
        assert math.hypot(v[0], v[1]) <= 0.4 + 1e-12
    assert v[0] == pytest.approx(v[1]) and math.hypot(v[0], v[1]) == pytest.approx(0.4)


def test_a_reference_moving_back_toward_the_state_adds_its_rate_to_the_approach() -> None:
    """p is 5 m short while its reference shrinks at 0.2 m/s: the approach (capped at 0.3 m/s) and the reference's
    rate add up to 0.1 m/s, not to the cap."""
    gen = TrajectoryGenerator(TrajectoryLimits())
    c0 = np.array([0.0, 0.0, 0.0, 1.0, 2.0, 1.0])
    gen.reset(c0)
    rate = np.array([0.0, 0.0, 0.0, -0.2, 0.0, 0.0])
    for k in range(1, 41):
        _, v, _ = gen.step(DT, c0 + np.array([0, 0, 0, 6.0, 0, 0]) + rate * k * DT, rate)
    assert v[3] == pytest.approx(0.1)


def test_the_cycles_fast_path_needs_a_start_too() -> None:
    with pytest.raises(ValueError, match=r"^TrajectoryGenerator\.step: call reset\(\) with the start state first$"):
        TrajectoryGenerator(TrajectoryLimits())._step(DT, [0.0] * 6, [0.0] * 6)


@pytest.mark.parametrize(("position_m", "angle_rad", "index", "offset", "formed"), [
    (0.05, 0.2, 3, 0.1, False),  # p 0.1 m off: not formed
    (0.05, 0.2, 4, 0.1, False),  # q
    (0.05, 0.2, 2, 0.1, True),  # thc 0.1 rad off: an angle, within 0.2 rad
    (0.05, 0.2, 5, 0.1, True),  # beta
    (0.2, 0.05, 3, 0.1, True),  # p within 0.2 m, though above the angle tolerance
    (0.2, 0.05, 5, 0.1, False),  # beta above 0.05 rad
    (0.2, 0.05, 2, 0.1, False),  # thc
])
def test_formed_judges_sides_in_metres_and_angles_in_radians(position_m: float, angle_rad: float, index: int,
                                                               offset: float, formed: bool) -> None:
    gen = TrajectoryGenerator(TrajectoryLimits(formed_position_m=position_m, formed_angle_rad=angle_rad))
    c0 = np.array([0.0, 0.0, 0.0, 2.0, 2.0, 1.0])
    gen.reset(c0)
    ref = c0.copy()
    ref[index] += offset
    assert gen.step(DT, ref, np.zeros(6))[2] is formed  # judged on the errors before the step's motion
