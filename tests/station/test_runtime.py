"""StationRuntime on simulated time against in-process kinematic robots over real signed MAVLink (virtual CAN FD)."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from station.clock import SimClock
from station.cluster import forward
from station.link import open_link
from station.link.codec import dialect
from station.missions import EXAMPLES_DIR, ObstacleSpec, load_mission
from station.runtime import RuntimeConfig, StationRuntime
from tests.station.sim_robots import KEY, Testbed, new_channel

DT_S = 0.05
SCATTERED = np.array([[3.0, -2.0, 0.0], [0.5, 2.5, 2.0], [-1.5, -3.0, 1.0]])
TARGET_VEL = np.array([0.15, 0.10])


class Run:
    """A testbed, a runtime on a SimClock and a moving target with noisy 10 Hz fixes."""

    def __init__(self, mission_name: str = "escort", *, tlog: str | None = None, mission=None, fixes_from_s=0.0,
                 **config) -> None:
        self.mission = mission or load_mission(EXAMPLES_DIR / f"{mission_name}.toml")
        self.clock = SimClock()
        self.bed = Testbed(SCATTERED, self.clock, station_tlog=tlog)
        self.messages: list[tuple[float, str]] = []
        self.runtime = StationRuntime(self.bed.station_link, self.mission, self.clock,
                                      config=RuntimeConfig(**config),
                                      log=lambda text: self.messages.append((self.clock.now_s(), text)))
        self.rng = np.random.default_rng(1)
        self.k = 0
        self.fixes_from_s = fixes_from_s

    def target(self, t: float) -> np.ndarray:
        return TARGET_VEL * t

    def step(self):
        self.clock.advance(DT_S)
        t = self.clock.now_s()
        fix = None
        if self.k % 2 == 0 and t >= self.fixes_from_s:
            fix = self.target(t) + self.rng.normal(0.0, 0.05, 2)
        self.k += 1
        self.bed.step(t, DT_S, fix)
        return self.runtime.cycle()

    def until(self, t_end: float):
        statuses = []
        for _ in range(int(round((t_end - self.clock.now_s()) / DT_S))):
            statuses.append(self.step())
        return statuses

    def close(self) -> None:
        self.bed.close()


@pytest.fixture
def run():
    runs: list[Run] = []

    def make(*args, **kwargs) -> Run:
        runs.append(Run(*args, **kwargs))
        return runs[-1]

    yield make
    for r in runs:
        r.close()


def test_runtime_arms_robots_and_converges_to_the_formation_around_the_moving_target(run) -> None:
    r = run("escort")
    phases, errors = set(), []
    for _ in range(1200):
        status = r.step()
        phases.add(status.phase)
        if status.t_s >= 30.0:
            c = forward(r.bed.poses())
            errors.append((np.hypot(*(c[0:2] - r.target(status.t_s))), abs(c[6] - 2.0), abs(c[7] - 2.0),
                           abs(c[8] - math.radians(60.0))))
    err = np.array(errors)
    assert math.sqrt(np.mean(err[:, 0] ** 2)) < 0.05
    assert err[:, 1:].max() < 0.05
    assert {"forming", "tracking"} <= phases
    assert all(robot.armed and robot.arm_commands == 1 for robot in r.bed.robots)
    assert [rs.arm_state for rs in status.robots] == ["armed"] * 3
    assert status.link_rejected == 0 and status.sent["CS_VELOCITY_BROADCAST"] == 1200
    assert status.received["CS_ROBOT_STATE"] == 3600 and status.received["CS_TARGET_FIX"] == 600
    assert status.tracking_error_m < 0.1
    assert "tracking" in status.line() and "robots 1:ok 2:ok 3:ok" in status.line()


def test_silent_robot_stops_every_robot_in_the_cycle_it_is_detected_and_the_mission_resumes_when_it_returns(
        run) -> None:
    r = run("escort")
    r.until(25.0)
    r.bed.robots[1].silent = True
    last_heard = r.clock.now_s()
    statuses = r.until(27.0)
    paused = [s for s in statuses if s.phase == "paused"]
    first = paused[0]
    # Detected in the first cycle more than 1 s after robot 2's last state, and every command is zero from then on.
    assert first.t_s - last_heard > 1.0 and first.t_s - last_heard <= 1.0 + DT_S + 1e-9
    assert all(s.phase != "paused" for s in statuses if s.t_s < first.t_s)
    assert all(s.commands == ((0.0, 0.0),) * 3 for s in paused) and paused[-1].t_s == pytest.approx(27.0)
    assert first.fault == "silent robot 2" and first.robots[1].alive is False
    notes = [text for _, text in r.messages if "silent" in text]
    assert len(notes) == 1 and "robot 2 silent for" in notes[0] and "mission paused" in notes[0]
    for robot in r.bed.robots:  # what the robots received after the detecting cycle: zeros only
        assert all(x == 0.0 and y == 0.0 for t, x, y in robot.commands_seen if t > first.t_s)
    r.bed.robots[1].silent = False
    statuses = r.until(45.0)
    assert statuses[0].phase != "paused"
    assert any("robot 2 reporting again: mission resumed" in text for _, text in r.messages)
    assert statuses[-1].phase == "tracking"
    c = forward(r.bed.poses())  # poses now, at t = 45 s
    assert np.hypot(*(c[0:2] - r.target(45.0))) < 0.1


def test_station_tlog_holds_every_message_and_mavlogdump_reads_it(run, tmp_path: Path) -> None:
    tlog = tmp_path / "station.tlog"
    r = run("escort", tlog=str(tlog))
    r.until(3.0)
    status = r.runtime.status()
    r.close()
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog), dialect="clusterspace")
    counts: dict[str, int] = {}
    for _ in range(100_000):
        msg = log.recv_match()
        if msg is None:
            break
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    log.close()
    # The station's own CS_LINK_STATUS (its drop counters, once a second) is logged, not sent.
    own_status = counts.get("CS_LINK_STATUS", 0) - status.received.get("CS_LINK_STATUS", 0)
    assert own_status == status.sent["HEARTBEAT"]
    for kind, n in status.sent.items():
        assert counts[kind] == n, kind
    for kind, n in status.received.items():
        assert counts[kind] == n + (own_status if kind == "CS_LINK_STATUS" else 0), kind
    dump = subprocess.run([sys.executable, str(Path(sys.executable).with_name("mavlogdump.py")), "--dialect",
                           "clusterspace", "--types", "CS_VELOCITY_BROADCAST", str(tlog)],
                          capture_output=True, text=True, timeout=60, check=True)
    assert dump.stdout.count("CS_VELOCITY_BROADCAST") == status.sent["CS_VELOCITY_BROADCAST"]


def test_obstacle_list_has_the_target_with_the_missions_radii_then_the_static_obstacles(run) -> None:
    base = load_mission(EXAMPLES_DIR / "escort.toml")
    mission = dataclasses.replace(base, obstacles=(ObstacleSpec(4.0, 1.0, 1.5, 0.7), ObstacleSpec(-2.0, 3.0, 2.0, 1.0,
                                                                                                  2.0, 0.5)))
    r = run(mission=mission, fixes_from_s=1.0)
    r.until(0.5)
    robot = r.bed.robots[0]
    assert robot.obstacle_count == 2 and robot.obstacles[0] == pytest.approx((4.0, 1.0, 1.5, 0.7))  # no target
    r.until(1.1)
    assert robot.obstacle_count == 3  # sent at once when the target appears, not at the next 2 Hz slot
    r.until(3.0)
    x, y, big, small = robot.obstacles[0]
    assert np.hypot(x - r.target(3.0)[0], y - r.target(3.0)[1]) < 0.2
    assert (big, small) == (1.0, pytest.approx(0.6))
    assert robot.obstacles[2] == (-2.0, 3.0, 2.0, 1.0)


def test_packets_with_a_wrong_key_are_rejected_and_do_not_count_as_a_robot_reporting(run) -> None:
    r = run("escort")
    r.bed.robots[1].silent = True  # robot 2 is replaced by an impostor that has the wrong key
    rogue = open_link(r.bed.url, key=bytes(range(50, 82)), system_id=2, component_id=1)
    try:
        for _ in range(30):
            rogue.send(dialect().MAVLink_cs_robot_state_message(0.5, 2.5, 11459, 16, 0))
            status = r.step()
        # A start byte inside a bad signature may open a frame that the next bytes close: idle bytes close it.
        rogue.send_packet(b"\x00" * 300)
        status = r.step()
    finally:
        rogue.close()
    assert status.phase == "waiting_for_robots" and status.commands == ((0.0, 0.0),) * 3
    assert status.link.rx_bad_signature == 30 and status.link_rejected == 30 + status.link.rx_garbage  # + the zeros
    assert status.robots[1].states_received == 0
    assert f"{status.link_rejected} rejected" in status.line()


def test_stop_commands_zero_and_disarms_and_no_cycle_runs_after_it(run) -> None:
    r = run("escort")
    r.until(10.0)
    assert any(robot.command != (0.0, 0.0) for robot in r.bed.robots)
    r.runtime.stop("test over")
    r.clock.advance(DT_S)
    r.bed.step(r.clock.now_s(), DT_S, None)
    assert all(robot.command == (0.0, 0.0) and not robot.armed for robot in r.bed.robots)
    status = r.runtime.status()
    assert status.phase == "stopped" and status.fault == "test over"
    with pytest.raises(RuntimeError, match="stopped"):
        r.runtime.cycle()


def test_stop_disarms_a_robot_whose_arm_answer_has_not_arrived(run) -> None:
    r = run("escort")
    for _ in range(100):
        status = r.step()
        if status.robots[1].arm_state == "pending":
            break
    assert status.robots[1].arm_state == "pending"
    r.bed.robots[1].silent = True  # it executes the arm command but its answer and reports never arrive
    r.clock.advance(DT_S)
    r.bed.step(r.clock.now_s(), DT_S, None)
    assert r.bed.robots[1].armed
    r.runtime.stop("test over")
    r.clock.advance(DT_S)
    r.bed.step(r.clock.now_s(), DT_S, None)
    assert not r.bed.robots[1].armed and r.bed.robots[1].command == (0.0, 0.0)


def test_cycle_refuses_a_clock_that_did_not_advance(run) -> None:
    r = run("escort")
    r.step()
    with pytest.raises(ValueError, match="time must increase"):
        r.runtime.cycle()


def test_run_on_a_sim_clock_repeats_cycles_at_the_rate_and_stops_the_robots_at_the_end(run) -> None:
    r = run("escort", rate_hz=10.0)
    status = r.runtime.run(2.0)
    assert status.cycles == 20 and status.phase == "stopped"
    assert r.clock.now_s() == pytest.approx(1.9)
    assert status.sent["CS_VELOCITY_BROADCAST"] == 20 + 3  # plus stop_repeats zero commands


def test_a_robot_that_never_answers_arming_is_retried_then_given_up_with_one_message(run) -> None:
    r = run("escort", arm_retry_s=0.5, arm_attempts=3)
    robot = r.bed.robots[2]
    robot.link.close()  # robot 3 hears nothing from now on but keeps reporting on a send-only link
    robot.link = open_link(r.bed.url, key=KEY, system_id=3, component_id=1)
    robot.step = _report_only(robot)  # type: ignore[method-assign]
    status = r.until(3.0)[-1]
    assert status.robots[2].arm_state == "no_answer" and status.robots[0].arm_state == "armed"
    assert status.sent["CS_SESSION_OPEN"] == 2 + 3
    assert sum("did not answer 3 arm commands" in text for _, text in r.messages) == 1


def _report_only(robot):
    def step(t: float, dt: float) -> None:
        for _ in range(1000):  # drop everything it receives
            if robot.link.recv(0.0) is None:
                break
        x, y, th = (float(v) for v in robot.pose)
        robot.link.send(dialect().MAVLink_cs_link_status_message(int(t * 1e6), 0, 77, *([0] * 13)))
        robot.link.send(dialect().MAVLink_cs_robot_state_message(x, y, round(math.degrees(th) * 100), 0, 0))
    return step


def test_runtime_rejects_bad_robot_ids_and_bad_rates() -> None:
    clock = SimClock()
    mission = load_mission(EXAMPLES_DIR / "escort.toml")
    link = open_link(new_channel(), key=KEY)
    try:
        for ids in ((1, 2), (1, 1, 2), (0, 1, 2), (1, 2, 33)):
            with pytest.raises(ValueError, match="robot_ids"):
                StationRuntime(link, mission, clock, robot_ids=ids)
    finally:
        link.close()
    with pytest.raises(ValueError, match="rate_hz"):
        RuntimeConfig(rate_hz=0.0)
    with pytest.raises(ValueError, match="must not exceed"):
        RuntimeConfig(rate_hz=1.0, obstacle_rate_hz=2.0)
    with pytest.raises(ValueError, match="arm_attempts"):
        RuntimeConfig(arm_attempts=0)
    for bad in (-1.0, math.inf, True):
        with pytest.raises(ValueError, match="stop_confirm_s"):
            RuntimeConfig(stop_confirm_s=bad)
    with pytest.raises(ValueError, match="stop_retry_s"):
        RuntimeConfig(stop_retry_s=0.0)
