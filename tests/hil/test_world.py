"""Tests of hil.world: robot kinematics, motor lag, encoders, targets, contacts and the safety monitor."""

import math

import numpy as np
import pytest

from hil.world import (
    ENCODER_COUNTS_PER_WHEEL_REV,
    MAX_WHEEL_SPEED_RADPS,
    MOTOR_TIME_CONSTANT_S,
    TRACK_WIDTH_M,
    WHEEL_RADIUS_M,
    ArcTrajectory,
    EvasiveTarget,
    Obstacle,
    SafetyMonitor,
    ScriptedTarget,
    Waypoint,
    WaypointTrajectory,
    World,
    WorldConfig,
    line_trajectory,
)


def _lag_distance(v_ss: float, t: float) -> float:
    return v_ss * (t - MOTOR_TIME_CONSTANT_S * (1.0 - math.exp(-t / MOTOR_TIME_CONSTANT_S)))


def test_straight_drive_matches_first_order_lag_distance():
    world = World(np.array([[1.0, 2.0, 0.5]]))
    world.set_duties(np.array([[0.5, 0.5]]))
    for _ in range(200):
        world.step(0.01)
    v_ss = 0.5 * MAX_WHEEL_SPEED_RADPS * WHEEL_RADIUS_M
    dist = _lag_distance(v_ss, 2.0)
    pose = world.poses()[0]
    assert world.t_s == pytest.approx(2.0)
    assert pose[0] == pytest.approx(1.0 + dist * math.cos(0.5), abs=1e-9)
    assert pose[1] == pytest.approx(2.0 + dist * math.sin(0.5), abs=1e-9)
    assert pose[2] == pytest.approx(0.5, abs=1e-12)


def test_wheel_speed_reaches_63_percent_after_one_time_constant():
    world = World(np.zeros((1, 3)))
    world.set_duties(np.array([[1.0, -0.5]]))
    world.step(MOTOR_TIME_CONSTANT_S)
    frac = 1.0 - math.exp(-1.0)
    np.testing.assert_allclose(world.wheel_speeds_radps()[0], [frac * 12.0, -frac * 6.0], rtol=1e-9)


def test_spin_in_place_keeps_position_and_turns_at_wheel_rate():
    world = World(np.array([[0.0, 0.0, 0.0]]))
    world.set_duties(np.array([[-0.2, 0.2]]))
    world.step(1.0)
    omega_ss = WHEEL_RADIUS_M * 2 * 0.2 * MAX_WHEEL_SPEED_RADPS / TRACK_WIDTH_M
    pose = world.poses()[0]
    assert np.hypot(pose[0], pose[1]) < 1e-12
    assert pose[2] == pytest.approx(_lag_distance(omega_ss, 1.0), abs=1e-9)


def test_constant_wheel_speeds_trace_a_circle_of_radius_v_over_omega():
    world = World(np.array([[0.0, 0.0, 0.0]]))
    world.set_duties(np.array([[0.3, 0.5]]))
    world.step(2.0)  # let the lag settle (e^-25)
    wl, wr = 0.3 * MAX_WHEEL_SPEED_RADPS, 0.5 * MAX_WHEEL_SPEED_RADPS
    radius = TRACK_WIDTH_M * (wl + wr) / (2.0 * (wr - wl))
    x, y, th = world.poses()[0]
    centre = np.array([x - radius * math.sin(th), y + radius * math.cos(th)])
    for _ in range(50):
        world.step(0.1)
        assert np.hypot(*(world.poses()[0, :2] - centre)) == pytest.approx(radius, abs=1e-6)


def test_heading_stays_wrapped_to_minus_pi_pi():
    world = World(np.array([[0.0, 0.0, 3.0]]))
    world.set_duties(np.array([[-1.0, 1.0]]))
    for _ in range(300):
        world.step(0.01)
        assert -math.pi < world.poses()[0, 2] <= math.pi


def test_step_size_does_not_change_the_result_at_equal_physics_rate():
    worlds = [World(np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])) for _ in range(2)]
    duties = np.array([[0.4, 0.9], [-0.3, 0.1]])
    for w in worlds:
        w.set_duties(duties)
    for _ in range(100):
        worlds[0].step(0.01)
    for _ in range(1000):
        worlds[1].step(0.001)
    np.testing.assert_allclose(worlds[0].poses(), worlds[1].poses(), atol=1e-9)
    np.testing.assert_array_equal(worlds[0].encoder_counts(), worlds[1].encoder_counts())


def test_encoder_counts_are_quantized_wheel_angle():
    world = World(np.zeros((1, 3)))
    world.set_duties(np.array([[0.5, -0.25]]))
    world.step(1.0)
    angle = np.array([_lag_distance(6.0, 1.0), _lag_distance(-3.0, 1.0)])
    counts = world.encoder_counts()[0]
    assert counts.dtype == np.int64
    np.testing.assert_array_equal(counts, np.floor(angle * ENCODER_COUNTS_PER_WHEEL_REV / (2 * math.pi)))


def test_bad_duties_are_rejected_and_previous_duties_kept():
    world = World(np.zeros((2, 3)))
    world.set_duties(np.array([[0.1, 0.1], [0.2, 0.2]]))
    with pytest.raises(ValueError, match="within"):
        world.set_duties(np.array([[1.5, 0.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="finite"):
        world.set_duties(np.array([[math.nan, 0.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="shape"):
        world.set_duties(np.zeros((3, 2)))
    world.step(1.0)
    assert world.wheel_speeds_radps()[1, 0] > 0.2 * MAX_WHEEL_SPEED_RADPS * 0.99


def test_bad_configuration_is_rejected_with_field_name():
    with pytest.raises(ValueError, match="physics_dt_s"):
        WorldConfig(physics_dt_s=0.01)
    with pytest.raises(ValueError, match="detect_radius_m"):
        Obstacle(0.0, 0.0, avoid_radius_m=1.0, detect_radius_m=0.5)
    with pytest.raises(ValueError, match="shape"):
        World(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="dt_s"):
        World(np.zeros((1, 3))).step(-1.0)


def test_robots_driving_head_on_record_one_contact():
    world = World(np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, math.pi]]))
    world.set_duties(np.array([[0.3, 0.3], [0.3, 0.3]]))
    for _ in range(400):
        world.step(0.01)
    robot_contacts = [c for c in world.contacts if c.kind == "robot-robot"]
    assert len(robot_contacts) == 1  # bodies pass through each other: one contact while they overlap
    first = robot_contacts[0]
    assert (first.a, first.b) == (0, 1)
    assert first.distance_m < 0.5 and first.overlap_m > 0.0


def test_contacts_with_obstacle_and_target_are_recorded():
    target = ScriptedTarget(WaypointTrajectory((0.0, 3.0), []))
    world = World(np.array([[-2.0, 0.0, 0.0], [0.0, 2.0, math.pi / 2]]), target=target,
                  obstacles=[Obstacle(0.0, 0.0, radius_m=0.3, name="box")])
    world.set_duties(np.array([[0.8, 0.8], [0.8, 0.8]]))
    world.step(2.0)
    kinds = {(c.kind, c.a, c.b) for c in world.contacts}
    assert ("robot-obstacle", 0, "box") in kinds
    assert ("robot-target", 1, "target") in kinds


def test_waypoint_trajectory_follows_speeds_and_stops():
    traj = WaypointTrajectory((0.0, 0.0), [Waypoint(2.0, 0.0, 0.5, stop_s=3.0), Waypoint(2.0, 1.0, 0.25)],
                              start_s=1.0)
    assert traj.state(0.5).x_m == 0.0
    s = traj.state(2.0)
    assert (s.x_m, s.vx_mps, s.heading_rad) == pytest.approx((0.5, 0.5, 0.0))
    s = traj.state(6.0)  # arrived at 5 s, stands until 8 s
    assert (s.x_m, s.y_m, s.vx_mps, s.vy_mps) == pytest.approx((2.0, 0.0, 0.0, 0.0))
    s = traj.state(10.0)
    assert (s.y_m, s.vy_mps, s.heading_rad) == pytest.approx((0.5, 0.25, math.pi / 2))
    assert traj.end_s == pytest.approx(12.0)
    s = traj.state(100.0)
    assert (s.x_m, s.y_m, s.vy_mps) == pytest.approx((2.0, 1.0, 0.0))


def test_line_trajectory_stops_at_stop_time():
    traj = line_trajectory((0.0, -1.0), math.pi / 2, 0.05, start_s=20.0, stop_s=200.0)
    assert traj.state(10.0).y_m == -1.0
    assert traj.state(110.0).y_m == pytest.approx(-1.0 + 0.05 * 90.0)
    assert traj.state(250.0).y_m == pytest.approx(-1.0 + 0.05 * 180.0)
    assert traj.state(250.0).vy_mps == 0.0


def test_arc_trajectory_stays_on_its_circle_at_constant_speed():
    traj = ArcTrajectory((0.0, 0.0), 0.0, 0.2, turn_radius_m=4.0, start_s=5.0, duration_s=60.0)
    for t in np.linspace(5.0, 64.0, 30):
        s = traj.state(float(t))
        assert math.hypot(s.x_m - 0.0, s.y_m - 4.0) == pytest.approx(4.0, abs=1e-12)
        assert math.hypot(s.vx_mps, s.vy_mps) == pytest.approx(0.2)
    a, b = traj.state(30.0), traj.state(30.001)
    assert (b.x_m - a.x_m) / 0.001 == pytest.approx(a.vx_mps, abs=1e-4)


def test_evasive_target_heads_for_widest_gap():
    target = EvasiveTarget((0.0, 0.0))
    robots = np.array([[2.0, 0.0], [0.0, 2.0], [-2.0, 0.0]])  # bearings 0, 90, 180 deg: widest gap is south
    assert target.desired_heading(robots) == pytest.approx(-math.pi / 2)
    robots = np.array([[2.0, 0.1], [-1.0, 1.8], [-1.0, -1.7]])
    h = target.desired_heading(robots)
    bearings = np.sort(np.arctan2(robots[:, 1], robots[:, 0]))
    assert h == pytest.approx((bearings[0] + bearings[1]) / 2)  # gaps 2.15, 2.03, 2.10 rad: the first is widest
    world = World(np.column_stack([robots, np.zeros(3)]), target=EvasiveTarget((0.0, 0.0), heading_rad=h,
                                                                                speed_mps=0.2))
    world.step(1.0)
    st = world.target_state()
    assert math.hypot(st.x_m, st.y_m) == pytest.approx(0.2, abs=1e-6)


def test_safety_monitor_records_entry_into_avoidance_radius_once():
    target = ScriptedTarget(WaypointTrajectory((3.0, 0.0), []), avoid_radius_m=1.0, detect_radius_m=2.0)
    world = World(np.array([[0.0, 0.0, 0.0], [0.0, 5.0, 0.0]]), target=target)
    monitor = SafetyMonitor()
    world.set_duties(np.array([[0.2, 0.2], [0.0, 0.0]]))
    for _ in range(1000):
        world.step(0.01)
        monitor.update(world)
    assert len(monitor.violations) == 1
    v = monitor.violations[0]
    assert (v.robot, v.what) == (0, "target") and v.distance_m < 1.0
    assert monitor.min_target_distance_m == pytest.approx(3.0 - world.poses()[0, 0])
    assert monitor.min_robot_distance_m == pytest.approx(5.0, abs=1e-6)


def test_vectorized_target_positions_match_scalar_states():
    trajectories = [WaypointTrajectory((1.0, 1.0), [Waypoint(3.0, 1.0, 0.5, stop_s=2.0), Waypoint(3.0, -1.0, 0.2)],
                                       start_s=1.0),
                    ArcTrajectory((0.0, 0.0), 0.3, 0.2, turn_radius_m=-3.0, start_s=2.0, duration_s=20.0)]
    times = np.linspace(0.0, 30.0, 301)
    for traj in trajectories:
        expected = np.array([[traj.state(float(t)).x_m, traj.state(float(t)).y_m] for t in times])
        np.testing.assert_allclose(traj.positions(times), expected, atol=1e-12)


def test_safety_monitor_sees_closest_approach_between_steps():
    # Two robots drive past each other 0.1 m apart; one coarse 2 s step: the closest approach is inside the step.
    world = World(np.array([[-0.6, 0.0, 0.0], [0.6, 0.1, math.pi]]))
    world.set_duties(np.ones((2, 2)))
    world.step(2.0)
    monitor = SafetyMonitor()
    monitor.update(world)
    assert monitor.min_robot_distance_m == pytest.approx(0.1, abs=1e-3)
    assert world.contacts[0].kind == "robot-robot"
