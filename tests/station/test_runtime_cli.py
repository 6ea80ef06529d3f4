"""`python -m station` as a user runs it (subprocess): --help, one-line errors with exit status 2, and a real run
over the HIL's user-space CAN FD bus against in-process robots, ended by --duration or by Ctrl-C."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from hil.links.canbus import BusServer
from station.link import open_link
from station.link.codec import dialect
from station.link.keys import create_key_file, load_key_file
from station.missions import EXAMPLES_DIR
from station.runtime import POSITIONING_SYSTEM_ID
from tests.station.sim_robots import SimRobot

pytestmark = pytest.mark.slow  # real firmware runs, QEMU or real time: left out of make test-fast

ESCORT = str(EXAMPLES_DIR / "escort.toml")
RUN_LIMIT_S = 30.0


def station(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "station", *args], capture_output=True, text=True, timeout=timeout)


def assert_one_line_usage_error(result: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("station: error: "), result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""
    for needle in needles:
        assert needle in lines[0]


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    path = tmp_path / "station.key"
    create_key_file(path)
    create_key_file(tmp_path / "positioning.key")
    return path


def fix_key_of(key_file: Path) -> str:
    return str(key_file.with_name("positioning.key"))


def test_help_describes_every_option_and_exits_0() -> None:
    result = station("--help")
    assert result.returncode == 0
    for option in ("--link", "--mission", "--key-file", "--log", "--rate-hz", "--duration"):
        assert option in result.stdout


def test_bad_link_url_is_one_line_with_exit_2(key_file: Path) -> None:
    keys = ("--key-file", str(key_file), "--fix-key-file", fix_key_of(key_file))
    assert_one_line_usage_error(station("--link", "/nonexistent/ttyRADIO", "--mission", ESCORT, *keys),
                                "--link /nonexistent/ttyRADIO", "could not open port")
    assert_one_line_usage_error(station("--link", "can:virtual", "--mission", ESCORT, *keys),
                                "can:INTERFACE:CHANNEL")


def test_bad_mission_field_names_the_file_and_field_with_exit_2(key_file: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(Path(ESCORT).read_text().replace("p_m = 2.0", "p_m = -2.0"))
    keys = ("--key-file", str(key_file), "--fix-key-file", fix_key_of(key_file))
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", str(bad), *keys), str(bad),
                                "shape.p_m", "must be > 0")
    bad.write_text(Path(ESCORT).read_text().replace("target_influence_radius_m = 1.0", "target_influence_radius_m = 2"))
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", str(bad), *keys),
                                "avoidance.target_influence_radius_m", "robot-to-centroid")
    bad.write_text(Path(ESCORT).read_text().replace("reacquire_after_s = 3.0",
                                                    "reacquire_after_s = 3.0\nmax_target_speed_mps = 0"))
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", str(bad), *keys),
                                "tracker.max_target_speed_mps", "must be > 0")


def test_missing_or_unsafe_key_file_is_one_line_with_exit_2(key_file: Path, tmp_path: Path) -> None:
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", ESCORT, "--key-file",
                                        str(tmp_path / "none.key")), "none.key", "no such key file")
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", ESCORT), "no signing key")
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", ESCORT, "--key-file",
                                        str(key_file)), "no key for the target fixes", "--fix-key-file",
                                "--allow-unsigned-fixes")
    os.chmod(fix_key_of(key_file), 0o644)
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", ESCORT, "--key-file",
                                        str(key_file), "--fix-key-file", fix_key_of(key_file)), "positioning.key",
                                "mode 0644")
    os.chmod(key_file, 0o644)
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", ESCORT, "--key-file",
                                        str(key_file), "--fix-key-file", fix_key_of(key_file)), "mode 0644",
                                "chmod 600")


def test_bad_options_are_one_line_with_exit_2(key_file: Path) -> None:
    assert_one_line_usage_error(station("--mission", ESCORT), "--link")
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", ESCORT, "--rate-hz", "0"),
                                "--rate-hz")
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", ESCORT, "--key-file", str(key_file),
                                        "--fix-key-file", fix_key_of(key_file), "--robot-ids", "1,2"),
                                "--robot-ids", "three distinct")
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", ESCORT, "--key-file", str(key_file),
                                        "--fix-key-file", fix_key_of(key_file), "--robot-ids", "1,2,33"),
                                "--robot-ids", "distinct system ids in 1..32")
    four = str(EXAMPLES_DIR / "escort_4.toml")
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", four, "--key-file", str(key_file),
                                        "--fix-key-file", fix_key_of(key_file), "--robot-ids", "1,2,3"),
                                "--robot-ids", "four distinct", "has 4 robots")
    ten = str(EXAMPLES_DIR / "escort_10.toml")
    assert_one_line_usage_error(station("--link", "can:virtual:x", "--mission", ten, "--key-file", str(key_file),
                                        "--fix-key-file", fix_key_of(key_file), "--robot-ids",
                                        "1,2,3,4,5,6,7,8,9,40"),
                                "--robot-ids", "distinct system ids in 1..32")


class BusRig:
    """A CAN bus server, three SimRobots and a positioning system in this process; the station is a subprocess."""

    def __init__(self) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="cs-cli-", dir="/tmp"))  # short: Unix socket paths are limited
        self.key_path = self.dir / "station.key"
        self.fix_key_path = self.dir / "positioning.key"
        key = create_key_file(self.key_path)
        fix_key = create_key_file(self.fix_key_path)
        self.bus = BusServer(str(self.dir / "bus.sock")).start()
        self.url = f"can:clusterspace:{self.bus.path}"
        self.robots = [SimRobot(i, open_link(self.url, key=key, system_id=i, component_id=1),
                                np.array(p, dtype=float))
                       for i, p in ((1, (0.0, 1.2, 0.0)), (2, (-1.0, -0.6, 0.0)), (3, (1.0, -0.6, 0.0)))]
        self.positioning = open_link(self.url, key=fix_key, system_id=POSITIONING_SYSTEM_ID, component_id=1)
        assert load_key_file(self.key_path) == key

    def fly(self, proc: subprocess.Popen[str], *, interrupt_after_s: float | None = None) -> None:
        """Step the robots at 20 Hz on wall time until the station exits (bounded by RUN_LIMIT_S)."""
        start = time.monotonic()
        t_prev = 0.0
        flying_since: float | None = None  # Ctrl-C comes that long after every robot is armed and commanded
        for _ in range(int(RUN_LIMIT_S * 20)):
            if proc.poll() is not None:
                break
            t = time.monotonic() - start
            for robot in self.robots:
                robot.step(t, t - t_prev)
            self.positioning.send(dialect().MAVLink_cs_target_fix_message(int(t * 1e6), 0.05 * t, 0.0, 1, 100))
            self._drain_positioning()
            t_prev = t
            if flying_since is None and all(robot.armed and robot.commands_seen for robot in self.robots):
                flying_since = t
            if interrupt_after_s is not None and flying_since is not None and t > flying_since + interrupt_after_s:
                proc.send_signal(signal.SIGINT)
                interrupt_after_s = None
            time.sleep(0.05)
        # What the station sent while stopping may still be in the bus server (a thread of this process that a
        # loaded machine schedules late): drain until every robot saw the stop, bounded by 5 s.
        for _ in range(100):
            time.sleep(0.05)
            for robot in self.robots:
                robot.step(time.monotonic() - start, 0.0)
            if all(robot.command == (0.0, 0.0) and not robot.armed for robot in self.robots):
                break

    def describe(self) -> str:
        """What the robots saw and the bus counted, for a failure message."""
        robots = "; ".join(f"robot {r.robot_id}: command {r.command}, armed {r.armed}, {r.arm_commands} arm commands, "
                           f"rx {r.link.counters.rx_accepted}" for r in self.robots)
        bus = self.bus.counters
        return f"{robots}; bus: {bus.frames_on_bus} frames, {bus.deliveries} deliveries, {bus.overruns} overruns\n"

    def _drain_positioning(self) -> None:
        """The positioning system only sends, but the bus gives it every frame: read them, so that its full socket
        does not count overruns (and the bus counters show only the robots' and station's)."""
        for _ in range(1000):
            if self.positioning.recv(0.0) is None:
                return

    def close(self) -> None:
        for link in [self.positioning, *(r.link for r in self.robots)]:
            link.close()
        self.bus.close()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def rig():
    r = BusRig()
    yield r
    r.close()


def start_station(rig: BusRig, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "station", "--link", rig.url, "--mission", ESCORT,
                             "--key-file", str(rig.key_path), "--fix-key-file", str(rig.fix_key_path), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen[str]) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=RUN_LIMIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err


def test_station_flies_robots_over_the_can_bus_for_its_duration_then_stops_them(rig: BusRig) -> None:
    proc = start_station(rig, "--duration", "3", "--rate-hz", "20")
    rig.fly(proc)
    rc, err = finish(proc)
    assert rc == 0, err
    assert "Traceback" not in err and "all robots reporting: mission started" in err
    assert "done after 60 cycles" in err and "robots stopped (end of run)" in err
    assert "robots 1:ok 2:ok 3:ok" in err  # status lines (one a second: stderr is not a terminal)
    for robot in rig.robots:
        # armed at start, disarmed at the end
        assert robot.arm_commands >= 2 and not robot.armed, rig.describe() + err[-1000:]
        assert any(abs(x) + abs(y) > 0.0 for _, x, y in robot.commands_seen)
        assert robot.command == (0.0, 0.0)


def test_ctrl_c_stops_the_robots_first_and_the_tlog_is_readable_by_mavlogdump(rig: BusRig) -> None:
    log_dir = rig.dir / "logs"
    rig.robots[1].disarms_to_drop = 2  # the station repeats the stop until robot 2 reports disarmed
    proc = start_station(rig, "--log", str(log_dir))
    rig.fly(proc, interrupt_after_s=2.0)
    rc, err = finish(proc)
    assert rc == 0, err
    assert "Traceback" not in err and "interrupted after" in err and "robots stopped" in err
    assert all(robot.command == (0.0, 0.0) and not robot.armed for robot in rig.robots), rig.describe() + err[-1000:]
    assert "did not report disarmed" not in err and rig.robots[1].disarms_to_drop == 0
    (tlog,) = log_dir.glob("station-*.tlog")
    dump = subprocess.run([sys.executable, str(Path(sys.executable).with_name("mavlogdump.py")), "--dialect",
                           "clusterspace", str(tlog)], capture_output=True, text=True, timeout=60, check=True)
    for kind in ("CS_VELOCITY_BROADCAST", "CS_ROBOT_STATE", "CS_TARGET_FIX", "CS_OBSTACLE", "HEARTBEAT", "COMMAND_LONG",
                 "COMMAND_ACK"):
        assert kind in dump.stdout, kind


def test_a_robot_that_never_reports_disarmed_is_named_after_the_stop_is_repeated(rig: BusRig) -> None:
    rig.robots[2].disarms_to_drop = 1000
    proc = start_station(rig, "--duration", "2")
    rig.fly(proc)
    rc, err = finish(proc)
    assert rc == 0, err
    assert "robots stopped (end of run); robot 3 did not report disarmed within 2 s" in err
    assert rig.robots[2].armed and 1000 - rig.robots[2].disarms_to_drop >= 5  # first stop, then every 0.2 s
    assert not rig.robots[0].armed and not rig.robots[1].armed
