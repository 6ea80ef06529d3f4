"""Tests of hil.model.world: robot kinematics, motor lag, encoders, targets, contacts and the safety monitor."""

import math

import numpy as np
import pytest

from hil import native
from hil.model.targets import (
    ArcTrajectory,
    EvasiveTarget,
    ScriptedTarget,
    Waypoint,
    WaypointTrajectory,
    line_trajectory,
)
from hil.model.world import (
    ENCODER_COUNTS_PER_WHEEL_REV,
    MAX_WHEEL_SPEED_RADPS,
    MOTOR_TIME_CONSTANT_S,
    TRACK_WIDTH_M,
    WHEEL_RADIUS_M,
    Obstacle,
    SafetyMonitor,
    World,
    WorldConfig,
)
from station.constants import ERRORS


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


# --- World.step against a straightforward reference of the same model ----------------------------------------------
# The reference below is written from the documented model, one sub-step at a time, with no shared code: the wheel
# speed relaxes by exp(-h / tau) per sub-step and its mean over the sub-step is ss + (w - ss) (tau / h) (1 - e^-h/tau);
# the wheel angle advances by mean * h; the pose moves along the exact arc (chord v h sinc(dth / 2) at the mid-step
# heading); the target advances sub-step by sub-step seeing the robots where they were at the start of each; a contact
# is recorded in the first sub-step a pair is closer than the sum of its radii. It is slow and readable on purpose.


def _reference_run(world: World, target, obstacles, steps, duties):
    """Replay ``steps`` (dt_s, duties (n, 2) or None to keep) on a plain-Python copy of ``world``'s initial state;
    return per step (t_s, poses, wheel speeds, encoder counts, per-pair minimum distance) and the contacts."""
    p, tau = world.params, world.params.motor_time_constant_s
    pose = [list(row) for row in world.poses().tolist()]
    wheel = [[0.0, 0.0] for _ in pose]
    angle = [[0.0, 0.0] for _ in pose]
    duty = [[0.0, 0.0] for _ in pose]
    n = len(pose)
    st = target.state() if target is not None else None
    bodies = [(i, p.body_radius_m) for i in range(n)]  # (key, radius): robots, the target, obstacles
    if target is not None:
        bodies.append(("target", target.body_radius_m))
    bodies += [(ob.name, ob.radius_m) for ob in obstacles]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    pairs += [(i, n) for i in range(n)] if target is not None else []
    first_ob = n + (1 if target is not None else 0)
    pairs += [(i, first_ob + k) for k in range(len(obstacles)) for i in range(n)]
    kinds = {n: "robot-target", **{first_ob + k: "robot-obstacle" for k in range(len(obstacles))}}

    def positions():
        xy = [(x, y) for x, y, _ in pose]
        if target is not None:
            xy.append((st.x_m, st.y_m))
        return xy + [(ob.x_m, ob.y_m) for ob in obstacles]

    def distances(xy):
        return [math.hypot(xy[a][0] - xy[b][0], xy[a][1] - xy[b][1]) for a, b in pairs]

    def limit(a, b):
        return bodies[a][1] + bodies[b][1]

    touching = [d < limit(a, b) for d, (a, b) in zip(distances(positions()), pairs, strict=True)]
    contacts = [(0.0, kinds.get(b, "robot-robot"), bodies[a][0], bodies[b][0], d, limit(a, b) - d)
                for d, (a, b), now in zip(distances(positions()), pairs, touching, strict=True) if now]
    t, out = 0.0, []
    for dt, new_duty in zip(steps, duties, strict=True):
        duty = new_duty.tolist() if new_duty is not None else duty
        n_sub = max(1, math.ceil(dt / world.config.physics_dt_s - 1e-9))
        h = dt / n_sub
        decay = math.exp(-h / tau)
        mean_gain = (tau / h) * (1.0 - decay)
        min_dist = [math.inf] * len(pairs)
        for k in range(n_sub):
            robots_before = np.array([[x, y] for x, y, _ in pose])
            for i in range(n):
                ss = [duty[i][0] * p.max_wheel_speed_radps, duty[i][1] * p.max_wheel_speed_radps]
                mean = [ss[s] + (wheel[i][s] - ss[s]) * mean_gain for s in range(2)]
                wheel[i] = [ss[s] + (wheel[i][s] - ss[s]) * decay for s in range(2)]
                angle[i] = [angle[i][s] + mean[s] * h for s in range(2)]
                dth = p.wheel_radius_m * (mean[1] - mean[0]) * h / p.track_width_m
                v = p.wheel_radius_m * (mean[0] + mean[1]) / 2.0
                chord = v * h * (math.sin(dth / 2) / (dth / 2) if dth != 0.0 else 1.0)
                x, y, th = pose[i]
                pose[i] = [x + chord * math.cos(th + dth / 2), y + chord * math.sin(th + dth / 2), th + dth]
            t_from = t + k * h
            t_sub = t + dt if k == n_sub - 1 else t + (k + 1) * h
            if target is not None:
                target.advance(t_from, t_sub - t_from, robots_before)
                st = target.state()
            for c, d in enumerate(distances(positions())):
                a, b = pairs[c]
                min_dist[c] = min(min_dist[c], d)
                if d < limit(a, b) and not touching[c]:
                    contacts.append((t_sub, kinds.get(b, "robot-robot"), bodies[a][0], bodies[b][0], d,
                                     limit(a, b) - d))
                touching[c] = d < limit(a, b)
        t += dt
        for row in pose:
            row[2] = math.remainder(row[2], 2.0 * math.pi)
        counts = [[math.floor(a * p.encoder_counts_per_wheel_rev / (2.0 * math.pi)) for a in row] for row in angle]
        out.append((t, [row[:] for row in pose], [row[:] for row in wheel], counts, min_dist))
    return out, contacts


def _compare_with_reference(world, make_target, obstacles, steps, duties):
    reference, ref_contacts = _reference_run(world, make_target(), obstacles, steps, duties)
    tol = 1e-12
    for (dt, duty), (t_ref, poses_ref, wheel_ref, counts_ref, dmin_ref) in zip(
            zip(steps, duties, strict=True), reference, strict=True):
        if duty is not None:
            world.set_duties(duty)
        world.step(dt)
        assert world.t_s == pytest.approx(t_ref, abs=tol)
        poses = world.poses()
        np.testing.assert_allclose(poses[:, :2], np.array(poses_ref)[:, :2], rtol=0.0, atol=tol)
        heading_err = [math.remainder(a - b, 2.0 * math.pi) for a, b in zip(poses[:, 2], np.array(poses_ref)[:, 2],
                                                                           strict=True)]
        assert max(abs(e) for e in heading_err) <= tol
        assert np.all((-math.pi < poses[:, 2]) & (poses[:, 2] <= math.pi))
        np.testing.assert_allclose(world.wheel_speeds_radps(), wheel_ref, rtol=0.0, atol=tol)
        np.testing.assert_array_equal(world.encoder_counts(), counts_ref)
        np.testing.assert_allclose(world.pair_distances()[1], dmin_ref, rtol=0.0, atol=tol)
    for got, (t_s, kind, a, b, dist, overlap) in zip(world.contacts, ref_contacts, strict=True):
        assert (got.kind, got.a, got.b) == (kind, a, b)
        assert got.t_s == pytest.approx(t_s, abs=tol)
        assert got.distance_m == pytest.approx(dist, abs=tol)
        assert got.overlap_m == pytest.approx(overlap, abs=tol)
    return world.contacts


def _random_duties(rng, n, count, every, scale=1.0):
    return [np.clip(rng.normal(0.3, 0.5, (n, 2)) * scale, -1.0, 1.0) if k % every == 0 else None
            for k in range(count)]


def test_world_step_matches_reference_with_target_obstacles_and_contacts():
    rng = np.random.default_rng(11)
    poses = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, math.pi], [0.0, -1.0, math.pi / 2]])
    obstacles = [Obstacle(0.3, 0.6, name="a"), Obstacle(-0.6, -0.7, radius_m=0.3, name="b")]

    def make_target():
        return ScriptedTarget(line_trajectory((0.0, 0.5), 0.0, 0.2, 0.5, 20.0))

    world = World(poses, target=make_target(), obstacles=obstacles)
    contacts = _compare_with_reference(world, make_target, obstacles, [0.01] * 600,
                                       _random_duties(rng, 3, 600, 7, scale=0.6))
    assert {c.kind for c in contacts} == {"robot-robot", "robot-target", "robot-obstacle"}


def test_world_step_matches_reference_with_evasive_target_and_uneven_steps():
    rng = np.random.default_rng(3)
    poses = np.array([[-1.0, -1.0, 0.3], [1.0, -1.0, 2.0], [1.0, 1.0, -2.5], [-1.0, 1.0, 3.1]])
    obstacles = [Obstacle(0.0, 1.5)]

    def make_target():
        return EvasiveTarget((0.0, 0.0), speed_mps=0.3, turn_rate_radps=1.0)

    world = World(poses, target=make_target(), obstacles=obstacles, config=WorldConfig(physics_dt_s=0.002))
    steps = [0.01, 0.003, 0.02, 0.0137] * 100
    contacts = _compare_with_reference(world, make_target, obstacles, steps, _random_duties(rng, 4, len(steps), 5))
    assert contacts


def test_world_step_matches_reference_for_one_robot_and_long_steps():
    rng = np.random.default_rng(11)
    world = World(np.array([[2.0, -1.0, -3.0]]), config=WorldConfig(physics_dt_s=0.0015))
    steps = [1.0, 0.01, 0.25, 2.0, 0.001] * 4
    _compare_with_reference(world, lambda: None, [], steps, _random_duties(rng, 1, len(steps), 2))


def test_world_limits_of_the_native_core_are_value_errors():
    World(np.column_stack([np.arange(64.0), np.zeros(64), np.zeros(64)])).step(0.01)
    with pytest.raises(ValueError, match="at most 64 robots"):
        World(np.zeros((65, 3)))
    with pytest.raises(ValueError, match="at most 1024 bodies"):
        World(np.zeros((1, 3)), obstacles=[Obstacle(float(k), 5.0, name=f"o{k}") for k in range(1024)])
    world = World(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="sub-steps"):
        world.step(100.001)
    assert world.t_s == 0.0


def test_native_contact_check_rejects_bad_pairs_and_small_buffers_without_writing():
    lib = native.load()
    x, y = np.array([[0.0, 0.1], [0.0, 1.0], [0.0, 0.1]]), np.zeros((3, 2))
    limits, min_dist, touching = np.array([0.5]), np.full(1, -1.0), np.zeros(1)
    onsets = np.full((2, 3), -1.0)
    ptr = native.double_pointer

    def check(pair_b, max_onsets):
        return lib.hil_world_contacts(3, 2, ptr(x), ptr(y), 1, ptr(np.zeros(1)), ptr(np.array([pair_b])),
                                      ptr(limits), ptr(min_dist), ptr(touching), ptr(onsets), max_onsets)

    argument, capacity = ERRORS["ARGUMENT"].code, ERRORS["CAPACITY"].code
    assert check(2.0, 2) == argument and check(0.5, 2) == argument  # body index out of range, not whole
    assert check(1.0, 1) == capacity  # two onsets can happen in three sub-steps
    assert min_dist[0] == -1.0 and touching[0] == 0.0 and np.all(onsets == -1.0)
    assert check(1.0, 2) == 2
    np.testing.assert_array_equal(onsets, [[0.0, 0.0, 0.1], [2.0, 0.0, 0.1]])
    assert (min_dist[0], touching[0]) == (0.1, 1.0)


def test_world_from_a_column_major_array_steps_as_from_a_row_major_one():
    poses = np.array([[0.0, 1.0], [0.0, 2.0], [0.0, 3.0]]).T  # (2, 3) in Fortran order
    worlds = [World(poses), World(np.ascontiguousarray(poses))]
    for w in worlds:
        w.set_duties(np.array([[0.5, 0.5], [0.5, 0.6]]))
        w.step(0.05)
    np.testing.assert_array_equal(worlds[0].poses(), worlds[1].poses())


def test_bad_duties_are_rejected_and_the_previous_ones_kept() -> None:
    world = World(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    world.set_duties([(0.5, -0.5), (1.0, -1.0)])
    for bad, match in (([(0.1, 0.2)], "shape \\(2, 2\\), got \\(1, 2\\)"),
                       ([(0.1, 0.2), (0.3,)], "different lengths"), ([("a", 0.2), (0.1, 0.2)], "not numbers"),
                       ([(0.1, math.nan), (0.1, 0.2)], "finite"), ([(0.1, 1.01), (0.1, 0.2)], "within \\[-1, 1\\]"),
                       ([(math.inf, 0.0), (0.0, 0.0)], "finite")):
        with pytest.raises(ValueError, match=match):
            world.set_duties(bad)
    twin = World(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    twin.set_duties(np.array([[0.5, -0.5], [1.0, -1.0]]))
    world.step(0.1)
    twin.step(0.1)
    assert np.abs(world.wheel_speeds_radps()).min() > 0.0
    assert world.poses().tolist() == twin.poses().tolist()  # the rejected calls changed nothing
