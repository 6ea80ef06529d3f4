"""The HIL's lockstep frames (native core, the firmware's codec) are byte-identical to pymavlink's, parse back from a
byte stream, and a wait for answers is bounded and says which robot failed."""

from __future__ import annotations

import socket
import time

import pytest

from hil.links.lockstep import (
    HIL_ERR_CLOSED,
    HIL_ERR_PROTOCOL,
    HIL_ERR_TIMEOUT,
    MAX_ROBOTS,
    Actuators,
    LockstepError,
    LockstepLinks,
    SensorSample,
)
from station.constants import MAX_COMMANDED_ROBOTS
from station.link.codec import dialect


def _pymavlink(system_id: int = 250, component_id: int = 1):
    return dialect().MAVLink(None, srcSystem=system_id, srcComponent=component_id)


def _wrap(value: int) -> int:
    return (value + 2**31) % 2**32 - 2**31


@pytest.mark.parametrize("sample", [
    SensorSample(123_450_000, -5, 19150 * 3, 0.01, -3.1, 1.25, -2.5, 1, 4096, 7),
    SensorSample(0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0),
    SensorSample(10_000, 2**31 + 5, -(2**31) - 3, 0.0, 0.0, 0.0, 0.0, 0, 2**32 + 1, 0),
])
def test_sensor_frames_equal_pymavlink_encoding_including_truncation_and_wraps(sample: SensorSample) -> None:
    links = LockstepLinks()
    mav = _pymavlink()
    for _ in range(3):  # sequence numbers advance the same way
        msg = dialect().MAVLink_cs_hil_sensors_message(
            sample.sim_time_us, _wrap(sample.encoder_left_counts), _wrap(sample.encoder_right_counts),
            sample.gyro_z_radps, sample.compass_heading_rad, sample.uwb_x_m, sample.uwb_y_m, sample.uwb_valid,
            sample.radio_rx_bytes_total % 2**32, sample.can_rx_frames_total)
        assert links.encode(2, sample) == bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256


def test_sequence_numbers_are_per_robot_and_restart_on_attach() -> None:
    links = LockstepLinks()
    sample = SensorSample(0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0)
    seqs = [links.encode(0, sample)[4], links.encode(0, sample)[4], links.encode(1, sample)[4]]
    a, b = socket.socketpair()
    with a, b:
        links.attach(0, a.fileno())
        seqs.append(links.encode(0, sample)[4])
    assert seqs == [0, 1, 0, 0]


def _actuator_frame(mav, t_us: int, left: float, right: float, status: int, radio: int, can: int) -> bytes:
    return bytes(dialect().MAVLink_cs_hil_actuators_message(t_us, left, right, status, radio, can).pack(mav))


def test_parser_reassembles_split_frames_and_skips_garbage_bad_crc_and_other_messages() -> None:
    mav = _pymavlink(1, 1)
    a = _actuator_frame(mav, 10_000, 0.5, -0.25, 16, 120, 0)
    b = _actuator_frame(mav, 20_000, 0.0, 0.0, 0, 0, 0)  # all-zero tail: truncated payload
    bad = bytearray(_actuator_frame(mav, 30_000, 1.0, 1.0, 0, 1, 0))
    bad[-1] ^= 0xFF
    other = bytes(dialect().MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3).pack(mav))
    stream = b"\x00\x11" + a + bytes(bad) + other + b
    links = LockstepLinks()
    got = []
    for i in range(0, len(stream), 7):
        got += links.feed(3, stream[i:i + 7])
    assert got == [Actuators(10_000, 0.5, -0.25, 16, 120, 0), Actuators(20_000, 0.0, 0.0, 0, 0, 0)]
    counters = links.counters(3)
    assert counters["crc_errors"] == 1 and counters["other_messages"] == 1
    assert links.counters(2) == {"crc_errors": 0, "other_messages": 0, "parse_errors": 0}


def test_send_and_collect_over_sockets_keep_early_bytes_for_the_next_step() -> None:
    """Robot 0 answers two steps in one write; the second answer waits, buffered, for its step."""
    pairs = [socket.socketpair() for _ in range(2)]
    try:
        links = LockstepLinks()
        for i, (ours, _) in enumerate(pairs):
            ours.setblocking(False)
            links.attach(i, ours.fileno())
        links.samples[0] = SensorSample(10_000, 1, 2, 0.1, 0.2, 0.0, 0.0, 0, 5, 0).row()
        links.samples[1] = SensorSample(10_000, 3, 4, 0.3, 0.4, 1.0, 2.0, 1, 6, 0).row()
        links.send(1.0)
        parsed = dialect().MAVLink(None)
        got = [parsed.parse_buffer(theirs.recv(4096)) for _, theirs in pairs]
        assert [m[0].encoder_left_counts for m in got] == [1, 3] and got[1][0].uwb_valid == 1
        mav = _pymavlink(1, 1)
        pairs[0][1].send(_actuator_frame(mav, 10_000, 0.5, 0.25, 2, 40, 0)
                         + _actuator_frame(mav, 20_000, -0.5, -0.25, 0, 80, 0))
        pairs[1][1].send(_actuator_frame(mav, 10_000, 1.0, 1.0, 0, 0, 0))
        links.collect(10_000, 1.0)
        assert links.answers[0].tolist() == [10_000, 0.5, 0.25, 2, 40, 0]
        assert links.answers[1].tolist() == [10_000, 1.0, 1.0, 0, 0, 0]
        links.detach(1)
        links.collect(20_000, 1.0)  # from the buffer, no read needed
        assert links.answers[0].tolist() == [20_000, -0.5, -0.25, 0, 80, 0]
    finally:
        for a, b in pairs:
            a.close()
            b.close()


def test_collect_names_the_robot_that_is_late_closed_or_answers_another_time() -> None:
    a, b = socket.socketpair()
    c, d = socket.socketpair()
    with a, b, c, d:
        links = LockstepLinks()
        for i, sock in enumerate((a, c)):
            sock.setblocking(False)
            links.attach(i, sock.fileno())
        mav = _pymavlink(1, 1)
        b.send(_actuator_frame(mav, 10_000, 0.0, 0.0, 0, 0, 0))
        start = time.monotonic()
        with pytest.raises(LockstepError) as late:
            links.collect(10_000, 0.2)
        assert (late.value.robot, late.value.code) == (1, HIL_ERR_TIMEOUT)
        assert 0.15 <= time.monotonic() - start < 5.0
        d.send(_actuator_frame(mav, 30_000, 0.0, 0.0, 0, 0, 0))
        with pytest.raises(LockstepError) as wrong:
            links.collect(20_000, 1.0)
        assert wrong.value.code == HIL_ERR_PROTOCOL
        b.close()
        with pytest.raises(LockstepError) as closed:
            links.collect(20_000, 1.0)
        assert (closed.value.robot, closed.value.code) == (0, HIL_ERR_CLOSED)


def test_bad_robot_index_is_a_value_error() -> None:
    links = LockstepLinks()
    with pytest.raises(ValueError, match="robot index"):
        links.detach(MAX_ROBOTS)
    with pytest.raises(ValueError, match="cannot attach"):
        links.attach(0, -1)


def test_every_robot_a_broadcast_commands_has_a_lockstep_link_in_the_native_core() -> None:
    """The Python rows and the C table have one size (HIL_MAX_ROBOTS = CS_MAX_COMMANDED_ROBOTS): the last robot's
    step goes out and its answer comes back in its own row."""
    assert MAX_ROBOTS == MAX_COMMANDED_ROBOTS == 32
    ours, theirs = socket.socketpair()
    with ours, theirs:
        ours.setblocking(False)
        links = LockstepLinks()
        last = MAX_ROBOTS - 1
        links.attach(last, ours.fileno())
        links.samples[last] = SensorSample(10_000, 7, 8, 0.0, 0.0, 0.0, 0.0, 0, 0, 0).row()
        links.send(1.0)
        assert dialect().MAVLink(None).parse_buffer(theirs.recv(4096))[0].encoder_right_counts == 8
        theirs.send(_actuator_frame(_pymavlink(32, 1), 10_000, 0.5, -0.5, 16, 0, 0))
        links.collect(10_000, 1.0)
        assert links.answers[last].tolist() == [10_000, 0.5, -0.5, 16, 0, 0]
        assert not links.answers[:last].any()


def test_a_missing_native_library_says_how_to_build_it(tmp_path) -> None:
    from hil import native

    with pytest.raises(native.NativeLibraryError, match="make firmware"):
        native.load(tmp_path / "libhilnative.so")
    (tmp_path / "libhilnative.so").write_bytes(b"not a shared object")
    with pytest.raises(native.NativeLibraryError, match="cannot load"):
        native.load(tmp_path / "libhilnative.so")
