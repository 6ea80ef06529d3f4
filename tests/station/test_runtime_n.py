"""StationRuntime sized by the mission's robot count, over real signed MAVLink (virtual CAN FD) to in-process
kinematic robots: 2 and 4 robots fly; clusters beyond what CS_VELOCITY_BROADCAST carries are refused in one line."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from station.clock import SimClock
from station.cluster import forward
from station.command_pack import MAX_COMMAND_MPS, MAX_COMMANDED_ROBOT_ID, decode_velocities, pack_velocity_commands
from station.constants import VELOCITY_UNIT_MPS
from station.link import open_link
from station.link.codec import dialect
from station.missions import EXAMPLES_DIR, load_mission, parse_mission
from station.runtime import StationRuntime
from tests.station.sim_robots import KEY, Testbed, new_channel

DT_S = 0.05
TARGET_VEL = np.array([0.15, 0.10])
STARTS = {2: [[2.0, -2.5, 0.0], [-1.5, 2.0, 1.0]],
          4: [[3.0, -2.0, 0.0], [0.5, 2.5, 2.0], [-2.5, -1.0, 1.0], [-1.0, -3.5, -2.0]]}


@pytest.mark.parametrize(("n", "name"), [(2, "escort_2"), (4, "escort_4")])
def test_runtime_flies_a_cluster_of_the_missions_size_over_the_signed_link(n: int, name: str) -> None:
    mission = load_mission(EXAMPLES_DIR / f"{name}.toml")
    clock = SimClock()
    bed = Testbed(np.array(STARTS[n]), clock)
    runtime = StationRuntime(bed.station_link, mission, clock, log=lambda text: None)
    rng = np.random.default_rng(1)
    try:
        assert runtime.robot_ids == tuple(range(1, n + 1))
        shape, cent = [], []
        for k in range(1400):
            clock.advance(DT_S)
            t = clock.now_s()
            bed.step(t, DT_S, TARGET_VEL * t + rng.normal(0.0, 0.05, 2) if k % 2 == 0 else None)
            status = runtime.cycle()
            if t >= 45.0:
                c = forward(bed.poses())
                cent.append(np.hypot(*(c[0:2] - TARGET_VEL * t)))
                shape.append(np.abs(c[3 + n:] - mission.formation.values).max())
        assert math.sqrt(np.mean(np.square(cent))) < 0.05 and max(shape) < 0.05
        assert status.phase == "tracking" and len(status.commands) == n and len(status.errors) == 2 * n
        assert [r.robot_id for r in status.robots] == list(range(1, n + 1))
        assert all(robot.armed for robot in bed.robots) and status.link_rejected == 0
        assert status.received["CS_ROBOT_STATE"] == 1400 * n
        assert f"robots {' '.join(f'{i}:ok' for i in range(1, n + 1))}" in status.line()
        runtime.stop()
        assert runtime.status().commands == ((0.0, 0.0),) * n
    finally:
        bed.close()


def test_runtime_refuses_robot_ids_that_do_not_fit_the_mission_or_the_command_message() -> None:
    clock = SimClock()
    link = open_link(new_channel(), key=KEY)
    try:
        four = load_mission(EXAMPLES_DIR / "escort_4.toml")
        for ids in ((1, 2, 3), (1, 2, 3, 3), (1, 2, 3, 33), (0, 1, 2, 3)):
            with pytest.raises(ValueError, match="robot_ids: need 4 distinct system ids in 1..32"):
                StationRuntime(link, four, clock, robot_ids=ids)
        assert StationRuntime(link, four, clock, robot_ids=(4, 3, 2, 32)).robot_ids == (4, 3, 2, 32)
        ten = load_mission(EXAMPLES_DIR / "escort_10.toml")
        assert StationRuntime(link, ten, clock).robot_ids == tuple(range(1, 11))
        data = tomllib.loads((EXAMPLES_DIR / "escort_10.toml").read_text())
        data.update(robots=MAX_COMMANDED_ROBOT_ID + 1, shape={"form": "regular", "radius_m": 12.0})
        too_many = parse_mission(data, "escort_33")
        with pytest.raises(ValueError, match="CS_VELOCITY_BROADCAST carries robot ids 1..32"):
            StationRuntime(link, too_many, clock)
    finally:
        link.close()


def test_commands_are_packed_into_one_broadcast_by_robot_id() -> None:
    mav = dialect()
    (msg,) = pack_velocity_commands(mav, 1_000_000, 7, (3, 1), [(0.1, -0.2), (0.3, 0.4)])
    assert msg.get_type() == "CS_VELOCITY_BROADCAST" and msg.seq == 7 and msg.robot_mask == 0b101
    assert list(msg.velocity_mmps[:6]) == [300, 400, 0, 0, 100, -200]
    assert len(msg.velocity_mmps) == 2 * MAX_COMMANDED_ROBOT_ID and not any(msg.velocity_mmps[6:])
    assert decode_velocities(msg) == {1: pytest.approx((0.3, 0.4)), 3: pytest.approx((0.1, -0.2))}


@pytest.mark.parametrize("value", [0.00049, -0.0005, 0.0015, 0.1234, -1.0, 40.0, -40.0])
def test_each_velocity_is_rounded_to_the_nearest_mm_per_s_and_held_to_the_int16_range(value: float) -> None:
    (msg,) = pack_velocity_commands(dialect(), 0, 0, (1,), [(value, 0.0)])
    got = decode_velocities(msg)[1][0]
    held = min(max(value, -MAX_COMMAND_MPS - VELOCITY_UNIT_MPS), MAX_COMMAND_MPS)  # int16: -32768..32767 mm/s
    assert abs(got - held) <= VELOCITY_UNIT_MPS / 2 + 1e-12
    assert -32768 <= msg.velocity_mmps[0] <= 32767


def test_a_velocity_that_is_not_finite_is_refused_with_a_clear_error() -> None:
    with pytest.raises(ValueError, match="velocity: must be finite"):
        pack_velocity_commands(dialect(), 0, 0, (1, 2), [(0.1, 0.0), (math.nan, 0.0)])
