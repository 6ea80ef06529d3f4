"""hil.firmware.QemuFirmware on its default HIL link, the FIFO pair: the HIL's ends, and a start that fails while the
guest waits in its open of IN (QEMU then ignores SIGTERM) still ends QEMU at once. Starts real QEMU; every process
is ended by its PID."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from hil.firmware import ARM_IMAGE, STOP_TIMEOUT_S, FirmwareError, FirmwareOptions, QemuFirmware
from station.link.keys import create_key_file

WAIT_S = 10.0


def _options(tmp_path: Path, qemu_hil: str = "fifo") -> FirmwareOptions:
    if not ARM_IMAGE.is_file():
        pytest.fail(f"{ARM_IMAGE} is missing: build it with `make firmware-arm`")
    key_file = tmp_path / "signing.key"
    if not key_file.exists():
        create_key_file(key_file)
    return FirmwareOptions(kind="qemu", link="serial", key_file=key_file, workdir=tmp_path, qemu_hil=qemu_hil)


def _waits_in_open(pid: int) -> bool:
    """Whether a thread of the process sleeps in a FIFO open (Linux: waiting for the other end)."""
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            if (task / "wchan").read_text() == "wait_for_partner":
                return True
        except OSError:
            continue
    return False


def test_fifo_link_gives_the_two_ends_and_removes_the_fifos(tmp_path: Path) -> None:
    fw = QemuFirmware(1, _options(tmp_path))
    try:
        fw.start()
        assert fw.hil is None and fw.radio is not None
        assert fw.hil_read_fd != fw.hil_write_fd
        assert all(path.exists() for path in fw.fifo_paths())
        assert os.get_blocking(fw.hil_read_fd) is False and os.get_blocking(fw.hil_write_fd) is False
    finally:
        fw.close()
    assert not any(path.exists() for path in fw.fifo_paths())
    assert fw.proc is not None and fw.proc.poll() is not None
    with pytest.raises(FirmwareError):
        _ = fw.hil_read_fd


def test_uart_link_gives_the_socket_twice(tmp_path: Path) -> None:
    fw = QemuFirmware(1, _options(tmp_path, "uart"))
    try:
        fw.start()
        assert fw.hil is not None
        assert fw.hil_read_fd == fw.hil_write_fd == fw.hil.fileno()
        assert not any(path.exists() for path in fw.fifo_paths())
    finally:
        fw.close()


def test_failed_start_ends_qemu_waiting_in_its_fifo_open_without_the_sigkill_delay(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    waited = []

    def no_writer(self: QemuFirmware, deadline: float) -> int:
        """Let the guest reach its open of IN, then fail as a timeout would."""
        start = time.monotonic()
        assert self.proc is not None
        while not _waits_in_open(self.proc.pid) and time.monotonic() - start < WAIT_S:
            time.sleep(0.01)
        assert _waits_in_open(self.proc.pid), self.log_tail()
        waited.append(time.monotonic() - start)
        raise FirmwareError("test: IN's write end is never opened")

    monkeypatch.setattr(QemuFirmware, "_open_fifo_writer", no_writer)
    fw = QemuFirmware(1, _options(tmp_path))
    start = time.monotonic()
    try:
        with pytest.raises(FirmwareError, match="did not start"):
            fw.start()
    finally:
        fw.close()
    spent = time.monotonic() - start - sum(waited)
    assert len(waited) == 3
    assert spent < STOP_TIMEOUT_S, spent  # SIGTERM, then SIGKILL after STOP_TIMEOUT_S, would take 3 times that
    assert not any(path.exists() for path in fw.fifo_paths())
