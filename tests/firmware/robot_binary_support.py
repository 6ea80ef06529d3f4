"""Play the station and the HIL against the real build/host/robot binary (its sanitized build).

The station side is station.link.codec (signed MAVLink 2 with the test's key); the HIL side speaks the lockstep
of docs/lockstep.md: CS_HIL_SENSORS with the radio total, then CS_HIL_ACTUATORS back, then exactly the radio bytes the
robot says it wrote. Every wait is bounded; every robot started is ended by its PID.
"""

from __future__ import annotations

import contextlib
import math
import re
import socket
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from station.constants import (
    CONTROL_PERIOD_S,
    CONTROL_PERIOD_US,
    POSITIONING_SYSTEM_ID,
    STATION_COMPONENT_ID,
    STATION_SYSTEM_ID,
)
from station.constants import ROBOT as MODEL
from station.link.codec import Encoder, Parser, Verifier, dialect
from station.link.keys import create_key_file
from tests.firmware.qemu_support import read_exactly, stop_process

REPO = Path(__file__).resolve().parents[2]
ROBOT = REPO / "build" / "host" / "robot-san"
PARAMS_C = REPO / "firmware" / "core" / "params.c"
BUILD_TIMEOUT_S = 300.0
IO_TIMEOUT_S = 10.0
STOP_TIMEOUT_S = 5.0  # for waits of the tests themselves
STEP_US = CONTROL_PERIOD_US
HIL_SYSID = POSITIONING_SYSTEM_ID
STATION_SYSID = STATION_SYSTEM_ID
STATION_COMPID = STATION_COMPONENT_ID
# encoder counts per (rad/s * one step)
COUNTS_PER_RADPS_STEP = MODEL.encoder_counts_per_wheel_rev / (2 * math.pi) * CONTROL_PERIOD_S
MAX_WHEEL_RADPS = MODEL.max_wheel_speed_radps


def build_robot() -> None:
    result = subprocess.run(["make", "--no-print-directory", "-s", "firmware"], cwd=REPO, capture_output=True,
                            text=True, timeout=BUILD_TIMEOUT_S, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"make firmware failed:\n{result.stdout}\n{result.stderr}")


def firmware_params() -> dict[str, float]:
    """Names and defaults of the firmware's parameter table, read from firmware/core/params.c."""
    rows = re.findall(r'\{"([A-Z0-9_]+)",\s*[-0-9.e]+f,\s*[-0-9.e]+f,\s*([-0-9.e]+)f\}', PARAMS_C.read_text())
    return {name: float(default) for name, default in rows}


def make_key(directory: Path, name: str = "robot.key") -> tuple[Path, bytes]:
    path = directory / name
    return path, create_key_file(path)


def listener() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    sock.listen(1)
    sock.settimeout(IO_TIMEOUT_S)
    return sock


@dataclass
class Robot:
    proc: subprocess.Popen[bytes]
    radio: socket.socket
    hil: socket.socket | None
    log_path: Path

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


@contextlib.contextmanager
def robot(tmp_path: Path, robot_id: int, key_file: Path | None, hil: bool,
          extra_args: tuple[str, ...] = ()) -> Iterator[Robot]:
    """Start the robot connecting to our radio (and HIL) listeners, with extra_args after the others; end it by its
    PID on leaving."""
    radio_l = listener()
    hil_l = listener() if hil else None
    args = [str(ROBOT), "--id", str(robot_id), "--radio", f"tcp:127.0.0.1:{radio_l.getsockname()[1]}"]
    args += ["--key-file", str(key_file)] if key_file is not None else ["--insecure-unsigned"]
    if hil_l is not None:
        args += ["--hil", f"tcp:127.0.0.1:{hil_l.getsockname()[1]}", "--timeout-s", "5"]
    args += extra_args
    log_path = tmp_path / f"robot{robot_id}.log"
    with log_path.open("wb") as log_file:
        proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=log_file, stderr=subprocess.STDOUT)
    conns: list[socket.socket] = []
    try:
        radio, _ = radio_l.accept()
        conns.append(radio)
        hil_sock = None
        if hil_l is not None:
            hil_sock, _ = hil_l.accept()
            conns.append(hil_sock)
        for s in conns:
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        yield Robot(proc=proc, radio=radio, hil=hil_sock, log_path=log_path)
    finally:
        for s in conns:
            s.close()
        radio_l.close()
        if hil_l is not None:
            hil_l.close()
        stop_process(proc)


class Station:
    """The station's end of the radio: signed (or unsigned, or wrongly signed) packets out, verified packets in.
    It remembers each robot's boot nonce from its CS_LINK_STATUS (boot_nonces) to open its session."""

    def __init__(self, key: bytes, sock: socket.socket) -> None:
        self.dialect = dialect()
        self._ts = 1_000_000
        self.signed = Encoder(STATION_SYSID, STATION_COMPID, key=key, clock_10us=self._clock)
        self.unsigned = Encoder(STATION_SYSID, STATION_COMPID, key=None)
        self.wrong = Encoder(STATION_SYSID, STATION_COMPID, key=bytes(32), clock_10us=self._clock)
        self.verifier = Verifier(key)
        self.parser = Parser(self.verifier.key_for)
        self.sock = sock
        self.sent_bytes = 0
        self.last_packet = b""
        self.boot_nonces: dict[int, int] = {}

    def _clock(self) -> int:
        self._ts += 1000
        return self._ts

    def send(self, msg: Any, encoder: Encoder | None = None) -> bytes:
        data = (encoder or self.signed).encode(msg)
        self.sock.sendall(data)
        self.sent_bytes += len(data)
        self.last_packet = data
        return data

    def resend(self, data: bytes) -> None:
        self.sock.sendall(data)
        self.sent_bytes += len(data)

    def decode(self, data: bytes) -> list[Any]:
        msgs = [m for m in self.parser.feed(data) if self.verifier.accept(m)]
        for m in msgs:
            if m.get_type() == "CS_LINK_STATUS":
                self.boot_nonces[m.get_srcSystem()] = int(m.boot_nonce)
        return msgs

    def open_session(self, robot_id: int, station_time_us: int = 0, arm: bool = True) -> bytes:
        """Sends the CS_SESSION_OPEN that quotes the robot's boot nonce (heard from its CS_LINK_STATUS)."""
        assert robot_id in self.boot_nonces, "the robot's CS_LINK_STATUS has not been heard"
        return self.send(self.dialect.MAVLink_cs_session_open_message(station_time_us, self.boot_nonces[robot_id],
                                                                      robot_id, int(arm)))

    def receive_until(self, predicate, timeout_s: float = IO_TIMEOUT_S) -> list[Any]:
        """Reads the radio (wall-clock mode) until predicate(messages so far) holds or the timeout passes."""
        deadline = time.monotonic() + timeout_s
        got: list[Any] = []
        while time.monotonic() < deadline and not predicate(got):
            self.sock.settimeout(max(0.01, deadline - time.monotonic()))
            try:
                chunk = self.sock.recv(4096)
            except TimeoutError:
                break
            if not chunk:
                break
            got += self.decode(chunk)
        return got


@dataclass
class Hil:
    """The HIL's end of the lockstep link, with a wheel plant (wheel speed = duty * 12 rad/s)."""

    sock: socket.socket
    station: Station
    time_us: int = 0
    left_counts: float = 0.0
    right_counts: float = 0.0
    robot_radio_total: int = 0
    hil_parser: Parser = field(default_factory=Parser)
    radio_log: bytearray = field(default_factory=bytearray)
    actuator_log: bytearray = field(default_factory=bytearray)

    def __post_init__(self) -> None:
        self.mav = self.station.dialect.MAVLink(None, srcSystem=HIL_SYSID, srcComponent=1)

    def step(self) -> tuple[Any, list[Any]]:
        """One lockstep step: sensors out, actuators in, then exactly the robot's radio bytes of this step."""
        d = self.station.dialect
        sensors = d.MAVLink_cs_hil_sensors_message(
            self.time_us, int(self.left_counts), int(self.right_counts), 0.0, 0.0, 0.0, 0.0,
            1 if (self.time_us // STEP_US) % 10 == 0 else 0, self.station.sent_bytes, 0)
        self.sock.sendall(sensors.pack(self.mav))
        act = None
        deadline = time.monotonic() + IO_TIMEOUT_S
        while act is None and time.monotonic() < deadline:
            self.sock.settimeout(max(0.01, deadline - time.monotonic()))
            chunk = self.sock.recv(512)
            assert chunk, "robot closed the HIL link"
            self.actuator_log += chunk
            for m in self.hil_parser.feed(chunk):
                if m.get_type() == "CS_HIL_ACTUATORS":
                    act = m
        assert act is not None, "no CS_HIL_ACTUATORS within the timeout"
        assert act.sim_time_us == self.time_us
        need = act.radio_tx_bytes_total - self.robot_radio_total
        data = read_exactly(self.station.sock, need, IO_TIMEOUT_S)
        assert len(data) == need, f"robot announced {need} radio bytes, {len(data)} arrived"
        self.robot_radio_total = act.radio_tx_bytes_total
        self.radio_log += data
        msgs = self.station.decode(data)
        self.left_counts += act.left_duty * MAX_WHEEL_RADPS * COUNTS_PER_RADPS_STEP
        self.right_counts += act.right_duty * MAX_WHEEL_RADPS * COUNTS_PER_RADPS_STEP
        self.time_us += STEP_US
        return act, msgs
