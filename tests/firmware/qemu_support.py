"""Start the mps2-an386 images of firmware/ports/mps2 in QEMU for tests, and end QEMU by its PID.

Every wait here is bounded in time; every QEMU started is ended (terminate, then kill) by its process id.
"""

from __future__ import annotations

import contextlib
import socket
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from hil.run.firmware import free_loopback_ports

REPO = Path(__file__).resolve().parents[2]
ARM_BUILD = REPO / "build" / "arm"
ROBOT_ELF = ARM_BUILD / "robot.elf"
PROBE_ELF = ARM_BUILD / "probe.elf"
BENCH_ELF = ARM_BUILD / "bench_cycles.elf"
UART_SELFTEST_ELF = ARM_BUILD / "uart_selftest.elf"
QEMU_BASE = [
    "qemu-system-arm",
    "-M",
    "mps2-an386",
    "-nographic",
    "-monitor",
    "none",
    "-semihosting-config",
    "enable=on,target=native",
    "-icount",
    "shift=0,align=off,sleep=off",
]
FAULT_EXIT_STATUS = 3  # MPS2_FAULT_EXIT_STATUS in firmware/ports/mps2/startup.h
BUILD_TIMEOUT_S = 300.0
START_ATTEMPTS = 3
CONNECT_TIMEOUT_S = 10.0
STOP_TIMEOUT_S = 5.0


def build_images() -> None:
    """Build the port's images with make (a no-op when they are up to date)."""
    result = subprocess.run(
        ["make", "--no-print-directory", "-s", "firmware-arm-images"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=BUILD_TIMEOUT_S,
        check=False,
    )
    if result.returncode != 0:
        raise RuntimeError(f"make firmware-arm-images failed:\n{result.stdout}\n{result.stderr}")


def run_image(elf: Path, append: str | None = None, timeout_s: float = 30.0) -> subprocess.CompletedProcess[str]:
    """Run an image without serial ports to its semihosting exit; output is QEMU's stdout plus stderr."""
    command = [*QEMU_BASE, "-serial", "null", "-kernel", str(elf)]
    if append is not None:
        command += ["-append", append]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, check=False)


def stop_process(proc: subprocess.Popen[bytes]) -> None:
    """End one process by its PID: SIGTERM, then SIGKILL when it does not exit in time."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=STOP_TIMEOUT_S)


@dataclass
class SerialQemu:
    """A running QEMU whose UARTs are TCP servers on loopback, with one connected client socket per UART."""

    proc: subprocess.Popen[bytes]
    log_path: Path
    uarts: list[socket.socket] = field(default_factory=list)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


def _connect(proc: subprocess.Popen[bytes], port: int, deadline: float) -> socket.socket | None:
    """Connect to QEMU's serial server on port, retrying until deadline or until QEMU exits."""
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            sock = socket.create_connection(("127.0.0.1", port), timeout=1.0)
        except OSError:
            time.sleep(0.02)
            continue
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return sock
    return None


@contextlib.contextmanager
def serial_qemu(elf: Path, uart_count: int, log_dir: Path, append: str | None = None) -> Iterator[SerialQemu]:
    """Start elf with uart_count UARTs as TCP servers (wait=on, nodelay=on) and connect to each in order.

    append is QEMU's -append text (the image reads it through semihosting).

    A port taken by someone else between choosing and binding makes QEMU exit at once: then it starts again on
    new ports, at most START_ATTEMPTS times. QEMU is ended by its PID on leaving the block.
    """
    last_log = ""
    for attempt in range(START_ATTEMPTS):
        ports = free_loopback_ports(uart_count)
        command = [*QEMU_BASE, "-kernel", str(elf)]
        if append is not None:
            command += ["-append", append]
        for port in ports:
            command += ["-serial", f"tcp:127.0.0.1:{port},server=on,wait=on,nodelay=on"]
        log_path = log_dir / f"qemu-{attempt}.log"
        with log_path.open("wb") as log_file:
            proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log_file, stderr=subprocess.STDOUT)
        running = SerialQemu(proc=proc, log_path=log_path)
        try:
            deadline = time.monotonic() + CONNECT_TIMEOUT_S
            for port in ports:
                sock = _connect(proc, port, deadline)
                if sock is None:
                    break
                running.uarts.append(sock)
            if len(running.uarts) == uart_count:
                yield running
                return
            last_log = running.log()
        finally:
            for sock in running.uarts:
                sock.close()
            stop_process(proc)
    raise RuntimeError(f"QEMU did not accept connections after {START_ATTEMPTS} attempts:\n{last_log}")


def read_exactly(sock: socket.socket, length: int, timeout_s: float) -> bytes:
    """Read length bytes, or fewer when timeout_s passes first."""
    deadline = time.monotonic() + timeout_s
    data = bytearray()
    while len(data) < length:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        sock.settimeout(remaining)
        try:
            chunk = sock.recv(length - len(data))
        except TimeoutError:
            break
        if not chunk:
            break
        data += chunk
    return bytes(data)
