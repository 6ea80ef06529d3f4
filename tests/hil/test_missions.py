"""The paper's missions end to end in lockstep HIL: the robots' firmware, the station runtime in the loop.

Which firmware: the missions' behaviour runs on the firmware library in-process (``lib``: the same firmware core
and lockstep step as the binaries; tests/hil/test_firmware_lib.py holds that it is the very run of the host
binaries). The host binaries as processes where they are the point (the same seed whether they poll or sleep
between steps), QEMU where the image is.

Each scenario runs once per session for its full duration with its own seed (tests/hil/conftest.py; the README's
scenario table comes from the same runs). Criteria:
no collision and no robot inside any avoidance radius r in every scenario; escort, patrol and oriented
escort track the target within 0.05 m RMS per axis (ground truth) after the transient; shape errors bounded; the
entrapped target never leaves the robots' triangle. Each run's report is computed once per module.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from hil.run.firmware import ARM_IMAGE, HOST_BINARY, FirmwareError
from hil.run.scenario import SCENARIOS_DIR, load_scenario, parse_scenario
from hil.run.sim import RunOptions, Simulation
from station.clock import SIM_SIGNING_EPOCH_UNIX_S
from tests.hil import runs
from tests.hil.sweep_support import descendants

pytestmark = pytest.mark.slow  # whole missions, QEMU: left out of make test-fast

TRACKING_LIMIT_M = 0.05  # the CAN run (60 s, seed 5) and the short runs below
SCENARIOS = runs.MISSIONS  # every mission scenario, for its full duration with its own seed


@dataclass(frozen=True)
class Bounds:
    """What a full-length run must hold after the transient: tracking RMS per axis (ground truth), the same from the
    UWB fixes (as the paper measured; dominated by the fixes' 0.05 m noise), shape RMS p and q, beta, the largest p
    and q error, and the robots' smallest distance apart (over every physics sub-step)."""

    rms_m: float
    measured_rms_m: float
    shape_rms_m: float
    beta_rms_rad: float
    shape_max_m: float
    robot_distance_m: float


# Set from seeds 1-5 (python -m tests.hil.spread --missions --seeds 1-5): each bound 1.5 times the worst value
# measured, rounded up (a distance kept: the smallest measured divided by 1.5). Measured spreads, in the order of the
# fields: tracking x and y | UWB-measured x and y | shape p and q | beta | max p and q | robot-robot.
BOUNDS = {
    # 0.028-0.037 | 0.066-0.072 | 0.017-0.021 | 0.013-0.016 | 0.051-0.070 | 1.51-1.54 m
    "entrapment": Bounds(0.056, 0.108, 0.032, 0.024, 0.105, 1.00),
    # 0.020-0.034 | 0.060-0.073 | 0.015-0.021 | 0.010-0.013 | 0.035-0.055 | 0.91-0.97 m (robots squeeze past it)
    "fig3_obstacle": Bounds(0.051, 0.111, 0.031, 0.020, 0.083, 0.60),
    # 0.019-0.034 | 0.060-0.073 | 0.013-0.022 | 0.008-0.017 | 0.036-0.077 | 1.55-1.62 m
    "fig4_obstacle_split": Bounds(0.051, 0.111, 0.033, 0.025, 0.116, 1.03),
    # 0.026-0.031 | 0.066-0.069 | 0.015-0.020 | 0.011-0.013 | 0.056-0.081 | 1.92-1.94 m
    "fig6_escort": Bounds(0.047, 0.105, 0.030, 0.019, 0.122, 1.28),
    # 0.026-0.032 | 0.065-0.070 | 0.020-0.027 | 0.013-0.015 | 0.061-0.090 | 1.91-1.93 m
    "fig7_patrol": Bounds(0.049, 0.105, 0.040, 0.022, 0.135, 1.27),
    # 0.077-0.094 | 0.100-0.111 | 0.271-0.309 | 0.089-0.092 | 1.00-1.18 (the detour) | 1.85-1.88 m
    "fig8_escort_obstacle": Bounds(0.141, 0.168, 0.464, 0.139, 1.77, 1.23),
    # 0.026-0.033 | 0.066-0.071 | 0.016-0.020 | 0.010-0.012 | 0.065-0.087 | 1.91-1.95 m
    "oriented_escort": Bounds(0.050, 0.107, 0.030, 0.019, 0.131, 1.27),
}


def _need(path: Path, make_target: str) -> None:
    if not path.is_file():
        pytest.fail(f"{path} is missing: build it with `make {make_target}` (make test does)")


@pytest.fixture
def reports(mission_runs: Any) -> Any:
    """reports(name): the report of the shared full-length run (tests/hil/conftest.py: once per session)."""
    return lambda name: mission_runs(name)[0]


def _assert_safe(report: dict[str, Any], robot_distance_m: float = 1.0) -> None:
    assert report["collisions"] == 0, report["collision_list"]
    assert report["min_robot_distance_m"] > robot_distance_m, report["min_robot_distance_m"]
    assert report["avoidance_violations"] == 0, report["avoidance_violation_list"]
    assert report["failsafe_events"] == 0 and report["station_pauses"] == 0, report["events"]
    assert report["link"]["rejected"] == 0
    assert report["link"]["station_refused"] == {}  # the station takes every field the firmware sends


@pytest.mark.parametrize("name", SCENARIOS)
def test_scenario_has_no_collision_no_robot_inside_an_avoidance_radius_and_robots_apart(reports, name: str) -> None:
    report = reports(name)
    _assert_safe(report, BOUNDS[name].robot_distance_m)
    assert report["sim_time_s"] == pytest.approx(load_scenario(name).duration_s)  # the full run: fig6's stop at 200 s


def test_every_mission_scenario_has_bounds() -> None:
    assert sorted(BOUNDS) == sorted(SCENARIOS)


@pytest.mark.parametrize("name", SCENARIOS)
def test_tracking_stays_within_its_bound_after_the_transient(reports, name: str) -> None:
    report, bound = reports(name), BOUNDS[name]
    tr = report["tracking"]
    assert tr["rms_x_m"] <= bound.rms_m and tr["rms_y_m"] <= bound.rms_m, tr
    # From the UWB fixes, as the paper measured (the fixes' own noise dominates); the paper block holds the same.
    assert tr["measured_epochs"] > 100
    assert tr["measured_rms_x_m"] <= bound.measured_rms_m and tr["measured_rms_y_m"] <= bound.measured_rms_m, tr
    assert tr["measured_rms_x_m"] == pytest.approx(math.sqrt(tr["measured_mse_x_m2"]))
    paper = report["paper"]
    assert (paper["reported"] is not None) == (report["mission_kind"] in ("escort", "patrol")), paper  # the paper's
    if paper["reported"] is not None:
        assert (paper["measured_rms_x_m"], paper["measured_rms_y_m"]) == (tr["measured_rms_x_m"],
                                                                          tr["measured_rms_y_m"])
        assert (paper["ground_truth_rms_x_m"], paper["ground_truth_rms_y_m"]) == (tr["rms_x_m"], tr["rms_y_m"])


@pytest.mark.parametrize("name", SCENARIOS)
def test_formation_shape_is_held_after_the_transient(reports, name: str) -> None:
    sh, bound = reports(name)["shape"], BOUNDS[name]
    assert sh["rms_p_m"] < bound.shape_rms_m and sh["rms_q_m"] < bound.shape_rms_m, sh
    assert sh["rms_beta_rad"] < bound.beta_rms_rad, sh
    assert sh["max_p_m"] < bound.shape_max_m and sh["max_q_m"] < bound.shape_max_m, sh


@pytest.mark.parametrize("name", ["fig3_obstacle", "fig4_obstacle_split", "fig8_escort_obstacle"])
def test_robots_enter_the_obstacle_field_keep_out_of_r_and_recover_the_shape(reports, name: str) -> None:
    report = reports(name)
    sc = load_scenario(name)
    ob = sc.obstacles[0]
    # Some robot met the field (inside R) but none came within r; the detour bends the shape by less than the
    # obstacle's field (R) and the shape is back over the last 10 s: seeds 1-5 measured RMS p, q 0.009-0.026 m, beta
    # 0.007-0.018 rad, max p, q 0.018-0.077 m (bounds 1.5 times the worst).
    assert ob.avoid_radius_m < report["min_obstacle_distance_m"] < ob.detect_radius_m
    sh = report["shape"]
    assert sh["max_p_m"] < ob.detect_radius_m and sh["max_q_m"] < ob.detect_radius_m, sh
    end = sh["last_10s"]
    assert end["rms_p_m"] < 0.04 and end["rms_q_m"] < 0.04 and end["rms_beta_rad"] < 0.025, end
    assert end["max_p_m"] < 0.116 and end["max_q_m"] < 0.116, end


def test_entrapped_target_never_leaves_the_robots_triangle(reports) -> None:
    ent = reports("entrapment")["entrapment"]
    assert ent["samples"] > 5000 and ent["outside_samples"] == 0, ent


def test_escort_over_can_fd_tracks_and_writes_a_candump_log(tmp_path: Path) -> None:
    sim = Simulation(load_scenario("fig6_escort"), RunOptions(seed=5, link="can", firmware="lib", out_dir=tmp_path,
                                                              duration_s=60.0))
    report = sim.run()
    _assert_safe(report)
    assert report["link"]["kind"] == "can" and report["link"]["packets_sent"] > 1000
    assert report["tracking"]["rms_x_m"] <= TRACKING_LIMIT_M and report["tracking"]["rms_y_m"] <= TRACKING_LIMIT_M
    lines = (tmp_path / "can.log").read_text().splitlines()
    assert len(lines) == report["link"]["packets_sent"] and lines[0].startswith("(0.0")


def test_same_seed_gives_the_same_report_except_wall_time(tmp_path: Path) -> None:
    _need(HOST_BINARY, "firmware")
    sc = load_scenario("fig8_escort_obstacle")

    def run(seed: int, out: str, spin_us: int = 2000) -> dict[str, Any]:
        report = Simulation(sc, RunOptions(seed=seed, firmware="host", out_dir=tmp_path / out, duration_s=12.0,
                                           firmware_spin_us=spin_us)).run()
        for key in ("wall_time_s", "real_time_factor", "wall_breakdown_s"):
            report.pop(key)
        return report

    first, second, other = run(7, "a"), run(7, "b", spin_us=0), run(8, "c")
    assert first == second  # also whether the firmware spins or sleeps between steps
    assert first["tracking"] != other["tracking"]  # the seed matters
    # The station's .tlog is stamped with simulated time: the same seed logs the same messages at the same
    # instants (the bytes differ only by the signatures: each run makes its own key), spanning the run.
    entries = _tlog_entries(tmp_path / "a" / "station.tlog")
    assert entries == _tlog_entries(tmp_path / "b" / "station.tlog")
    stamps_s = [t_us / 1e6 - SIM_SIGNING_EPOCH_UNIX_S for t_us, _ in entries]
    assert stamps_s == sorted(stamps_s) and stamps_s[0] >= 0.0 and 11.0 < stamps_s[-1] <= 12.0


def _tlog_entries(path: Path) -> list[tuple[int, str]]:
    """(time stamp in us, message type) of each .tlog entry, as pymavlink's log reader sees them."""
    log = mavutil.mavlink_connection(str(path), dialect="clusterspace")
    entries = []
    for _ in range(1_000_000):
        msg = log.recv_match()
        if msg is None:
            break
        entries.append((int(round(msg._timestamp * 1e6)), msg.get_type()))
    log.close()
    return entries


def _qemu_log_says(workdir: Path, text: str) -> None:
    for robot_id in (1, 2, 3):
        log = (workdir / f"robot{robot_id}-qemu.log").read_text(errors="replace")
        assert text in log, log
        assert not list(workdir.glob("*.fifo"))  # removed on close


def test_qemu_firmware_runs_the_escort_start_in_lockstep(tmp_path: Path) -> None:
    _need(ARM_IMAGE, "firmware-arm")
    sim = Simulation(load_scenario("fig6_escort"), RunOptions(seed=1, firmware="qemu", out_dir=tmp_path / "out",
                                                              workdir=tmp_path / "work", duration_s=3.0,
                                                              step_timeout_s=30.0))
    report = sim.run()
    _qemu_log_says(tmp_path / "work", "HIL lockstep on semihosting FIFOs, signed radio on semihosting FIFOs")
    _assert_safe(report)
    assert report["firmware"] == "qemu" and report["station_final_phase"] in ("forming", "tracking")
    received = report["link"]["station_received"]
    assert received.get("CS_ROBOT_STATE", 0) >= 3 * 10 * 2 and received.get("COMMAND_ACK", 0) == 3
    # The robots drove toward their places around the target.
    start = sim.timeline.robots[0][:, :2]
    end = sim.timeline.robots[-1][:, :2]
    assert max(math.dist(a, b) for a, b in zip(start, end, strict=True)) > 0.2


def test_qemu_firmware_image_may_live_under_a_path_with_spaces(tmp_path: Path) -> None:
    _need(ARM_IMAGE, "firmware-arm")
    image = tmp_path / "My Projects" / "robot.elf"  # a checkout under such a folder
    image.parent.mkdir()
    shutil.copyfile(ARM_IMAGE, image)
    sim = Simulation(load_scenario("fig6_escort"), RunOptions(seed=1, firmware="qemu", out_dir=tmp_path / "out",
                                                              workdir=tmp_path / "work", duration_s=1.0,
                                                              step_timeout_s=30.0, arm_image=image))
    report = sim.run()
    assert report["sim_time_s"] == pytest.approx(1.0)
    assert report["link"]["station_received"].get("COMMAND_ACK", 0) == 3  # every robot parsed its id and key


def test_qemu_firmware_refuses_a_work_directory_with_spaces_before_starting(tmp_path: Path) -> None:
    _need(ARM_IMAGE, "firmware-arm")
    sim = Simulation(load_scenario("fig6_escort"), RunOptions(seed=1, firmware="qemu", out_dir=tmp_path / "out",
                                                              workdir=tmp_path / "my work", duration_s=1.0))
    with pytest.raises(FirmwareError, match="without spaces in their paths, got '.*my work"):
        sim.run()


class _KillHostRobot2(Simulation):
    """Ends robot 2's process by its PID (SIGKILL, behind the HIL's back) in the station's cycle at 0.5 s: in the
    middle of a tick, the engine's steps sent and the answers not yet collected."""

    def _station_tick(self, k: int, t: float) -> None:
        super()._station_tick(k, t)
        if k == 50:
            pid = self._robots[1].fw.pid
            assert pid is not None
            os.kill(pid, signal.SIGKILL)


def test_a_host_firmware_dying_mid_tick_ends_the_run_naming_its_robot_and_every_process(tmp_path: Path) -> None:
    _need(HOST_BINARY, "firmware")
    sim = _KillHostRobot2(load_scenario("fig6_escort"), RunOptions(seed=1, firmware="host", out_dir=tmp_path / "out",
                                                                   duration_s=2.0, step_timeout_s=5.0))
    with pytest.raises(FirmwareError, match="robot 2"):
        sim.run()
    assert descendants(os.getpid()) == {}  # the other robots' processes ended too


def test_qemu_firmware_runs_lockstep_over_uart1_and_uart0_too(tmp_path: Path) -> None:
    _need(ARM_IMAGE, "firmware-arm")
    sim = Simulation(load_scenario("fig6_escort"), RunOptions(seed=1, firmware="qemu", out_dir=tmp_path / "out",
                                                              workdir=tmp_path / "work", duration_s=2.0,
                                                              step_timeout_s=30.0, qemu_links="uart"))
    report = sim.run()
    _qemu_log_says(tmp_path / "work", "HIL lockstep on UART1, signed radio on UART0")
    _assert_safe(report)
    assert report["firmware"] == "qemu" and report["sim_time_s"] == pytest.approx(2.0)
    received = report["link"]["station_received"]
    assert received.get("CS_ROBOT_STATE", 0) >= 3 * 10 * 1 and received.get("COMMAND_ACK", 0) == 3


def test_scenario_firmware_parameters_are_set_through_the_param_protocol(tmp_path: Path) -> None:
    data = tomllib.loads((SCENARIOS_DIR / "fig6_escort.toml").read_text())
    data["firmware"] = {"params": {"VT_V_MAX": 0.05}}  # the robots' speed limit, m/s
    sc = parse_scenario(data, "slow.toml", SCENARIOS_DIR)
    sim = Simulation(sc, RunOptions(seed=2, firmware="lib", out_dir=tmp_path, duration_s=8.0))
    report = sim.run()
    assert report["link"]["station_received"].get("PARAM_VALUE") == 3  # each robot answered its PARAM_SET
    assert max(report["robot_travel_m"]) < 0.05 * 8.0 + 0.05, report["robot_travel_m"]


@pytest.mark.parametrize("bad", [-1, 100_001, 2.5, True])
def test_run_options_refuse_a_firmware_spin_outside_the_firmwares_range(bad: object) -> None:
    with pytest.raises(ValueError, match="firmware_spin_us must be"):
        RunOptions(seed=1, firmware_spin_us=bad)  # type: ignore[arg-type]
