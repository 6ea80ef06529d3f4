"""Cluster-space piloting (station.pilot.PilotSource as the trajectory's reference) against ideal kinematic robots:
the centroid goes the commanded way at the mission's speed limit, the formation turns, grows and skews, never past
its bounds, and a stale command stops the cluster (dead man's switch). The mission's reference comes back after.
Clusters of 2, 4 and 12 robots are piloted the same way."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station.cluster import forward, inverse
from station.cluster_n import regulated_indices
from station.cycle import ClusterStation
from station.formation import closest_pair
from station.missions import EXAMPLES_DIR, load_mission
from station.pilot import PilotSource, shape_bounds

DT_S = 0.05
MISSION = load_mission(EXAMPLES_DIR / "escort.toml")
SHAPE = MISSION.shape


def _formation(xc: float = 0.0, yc: float = 0.0) -> np.ndarray:
    c = np.array([xc, yc, MISSION.thc_rad, 0.0, 0.0, 0.0, SHAPE.p_m, SHAPE.q_m, SHAPE.beta_rad])
    return inverse(c).reshape(3, 3)


def _fly(station: ClusterStation, poses: np.ndarray, t0: float, seconds: float, pilot: PilotSource | None = None,
         axes: tuple[float, ...] | None = None) -> tuple[np.ndarray, float, list[float]]:
    """Close the loop for `seconds` (the target fixed at the origin, fixed 10 Hz fixes); return poses, time, speeds."""
    speeds = []
    t = t0
    for k in range(int(round(seconds / DT_S))):
        t = t0 + k * DT_S
        if pilot is not None and axes is not None:
            pilot.command(t, axes)
        res = station.step(t, poses, (0.0, 0.0) if k % 2 == 0 else None)
        poses[:, 0:2] += res.robot_velocities * DT_S
        speeds.append(float(np.hypot(*res.desired_rate[:2])))
    return poses, t + DT_S, speeds


def _cluster(poses: np.ndarray) -> np.ndarray:
    return forward(poses.reshape(-1))


@pytest.fixture
def piloted() -> tuple[ClusterStation, PilotSource, np.ndarray, float]:
    station = ClusterStation(MISSION)
    poses, t, _ = _fly(station, _formation(), 0.0, 2.0)
    res = station.step(t, poses, (0.0, 0.0))
    start = [res.desired_c[k] for k in (0, 1, 2, 6, 7, 8)]
    pilot = PilotSource(MISSION, start, t)
    station.set_reference(pilot)
    return station, pilot, poses, t + DT_S


@pytest.mark.parametrize(("axes", "direction"), [((0, 1, 0, 0, 0), (0, 1)), ((1, 0, 0, 0, 0), (1, 0)),
                                                 ((-1, -1, 0, 0, 0), (-1, -1))])
def test_centroid_goes_the_commanded_way_at_the_missions_speed_limit(piloted, axes, direction) -> None:
    station, pilot, poses, t = piloted
    before = _cluster(poses)
    poses, t, speeds = _fly(station, poses, t, 8.0, pilot, axes)
    moved = _cluster(poses)[:2] - before[:2]
    unit = np.array(direction, dtype=float) / np.linalg.norm(direction)
    assert float(moved @ unit) > 1.5  # at 0.4 m/s after the 0.2 m/s^2 ramp: about 2.8 m in 8 s
    assert abs(float(moved @ np.array([-unit[1], unit[0]]))) < 0.1  # and not sideways
    assert max(speeds) <= MISSION.trajectory.centroid_speed_mps + 1e-9  # diagonal too: a vector limit
    assert station.step(t, poses, (0.0, 0.0)).phase in ("forming", "tracking")


def test_the_formation_turns_grows_and_skews_within_its_bounds(piloted) -> None:
    station, pilot, poses, t = piloted
    c0 = _cluster(poses)
    poses, t, _ = _fly(station, poses, t, 4.0, pilot, (0, 0, 1, 0, 0))
    assert _cluster(poses)[2] - c0[2] > 0.5  # turned (20 deg/s limit)
    poses, t, _ = _fly(station, poses, t, 30.0, pilot, (0, 0, 0, 1, 1))  # grow and widen as far as allowed
    c = _cluster(poses)
    bounds = shape_bounds(MISSION)
    assert c[6] > 1.5 * SHAPE.p_m and c[7] > 1.5 * SHAPE.q_m
    assert c[6] <= bounds.side_max_m + 0.05 and c[7] <= bounds.side_max_m + 0.05
    assert c[8] <= bounds.beta_max_rad + 0.05
    poses, t, _ = _fly(station, poses, t, 40.0, pilot, (0, 0, 0, -1, -1))  # shrink and narrow as far as allowed
    c = _cluster(poses)
    third = math.sqrt(c[6] ** 2 + c[7] ** 2 - 2 * c[6] * c[7] * math.cos(c[8]))
    assert min(c[6], c[7], third) >= bounds.spacing_m - 0.05 and c[8] >= bounds.beta_min_rad - 0.05


def test_a_stale_command_stops_the_cluster(piloted) -> None:
    station, pilot, poses, t = piloted
    pilot.command(t, (0, 1, 0, 0, 0))
    poses, t, _ = _fly(station, poses, t, 3.0)  # no new command after the first: counts as zero after 0.5 s
    moved_early = _cluster(poses)[1]
    poses, t, speeds = _fly(station, poses, t, 5.0)
    assert speeds[-1] < 1e-3
    assert abs(_cluster(poses)[1] - moved_early) < 0.15  # it braked to a stop instead of driving on


def test_back_to_the_mission_returns_the_cluster_to_the_target(piloted) -> None:
    station, pilot, poses, t = piloted
    poses, t, _ = _fly(station, poses, t, 5.0, pilot, (1, 0, 0, 0, 0))
    assert _cluster(poses)[0] > 1.0
    station.set_reference(None)
    poses, t, _ = _fly(station, poses, t, 25.0)
    assert np.hypot(*_cluster(poses)[:2]) < 0.1


def test_bad_commands_are_refused() -> None:
    pilot = PilotSource(MISSION, [0, 0, 0, SHAPE.p_m, SHAPE.q_m, SHAPE.beta_rad], 0.0)
    for axes in ([0, 0, 0, 0], [math.nan, 0, 0, 0, 0], "north"):
        with pytest.raises(ValueError):
            pilot.command(0.0, axes)  # type: ignore[arg-type]
    pilot.command(0.0, (5.0, -5.0, 0, 0, 0))
    assert pilot.axes[:2] == (1.0, -1.0)


@pytest.mark.parametrize("name", ["escort_2", "escort_4", "escort_12"])
def test_a_cluster_of_n_robots_is_piloted_and_keeps_its_spacing(name: str) -> None:
    mission = load_mission(EXAMPLES_DIR / f"{name}.toml")
    n = mission.robot_count
    regulated = regulated_indices(n)
    f = mission.formation
    poses = inverse(np.array([0.0, 0.0, mission.thc_rad, *([0.0] * n), *f.values])).reshape(n, 3)
    station = ClusterStation(mission)
    poses, t, _ = _fly(station, poses, 0.0, 2.0)
    res = station.step(t, poses, (0.0, 0.0))
    pilot = PilotSource(mission, [res.desired_c[k] for k in regulated], t)
    station.set_reference(pilot)
    before = forward(poses.reshape(-1))
    poses, t, speeds = _fly(station, poses, t + DT_S, 8.0, pilot, (0, 1, 0, 0, 0))
    assert forward(poses.reshape(-1))[1] - before[1] > 1.5
    assert max(speeds) <= mission.trajectory.centroid_speed_mps + 1e-9
    bounds = shape_bounds(mission)
    for axes in ((0, 0, 0, 1, 1), (0, 0, 0, -1, -1)):  # as large and as small, as wide and as narrow as allowed
        poses, t, _ = _fly(station, poses, t, 30.0, pilot, axes)
        c = forward(poses.reshape(-1))
        sides = c[3 + n:2 + 2 * n]
        grew = max(sides) / max(f.sides_m)
        assert grew > 1.3 if axes[3] > 0 else grew < 0.9, grew
        assert bounds.side_min_m - 0.05 <= min(sides) and max(sides) <= bounds.side_max_m + 0.05, sides
        assert closest_pair(poses[:, 0:2])[0] >= bounds.spacing_m - 0.05
        assert all(abs(b) <= bounds.beta_max_rad + 0.05 for b in c[2 + 2 * n:])
