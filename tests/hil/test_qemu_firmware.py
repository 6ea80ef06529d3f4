"""hil.run.firmware.QemuFirmware on its default links, the two FIFO pairs (HIL link and radio): the HIL's ends; a start
that fails while the guest waits in its open of either IN (QEMU then ignores SIGTERM) still ends QEMU at once; a
radio FIFO the image cannot open ends the start with the image's message; a QEMU that dies mid-run ends the run with
a FirmwareError naming its robot. The UART links give each socket twice. Starts real QEMU; every process is ended
by its PID."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from hil.run.firmware import ARM_IMAGE, FirmwareError, FirmwareOptions, QemuFirmware
from hil.run.scenario import load_scenario
from hil.run.sim import RunOptions, Simulation
from station.link.keys import create_key_file

pytestmark = pytest.mark.slow  # real firmware runs, QEMU or real time: left out of make test-fast

WAIT_S = 10.0


def _options(tmp_path: Path, qemu_links: str = "fifo") -> FirmwareOptions:
    if not ARM_IMAGE.is_file():
        pytest.fail(f"{ARM_IMAGE} is missing: build it with `make firmware-arm`")
    key_file = tmp_path / "signing.key"
    if not key_file.exists():
        create_key_file(key_file)
    return FirmwareOptions(kind="qemu", link="serial", key_file=key_file, workdir=tmp_path, qemu_links=qemu_links)


def _waits_in_open(pid: int) -> bool:
    """Whether a thread of the process sleeps in a FIFO open (Linux: waiting for the other end)."""
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            if (task / "wchan").read_text() == "wait_for_partner":
                return True
        except OSError:
            continue
    return False


def test_fifo_links_give_the_ends_of_both_pairs_and_remove_the_fifos(tmp_path: Path) -> None:
    fw = QemuFirmware(1, _options(tmp_path))
    paths = (*fw.fifo_paths(), *fw.radio_fifo_paths())
    try:
        fw.start()
        assert fw.hil is None and fw.radio is None
        fds = (fw.hil_read_fd, fw.hil_write_fd, fw.radio_read_fd, fw.radio_write_fd)
        assert len(set(fds)) == 4
        assert all(path.exists() for path in paths)
        assert not any(os.get_blocking(fd) for fd in fds)
    finally:
        fw.close()
    assert not any(path.exists() for path in paths)
    assert fw.proc is not None and fw.proc.poll() is not None
    with pytest.raises(FirmwareError):
        _ = fw.hil_read_fd
    with pytest.raises(FirmwareError):
        _ = fw.radio_write_fd


def test_uart_links_give_each_socket_twice(tmp_path: Path) -> None:
    fw = QemuFirmware(1, _options(tmp_path, "uart"))
    try:
        fw.start()
        assert fw.hil is not None and fw.radio is not None
        assert fw.hil_read_fd == fw.hil_write_fd == fw.hil.fileno()
        assert fw.radio_read_fd == fw.radio_write_fd == fw.radio.fileno()
        assert not any(path.exists() for path in (*fw.fifo_paths(), *fw.radio_fifo_paths()))
    finally:
        fw.close()


@pytest.mark.parametrize("stuck", ["HIL", "radio"])
def test_failed_start_ends_qemu_waiting_in_a_fifo_open_without_the_sigkill_delay(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, stuck: str) -> None:
    waited = []
    open_writer = QemuFirmware._open_fifo_writer

    def no_writer(self: QemuFirmware, path: Path, deadline: float) -> int:
        """Open the IN FIFOs before the stuck one; let the guest reach the open of that one, then fail as a
        timeout would."""
        if path != (self.fifo_paths() if stuck == "HIL" else self.radio_fifo_paths())[0]:
            return open_writer(self, path, deadline)
        start = time.monotonic()
        assert self.proc is not None
        while not _waits_in_open(self.proc.pid) and time.monotonic() - start < WAIT_S:
            time.sleep(0.01)
        assert _waits_in_open(self.proc.pid), self.log_tail()
        waited.append(time.monotonic() - start)
        raise FirmwareError(f"test: {path}'s write end is never opened")

    monkeypatch.setattr(QemuFirmware, "_open_fifo_writer", no_writer)
    fw = QemuFirmware(1, _options(tmp_path))
    try:
        with pytest.raises(FirmwareError, match="did not start"):
            fw.start()
    finally:
        fw.close()
    assert len(waited) == 3
    # Let out of its open, the guest ended QEMU itself (status 1) or QEMU took the SIGTERM (and exits 0): never the
    # SIGKILL that follows STOP_TIMEOUT_S of a QEMU holding its big lock in a blocking open.
    assert fw.proc is not None and fw.proc.returncode in (0, 1), fw.proc.returncode
    assert not any(path.exists() for path in (*fw.fifo_paths(), *fw.radio_fifo_paths()))


def test_a_radio_fifo_the_image_cannot_open_ends_the_start_with_its_message(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    command = QemuFirmware.command
    missing = tmp_path / "missing-radio-out.fifo"

    def missing_radio_out(self: QemuFirmware, ports: list[int]) -> list[str]:
        return [word.replace(str(self.radio_fifo_paths()[1]), str(missing)) for word in command(self, ports)]

    monkeypatch.setattr(QemuFirmware, "command", missing_radio_out)
    fw = QemuFirmware(2, _options(tmp_path))
    try:
        with pytest.raises(FirmwareError, match=f"robot 2 firmware exited with status 1: .*--radio-fifos OUT: "
                                                f"cannot open {missing}"):
            fw.start()
    finally:
        fw.close()
    assert fw.proc is not None and fw.proc.returncode == 1  # the image ended itself, nobody had to stop it


class _KillRobot2(Simulation):
    """Ends robot 2's QEMU by its PID (SIGKILL, behind the HIL's back) once 0.5 s are simulated."""

    def _after_tick(self, t_next: float) -> None:
        if abs(t_next - 0.5) < 1e-9:
            pid = self._robots[1].fw.pid
            assert pid is not None
            os.kill(pid, signal.SIGKILL)


def test_a_qemu_dying_mid_run_ends_the_run_naming_its_robot(tmp_path: Path) -> None:
    _options(tmp_path)  # the image is there
    sim = _KillRobot2(load_scenario("fig6_escort"), RunOptions(seed=1, firmware="qemu", out_dir=tmp_path / "out",
                                                               workdir=tmp_path / "work", duration_s=2.0,
                                                               step_timeout_s=WAIT_S))
    with pytest.raises(FirmwareError, match="robot 2"):
        sim.run()
    assert not list((tmp_path / "work").glob("*.fifo"))
