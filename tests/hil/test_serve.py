"""`python -m hil serve` in real time with a separately started `python -m station` (both as subprocesses):
over the radio (loopback TCP and a pty) and over CAN FD, the station connects, arms the robots and flies the escort."""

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
ANNOUNCE_TIMEOUT_S = 30.0


def _read_command(proc: subprocess.Popen[bytes]) -> list[str]:
    """The station command line that serve prints once it is ready (read unbuffered, bounded in time)."""
    deadline = time.monotonic() + ANNOUNCE_TIMEOUT_S
    fd = proc.stdout.fileno()  # type: ignore[union-attr]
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
        for line in seen.decode(errors="replace").splitlines():
            if "start the station with: python -m station" in line and seen.endswith(b"\n"):
                return line.split("python -m station", 1)[1].split()
    raise AssertionError(f"hil serve did not announce its endpoint: {seen.decode(errors='replace')}")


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
         "--duration", "9",
         "--workdir", str(tmp_path / "work"), "--out", str(out), *keys],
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
        station = subprocess.run([sys.executable, "-m", "station", *args, "--duration", "5", "--quiet"], cwd=REPO,
                                 capture_output=True, text=True, timeout=60, check=False)
        serve_out = serve.communicate(timeout=60)[0].decode(errors="replace")
    finally:
        stop_process(serve)  # type: ignore[arg-type]
    assert station is not None and station.returncode == 0, station.stderr if station else ""
    said = station.stderr + station.stdout
    assert "all robots reporting: mission started" in said
    # The firmware confirmed the stop: each robot reported a state without the ARMED bit within the wait.
    assert "robots stopped (end of run)" in said and "did not report disarmed" not in said, said
    assert serve.returncode == 0, serve_out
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
        said = serve.communicate(timeout=60)[0].decode(errors="replace")
    finally:
        stop_process(serve)  # type: ignore[arg-type]
    assert serve.returncode == 0, said
    assert f"hil serve: stopped by {sig.name} after" in said and "tracking after" in said, said
    assert "Traceback" not in said
    report = json.loads((out / "report.json").read_text())
    assert 0.5 < report["sim_time_s"] < 30.0
