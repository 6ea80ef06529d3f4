"""`python -m hil serve` in real time with a separately started `python -m station` (both as subprocesses):
over the radio (loopback TCP and a pty) and over CAN FD, the station connects, arms the robots and flies the escort.

Two processes on the wall clock: serve runs far longer than the station needs (SERVE_S) and is ended by SIGTERM once
the station has exited, so a slow start of the station on a loaded machine cannot make serve end (and close the
radio) while the station is still flying or confirming the stop. The waits that remain are on the wall clock and
generous; their failure messages say that they timed out."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil.run.firmware import HOST_BINARY, stop_process

pytestmark = pytest.mark.slow  # real firmware runs, QEMU or real time: left out of make test-fast

REPO = Path(__file__).resolve().parents[2]
ANNOUNCE_TIMEOUT_S = 60.0  # serve starts three firmware processes before it announces its endpoint
SERVE_S = 300.0  # serve's --duration: it is stopped by SIGTERM long before
STATION_TIMEOUT_S = 120.0  # the station's --duration 5 s, its start and its stop, on a loaded machine
WATCHDOG_WAIT_S = 2.0  # real time for serve's robots after the station ends: four times their WD_TIMEOUT


def _wait_for(proc: subprocess.Popen[bytes], fd: int, needle: str, what: str) -> str:
    """Read proc's output on fd (unbuffered) until a whole line holds needle; return everything read. Bounded by
    ANNOUNCE_TIMEOUT_S; the failure says whether the process exited or the wait timed out."""
    deadline = time.monotonic() + ANNOUNCE_TIMEOUT_S
    seen = b""
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.5)
        if not ready:
            if proc.poll() is not None:
                break
            continue
        chunk = os.read(fd, 4096)
        if not chunk:
            break
        seen += chunk
        text = seen.decode(errors="replace")
        if any(needle in line for line in text.splitlines()) and text.endswith("\n"):
            return text
    state = "exited" if proc.poll() is not None else f"timed out after {ANNOUNCE_TIMEOUT_S:g} s"
    raise AssertionError(f"{what} ({state}): {seen.decode(errors='replace')}")


def _read_command(proc: subprocess.Popen[bytes]) -> list[str]:
    """The station command line that serve prints once it is ready."""
    text = _wait_for(proc, proc.stdout.fileno(), "start the station with: python -m station",  # type: ignore[union-attr]
                     "hil serve did not announce its endpoint")
    line = next(line for line in text.splitlines() if "start the station with: python -m station" in line)
    return line.split("python -m station", 1)[1].split()


def _serve(tmp_path: Path, *args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "hil", "serve", "fig6_escort", "--duration", f"{SERVE_S:g}", "--workdir",
         str(tmp_path / "work"), "--out", str(tmp_path / "out"), *args],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, bufsize=0)


def _end_serve(serve: subprocess.Popen[bytes]) -> str:
    """SIGTERM (serve ends after the tick in progress and writes its report), then its output; bounded in time."""
    serve.send_signal(signal.SIGTERM)
    try:
        return serve.communicate(timeout=STATION_TIMEOUT_S)[0].decode(errors="replace")
    except subprocess.TimeoutExpired:
        raise AssertionError(f"hil serve did not end within {STATION_TIMEOUT_S:g} s of SIGTERM (timed out)") from None


def _flying_station(serve: subprocess.Popen[bytes], *station_args: str) -> tuple[subprocess.Popen[bytes], str]:
    """A station started on serve's announced endpoint, once it has started the mission 2 s ago (its stderr so far)."""
    args = _read_command(serve)
    station = subprocess.Popen([sys.executable, "-m", "station", *args, "--quiet", *station_args], cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, bufsize=0)
    said = _wait_for(station, station.stderr.fileno(), "all robots reporting: mission started",  # type: ignore
                     "the station did not start the mission")
    time.sleep(2.0)  # flying
    return station, said


def _station_ends(station: subprocess.Popen[bytes], after: str) -> str:
    """The rest of the station's stderr once it has exited (bounded: the failure says it timed out)."""
    try:
        return station.communicate(timeout=STATION_TIMEOUT_S)[1].decode(errors="replace")
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the station did not end within {STATION_TIMEOUT_S:g} s of {after} (timed out)") \
            from None


@pytest.mark.parametrize(("link", "radio", "firmware"), [("serial", "tcp", "host"), ("serial", "pty", "host"),
                                                      ("can", "tcp", "host"), ("serial", "tcp", "lib")])
def test_station_started_by_hand_connects_to_serve_and_flies_the_escort(tmp_path: Path, link: str, radio: str,
                                                                        firmware: str) -> None:
    """The host binaries by default, and the firmware library in the serving process (``--firmware lib``)."""
    if firmware == "host" and not HOST_BINARY.is_file():
        pytest.fail(f"{HOST_BINARY} is missing: build it with `make firmware`")
    out = tmp_path / "out"
    keys: list[str] = []
    if radio == "pty":  # the user's own keys (the other cases: new ones in the work directory)
        from station.link.keys import create_key_file

        create_key_file(tmp_path / "mine.key")
        create_key_file(tmp_path / "fixes.key")
        keys = ["--key-file", str(tmp_path / "mine.key"), "--fix-key-file", str(tmp_path / "fixes.key")]
    serve = subprocess.Popen(
        [sys.executable, "-m", "hil", "serve", "fig6_escort", "--link", link, "--radio", radio, "--firmware", firmware,
         "--duration",
         f"{SERVE_S:g}", "--workdir", str(tmp_path / "work"), "--out", str(out), *keys],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, bufsize=0)
    station = None
    try:
        args = _read_command(serve)
        for option, value in zip(keys[::2], keys[1::2], strict=True):
            assert args[args.index(option) + 1] == value  # the station is told to use the same keys
        if link == "serial":
            assert args[1].startswith("tcp:127.0.0.1:" if radio == "tcp" else "/dev/pts/")
        else:
            assert args[1].startswith("can:clusterspace:")
        try:
            station = subprocess.run([sys.executable, "-m", "station", *args, "--duration", "5", "--quiet"],
                                     cwd=REPO, capture_output=True, text=True, timeout=STATION_TIMEOUT_S, check=False)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"the station did not end within {STATION_TIMEOUT_S:g} s (timed out)") from None
        serve_out = _end_serve(serve)
    finally:
        stop_process(serve)  # type: ignore[arg-type]
    assert station is not None and station.returncode == 0, station.stderr if station else ""
    said = station.stderr + station.stdout
    assert "all robots reporting: mission started" in said
    # The firmware confirmed the stop: each robot reported a state without the ARMED bit within the wait.
    assert "robots stopped (end of run)" in said and "did not report disarmed" not in said, said
    assert serve.returncode == 0 and "hil serve: stopped by SIGTERM" in serve_out, serve_out
    report = json.loads((out / "report.json").read_text())
    assert report["collisions"] == 0 and report["link"]["kind"] == link and report["firmware"] == firmware
    assert report["link"]["rejected"] == 0
    # The station's commands reached the robots: they drove toward their places around the target.
    assert max(report["robot_travel_m"]) > 0.5, report["robot_travel_m"]


def test_serve_refuses_an_unsafe_key_file_in_one_line(tmp_path: Path) -> None:
    key = tmp_path / "link.key"
    key.write_bytes(bytes(32))
    key.chmod(0o644)
    run = subprocess.run([sys.executable, "-m", "hil", "serve", "fig6_escort", "--key-file", str(key), "--duration",
                          "1", "--workdir", str(tmp_path / "work")], cwd=REPO, capture_output=True, text=True,
                         timeout=60, check=False)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert run.stderr.startswith("hil: ") and "mode 0644" in run.stderr and str(key) in run.stderr


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_ctrl_c_end_serve_with_its_summary_and_report(tmp_path: Path, sig: signal.Signals) -> None:
    if not HOST_BINARY.is_file():
        pytest.fail(f"{HOST_BINARY} is missing: build it with `make firmware`")
    out = tmp_path / "out"
    serve = subprocess.Popen(
        [sys.executable, "-m", "hil", "serve", "fig6_escort", "--duration", "120", "--workdir", str(tmp_path / "w"),
         "--out", str(out)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, bufsize=0)
    try:
        _read_command(serve)
        time.sleep(1.0)
        serve.send_signal(sig)
        try:
            said = serve.communicate(timeout=STATION_TIMEOUT_S)[0].decode(errors="replace")
        except subprocess.TimeoutExpired:
            raise AssertionError(f"hil serve did not end within {STATION_TIMEOUT_S:g} s of {sig.name} "
                                 "(timed out)") from None
    finally:
        stop_process(serve)  # type: ignore[arg-type]
    assert serve.returncode == 0, said
    assert f"hil serve: stopped by {sig.name} after" in said and "tracking after" in said, said
    assert "Traceback" not in said
    report = json.loads((out / "report.json").read_text())
    assert 0.0 < report["sim_time_s"] < 120.0  # ended by the signal, not by its --duration


@pytest.mark.parametrize("interrupts", [1, 2])
def test_ctrl_c_on_the_station_stops_the_real_firmware(tmp_path: Path, interrupts: int) -> None:
    """The station flying the robots of hil serve (real firmware, radio) gets Ctrl-C: once, it stops them and waits
    until each firmware reports itself disarmed; twice in a row, the second ends that wait (the stop still goes out
    whole). Either way every robot ends in failsafe, which the report's events show."""
    if not HOST_BINARY.is_file():
        pytest.fail(f"{HOST_BINARY} is missing: build it with `make firmware`")
    serve = _serve(tmp_path)
    station = None
    try:
        station, said = _flying_station(serve)
        for k in range(interrupts):
            if k:
                time.sleep(0.05)
            station.send_signal(signal.SIGINT)
        said += _station_ends(station, "Ctrl-C")
        time.sleep(WATCHDOG_WAIT_S)  # serve runs on: a robot that missed the stop meets its watchdog
        serve_out = _end_serve(serve)
    finally:
        if station is not None:
            stop_process(station)  # type: ignore[arg-type]
        stop_process(serve)  # type: ignore[arg-type]
    assert station.returncode == 0 and "Traceback" not in said and "interrupted after" in said, said
    assert "robots stopped (end of run)" in said and "did not report disarmed" not in said, said
    if interrupts == 1:  # confirmed by the firmware: each robot reported a state without the ARMED bit
        assert "gave up waiting" not in said, said
    assert serve.returncode == 0, serve_out
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    stopped = {e["robot"] for e in report["events"] if e["kind"] == "robot_failsafe"}
    assert stopped == {1, 2, 3}, report["events"]


def test_a_serve_that_stalls_goes_on_from_the_wall_clock_and_its_robots_keep_taking_commands(tmp_path: Path) -> None:
    """hil serve is stopped for 1.5 s (SIGSTOP: what a loaded machine does to it) while a station flies its robots.
    It drops the lost time instead of catching up: catching up ran the robots' clocks ahead of the station's and every
    robot then refused all later commands as stale (312 each in 15 s before this was fixed). Checked on what the
    robots report: their CS_LINK_STATUS rx_stale in the station's .tlog."""
    if not HOST_BINARY.is_file():
        pytest.fail(f"{HOST_BINARY} is missing: build it with `make firmware`")
    from pymavlink import mavutil

    serve = _serve(tmp_path)
    station = None
    try:
        station, said = _flying_station(serve, "--duration", "15", "--log", str(tmp_path / "log"))
        serve.send_signal(signal.SIGSTOP)
        time.sleep(1.5)
        serve.send_signal(signal.SIGCONT)
        said += _station_ends(station, "its --duration")
        serve_out = _end_serve(serve)
    finally:
        if station is not None:
            stop_process(station)  # type: ignore[arg-type]
        serve.send_signal(signal.SIGCONT)
        stop_process(serve)  # type: ignore[arg-type]
    assert station.returncode == 0, said
    (tlog,) = (tmp_path / "log").glob("station-*.tlog")
    log = mavutil.mavlink_connection(str(tlog), dialect="clusterspace")
    stale: dict[int, int] = {}
    for _ in range(1_000_000):
        msg = log.recv_match(type="CS_LINK_STATUS")
        if msg is None:
            break
        if msg.get_srcSystem() in (1, 2, 3):
            stale[msg.get_srcSystem()] = msg.rx_stale
    log.close()
    assert sorted(stale) == [1, 2, 3] and max(stale.values()) < 10, stale
    assert "fixes 0 used" not in said, said
    assert "hil serve: fell behind the wall clock by" in serve_out, serve_out
