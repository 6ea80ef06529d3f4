"""The station Link against every backend that runs here: TCP, UDP (mavutil), CAN FD (python-can virtual), and a
pty serial port. One back-to-back test class; each case builds its own pair and closes it."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from station.command_pack import decode_velocities, pack_velocity_commands
from station.link import LinkClosed, LinkError, LinkTimeout, open_link
from station.link.codec import Encoder, dialect

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def open_pair(kind: str, *, key_a=KEY, key_b=KEY, signing_b=True, tlog=None):
    """(station side a, robot side b); b speaks first (udpin/tcpin learn their peer from it)."""
    if kind == "tcp":
        port = free_port()
        a = open_link(f"tcpin:127.0.0.1:{port}", key=key_a, tlog=tlog)
        b = open_link(f"tcp:127.0.0.1:{port}", key=key_b, signing=signing_b, system_id=1, component_id=1)
    elif kind == "udp":
        port = free_port()
        a = open_link(f"udpin:127.0.0.1:{port}", key=key_a, tlog=tlog)
        b = open_link(f"udpout:127.0.0.1:{port}", key=key_b, signing=signing_b, system_id=1, component_id=1)
    else:
        channel = f"test_{uuid.uuid4().hex}"
        a = open_link(f"can:virtual:{channel}", key=key_a, tlog=tlog)
        b = open_link(f"can:virtual:{channel}", key=key_b, signing=signing_b, system_id=1, component_id=1)
    return a, b


def robot_state(seq: int):
    """A robot state numbered by its cmd_seq."""
    return dialect().MAVLink_cs_robot_state_message(1.5, -2.0, -9000, 2, seq)


def velocity_cmd(seq: int):
    [msg] = pack_velocity_commands(dialect(), 10 * seq, seq, [1, 2, 3], [(0.1, -0.1), (0.2, -0.2), (0.3, -0.3)])
    return msg


def recv_type(link, msg_type: str, timeout_s: float = 2.0):
    return link.wait_for(msg_type, timeout_s)


@pytest.mark.parametrize("kind", ["tcp", "udp", "can"])
class TestLinkBackToBack:
    def test_signed_messages_cross_both_ways_with_their_fields(self, kind):
        a, b = open_pair(kind)
        with a, b:
            b.send(robot_state(1000))
            got = recv_type(a, "CS_ROBOT_STATE")
            assert (got.cmd_seq, got.x_m, got.heading_cdeg, got.status) == (1000, 1.5, -9000, 2)
            assert got.get_srcSystem() == 1
            a.send(velocity_cmd(5))
            cmd = recv_type(b, "CS_VELOCITY_BROADCAST")
            assert cmd.seq == 5 and cmd.robot_mask == 0b111
            assert decode_velocities(cmd) == {1: pytest.approx((0.1, -0.1)), 2: pytest.approx((0.2, -0.2)),
                                              3: pytest.approx((0.3, -0.3))}
            assert a.counters.rx_accepted == 1 and a.counters.sent_packets == 1

    def test_unsigned_sender_is_refused_except_for_heartbeat(self, kind):
        a, b = open_pair(kind, signing_b=False)
        with a, b:
            b.send(robot_state(1))
            b.send(dialect().MAVLink_heartbeat_message(10, 8, 0, 0, 4, 3))
            assert recv_type(a, "HEARTBEAT").type == 10
            assert a.recv(0.2) is None
            assert a.counters.rx_unsigned_rejected == 1
            assert a.counters.rx_accepted == 1

    def test_wrong_key_is_counted_as_bad_signature(self, kind):
        a, b = open_pair(kind, key_b=OTHER_KEY)
        with a, b:
            b.send(robot_state(1))
            b.send(robot_state(2))
            deadline = time.monotonic() + 2.0
            while a.counters.rx_bad_signature < 2 and time.monotonic() < deadline:
                assert a.recv(0.05) is None
            assert a.counters.rx_bad_signature == 2 and a.counters.rx_accepted == 0

    def test_replayed_packet_is_refused_and_counted(self, kind):
        a, b = open_pair(kind)
        with a, b:
            packet = Encoder(1, 1, key=KEY).encode(robot_state(3), timestamp_10us=123456)
            b.send_packet(packet, dialect().MAVLINK_MSG_ID_CS_ROBOT_STATE)
            assert recv_type(a, "CS_ROBOT_STATE").cmd_seq == 3
            b.send_packet(packet, dialect().MAVLINK_MSG_ID_CS_ROBOT_STATE)
            b.send(robot_state(4))  # a fresh packet still gets through
            assert recv_type(a, "CS_ROBOT_STATE").cmd_seq == 4
            assert a.counters.rx_replayed == 1

    def test_recv_is_bounded_close_is_idempotent_and_closed_links_refuse_work(self, kind):
        a, b = open_pair(kind)
        start = time.monotonic()
        assert a.recv(0.1) is None
        assert time.monotonic() - start < 1.0
        with pytest.raises(LinkTimeout):
            a.wait_for("CS_OBSTACLE", 0.1)
        with pytest.raises(ValueError):
            a.recv(-1.0)
        b.close()
        b.close()
        a.close()
        a.close()
        with pytest.raises(LinkClosed):
            a.recv(0.0)
        with pytest.raises(LinkClosed):
            b.send(robot_state(1))

    def test_tlog_is_readable_by_mavlogdump_with_the_dialect(self, kind, tmp_path):
        tlog = tmp_path / "station.tlog"
        a, b = open_pair(kind, tlog=tlog)
        with a, b:
            b.send(robot_state(77))
            recv_type(a, "CS_ROBOT_STATE")
            a.send(velocity_cmd(9))
        mavlogdump = Path(sys.executable).with_name("mavlogdump.py")
        run = subprocess.run([sys.executable, str(mavlogdump), "--dialect", "clusterspace", str(tlog)],
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stderr
        assert "CS_ROBOT_STATE" in run.stdout and "cmd_seq : 77" in run.stdout
        assert "CS_VELOCITY_BROADCAST" in run.stdout


def test_serial_backend_over_a_pty_sends_and_receives_signed_packets():
    master, slave = os.openpty()
    try:
        link = open_link(os.ttyname(slave), key=KEY, baud=57600)
        with link:
            link.send(velocity_cmd(1))
            data = b""
            deadline = time.monotonic() + 2.0
            while len(data) < 20 and time.monotonic() < deadline:
                data += os.read(master, 512)
            assert data[0] == 0xFD and data[2] & 0x01  # MAVLink 2, signed
            os.write(master, Encoder(1, 1, key=KEY).encode(robot_state(42)))
            assert recv_type(link, "CS_ROBOT_STATE").cmd_seq == 42
    finally:
        os.close(master)
        os.close(slave)


def test_open_link_rejects_bad_arguments_with_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="signing is on by default"):
        open_link("udpin:127.0.0.1:0")
    with pytest.raises(ValueError, match="can:INTERFACE:CHANNEL"):
        open_link("can:virtual", key=KEY)
    with pytest.raises(ValueError, match="32 bytes"):
        open_link("can:virtual:x", key=b"short")
    with pytest.raises(ValueError, match="no such key file"):
        open_link("can:virtual:x", key_file=tmp_path / "absent.key")
    with pytest.raises(LinkError, match="cannot open CAN interface"):
        open_link("can:no_such_interface:x", key=KEY)
