"""Each mission kind against ideal kinematic robots and a moving, noisily measured target (dt = 0.05 s)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from station.cluster import forward, handedness, wrap_pi
from station.cycle import ClusterStation
from station.missions import EXAMPLES_DIR, load_mission
from tests.station.sim_robots import unicycle_step

DT_S = 0.05
SCATTERED = np.array([[3.0, -2.0, 0.0], [0.5, 2.5, 2.0], [-1.5, -3.0, 1.0]])  # counter-clockwise numbering
TARGET_VEL = np.array([0.15, 0.10])


def target_at(t_s: float) -> np.ndarray:
    return TARGET_VEL * t_s


def run(station: ClusterStation, duration_s: float, poses: np.ndarray, unicycle: bool = False, seed: int = 0):
    """Close the loop; yield (t, result, true target, poses after the step)."""
    rng = np.random.default_rng(seed)
    poses = poses.copy()
    for k in range(int(duration_s / DT_S)):
        t = k * DT_S
        target = target_at(t)
        fix = target + rng.normal(0.0, 0.05, 2) if k % 2 == 0 else None  # 10 Hz UWB
        res = station.step(t, poses, fix)
        v = res.robot_velocities
        if unicycle:
            unicycle_step(poses, v, DT_S)  # heading loop on the robot: turn toward the command, drive along it
        else:
            poses[:, 0:2] += v * DT_S
        yield t, res, target, poses


def errors_after(station: ClusterStation, settle_s: float, duration_s: float, expected_thc, expected_shape,
                 unicycle: bool = False, poses: np.ndarray = SCATTERED):
    """RMS centroid error to the true target, worst shape and thc errors after settle_s; and the phases seen."""
    cent, shape, thc, phases = [], [], [], set()
    for t, res, target, now in run(station, duration_s, poses, unicycle=unicycle):
        phases.add(res.phase)
        if t < settle_s:
            continue
        c = forward(now.reshape(-1), signed_beta=station.mission.signed_beta)
        cent.append(np.hypot(*(c[0:2] - target)))
        p, q, beta = expected_shape(t)
        shape.append(max(abs(c[6] - p), abs(c[7] - q), abs(c[8] - beta)))
        thc.append(abs(wrap_pi(c[2] - expected_thc(t))))
    return math.sqrt(np.mean(np.square(cent))), max(shape), max(thc), phases


def mission(kind: str):
    return load_mission(EXAMPLES_DIR / f"{kind}.toml")


def test_scattered_start_is_numbered_counter_clockwise() -> None:
    assert handedness(SCATTERED.reshape(-1)) == 1


def test_escort_converges_from_scattered_robots_to_the_formation_around_the_moving_target() -> None:
    m = mission("escort")
    rms, shape_err, thc_err, phases = errors_after(
        ClusterStation(m), 25.0, 60.0, lambda t: m.thc_rad, lambda t: (m.shape.p_m, m.shape.q_m, m.shape.beta_rad))
    assert rms < 0.05 and shape_err < 0.03 and thc_err < 0.03
    assert {"forming", "tracking"} <= phases


def test_escort_with_unicycle_robots_converges_too() -> None:
    m = mission("escort")
    rms, shape_err, thc_err, _ = errors_after(
        ClusterStation(m), 30.0, 60.0, lambda t: m.thc_rad, lambda t: (m.shape.p_m, m.shape.q_m, m.shape.beta_rad),
        unicycle=True)
    assert rms < 0.08 and shape_err < 0.06 and thc_err < 0.05


def test_patrol_rotates_the_formation_at_omega_around_the_moving_target() -> None:
    m = mission("patrol")
    rms, shape_err, thc_err, _ = errors_after(
        ClusterStation(m), 25.0, 60.0, lambda t: m.thc_rad + m.omega_radps * t,
        lambda t: (m.shape.p_m, m.shape.q_m, m.shape.beta_rad))
    assert rms < 0.05 and shape_err < 0.03 and thc_err < 0.03


def test_oriented_escort_puts_robot_one_ahead_along_the_target_velocity() -> None:
    m = mission("oriented_escort")
    heading = math.atan2(TARGET_VEL[0], TARGET_VEL[1])  # thc = atan2(Vx, Vy)
    rms, shape_err, thc_err, _ = errors_after(
        ClusterStation(m), 25.0, 60.0, lambda t: heading, lambda t: (m.shape.p_m, m.shape.q_m, m.shape.beta_rad))
    assert rms < 0.05 and shape_err < 0.03 and thc_err < 0.2
    # Robot 1 leads: it is the robot furthest along the direction of travel.
    *_, (_, _, target, poses) = run(ClusterStation(m), 40.0, SCATTERED)
    along = (poses[:, 0:2] - target) @ (TARGET_VEL / np.linalg.norm(TARGET_VEL))
    assert int(np.argmax(along)) == 0


def test_oriented_escort_holds_its_heading_while_the_target_stands_still() -> None:
    m = mission("oriented_escort")
    station = ClusterStation(m)
    rng = np.random.default_rng(3)
    poses = SCATTERED.copy()
    for k in range(800):
        res = station.step(k * DT_S, poses, rng.normal(0.0, 0.05, 2) if k % 2 == 0 else None)
        poses[:, 0:2] += res.robot_velocities * DT_S
    c = forward(poses.reshape(-1))
    assert abs(wrap_pi(c[2] - m.thc_rad)) < 0.05 and np.hypot(c[0], c[1]) < 0.05


def test_entrapment_tightens_from_the_safe_shape_to_the_final_shape_after_forming() -> None:
    m = mission("entrapment")
    assert m.safe_shape is not None
    station = ClusterStation(m)
    largest_after_forming, final_shape, phase = 0.0, None, ""
    for t, res, _, poses in run(station, 70.0, SCATTERED):
        c = forward(poses.reshape(-1))
        if 8.0 < t < 12.0:
            largest_after_forming = max(largest_after_forming, c[6])
        final_shape, phase = c, res.phase
    assert largest_after_forming > m.safe_shape.p_m - 0.3  # it first formed at the safe size
    assert abs(final_shape[6] - m.shape.p_m) < 0.03 and abs(final_shape[7] - m.shape.q_m) < 0.03
    assert np.hypot(*(final_shape[0:2] - target_at(t))) < 0.08
    assert phase == "tracking"


def test_unsigned_beta_forms_the_mirror_image_from_a_clockwise_start_and_signed_beta_does_not() -> None:
    clockwise = SCATTERED.copy()
    clockwise[:, 0] = -clockwise[:, 0]
    assert handedness(clockwise.reshape(-1)) == -1
    m = dataclasses.replace(mission("escort"), shape=dataclasses.replace(mission("escort").shape, q_m=3.0))
    for signed, expected_hand in ((False, -1), (True, 1)):
        mm = dataclasses.replace(m, signed_beta=signed)
        *_, (_, res, target, poses) = run(ClusterStation(mm), 60.0, clockwise)
        assert handedness(poses.reshape(-1)) == expected_hand
        c = forward(poses.reshape(-1), signed_beta=signed)
        assert abs(c[6] - 2.0) < 0.03 and abs(c[7] - 3.0) < 0.03 and abs(abs(c[8]) - m.shape.beta_rad) < 0.03
        assert np.hypot(*(c[0:2] - target)) < 0.08


def test_speed_limit_is_never_exceeded_and_scales_all_robots_alike() -> None:
    m = mission("escort")
    far = SCATTERED.copy()
    far[:, 0:2] *= 5.0
    scaled = 0
    for _, res, _, _ in run(ClusterStation(m), 20.0, far):
        speeds = np.hypot(res.robot_velocities[:, 0], res.robot_velocities[:, 1])
        assert speeds.max() <= m.robot_speed_mps + 1e-9
        scaled += res.scale < 1.0
    assert scaled > 0


def test_no_commands_before_the_first_target_fix() -> None:
    station = ClusterStation(mission("escort"))
    res = station.step(0.0, SCATTERED, None)
    assert res.phase == "waiting_for_target" and not res.robot_velocities.any()


def test_singular_measured_formation_stops_the_robots_with_a_message_and_then_resumes() -> None:
    station = ClusterStation(mission("escort"))
    station.step(0.0, SCATTERED, (0.0, 0.0))
    collinear = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.01, 0.0]])
    res = station.step(0.05, collinear, (0.0, 0.0))
    assert res.phase == "singular" and "collinear" in (res.fault or "") and not res.robot_velocities.any()
    res = station.step(0.10, SCATTERED, None)
    assert res.phase in ("forming", "tracking") and np.all(np.isfinite(res.robot_velocities))


@pytest.mark.parametrize(
    ("args", "words"),
    [
        ((0.0, np.zeros((2, 3)), None), "robot_poses"),
        ((0.0, SCATTERED, (1.0, math.nan)), "target_fix"),
        ((math.inf, SCATTERED, None), "t_s"),
    ],
)
def test_step_rejects_bad_input_with_the_argument_named(args: tuple, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        ClusterStation(mission("escort")).step(*args)


def test_step_rejects_time_that_does_not_increase() -> None:
    station = ClusterStation(mission("escort"))
    station.step(1.0, SCATTERED, None)
    with pytest.raises(ValueError, match="must increase"):
        station.step(1.0, SCATTERED, None)
