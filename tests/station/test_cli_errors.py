"""The station's answers to the mistakes users make with outside clients and links: one line, a non-zero exit status,
and nothing stale (a URL without a scheme, an unknown scheme, SocketCAN on a kernel without it, no robot at all, old
bytes waiting in a pseudo-terminal)."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil.links.radio import PtyEndpoint
from station.link import open_link
from station.link.codec import Encoder, dialect
from station.link.url import check_url

REPO = Path(__file__).resolve().parents[2]
MISSION = REPO / "station" / "missions" / "escort.toml"


def _station(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "station", "--mission", str(MISSION), "--insecure-unsigned",
                           "--quiet", *args], capture_output=True, text=True, timeout=timeout_s, cwd=REPO)


def _error_lines(result: subprocess.CompletedProcess[str]) -> list[str]:
    return [line for line in result.stderr.splitlines() if "error" in line]


@pytest.mark.parametrize(("url", "reason"), [
    ("127.0.0.1:5760", "has no scheme: write tcp:127.0.0.1:5760"),
    ("bogus:foo", "unknown scheme 'bogus'"),
    ("tcp:127.0.0.1", "must be tcp:HOST:PORT"),
    ("tcp:127.0.0.1:http", "port must be a number 1..65535"),
    ("can:socketcan", "must be can:INTERFACE:CHANNEL"),
    ("flight.tlog", "is a log file, not a link"),
    ("/dev/ttyUSB0,fast", "baud rate must be a whole number"),
])
def test_a_url_no_transport_takes_is_refused_in_one_line(url: str, reason: str) -> None:
    with pytest.raises(ValueError, match=reason.replace("(", r"\(")):
        check_url(url)
    result = _station("--link", url)
    assert result.returncode == 2, result.stderr
    lines = _error_lines(result)
    assert "Traceback" not in result.stderr and len(lines) == 1, result.stderr
    assert lines[0].startswith(f"station: error: --link {url}: ") and reason in lines[0]


@pytest.mark.parametrize("url", ["tcp:127.0.0.1:5760", "tcpin:127.0.0.1:0", "udpin:[::1]:14550", "/dev/ttyUSB0,57600",
                                 "/dev/pts/7", "unix:/tmp/x.sock", "can:clusterspace:/tmp/bus.sock", "COM3"])
def test_the_forms_users_write_pass(url: str) -> None:
    check_url(url)


def test_socketcan_on_a_kernel_without_it_is_one_line() -> None:
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
        pytest.skip("this kernel has SocketCAN")
    except OSError:
        pass
    result = _station("--link", "can:socketcan:can0")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(_error_lines(result)) == 1 and "this machine has no SocketCAN" in result.stderr
    assert "can:clusterspace:PATH" in result.stderr


def test_no_robot_heard_ends_the_station_with_status_1_in_one_line() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    result = _station("--link", f"udpin:127.0.0.1:{port}", "--robot-timeout", "1")  # within _station's timeout
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert _error_lines(result) == [f"station: error: no robot heard within 1 s on udpin:127.0.0.1:{port} (received 0 "
                                    "messages, rejected 0): check the URL (a listener, tcp:HOST:PORT, serial device), "
                                    "that the robots run, and the --robot-ids"]


def test_opening_a_pty_drops_what_waited_in_it_before() -> None:
    d = dialect()
    old, new = Encoder(1, 1), Encoder(2, 1)
    beat = d.MAVLink_heartbeat_message(d.MAV_TYPE_GROUND_ROVER, d.MAV_AUTOPILOT_INVALID, 0, 0, d.MAV_STATE_ACTIVE, 3)
    with PtyEndpoint() as radio:
        for _ in range(200):  # what the robots sent before the station came: far more than the pty holds
            radio.write(b"".join(old.encode(beat) for _ in range(40)))
        assert radio.dropped_bytes > 0
        with open_link(radio.address, signing=False) as link:
            radio.write(new.encode(beat))
            senders = []
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline and not senders:
                msg = link.recv(0.2)
                while msg is not None:
                    senders.append(msg.get_srcSystem())
                    msg = link.recv(0.0)
    assert senders == [2]
