"""Fault scenarios in lockstep HIL: the robots' firmware, the station runtime in the loop.

Which firmware: the faults' effects run on the firmware library in-process (``lib``, the same firmware core as the
binaries, tests/hil/test_firmware_lib.py); a robot's firmware restart on the host binaries, where killing a process
by its PID and a new process connecting are the point.

Every scenario is hil/scenarios/faults/*.toml (the escort mission from formation, faults from 10-15 s); each run
happens once per module and its report.json "faults" block holds what the fault did, as measured. Pass criteria:

- radio loss 10 %: tracking RMS (ground truth, per axis) at most twice the nominal run's; 30 %: bounded (0.1 m);
  2 s outage: the robots' watchdogs stop them, the station pauses and resumes, the formation comes back; no
  collision and no robot inside an avoidance radius in any of them;
- station killed: every robot stopped (zero duties, failsafe) within 0.5 s of the last command it accepted, by
  its own watchdog, and its wheels have stopped 0.5 s later;
- a robot's firmware restarted: the station pauses within 1.2 s with everyone stopped, re-arms the new process and
  resumes once it is armed and located, without a lunge; none of its packets is rejected;
- UWB outage of 3 s: the robot's estimator dead-reckons (degraded flag after EST_FIX_TMO = 2 s), error bounded,
  flag cleared and error back to nominal when fixes return;
- target lost for 2 s: no lunge (commands and robot speeds bounded, no jump of the station's target reference), then
  tracking again.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import pytest

from hil.run.scenario import SCENARIOS_DIR, ScenarioError, load_scenario, parse_scenario
from hil.run.sim import RunOptions, Simulation
from tests.hil.runs import FAULT_SEED

pytestmark = pytest.mark.slow  # whole fault scenarios: left out of make test-fast

FAULTS_DIR = SCENARIOS_DIR / "faults"
SEED = FAULT_SEED


@pytest.fixture
def runs(fault_runs: Any) -> Any:
    """The shared fault runs (tests/hil/conftest.py: each happens once per session, with runs.FAULT_SEED)."""
    return fault_runs


# Bounds from measurements: seeds 1-5 (python -m tests.hil.spread --faults --seeds 1-5), each bound at most about 1.5
# times the worst value measured (for a distance kept: at least the smallest divided by 1.5).
MIN_ROBOT_DISTANCE_M = 1.3  # robots apart in every fault run: measured 1.93-1.97 m (the escort's 2 m triangle)


def _safe(report: dict[str, Any]) -> None:
    assert report["collisions"] == 0, report["collision_list"]
    assert report["avoidance_violations"] == 0, report["avoidance_violation_list"]
    assert report["min_robot_distance_m"] > MIN_ROBOT_DISTANCE_M, report["min_robot_distance_m"]


def _measurement(report: dict[str, Any]) -> dict[str, Any]:
    (m,) = report["faults"]["measurements"]
    return m


def test_radio_loss_of_10_percent_keeps_tracking_within_twice_nominal(runs) -> None:
    nominal, _ = runs("nominal")
    lossy, _ = runs("radio_loss_10")
    _safe(nominal)
    _safe(lossy)
    # per packet and receiver, in the fault's window: measured 0.093-0.103
    assert 0.08 < _measurement(lossy)["loss_fraction"] < 0.12
    for axis in ("rms_x_m", "rms_y_m"):  # measured 0.020-0.030 m with loss, 0.020-0.030 m without
        assert lossy["tracking"][axis] <= 1.5 * nominal["tracking"][axis], (lossy["tracking"], nominal["tracking"])
    assert lossy["station_pauses"] == 0 and lossy["shape"]["max_p_m"] < 0.12  # max_p measured 0.040-0.077 m


def test_radio_loss_of_30_percent_keeps_tracking_bounded_and_nobody_collides(runs) -> None:
    report, _ = runs("radio_loss_30")
    _safe(report)
    assert 0.27 < _measurement(report)["loss_fraction"] < 0.33  # measured 0.288-0.303
    # RMS measured 0.023-0.032 m (x), 0.020-0.031 m (y); largest error 0.062-0.085 m; max p, q 0.055-0.079 m.
    assert report["tracking"]["rms_x_m"] < 0.048 and report["tracking"]["rms_y_m"] < 0.048, report["tracking"]
    assert report["tracking"]["max_error_m"] < 0.13
    assert report["shape"]["max_p_m"] < 0.12 and report["shape"]["max_q_m"] < 0.12


def test_two_second_radio_outage_stops_the_robots_pauses_and_recovers_the_formation(runs) -> None:
    report, sim = runs("radio_outage")
    _safe(report)
    events = [e["text"] for e in report["events"]]
    assert report["failsafe_events"] == 3, events  # every robot's watchdog stopped it once
    # One pause message per robot as each falls silent, one resume when they report again.
    kinds = [e["kind"] for e in report["events"]]
    assert report["station_pauses"] == kinds.count("mission_paused") == 1, events  # one pause, however many robots
    assert kinds.count("mission_resumed") == 1, events
    m = _measurement(report)
    assert m["end_centroid_error_m"] < 0.065, m  # 5 s after the outage: measured 0.015-0.043 m
    # The shape over the last 10 s: max p, q measured 0.027-0.059 m and 0.032-0.044 m.
    assert report["shape"]["last_10s"]["max_p_m"] < 0.09 and report["shape"]["last_10s"]["max_q_m"] < 0.07


def test_killed_station_leaves_every_robot_stopped_by_its_own_watchdog_within_half_a_second(runs) -> None:
    report, _ = runs("station_kill")
    _safe(report)
    m = _measurement(report)
    assert len(m["robots"]) == 3
    for robot in m["robots"]:
        # The last command sent before the kill reached the robot and was accepted (reported as cmd_seq) ...
        assert robot["last_command_s"] <= m["killed_s"] + 0.1 and robot["last_command_seq_reported"] == \
            robot["last_command_seq"], robot
        # ... then the watchdog (WD_TIMEOUT 0.5 s), not anything sooner, put the duties to zero and failsafe on.
        assert 0.4 < robot["stop_latency_s"] <= 0.5 + 1e-9, robot
        assert robot["wheel_radps_at_stop"] > 0.1  # it was driving
        # The wheels have run down (motor lag 0.08 s): measured at most 0.0011-0.0050 rad/s.
        assert robot["wheel_radps_after_0_5s"] < 0.0075, robot


def test_restarted_firmware_pauses_the_mission_and_resumes_once_rearmed_without_a_lunge(runs) -> None:
    report, _ = runs("firmware_restart")
    _safe(report)
    m = _measurement(report)
    old_pid, new_pid = m["pids"]
    assert old_pid and new_pid and old_pid != new_pid
    # Silent > 1 s after its last report (10 Hz telemetry: at most 0.1 s before the kill).
    assert m["killed_s"] + 0.9 < m["station_paused_s"] <= m["killed_s"] + 1.2, m
    assert m["paused_motion"]["max_robot_speed_mps"] < 0.008, m  # everyone stopped while paused: 0.0014-0.0054 m/s
    # Re-armed 0.20 s and resumed 0.20-0.25 s after the restart (every seed).
    assert m["restarted_s"] < m["rearmed_s"] <= m["station_resumed_s"] < m["restarted_s"] + 0.4, m
    # No lunge: largest speed 0.19-0.26 m/s; the centroid 10 s after the restart 0.019-0.068 m from the target.
    assert m["max_robot_speed_mps"] < 0.3 and m["end_centroid_error_m"] < 0.1, m
    # The new process signs on the network's time base: nothing it sent was taken for a replay.
    assert report["link"]["rejected"] == 0, report["link"]
    assert report["station_final_phase"] == "tracking"


def test_uwb_outage_dead_reckons_flags_degraded_and_recovers(runs) -> None:
    report, _ = runs("uwb_outage")
    _safe(report)
    m = _measurement(report)
    # EST_FIX_TMO = 2 s after the last fix, which came at most one fix period (0.1 s) before the outage began.
    assert m["start_s"] + 2.0 - 0.1 <= m["degraded_from_s"] <= m["start_s"] + 2.2, m
    assert m["end_s"] <= m["degraded_cleared_s"] <= m["end_s"] + 0.3, m
    assert m["estimate_error_max_during_m"] < 0.054, m  # dead reckoning on encoders and gyro: 0.017-0.036 m
    assert m["estimate_error_after_m"] < 1.9 * m["estimate_error_before_m"], m  # after / before: 0.78-1.25
    assert report["station_pauses"] == 0


def test_lost_target_holds_the_cluster_without_a_lunge_and_reacquires(runs) -> None:
    report, _ = runs("target_lost")
    nominal, _ = runs("nominal")
    _safe(report)
    m = _measurement(report)
    assert m["station_phases_during"] == ["tracking"], m  # the tracker predicts through the gap
    # At re-acquisition the estimate may move by a fix's error: the cluster may re-form (rate-limited), never stop.
    assert set(m["station_phases"]) <= {"forming", "tracking"} and report["station_final_phase"] == "tracking", m
    # No jump of the centroid reference (desired centroid, rate-limited to 0.4 m/s: 0.02 m per cycle) at
    # re-acquisition; the target estimate itself moves by one fix's noise then (sigma 0.05 m per axis).
    assert m["max_reference_step_m"] <= 0.021 and m["max_reference_step_m"] <= 2 * m["max_reference_step_before_m"], m
    assert m["max_estimate_step_m"] < 0.2, m  # measured 0.051-0.158 m
    assert m["max_command_mps_during_and_after"] < m["max_command_mps_before"] + 0.1, m
    # Largest speed 0.19-0.23 m/s; the centroid 5 s after re-acquisition 0.017-0.068 m from the target.
    assert m["max_robot_speed_mps"] < 0.3 and m["end_centroid_error_m"] < 0.1, m
    # Tracking over the whole run with the gap: RMS measured 0.023-0.054 m (x), 0.021-0.051 m (y), up to 2.6 times
    # the nominal run's (seed 4: 1.1 times).
    assert report["tracking"]["rms_x_m"] < 0.08 and report["tracking"]["rms_y_m"] < 0.08, (
        report["tracking"], nominal["tracking"])


def _scenario_data(**faults: Any) -> dict[str, Any]:
    return {"base": "nominal.toml", "faults": [faults]}


@pytest.mark.parametrize(("fault", "message"), [
    ({"kind": "radio_loss", "start_s": 1.0, "duration_s": 1.0}, "faults[0].loss_prob: is missing"),
    ({"kind": "radio_loss", "start_s": 1.0, "duration_s": 1.0, "loss_prob": 1.5}, "faults[0].loss_prob: must be in"),
    ({"kind": "uwb_outage", "start_s": 1.0, "duration_s": 1.0, "robot": 4}, "faults[0].robot: must be in [1, 3]"),
    ({"kind": "uwb_outage", "start_s": 1.0, "duration_s": 1.0, "robot": 1.5}, "faults[0].robot: must be a whole"),
    ({"kind": "station_kill", "start_s": 99.0}, "faults[0].start_s: must be below the scenario's duration_s"),
    ({"kind": "earthquake", "start_s": 1.0}, "faults[0].kind: must be one of"),
    ({"kind": "target_lost", "start_s": 1.0}, "faults[0].duration_s: is missing"),
    ({"kind": "target_lost", "start_s": 1.0, "duration_s": 1.0, "robot": 2}, "faults[0].robot: unknown key"),
    ({"kind": "rogue", "start_s": 1.0, "duration_s": 1.0, "can_node_id": 256}, "faults[0].can_node_id: must be in"),
    ({"kind": "rogue", "start_s": 1.0, "duration_s": 1.0, "can_node_id": 2.5}, "can_node_id: must be a whole"),
    ({"kind": "uwb_outage", "start_s": 1.0, "duration_s": 1.0, "robot": 1, "can_node_id": 3},
     "faults[0].can_node_id: unknown key"),
])
def test_bad_fault_entries_are_rejected_naming_the_field(fault: dict[str, Any], message: str) -> None:
    with pytest.raises(ScenarioError, match=r"faults\[0\]") as err:
        parse_scenario(_scenario_data(**fault), "bad.toml", FAULTS_DIR)
    assert message in str(err.value)


def test_overlapping_faults_of_one_robot_are_rejected() -> None:
    data = {"base": "nominal.toml", "faults": [
        {"kind": "firmware_restart", "robot": 1, "start_s": 5.0, "duration_s": 3.0},
        {"kind": "firmware_restart", "robot": 1, "start_s": 7.0, "duration_s": 3.0}]}
    with pytest.raises(ScenarioError, match=r"faults\[1\]\.start_s: overlaps faults\[0\]"):
        parse_scenario(data, "bad.toml", FAULTS_DIR)


def test_radio_faults_need_the_serial_link(tmp_path: Path) -> None:
    sc = load_scenario(FAULTS_DIR / "radio_outage.toml")
    with pytest.raises(ValueError, match=r"faults\[0\]: radio_outage needs --link serial"):
        Simulation(sc, RunOptions(seed=1, link="can", out_dir=tmp_path))


def test_scenario_base_file_is_merged_under_the_file_and_a_missing_base_is_named() -> None:
    sc = load_scenario(FAULTS_DIR / "station_kill.toml")
    assert sc.name == "faults_station_kill" and sc.duration_s == 20.0 and sc.from_s == 10.0
    assert sc.robots == load_scenario(FAULTS_DIR / "nominal.toml").robots
    with pytest.raises(ScenarioError, match="base: no scenario file"):
        parse_scenario({"base": "nope.toml"}, "x.toml", FAULTS_DIR)
    assert math.isinf(sc.faults[0].duration_s)


def test_three_robots_answering_at_once_on_a_lossy_radio_and_the_station_asks_again(tmp_path: Path) -> None:
    """All three robots answer PARAM_REQUEST_LIST at once on the shared 57600-baud radio, which loses 5 % of its
    packets, PARAM_VALUEs among them; the station re-requests each missing index until every table is complete."""
    data = tomllib.loads((FAULTS_DIR / "nominal.toml").read_text())
    data.update(duration_s=12.0, from_s=2.0, checks={"read_params_s": 6.0, "read_params_every_s": 0.0},
                radio={"packet_loss_prob": 0.05})
    scenario = parse_scenario(data, "all_at_once.toml", FAULTS_DIR)
    report = Simulation(scenario, RunOptions(seed=SEED, firmware="lib", out_dir=tmp_path)).run()
    faults = report["faults"]
    assert report["link"]["packets_lost"] > 0  # the loss hit the answers' packets too
    assert sum(faults["params_retries"].values()) >= 1, faults["params_retries"]
    assert faults["params_missing"] == {"1": [], "2": [], "3": []}
    assert [len(faults["params_read"][r]) for r in ("1", "2", "3")] == [25, 25, 25]  # the table, LSTAT_PERIOD last
