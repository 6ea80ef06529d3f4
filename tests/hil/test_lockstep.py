"""The lockstep messages are byte-identical to pymavlink's and parse back from a byte stream."""

from __future__ import annotations

import pytest

from hil.lockstep import ActuatorParser, Actuators, SensorEncoder, SensorSample
from station.link.codec import dialect


def _pymavlink(system_id: int = 250, component_id: int = 1):
    return dialect().MAVLink(None, srcSystem=system_id, srcComponent=component_id)


@pytest.mark.parametrize("sample", [
    SensorSample(123_450_000, -5, 19150 * 3, 0.01, -3.1, 1.25, -2.5, 1, 4096, 7),
    SensorSample(0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0),
    SensorSample(10_000, 2**31 + 5, -(2**31) - 3, 0.0, 0.0, 0.0, 0.0, 0, 2**32 + 1, 0),
])
def test_sensor_frames_equal_pymavlink_encoding_including_truncation_and_wraps(sample: SensorSample) -> None:
    enc = SensorEncoder()
    mav = _pymavlink()
    for _ in range(3):  # sequence numbers advance the same way
        ours = enc.encode(sample)
        wrap = lambda v: (v + 2**31) % 2**32 - 2**31  # noqa: E731
        msg = dialect().MAVLink_cs_hil_sensors_message(
            sample.sim_time_us, wrap(sample.encoder_left_counts), wrap(sample.encoder_right_counts),
            sample.gyro_z_radps, sample.compass_heading_rad, sample.uwb_x_m, sample.uwb_y_m, sample.uwb_valid,
            sample.radio_rx_bytes_total % 2**32, sample.can_rx_frames_total)
        assert ours == bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256


def _actuator_frame(mav, t_us: int, left: float, right: float, status: int, radio: int, can: int) -> bytes:
    return bytes(dialect().MAVLink_cs_hil_actuators_message(t_us, left, right, status, radio, can).pack(mav))


def test_actuator_parser_reassembles_split_frames_and_skips_garbage_bad_crc_and_other_messages() -> None:
    mav = _pymavlink(1, 1)
    a = _actuator_frame(mav, 10_000, 0.5, -0.25, 16, 120, 0)
    b = _actuator_frame(mav, 20_000, 0.0, 0.0, 0, 0, 0)  # all-zero tail: truncated payload
    bad = bytearray(_actuator_frame(mav, 30_000, 1.0, 1.0, 0, 1, 0))
    bad[-1] ^= 0xFF
    other = bytes(dialect().MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3).pack(mav))
    stream = b"\x00\x11" + a + bytes(bad) + other + b
    parser = ActuatorParser()
    got = []
    for i in range(0, len(stream), 7):
        got += parser.feed(stream[i:i + 7])
    assert got == [Actuators(10_000, 0.5, -0.25, 16, 120, 0), Actuators(20_000, 0.0, 0.0, 0, 0, 0)]
    assert parser.crc_errors == 1 and parser.other_messages == 1 and parser.garbage_bytes >= 2
