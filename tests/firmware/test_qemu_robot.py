"""build/arm/robot.elf in QEMU (mps2-an386): UART0 = radio, UART1 = HIL link, both as TCP serial ports on loopback,
or the HIL link on two FIFOs through semihosting (--hil-fifos IN OUT), and the radio too (--radio-fifos IN OUT).
The test plays the HIL (lockstep steps) and the station (signed MAVLink): HEARTBEAT, the parameter list, arming,
a signed command that moves the motors, and the CPU load from the port's cycle meter in telemetry; over the FIFOs,
lockstep with arming (and the parameter list over the radio FIFOs), and exit status 1 when a FIFO cannot be opened,
the HIL closes it or a write fails."""

from __future__ import annotations

import errno
import os
import select
import time
from pathlib import Path
from typing import Any

import pytest

from station.command_pack import pack_velocity_commands
from station.link.codec import dialect
from tests.firmware import qemu_support as q
from tests.firmware import robot_binary_support as rb

pytestmark = pytest.mark.slow  # real firmware runs, QEMU or real time: left out of make test-fast


@pytest.fixture(scope="module")
def robot_image() -> Path:
    q.build_images()
    return q.ROBOT_ELF


def _arm_and_list_params(st: Any, hil: Any, robot_id: int, steps: int, qemu: Any) -> tuple[Any, list[Any]]:
    """Open robot_id's session (armed: it quotes the boot nonce of the first tick's CS_LINK_STATUS) and ask it for
    its parameters, run ``steps`` lockstep steps in all (robot k's first heartbeat comes (k - 1) x 13 steps after
    boot: each robot sends in its own phase); the last answer and every message. Checks that it sent heartbeats,
    acknowledged the arming and is armed."""
    d = st.dialect
    act, got = hil.step()
    assert robot_id in st.boot_nonces, qemu.log()  # the image drew a nonce (host entropy through semihosting)
    st.open_session(robot_id, hil.time_us)
    st.send(d.MAVLink_param_request_list_message(robot_id, 1))
    for _ in range(steps - 1):
        act, msgs = hil.step()
        got += msgs
    kinds = [m.get_type() for m in got]
    assert "HEARTBEAT" in kinds and "COMMAND_ACK" in kinds, qemu.log()
    assert act.status & d.CS_ROBOT_STATUS_ARMED
    return act, got


def test_robot_image_runs_lockstep_answers_params_and_drives_on_signed_commands(
        robot_image: Path, tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    expected = rb.firmware_params()
    with q.serial_qemu(robot_image, 2, tmp_path, append=f"--id 2 --key-file {key_file}") as qemu:
        radio, hil_sock = qemu.uarts
        st = rb.Station(key, radio)
        d = st.dialect
        hil = rb.Hil(hil_sock, st)
        act, got = _arm_and_list_params(st, hil, 2, 20, qemu)  # robot 2's heartbeat phase: tick 13
        values = {m.param_id: m.param_value for m in got if m.get_type() == "PARAM_VALUE"}
        assert set(values) == set(expected)
        for i in range(40):
            if i % 5 == 0:
                st.send(*pack_velocity_commands(d, hil.time_us, i, [1, 2, 3], [(0.0, 0.0), (0.3, 0.0), (0.0, 0.0)]))
            act, msgs = hil.step()
            got += msgs
        assert act.left_duty > 0.05 and act.right_duty > 0.05
        assert not act.status & d.CS_ROBOT_STATUS_FAILSAFE
        states = [m for m in got if m.get_type() == "CS_ROBOT_STATE"]
        assert len(states) == 6  # TELEM_HZ 10 (default) over 60 steps of 10 ms
        statuses = [m for m in got if m.get_type() == "CS_LINK_STATUS"]
        assert statuses and 0 < statuses[-1].cpu_load < 1000, [m.cpu_load for m in statuses]


def test_robot_image_without_options_says_what_is_missing(robot_image: Path) -> None:
    result = q.run_image(robot_image, timeout_s=30.0)
    assert result.returncode == 2
    assert "--id N is required" in result.stdout + result.stderr


class FifoLink:
    """The HIL's ends of the image's --hil-fifos pair, with the socket calls rb.Hil uses (sendall, settimeout,
    recv); every wait bounded by the timeout."""

    def __init__(self, read_fd: int, write_fd: int) -> None:
        self.read_fd = read_fd
        self.write_fd = write_fd
        self.timeout_s = rb.IO_TIMEOUT_S

    def settimeout(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s

    def sendall(self, data: bytes) -> None:
        view = memoryview(data)
        deadline = time.monotonic() + rb.IO_TIMEOUT_S
        while view:
            _, ready, _ = select.select([], [self.write_fd], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                raise TimeoutError("the IN FIFO stays full")
            view = view[os.write(self.write_fd, view):]

    def recv(self, size: int) -> bytes:
        ready, _, _ = select.select([self.read_fd], [], [], self.timeout_s)
        if not ready:
            raise TimeoutError("nothing on the OUT FIFO")
        return os.read(self.read_fd, size)


def _open_fifo_writer(path: Path, qemu: q.SerialQemu) -> int:
    """IN's write end, once the image waits in its open of IN (ENXIO until then)."""
    deadline = time.monotonic() + q.CONNECT_TIMEOUT_S
    while time.monotonic() < deadline and qemu.proc.poll() is None:
        try:
            return os.open(path, os.O_WRONLY | os.O_NONBLOCK)
        except OSError as exc:
            if exc.errno != errno.ENXIO:
                raise
        time.sleep(0.01)
    raise AssertionError(f"the image did not open {path}: {qemu.log()}")


def test_robot_image_runs_lockstep_over_hil_fifos_and_exits_one_when_the_hil_closes_them(
        robot_image: Path, tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    fifo_in, fifo_out = tmp_path / "in.fifo", tmp_path / "out.fifo"
    os.mkfifo(fifo_in)
    os.mkfifo(fifo_out)
    read_fd = os.open(fifo_out, os.O_RDONLY | os.O_NONBLOCK)
    write_fd = -1
    try:
        with q.serial_qemu(robot_image, 1, tmp_path,
                           append=f"--id 2 --key-file {key_file} --hil-fifos {fifo_in} {fifo_out}") as qemu:
            write_fd = _open_fifo_writer(fifo_in, qemu)
            st = rb.Station(key, qemu.uarts[0])
            hil = rb.Hil(FifoLink(read_fd, write_fd), st)  # type: ignore[arg-type]
            act, _ = _arm_and_list_params(st, hil, 2, 20, qemu)
            assert "HIL lockstep on semihosting FIFOs" in qemu.log()
            os.close(write_fd)  # the HIL goes away: the image's blocking read of IN ends with end of file
            write_fd = -1
            assert qemu.proc.wait(timeout=q.STOP_TIMEOUT_S) == 1
            assert "HIL FIFO IN: end of file" in qemu.log()
    finally:
        for fd in (read_fd, write_fd):
            if fd >= 0:
                os.close(fd)


@pytest.mark.parametrize("case", ["missing OUT", "missing IN", "IN at its end"])
def test_robot_image_ends_with_status_one_when_a_hil_fifo_fails(robot_image: Path, tmp_path: Path,
                                                                  case: str) -> None:
    fifo_out = tmp_path / "out.fifo"
    fifo_in = tmp_path / "in"
    if case != "missing OUT":
        os.mkfifo(fifo_out)
    if case == "IN at its end":
        fifo_in.write_bytes(b"")  # a regular file: every read of it gives nothing, like a FIFO without a writer
    result = q.run_image(robot_image, f"--id 1 --insecure-unsigned --hil-fifos {fifo_in} {fifo_out}",
                         timeout_s=30.0)
    output = result.stdout + result.stderr
    assert result.returncode == 1, output
    expected = {"missing OUT": f"--hil-fifos OUT: cannot open {fifo_out}",
                "missing IN": f"--hil-fifos IN: cannot open {fifo_in}",
                "IN at its end": "HIL FIFO IN: end of file"}[case]
    assert expected in output


def test_robot_image_runs_lockstep_with_the_radio_on_fifos_too_and_exits_one_when_the_hil_closes_radio_in(
        robot_image: Path, tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    paths = {name: tmp_path / f"{name}.fifo" for name in ("hil-in", "hil-out", "radio-in", "radio-out")}
    for path in paths.values():
        os.mkfifo(path)
    fds = {"hil-out": os.open(paths["hil-out"], os.O_RDONLY | os.O_NONBLOCK),
           "radio-out": os.open(paths["radio-out"], os.O_RDONLY | os.O_NONBLOCK)}
    append = (f"--id 3 --key-file {key_file} --hil-fifos {paths['hil-in']} {paths['hil-out']} "
              f"--radio-fifos {paths['radio-in']} {paths['radio-out']}")
    try:
        with q.serial_qemu(robot_image, 1, tmp_path, append=append) as qemu:
            fds["hil-in"] = _open_fifo_writer(paths["hil-in"], qemu)  # the image opens the HIL's IN first
            fds["radio-in"] = _open_fifo_writer(paths["radio-in"], qemu)
            st = rb.Station(key, FifoLink(fds["radio-out"], fds["radio-in"]))  # type: ignore[arg-type]
            hil = rb.Hil(FifoLink(fds["hil-out"], fds["hil-in"]), st)  # type: ignore[arg-type]
            _, got = _arm_and_list_params(st, hil, 3, 30, qemu)  # robot 3: first heartbeat at tick 26
            assert {m.param_id for m in got if m.get_type() == "PARAM_VALUE"} == set(rb.firmware_params())
            assert hil.robot_radio_total > 64 * 4  # several reads of the radio's IN per step, many packets out
            assert "HIL lockstep on semihosting FIFOs, signed radio on semihosting FIFOs" in qemu.log()
            qemu.uarts[0].settimeout(0.1)
            with pytest.raises(TimeoutError):
                qemu.uarts[0].recv(1)  # nothing on UART0
            os.close(fds.pop("radio-in"))  # the HIL goes away, then announces one radio byte more than it sent
            st.sent_bytes += 1
            with pytest.raises(AssertionError, match="robot closed the HIL link"):
                hil.step()
            assert qemu.proc.wait(timeout=q.STOP_TIMEOUT_S) == 1
            assert "radio FIFO IN: end of file" in qemu.log()
    finally:
        for fd in fds.values():
            os.close(fd)


def _sensor_messages(steps: int, radio_total: int) -> bytes:
    """steps CS_HIL_SENSORS, 10 ms apart, all with the same radio_rx_bytes_total, as the HIL packs them."""
    d = dialect()
    mav = d.MAVLink(None, srcSystem=rb.HIL_SYSID, srcComponent=1)
    return b"".join(d.MAVLink_cs_hil_sensors_message(k * rb.STEP_US, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, radio_total, 0)
                    .pack(mav) for k in range(steps))


@pytest.mark.parametrize("case", ["missing OUT", "missing IN", "IN at its end", "OUT write error"])
def test_robot_image_ends_with_status_one_when_a_radio_fifo_fails(robot_image: Path, tmp_path: Path,
                                                                   case: str) -> None:
    """The HIL pair as regular files (OUT takes the answers, IN holds the steps), the radio pair as the case needs:
    IN at its end is an empty file while a step wants 10 bytes; the write error is OUT on /dev/full."""
    hil_in, hil_out = tmp_path / "hil-in", tmp_path / "hil-out"
    hil_out.write_bytes(b"")
    hil_in.write_bytes(_sensor_messages(300, 10 if case == "IN at its end" else 0))
    radio_in = tmp_path / "radio-in"
    radio_out = Path("/dev/full") if case == "OUT write error" else tmp_path / "radio-out"
    if case != "missing OUT" and radio_out != Path("/dev/full"):
        radio_out.write_bytes(b"")
    if case != "missing IN":
        radio_in.write_bytes(b"")
    start = time.monotonic()
    result = q.run_image(robot_image, f"--id 1 --insecure-unsigned --hil-fifos {hil_in} {hil_out} "
                                      f"--radio-fifos {radio_in} {radio_out}", timeout_s=30.0)
    output = result.stdout + result.stderr
    assert result.returncode == 1, output
    expected = {"missing OUT": f"--radio-fifos OUT: cannot open {radio_out}",
                "missing IN": f"--radio-fifos IN: cannot open {radio_in}",
                "IN at its end": "radio FIFO IN: end of file",
                "OUT write error": "radio FIFO OUT: write error"}[case]
    assert expected in output
    assert time.monotonic() - start < 10.0
