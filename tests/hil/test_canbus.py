"""Tests of hil.links.canbus: relay through a running server, python-can clients, byte layout, malformed input, log."""

import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import can
import pytest

from hil.links.canbus import BusServer, candump_line, decode, encode, frame_time_s


@pytest.fixture
def short_dir():
    path = Path(tempfile.mkdtemp(prefix="csbus", dir="/tmp"))
    yield path
    shutil.rmtree(path, ignore_errors=True)

BITRATE = 200  # bit/s: slow enough that three frames sent one after another queue behind the first


def _raw_client(path: Path) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    sock.connect(str(path))
    sock.settimeout(2.0)
    return sock


def _wait_clients(server: BusServer, n: int) -> None:
    for _ in range(200):
        if server.counters.clients_connected >= n:
            return
        time.sleep(0.005)
    raise AssertionError(f"only {server.counters.clients_connected} of {n} clients connected")


def _canfd_frame_bytes(can_id: int, flags: int, data: bytes) -> bytes:
    """struct canfd_frame written out field by field, independent of hil.links.canbus.encode."""
    return can_id.to_bytes(4, "little") + bytes([len(data), flags, 0, 0]) + data + bytes(64 - len(data))


def test_two_python_can_clients_exchange_fd_frames(short_dir):
    path = str(short_dir / "bus.sock")
    with BusServer(path) as server:
        with can.Bus(interface="clusterspace", channel=path, fd=True) as a, \
                can.Bus(interface="clusterspace", channel=path, fd=True) as b:
            _wait_clients(server, 2)
            sent = can.Message(arbitration_id=0x1ABCDE, is_extended_id=True, is_fd=True, bitrate_switch=True,
                               data=bytes(range(48)))
            a.send(sent)
            got = b.recv(timeout=2.0)
            assert got is not None and got.equals(sent, timestamp_delta=None, check_channel=False)
            assert got.is_fd and got.bitrate_switch and got.dlc == 48
            b.send(can.Message(arbitration_id=0x123, is_extended_id=False, data=b"\x01\x02"))
            back = a.recv(timeout=2.0)
            assert back is not None
            assert (back.arbitration_id, back.is_fd, bytes(back.data)) == (0x123, False, b"\x01\x02")
            assert a.recv(timeout=0.05) is None  # a's own frame did not come back
        assert server.counters.frames_on_bus == 2 and server.counters.deliveries == 2


def test_relayed_frames_are_byte_identical_struct_canfd_frame(short_dir):
    path = str(short_dir / "bus.sock")
    with BusServer(path) as server, can.Bus(interface="clusterspace", channel=path, fd=True) as bus:
        listener = _raw_client(short_dir / "bus.sock")
        try:
            _wait_clients(server, 2)
            bus.send(can.Message(arbitration_id=0x12345678 & 0x1FFFFFFF, is_extended_id=True, is_fd=True,
                                 bitrate_switch=True, data=b"\xde\xad\xbe\xef"))
            raw = listener.recv(100)
            assert raw == _canfd_frame_bytes(0x12345678 | 0x80000000, 0x01 | 0x04, b"\xde\xad\xbe\xef")
            bus.send(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"\xaa"))
            raw = listener.recv(100)
            assert raw == struct.pack("<IBBBB8s", 0x7FF, 1, 0, 0, 0, b"\xaa")
        finally:
            listener.close()


def test_malformed_datagrams_are_dropped_and_counted_by_reason(short_dir):
    path = short_dir / "bus.sock"
    with BusServer(str(path)) as server:
        tx, rx = _raw_client(path), _raw_client(path)
        try:
            _wait_clients(server, 2)
            bad = [
                bytes(10),  # size
                bytes(80),  # size (oversize)
                _canfd_frame_bytes(0x80000001, 0x04, bytes(13)),  # len: 13 is no FD length
                _canfd_frame_bytes(0x80000001, 0x80, bytes(8)),  # flags
                _canfd_frame_bytes(0x20000001, 0x04, bytes(8)),  # error frame
                struct.pack("<IBBBB8s", 0x800, 1, 0, 0, 0, bytes(8)),  # 12-bit id without EFF
                struct.pack("<IBBBB8s", 0x100, 9, 0, 0, 0, bytes(8)),  # classic len 9
            ]
            for datagram in bad:
                tx.send(datagram)
            good = encode(0x42, b"ok", is_extended=False, is_fd=True)
            tx.send(good)
            assert rx.recv(100) == good  # only the valid frame came through
            assert server.counters.malformed == 7
            assert server.counters.malformed_by_reason == {"size": 2, "len": 2, "flags": 1, "error_frame": 1, "id": 1}
            assert server.counters.frames_on_bus == 1
        finally:
            tx.close()
            rx.close()


def test_candump_log_is_readable_by_python_can_and_matches_format(short_dir):
    path = str(short_dir / "bus.sock")
    log = short_dir / "can.log"
    with BusServer(path, log_path=str(log), clock=lambda: 1700000000.0) as server, \
            can.Bus(interface="clusterspace", channel=path) as a, can.Bus(interface="clusterspace", channel=path) as b:
        _wait_clients(server, 2)
        msgs = [can.Message(arbitration_id=0x12345678, is_fd=True, bitrate_switch=True, data=b"\xde\xad\xbe\xef"),
                can.Message(arbitration_id=0x123, is_extended_id=False, data=b"\x11\x22"),
                can.Message(arbitration_id=0x10, is_extended_id=False, is_remote_frame=True, dlc=4)]
        for m in msgs:
            a.send(m)
            assert b.recv(timeout=2.0) is not None
    lines = log.read_text().splitlines()
    assert lines[0] == "(1700000000.000000) vcan0 12345678##5DEADBEEF"  # BRS | FDF
    assert lines[1:] == ["(1700000000.000000) vcan0 123#1122", "(1700000000.000000) vcan0 010#R4"]
    parsed = list(can.CanutilsLogReader(str(log)))
    assert [(p.arbitration_id, p.is_fd, p.bitrate_switch, p.is_remote_frame, bytes(p.data or b"")) for p in parsed] == [
        (0x12345678, True, True, False, b"\xde\xad\xbe\xef"), (0x123, False, False, False, b"\x11\x22"),
        (0x10, False, False, True, b"")]


def test_with_bitrate_lowest_id_wins_arbitration_and_frames_take_their_bit_time(short_dir):
    path = short_dir / "bus.sock"
    with BusServer(str(path), bitrate=BITRATE) as server:  # a 1-byte classic frame takes 275 ms
        tx, rx = _raw_client(path), _raw_client(path)
        try:
            _wait_clients(server, 2)
            t0 = time.monotonic()
            tx.send(encode(0x700, b"\x00", is_extended=False, is_fd=False))
            for _ in range(1000):  # until 0x700 is on the bus (the server counts its bit time), bounded
                if server.counters.busy_s > 0.0:
                    break
                time.sleep(0.005)
            assert server.counters.busy_s > 0.0, "the bus server did not take the first frame (timed out)"
            for ident in (0x300, 0x100, 0x200):  # these queue behind it (for 275 ms) and arbitrate
                tx.send(encode(ident, b"\x00", is_extended=False, is_fd=False))
            order = [decode(rx.recv(100)).can_id for _ in range(4)]
            elapsed = time.monotonic() - t0
        finally:
            tx.close()
            rx.close()
    assert order == [0x700, 0x100, 0x200, 0x300]
    one = frame_time_s(decode(encode(0x1, b"\x00", is_extended=False, is_fd=False)), BITRATE)
    assert one == pytest.approx(0.275)
    assert elapsed >= 4 * one  # a lower bound only: the bus can never be faster than its bit time
    assert server.counters.busy_s == pytest.approx(4 * one)


def test_fd_bit_time_counts_data_phase_at_data_bitrate():
    frame = decode(encode(0x1, bytes(64), is_extended=True, is_fd=True, brs=True))
    expected = (36 + 12) / 500_000 + (1 + 4 + 512 + 4 + 21 + 1) / 2_000_000
    assert frame_time_s(frame, 500_000, 2_000_000) == pytest.approx(expected)
    slow = decode(encode(0x1, bytes(64), is_extended=True, is_fd=True, brs=False))
    assert frame_time_s(slow, 500_000, 2_000_000) == pytest.approx((36 + 12 + 543) / 500_000)


def test_candump_line_of_classic_frame_with_len8_dlc():
    raw = struct.pack("<IBBBB8s", 0x80000001, 8, 0, 0, 0xF, bytes(range(8)))
    assert candump_line(decode(raw), 1.5, "can0") == "(1.500000) can0 00000001#0001020304050607_F"


def test_server_refuses_a_live_path_and_replaces_a_stale_one(short_dir):
    path = short_dir / "bus.sock"
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    stale.bind(str(path))
    stale.close()  # the file stays, nobody listens
    with BusServer(str(path)):
        with pytest.raises(ValueError, match="another bus server"):
            BusServer(str(path)).open()
    assert not path.exists()
    (short_dir / "plain").write_text("x")
    with pytest.raises(ValueError, match="not a socket"):
        BusServer(str(short_dir / "plain")).open()
    with pytest.raises(ValueError, match="at most 107"):
        BusServer("/tmp/" + "x" * 120)
    with pytest.raises(ValueError, match="bitrate"):
        BusServer(str(path), bitrate=0)


def test_python_can_bus_without_server_raises_initialization_error(short_dir):
    with pytest.raises(can.CanInitializationError, match="no clusterspace CAN bus server"):
        can.Bus(interface="clusterspace", channel=str(short_dir / "missing.sock"))


def test_command_line_server_relays_and_logs_until_sigterm(short_dir):
    path, log = short_dir / "bus.sock", short_dir / "can.log"
    proc = subprocess.Popen([sys.executable, "-m", "hil.links.canbus", "serve", str(path), "--log", str(log),
                             "--duration", "30"], stdout=subprocess.PIPE, text=True)
    try:
        assert "serving" in proc.stdout.readline()
        with can.Bus(interface="clusterspace", channel=str(path)) as a, \
                can.Bus(interface="clusterspace", channel=str(path)) as b:
            time.sleep(0.1)
            a.send(can.Message(arbitration_id=0x1F, is_fd=True, data=b"\x01"))
            assert b.recv(timeout=2.0) is not None
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5.0)
    assert proc.returncode == 0
    assert "1 frames on the bus" in out
    assert log.read_text().split()[1:] == ["vcan0", "0000001F##401"]
    assert not path.exists()


def test_command_line_rejects_bad_arguments_without_traceback(short_dir):
    proc = subprocess.run([sys.executable, "-m", "hil.links.canbus", "serve", str(short_dir / "b.sock"), "--bitrate",
                           "-5"], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2 and "must be a whole number > 0" in proc.stderr and "Traceback" not in proc.stderr


def test_a_client_that_left_while_a_frame_was_relayed_to_it_is_dropped_once(short_dir):
    """A frame arrives, then the receiver hangs up: in one poll the relay to it fails (it is dropped) and its own
    hang-up event, now stale, must be skipped rather than crash the server's loop."""
    path = short_dir / "bus.sock"
    server = BusServer(str(path))
    server.open()  # polled by hand here: no background thread, so the order of events is fixed
    try:
        tx, rx = _raw_client(path), _raw_client(path)
        with tx:
            for _ in range(20):
                server.poll(0.01)
                if server.counters.clients_connected == 2:
                    break
            tx.send(encode(0x42, b"hi", is_extended=False, is_fd=True))
            rx.close()
            time.sleep(0.05)
            server.poll(0.1)  # raised ValueError (fd -1) before the fix
            server.poll(0.01)
            assert server.counters.clients_connected == 1 and server.counters.frames_on_bus == 1
    finally:
        server.close()
