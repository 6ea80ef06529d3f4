"""The paper's missions end to end in lockstep HIL: the robots' firmware, the station runtime in the loop.

Which firmware: the missions' behaviour runs on the firmware library in-process (``lib``: the same firmware core
and lockstep step as the binaries; tests/hil/test_firmware_lib.py holds that it is the very run of the host
binaries). The host binaries as processes where they are the point (the same seed whether they poll or sleep
between steps), QEMU where the image is.

Durations are shortened where the criterion allows (the transient `from_s` stays as in the scenario). Criteria:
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
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from hil.run.firmware import ARM_IMAGE, HOST_BINARY, FirmwareError
from hil.run.scenario import SCENARIOS_DIR, load_scenario, parse_scenario
from hil.run.sim import RunOptions, Simulation
from station.clock import SIM_SIGNING_EPOCH_UNIX_S
from tests.hil.sweep_support import descendants

pytestmark = pytest.mark.slow  # whole missions, QEMU: left out of make test-fast

TRACKING_LIMIT_M = 0.05
RUNS: dict[str, tuple[float | None, str, str]] = {
    # name: (simulated seconds, link, firmware)
    "fig6_escort": (100.0, "serial", "lib"),
    "fig7_patrol": (100.0, "serial", "lib"),
    "oriented_escort": (120.0, "serial", "lib"),
    "fig3_obstacle": (60.0, "serial", "lib"),
    "fig4_obstacle_split": (60.0, "serial", "lib"),
    "fig8_escort_obstacle": (170.0, "serial", "lib"),
    "entrapment": (90.0, "serial", "lib"),
}


def _need(path: Path, make_target: str) -> None:
    if not path.is_file():
        pytest.fail(f"{path} is missing: build it with `make {make_target}` (make test does)")


@pytest.fixture(scope="module")
def reports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    cache: dict[str, dict[str, Any]] = {}

    def get(name: str) -> dict[str, Any]:
        if name not in cache:
            duration, link, firmware = RUNS[name]
            out = tmp_path_factory.mktemp(name)
            sim = Simulation(load_scenario(name), RunOptions(seed=3, link=link, firmware=firmware, out_dir=out,
                                                             duration_s=duration))
            cache[name] = sim.run()
        return cache[name]

    return get  # type: ignore[return-value]


def _assert_safe(report: dict[str, Any]) -> None:
    assert report["collisions"] == 0, report["collision_list"]
    assert report["avoidance_violations"] == 0, report["avoidance_violation_list"]
    assert report["failsafe_events"] == 0 and report["station_pauses"] == 0, report["events"]
    assert report["link"]["rejected"] == 0


@pytest.mark.parametrize("name", sorted(RUNS))
def test_scenario_has_no_collision_and_no_robot_inside_an_avoidance_radius(reports, name: str) -> None:
    _assert_safe(reports(name))


@pytest.mark.parametrize("name", ["fig6_escort", "fig7_patrol", "oriented_escort"])
def test_tracking_stays_within_five_centimetres_rms_per_axis_after_the_transient(reports, name: str) -> None:
    tr = reports(name)["tracking"]
    assert tr["rms_x_m"] <= TRACKING_LIMIT_M and tr["rms_y_m"] <= TRACKING_LIMIT_M, tr
    assert tr["measured_epochs"] > 100  # the UWB-based figures are computed too
    assert math.isfinite(tr["measured_mse_x_m2"]) and math.isfinite(tr["measured_mse_y_m2"])


@pytest.mark.parametrize("name", ["fig6_escort", "fig7_patrol", "oriented_escort", "entrapment"])
def test_formation_shape_is_held_after_the_transient(reports, name: str) -> None:
    sh = reports(name)["shape"]
    assert sh["rms_p_m"] < 0.05 and sh["rms_q_m"] < 0.05 and sh["rms_beta_rad"] < 0.05, sh
    assert sh["max_p_m"] < 0.2 and sh["max_q_m"] < 0.2 and sh["max_beta_rad"] < 0.2, sh


@pytest.mark.parametrize("name", ["fig3_obstacle", "fig4_obstacle_split", "fig8_escort_obstacle"])
def test_robots_enter_the_obstacle_field_keep_out_of_r_and_recover_the_shape(reports, name: str) -> None:
    report = reports(name)
    sc = load_scenario(name)
    ob = sc.obstacles[0]
    # Some robot met the field (inside R) but none came within r; the detour bends the shape by less than the
    # obstacle's field (R) and the shape is back (RMS within 5 cm and 0.05 rad) over the last 10 s.
    assert ob.avoid_radius_m < report["min_obstacle_distance_m"] < ob.detect_radius_m
    sh = report["shape"]
    assert sh["max_p_m"] < ob.detect_radius_m and sh["max_q_m"] < ob.detect_radius_m, sh
    end = sh["last_10s"]
    assert end["rms_p_m"] < 0.05 and end["rms_q_m"] < 0.05 and end["rms_beta_rad"] < 0.05, end
    assert end["max_p_m"] < 0.15 and end["max_q_m"] < 0.15, end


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
