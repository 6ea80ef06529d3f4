"""The real host firmware (sanitized build) under attack, as someone with a radio on its link would try it:

- a recording of a whole signed session (the opening that armed it, 2 s of velocity commands) replayed into a
  freshly booted robot with the station silent, paced as recorded, in one burst, or looped three times: the robot
  never arms and its motors never turn; every packet is counted (rx_old_session, then rx_replayed);
- one packet of every kind a receiver must drop (bad CRC, unsigned, wrongly signed, replayed, stale command,
  another boot's session, unknown message id, unknown incompatibility flags, impossible length): each shows in
  its own CS_LINK_STATUS counter, exactly once;
- a passive pymavlink reader (mavutil with the key, as MAVProxy's signing) verifies every packet the robot sends,
  before and after the session opens: the robot signs on MAVLink's epoch (the host clock, then the station's);
- CAN hold-and-release: a node wedges a frame with a wrong sequence number into each of 10 station commands (the
  robot drops the rest of the packet), keeps the frames and releases them 1 s later: all 10 complete with good
  signatures and all 10 are refused as stale; nothing moves.
"""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from station.command_pack import pack_velocity_commands
from station.constants import CAN_PRIORITY, STATION_COMPONENT_ID, STATION_SYSTEM_ID
from station.link.codec import Encoder
from tests.firmware import robot_binary_support as rb
from tests.firmware.qemu_support import stop_process

STATION_SYSID, STATION_COMPID = STATION_SYSTEM_ID, STATION_COMPONENT_ID


@pytest.fixture(scope="module", autouse=True)
def built() -> None:
    rb.build_robot()


def _velocity(d, seq: int, t_us: int):
    """A broadcast to an 8-robot cluster (71 bytes signed: two CAN FD frames) driving robots 1..3."""
    [msg] = pack_velocity_commands(d, t_us, seq, list(range(1, 9)), [(0.3, 0.1)] * 3 + [(0.2, 0.2)] * 5)
    return msg


def _record_a_session(tmp_path: Path, key_file: Path, key: bytes) -> list[tuple[int, bytes]]:
    """Robot 1's first life: the station opens its session (armed) and drives it for 2 s. Returns every station
    packet with the step it was sent at, as a radio listener recorded them."""
    recording: list[tuple[int, bytes]] = []
    with rb.robot(tmp_path, 1, key_file, hil=True) as r:
        st = rb.Station(key, r.radio)
        hil = rb.Hil(r.hil, st)
        hil.step()
        recording.append((1, st.open_session(1, hil.time_us)))
        for step in range(1, 200):
            if step % 5 == 0:
                recording.append((step, st.send(_velocity(st.dialect, step, hil.time_us))))
            act, _ = hil.step()
        assert act.status & st.dialect.CS_ROBOT_STATUS_ARMED and act.left_duty > 0.05  # it drove
    return recording


@pytest.mark.parametrize("mode", ["paced", "burst", "looped"])
def test_a_recorded_session_replayed_after_a_reboot_moves_nothing(tmp_path: Path, mode: str) -> None:
    key_file, key = rb.make_key(tmp_path)
    recording = _record_a_session(tmp_path, key_file, key)
    loops = 3 if mode == "looped" else 1
    schedule = [(0, p) for _, p in recording] if mode == "burst" else [
        (loop * 200 + step, p) for loop in range(loops) for step, p in recording]
    with rb.robot(tmp_path, 1, key_file, hil=True) as r:  # the reboot: a new process, a new boot nonce
        st = rb.Station(key, r.radio)
        d = st.dialect
        hil = rb.Hil(r.hil, st)
        states, statuses = [], []
        for step in range(loops * 200 + 20):
            for _, packet in [s for s in schedule if s[0] == step]:
                st.resend(packet)
            act, msgs = hil.step()
            assert act.left_duty == 0.0 and act.right_duty == 0.0, (mode, step)
            assert not act.status & d.CS_ROBOT_STATUS_ARMED, (mode, step)
            states += [m for m in msgs if m.get_type() == "CS_ROBOT_STATE"]
            statuses += [m for m in msgs if m.get_type() == "CS_LINK_STATUS"]
        assert hil.left_counts == 0.0 and hil.right_counts == 0.0  # the wheels never turned
        assert all(s.cmd_seq == 0 for s in states)
    last = statuses[-1]
    assert last.session_time_us == 0  # no session was opened
    assert last.rx_old_session == len(recording)  # each packet of the first pass: no session of this boot
    assert last.rx_replayed == (loops - 1) * len(recording)  # the later passes: replays of those
    assert last.rx_bad_signature == 0 and last.rx_crc_errors == 0


def test_every_kind_of_drop_shows_in_its_own_counter_exactly_once(tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    with rb.robot(tmp_path, 2, key_file, hil=True) as r:
        st = rb.Station(key, r.radio)
        d = st.dialect
        hil = rb.Hil(r.hil, st)
        hil.step()
        st.open_session(2, 10_000_000 + hil.time_us)  # the station's clock reads 10 s ahead of the robot's
        hil.step()
        good = st.send(_velocity(d, 1, 10_000_000 + hil.time_us))
        hil.step()
        before = _last_status(hil)
        damaged = bytearray(st.signed.encode(_velocity(d, 2, 10_000_000 + hil.time_us)))
        damaged[14] ^= 0x40
        st.resend(bytes(damaged))                                                  # rx_crc_errors
        st.send(_velocity(d, 3, 10_000_000 + hil.time_us), st.unsigned)           # rx_unsigned
        st.send(_velocity(d, 4, 10_000_000 + hil.time_us), st.wrong)              # rx_bad_signature
        st.resend(good)                                                            # rx_replayed
        st.send(_velocity(d, 5, 9_000_000))                                        # rx_stale: 1 s old
        st.send(d.MAVLink_cs_session_open_message(0, st.boot_nonces[2] ^ 1, 2, 1))  # rx_old_session
        st.resend(bytes([0xFD, 9, 0, 0, 0, 7, 7, 0x55, 0x55, 0x55]))               # rx_unknown_msgid
        st.resend(bytes([0xFD, 9, 0x80, 0, 0, 7, 7, 0, 0, 0]))                     # rx_bad_flags
        st.resend(bytes([0xFD, 200, 0, 0, 0, 7, 7, 0, 0, 0]))                      # rx_bad_length (HEARTBEAT: 9)
        for _ in range(101):  # a CS_LINK_STATUS a second
            hil.step()
        after = _last_status(hil)
    counters = ("rx_crc_errors", "rx_unsigned", "rx_bad_signature", "rx_replayed", "rx_stale", "rx_old_session",
                "rx_unknown_msgid", "rx_bad_flags", "rx_bad_length")
    assert {c: getattr(after, c) - getattr(before, c) for c in counters} == dict.fromkeys(counters, 1)
    assert after.rx_can_gaps == 0 and after.rx_streams_full == 0


def _last_status(hil: rb.Hil):
    """Steps until the robot's next CS_LINK_STATUS (at most 1.1 s) and returns it."""
    for _ in range(110):
        _, msgs = hil.step()
        statuses = [m for m in msgs if m.get_type() == "CS_LINK_STATUS"]
        if statuses:
            return statuses[-1]
    raise AssertionError("no CS_LINK_STATUS within 1.1 s")


def test_a_passive_pymavlink_reader_with_the_key_verifies_every_robot_packet(tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    port = _free_udp_port()
    reader = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="clusterspace")
    reader.setup_signing(key, sign_outgoing=False)  # what MAVProxy's `signing key` does
    tap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        with rb.robot(tmp_path, 2, key_file, hil=False) as r:  # the wall clock: signs on the host's MAVLink time
            st = rb.Station(key, r.radio)
            st.signed = Encoder(STATION_SYSID, STATION_COMPID, key=key)  # a station on the wall clock too
            got = _forward(st, tap, port, lambda ms: 2 in st.boot_nonces)
            st.open_session(2, int(time.monotonic() * 1e6), arm=False)
            got += _forward(st, tap, port, lambda ms: sum(m.get_type() == "HEARTBEAT" for m in ms) >= 2)
        heard = _read_all(reader)
    finally:
        tap.close()
        reader.close()
    kinds = {m.get_type() for m in got}
    assert {"HEARTBEAT", "CS_ROBOT_STATE", "CS_LINK_STATUS", "COMMAND_ACK"} <= kinds
    assert [m.get_type() for m in heard if m.get_type() != "BAD_DATA"] == [m.get_type() for m in got]
    assert reader.mav.signing.badsig_count == 0 and reader.mav.signing.goodsig_count == len(got)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _forward(st: rb.Station, tap: socket.socket, port: int, predicate) -> list:
    """Reads the robot's radio until predicate(messages) (at most 5 s), passing every byte on to the reader."""
    got: list = []
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and not predicate(got):
        st.sock.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            chunk = st.sock.recv(4096)
        except TimeoutError:
            break
        tap.sendto(chunk, ("127.0.0.1", port))
        got += st.decode(chunk)
    return got


def _read_all(reader) -> list:
    out = []
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        msg = reader.recv_match(blocking=True, timeout=0.2)
        if msg is None:
            break
        out.append(msg)
    return out


class _CanHil:
    """The HIL's end of a robot on CAN FD only (--can unix:PATH, no radio): the test is the bus. Each step sends
    the frames queued for the robot, then CS_HIL_SENSORS with their running total, reads CS_HIL_ACTUATORS and exactly
    the frames the robot says it wrote, and decodes the robot's messages (reassembled per source, verified)."""

    def __init__(self, hil: socket.socket, can: socket.socket, key: bytes) -> None:
        from hil.links.station_link import CanReceiver
        from station.link.codec import Parser, Verifier

        self.hil, self.can = hil, can
        self.verifier = Verifier(key)
        self.receiver = CanReceiver(self.verifier.key_for)
        self.hil_parser = Parser()
        self.d = rb.dialect()
        self.mav = self.d.MAVLink(None, srcSystem=rb.HIL_SYSID, srcComponent=1)
        self.time_us = 0
        self.frames_in = 0
        self.frames_out = 0
        self.queue: list[bytes] = []

    def step(self) -> tuple[object, list]:
        for raw in self.queue:
            self.can.send(raw)
            self.frames_in += 1
        self.queue.clear()
        sensors = self.d.MAVLink_cs_hil_sensors_message(self.time_us, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, self.frames_in)
        self.hil.sendall(sensors.pack(self.mav))
        act = None
        deadline = time.monotonic() + rb.IO_TIMEOUT_S
        while act is None and time.monotonic() < deadline:
            self.hil.settimeout(max(0.01, deadline - time.monotonic()))
            for m in self.hil_parser.feed(self.hil.recv(512)):
                if m.get_type() == "CS_HIL_ACTUATORS":
                    act = m
        assert act is not None and act.sim_time_us == self.time_us
        msgs: list = []
        self.can.settimeout(rb.IO_TIMEOUT_S)
        for _ in range(act.can_tx_frames_total - self.frames_out):
            msgs += [m for m in self.receiver.feed(self.can.recv(128)) if self.verifier.accept(m)]
        self.frames_out = act.can_tx_frames_total
        self.time_us += rb.STEP_US
        return act, msgs


def test_can_hold_and_release_of_the_stations_commands_is_refused_as_stale(tmp_path: Path) -> None:
    """A node interleaves a frame with a wrong sequence number between the two frames of each station command (the
    receiver drops the rest of the packet), keeps the frames and releases them 1 s later, the station silent."""
    import subprocess

    from station.link import canfd

    key_file, key = rb.make_key(tmp_path)
    hil_l = rb.listener()
    can_path = tmp_path / "can.sock"
    can_l = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    can_l.bind(str(can_path))
    can_l.listen(1)
    can_l.settimeout(rb.IO_TIMEOUT_S)
    args = [str(rb.ROBOT), "--id", "1", "--key-file", str(key_file), "--can", f"unix:{can_path}",
            "--hil", f"tcp:127.0.0.1:{hil_l.getsockname()[1]}", "--timeout-s", "5"]
    with (tmp_path / "robot.log").open("wb") as log:
        proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
    try:
        hil_sock, _ = hil_l.accept()
        can_sock, _ = can_l.accept()
        hil = _CanHil(hil_sock, can_sock, key)
        d = hil.d
        station = Encoder(STATION_SYSID, STATION_COMPID, key=key, clock_10us=lambda: 1_000_000 + hil.time_us // 10)
        segmenter = canfd.Segmenter(STATION_SYSID)

        def frames(msg) -> list[bytes]:
            packet = station.encode(msg)
            return [f.to_canfd_bytes() for f in segmenter.segment(packet, CAN_PRIORITY["COMMAND"])]

        _, msgs = hil.step()
        nonce = next(m.boot_nonce for m in msgs if m.get_type() == "CS_LINK_STATUS")
        hil.queue += frames(d.MAVLink_cs_session_open_message(hil.time_us, nonce, 1, 1))
        for step in range(100):  # the station drives for 1 s: accepted
            if step % 5 == 0:
                hil.queue += frames(_velocity(d, step, hil.time_us))
            act, _ = hil.step()
        assert act.left_duty > 0.05 and act.status & d.CS_ROBOT_STATUS_ARMED
        held: list[bytes] = []
        for k in range(10):  # the next 10 commands: held
            first, second = frames(_velocity(d, 1000 + k, hil.time_us))
            seq = int.from_bytes(second[:4], "little") & 0xFF
            wedge = canfd.StreamFrame(canfd.make_id(CAN_PRIORITY["COMMAND"], False, 1, STATION_SYSID, seq + 7), b"\0")
            hil.queue += [first, wedge.to_canfd_bytes(), second]
            held += [first, second]
            for _ in range(5):
                hil.step()
        for _ in range(100):  # 1 s, the station silent: the watchdog stopped the robot
            act, _ = hil.step()
        assert act.left_duty == 0.0 and act.status & d.CS_ROBOT_STATUS_FAILSAFE
        hil.queue += held  # released, in order: each packet completes with a good signature
        states, statuses = [], []
        for _ in range(110):
            act, msgs = hil.step()
            assert act.left_duty == 0.0 and act.right_duty == 0.0  # nothing moves
            states += [m for m in msgs if m.get_type() == "CS_ROBOT_STATE"]
            statuses += [m for m in msgs if m.get_type() == "CS_LINK_STATUS"]
        assert all(s.cmd_seq == 95 for s in states)  # the last command before the hold
        assert statuses[-1].rx_stale == 10 and statuses[-1].rx_can_gaps >= 10
    finally:
        stop_process(proc)  # by its PID
        hil_l.close()
        can_l.close()
