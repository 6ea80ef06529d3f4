"""StationRuntime sized by the mission's robot count, over real signed MAVLink (virtual CAN FD) to in-process
kinematic robots: 2 and 4 robots fly; clusters beyond what CS_VELOCITY_CMD carries are refused in one line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station.clock import SimClock
from station.cluster import forward
from station.command_pack import MAX_COMMANDED_ROBOT_ID, pack_velocity_commands
from station.link import open_link
from station.link.codec import dialect
from station.missions import EXAMPLES_DIR, load_mission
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
        for ids in ((1, 2, 3), (1, 2, 3, 3), (1, 2, 3, 5)):
            with pytest.raises(ValueError, match="robot_ids: need 4 distinct system ids in 1..4"):
                StationRuntime(link, four, clock, robot_ids=ids)
        assert StationRuntime(link, four, clock, robot_ids=(4, 3, 2, 1)).robot_ids == (4, 3, 2, 1)
        ten = load_mission(EXAMPLES_DIR / "escort_10.toml")
        with pytest.raises(ValueError, match="CS_VELOCITY_CMD carries robot ids 1..4"):
            StationRuntime(link, ten, clock)
    finally:
        link.close()


def test_commands_are_packed_into_one_velocity_message_by_robot_id() -> None:
    mav = dialect()
    (msg,) = pack_velocity_commands(mav, 1_000_000, 7, (3, 1), [(0.1, -0.2), (0.3, 0.4)])
    assert msg.get_type() == "CS_VELOCITY_CMD" and msg.seq == 7 and msg.robot_count == 3
    assert list(msg.xdot_mps) == pytest.approx([0.3, 0.0, 0.1, 0.0]) and len(msg.xdot_mps) == MAX_COMMANDED_ROBOT_ID
    assert list(msg.ydot_mps) == pytest.approx([0.4, 0.0, -0.2, 0.0])
