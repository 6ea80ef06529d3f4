"""N-robot missions (N = 2, 4, 5, 8, 10) against ideal kinematic robots from scattered starts and a moving, noisily
measured target (dt = 0.05 s): tracking converges, the shape is held, and no two robots ever come closer than the
robot-robot avoidance's collision radius (its safety distance; bodies touch at 0.5 m)."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

from station.cluster import forward, inverse, wrap_pi
from station.cycle import ClusterStation
from station.formation import closest_pair, inside_polygon
from station.missions import EXAMPLES_DIR, Mission, load_mission, parse_mission
from tests.station.sim_robots import unicycle_step

DT_S = 0.05
TARGET_VEL = np.array([0.15, 0.10])
BODIES_TOUCH_M = 0.5


def target_at(t_s: float) -> np.ndarray:
    return TARGET_VEL * t_s


def scattered(n: int, seed: int, spread_m: float = 6.0, min_gap_m: float = 1.0) -> np.ndarray:
    """N robots at random in a square about the target's start, at least min_gap_m apart, random headings."""
    rng = np.random.default_rng(seed)
    while True:
        xy = rng.uniform(-spread_m, spread_m, (n, 2))
        if closest_pair(xy)[0] >= min_gap_m and np.hypot(*(xy[0] - xy.mean(axis=0))) > 0.5:
            return np.column_stack([xy, rng.uniform(-math.pi, math.pi, n)])


def mission_of(n: int) -> Mission:
    """The example for N robots (escort_2, escort_4, patrol_5, escort_10), or escort_10's file resized (8)."""
    names = {2: "escort_2", 4: "escort_4", 5: "patrol_5", 10: "escort_10"}
    if n in names:
        return load_mission(EXAMPLES_DIR / f"{names[n]}.toml")
    data = tomllib.loads((EXAMPLES_DIR / "escort_10.toml").read_text())
    data.update(name=f"escort_{n}", robots=n, shape={"form": "regular", "radius_m": 2.5})
    return parse_mission(data, f"escort_{n}")


def fly(station: ClusterStation, poses: np.ndarray, duration_s: float, *, unicycle: bool = False, seed: int = 0):
    """Close the loop; yield (t, result, true target, poses after the step)."""
    rng = np.random.default_rng(seed)
    poses = poses.copy()
    for k in range(int(duration_s / DT_S)):
        t = k * DT_S
        fix = target_at(t) + rng.normal(0.0, 0.05, 2) if k % 2 == 0 else None  # 10 Hz UWB
        res = station.step(t, poses, fix)
        if unicycle:
            unicycle_step(poses, res.robot_velocities, DT_S)
        else:
            poses[:, 0:2] += res.robot_velocities * DT_S
        yield t, res, target_at(t), poses


def errors(station: ClusterStation, poses: np.ndarray, duration_s: float, settle_s: float, expected_thc,
           *, unicycle: bool = False):
    """(RMS centroid error, worst shape error, worst thc error) after settle_s, the closest approach of any two
    robots over the whole run, and the cycles with robot-robot avoidance active."""
    m = station.mission
    n = m.robot_count
    shape = np.array(m.formation.values)
    angles = np.arange(n - 1, 2 * n - 3)
    cent, worst_shape, worst_thc, closest, avoiding = [], 0.0, 0.0, math.inf, 0
    for t, res, target, now in fly(station, poses, duration_s, unicycle=unicycle):
        closest = min(closest, closest_pair(now[:, 0:2])[0])
        avoiding += res.avoiding_pairs > 0
        if t < settle_s:
            continue
        c = forward(now.reshape(-1), signed_beta=m.signed_beta)
        cent.append(np.hypot(*(c[0:2] - target)))
        e = c[3 + n:] - shape
        e[angles] = (e[angles] + math.pi) % (2 * math.pi) - math.pi
        worst_shape = max(worst_shape, float(np.abs(e).max()))
        worst_thc = max(worst_thc, abs(wrap_pi(c[2] - expected_thc(t))))
    return math.sqrt(np.mean(np.square(cent))), worst_shape, worst_thc, closest, avoiding


@pytest.mark.parametrize("n", [2, 4, 5, 8, 10])
@pytest.mark.parametrize("seed", [1, 2])
def test_cluster_of_n_forms_around_the_moving_target_from_scattered_starts_without_robots_meeting(
        n: int, seed: int) -> None:
    m = mission_of(n)
    assert m.robot_avoidance is not None
    omega = m.omega_radps
    rms, shape_err, thc_err, closest, _ = errors(
        ClusterStation(m), scattered(n, seed), 100.0, 70.0, lambda t: m.thc_rad + omega * t)
    assert rms < 0.05 and shape_err < 0.03 and thc_err < 0.03
    assert closest > m.robot_avoidance.collision_radius_m


def test_unicycle_robots_of_an_eight_robot_cluster_converge_without_meeting() -> None:
    m = mission_of(8)
    assert m.robot_avoidance is not None
    rms, shape_err, thc_err, closest, _ = errors(ClusterStation(m), scattered(8, 3), 110.0, 80.0,
                                                 lambda t: m.thc_rad, unicycle=True)
    assert rms < 0.08 and shape_err < 0.06 and thc_err < 0.05
    assert closest > m.robot_avoidance.collision_radius_m


def mirrored_start(m: Mission) -> np.ndarray:
    """The robots in their formation slots numbered the other way round: reaching the formation, every beta_k
    passes 0 and the robots cross each other's paths near robot 1 and robot 2's line."""
    n = m.robot_count
    r = inverse(np.array([0.0, 0.0, m.thc_rad, *([0.0] * n), *m.formation.values])).reshape(n, 3)
    r[:, 0] = -r[:, 0]
    return r


def test_robots_crossing_each_others_paths_keep_their_distance_only_with_the_avoidance() -> None:
    m = mission_of(5)
    assert m.robot_avoidance is not None
    with_field = errors(ClusterStation(m), mirrored_start(m), 90.0, 60.0, lambda t: m.thc_rad + m.omega_radps * t)
    assert with_field[4] > 20  # it acted
    assert with_field[3] > m.robot_avoidance.collision_radius_m and with_field[0] < 0.05 and with_field[1] < 0.03
    without = dataclasses.replace(m, robot_avoidance=None)
    closest = errors(ClusterStation(without), mirrored_start(m), 60.0, 59.0, lambda t: 0.0)[3]
    assert closest < BODIES_TOUCH_M  # the formation controller alone drives them into each other


def test_oriented_escort_of_six_robots_puts_robot_one_ahead() -> None:
    m = load_mission(EXAMPLES_DIR / "oriented_escort_6.toml")
    heading = math.atan2(TARGET_VEL[0], TARGET_VEL[1])
    rms, shape_err, thc_err, closest, _ = errors(ClusterStation(m), scattered(6, 4), 90.0, 60.0, lambda t: heading)
    assert rms < 0.05 and shape_err < 0.03 and thc_err < 0.2 and closest > 0.6
    *_, (_, _, target, poses) = fly(ClusterStation(m), scattered(6, 4), 60.0)
    along = (poses[:, 0:2] - target) @ (TARGET_VEL / np.linalg.norm(TARGET_VEL))
    assert int(np.argmax(along)) == 0


def test_entrapment_of_six_robots_tightens_and_keeps_the_target_inside_their_hexagon() -> None:
    m = load_mission(EXAMPLES_DIR / "entrapment_6.toml")
    assert m.safe_formation is not None
    station = ClusterStation(m)
    largest, inside_after_forming, samples, closest, phase = 0.0, 0, 0, math.inf, ""
    for t, res, target, poses in fly(station, scattered(6, 5), 80.0):
        phase = res.phase
        closest = min(closest, closest_pair(poses[:, 0:2])[0])
        c = forward(poses.reshape(-1))
        if 12.0 < t < 16.0:
            largest = max(largest, c[3 + 6])  # p2 while still at the safe size
        if t > 30.0:
            samples += 1
            inside_after_forming += bool(inside_polygon(poses[:, 0:2], target))
    assert largest > m.safe_formation.sides_m[0] - 0.3
    np.testing.assert_allclose(c[3 + 6:], m.formation.values, atol=0.03)
    assert np.hypot(*(c[0:2] - target)) < 0.08 and phase == "tracking"
    assert inside_after_forming == samples and closest > 0.6


def test_two_robot_cluster_holds_its_distance_and_orientation() -> None:
    m = mission_of(2)
    rms, shape_err, thc_err, closest, avoiding = errors(ClusterStation(m), scattered(2, 6), 60.0, 40.0,
                                                        lambda t: m.thc_rad)
    assert rms < 0.05 and shape_err < 0.03 and thc_err < 0.03 and closest > 0.6


def test_n_robot_station_stops_on_a_singular_measurement_and_resumes() -> None:
    m = mission_of(5)
    station = ClusterStation(m)
    poses = scattered(5, 7)
    station.step(0.0, poses, (0.0, 0.0))
    singular = poses.copy()
    singular[3, 0:2] = singular[0, 0:2]  # robot 4 on robot 1
    res = station.step(0.05, singular, (0.0, 0.0))
    assert res.phase == "singular" and "robots 1 and 4 coincide" in (res.fault or "")
    assert res.robot_velocities.shape == (5, 2) and not res.robot_velocities.any() and res.errors.shape == (10,)
    res = station.step(0.10, poses, None)
    assert res.phase in ("forming", "tracking") and np.all(np.isfinite(res.robot_velocities))
    with pytest.raises(ValueError, match="robot_poses"):
        station.step(0.15, poses[:4], None)
