"""The station's view of a cluster of four robots, over real signed MAVLink (virtual CAN FD) to in-process kinematic
robots, written to an MCAP file and read back with the mcap package: the errors are named by the N-robot variables,
the desired formation has a corner per robot where the N-robot kinematics put it, the health lists every robot with
every drop counter of its CS_LINK_STATUS, and the console's state and piloting work for N robots too."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from station.clock import SimClock
from station.cluster import inverse
from station.cluster_n import regulated_indices, regulated_names
from station.fleet import LINK_STATUS_COUNTERS
from station.missions import EXAMPLES_DIR, load_mission
from station.runtime import StationRuntime
from station.viz.operator import StationOperator
from station.viz.sinks import VizSink
from tests.station.sim_robots import Testbed

DT_S = 0.05
STARTS = [[3.0, -2.0, 0.0], [0.5, 2.5, 2.0], [-2.5, -1.0, 1.0], [-1.0, -3.5, -2.0]]


def test_a_four_robot_station_publishes_its_view_and_is_piloted(tmp_path: Path) -> None:
    mission = load_mission(EXAMPLES_DIR / "escort_4.toml")
    n = mission.robot_count
    clock = SimClock()
    bed = Testbed(np.array(STARTS), clock)
    runtime = StationRuntime(bed.station_link, mission, clock, log=lambda text: None)
    sink = VizSink(threaded=False)
    sink.open_mcap(tmp_path / "station.mcap")
    operator = StationOperator(runtime, new_runtime=lambda m: runtime, missions={mission.name: mission}, sink=sink,
                               log=lambda text: None)
    try:
        for k in range(1000):
            clock.advance(DT_S)
            t = clock.now_s()
            bed.step(t, DT_S, np.array([0.0, 0.0]) if k % 2 == 0 else None)
            operator.on_cycle(runtime.cycle())
            sink.worker.drain()
        state = operator.console_state()
        assert state["phase"] == "tracking" and len(state["robots"]) == n and len(state["desired"]) == n
        assert list(state["errors"]) == list(regulated_names(n))
        # Piloting north: the piloted reference moves the centroid; the console reports the pilot's axes.
        start_y = np.mean(bed.poses().reshape(-1, 3)[:, 1])
        for _ in range(120):
            clock.advance(DT_S)
            operator.control({"type": "control", "command": "pilot", "axes": [0, 1, 0, 0, 0]})
            bed.step(clock.now_s(), DT_S, np.array([0.0, 0.0]))
            operator.on_cycle(runtime.cycle())
            sink.worker.drain()
        assert operator.console_state()["source"] == "pilot"
        assert np.mean(bed.poses().reshape(-1, 3)[:, 1]) - start_y > 1.0
    finally:
        operator.close()
        bed.close()
    messages: dict[str, list[dict]] = {}
    with (tmp_path / "station.mcap").open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding == "json":
                messages.setdefault(channel.topic, []).append(json.loads(message.data))
    status = messages["/station/status"]
    assert len(status) == 1120 and all(list(s["errors"]) == list(regulated_names(n)) for s in status)
    assert status[999]["phase"] == "tracking" and status[-1]["source"] == "pilot"
    last = messages["/station/robots"][-1]["robots"]
    assert [r["id"] for r in last] == [1, 2, 3, 4]
    assert all(set(r["drops"]) == set(LINK_STATUS_COUNTERS) and r["armed"] for r in last)


def test_the_desired_formation_of_n_robots_is_where_the_inverse_kinematics_put_it() -> None:
    from station.viz.station_view import desired_positions

    for name in ("escort_2", "escort_4", "escort_12"):
        mission = load_mission(EXAMPLES_DIR / f"{name}.toml")
        n = mission.robot_count
        c = np.array([1.5, -2.0, 0.4, *([0.0] * n), *mission.formation.values])
        expected = inverse(c).reshape(n, 3)[:, 0:2]
        assert np.allclose(desired_positions(c, n), expected, atol=1e-9), name
        assert desired_positions(np.full(3 * n, np.nan), n) is None
        assert len(regulated_indices(n)) == 2 * n


@pytest.mark.parametrize("bad", [[0.0] * 8, [1.0] * 13])
def test_a_desired_cluster_of_the_wrong_size_or_a_singular_shape_draws_no_formation(bad: list[float]) -> None:
    from station.viz.station_view import desired_positions

    c = np.array(bad)
    assert desired_positions(c, 4) is None  # 8 values is no 4-robot C; 13 neither
