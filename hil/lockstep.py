"""The HIL link's lockstep messages, framed by hand for speed: CS_HIL_SENSORS out, CS_HIL_ACTUATORS in.

The HIL link is unsigned and point to point (lockstep.md). These are ordinary MAVLink 2 frames of the generated
clusterspace dialect (layout, CRC extra and field order taken from it), built with ``struct`` and a C CRC
(fastcrc's CRC-16/MCRF4XX, which is MAVLink's X.25 checksum) instead of pymavlink's per-message objects: the HIL
sends 300 of them per simulated second. ``tests/hil/test_lockstep.py`` checks them against pymavlink byte for byte.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from fastcrc import crc16

from station.link.codec import dialect

MAVLINK2_STX = 0xFD
HEADER_LEN = 10
CRC_LEN = 2
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
HIL_SYSTEM_ID = 250  # the HIL and the positioning system speak as system 250
HIL_COMPONENT_ID = 1


def _crc(frame_wo_stx: bytes, crc_extra: int) -> int:
    return crc16.mcrf4xx(frame_wo_stx + bytes((crc_extra,)))


@dataclass(frozen=True)
class SensorSample:
    """One CS_HIL_SENSORS message's content (the lockstep totals included)."""

    sim_time_us: int
    encoder_left_counts: int
    encoder_right_counts: int
    gyro_z_radps: float
    compass_heading_rad: float
    uwb_x_m: float
    uwb_y_m: float
    uwb_valid: int
    radio_rx_bytes_total: int
    can_rx_frames_total: int


@dataclass(frozen=True)
class Actuators:
    """One decoded CS_HIL_ACTUATORS message."""

    sim_time_us: int
    left_duty: float
    right_duty: float
    status: int
    radio_tx_bytes_total: int
    can_tx_frames_total: int


class SensorEncoder:
    """Encodes CS_HIL_SENSORS frames for one robot's HIL link (its own sequence numbers)."""

    def __init__(self, system_id: int = HIL_SYSTEM_ID, component_id: int = HIL_COMPONENT_ID) -> None:
        cls = dialect().MAVLink_cs_hil_sensors_message
        self._payload = cls.unpacker
        self._crc_extra = cls.crc_extra
        self._msgid = cls.id.to_bytes(3, "little")
        self._sys = system_id
        self._comp = component_id
        self._seq = 0

    def encode(self, s: SensorSample) -> bytes:
        """The MAVLink 2 frame of ``s`` (payload trailing zeros truncated, as MAVLink 2 requires)."""
        payload = self._payload.pack(
            s.sim_time_us, _int32(s.encoder_left_counts), _int32(s.encoder_right_counts), s.gyro_z_radps,
            s.compass_heading_rad, s.uwb_x_m, s.uwb_y_m, s.uwb_valid, s.radio_rx_bytes_total & 0xFFFFFFFF,
            s.can_rx_frames_total & 0xFFFFFFFF).rstrip(b"\0") or b"\0"
        header = bytes((len(payload), 0, 0, self._seq, self._sys, self._comp)) + self._msgid
        self._seq = (self._seq + 1) & 0xFF
        body = header + payload
        return b"\xfd" + body + struct.pack("<H", _crc(body, self._crc_extra))


def _int32(value: int) -> int:
    return (int(value) + 2**31) % 2**32 - 2**31


class LinkProtocolError(RuntimeError):
    """The firmware sent something on its HIL link that is not the expected lockstep message."""


class ActuatorParser:
    """Frames the bytes of one robot's HIL link into CS_HIL_ACTUATORS messages.

    Frames with a bad CRC or of another message id are counted (``crc_errors``, ``other_messages``) and skipped.
    """

    def __init__(self) -> None:
        cls = dialect().MAVLink_cs_hil_actuators_message
        self._unpacker = cls.unpacker
        self._size = cls.unpacker.size
        self._crc_extra = cls.crc_extra
        self._msgid = cls.id
        self._buf = bytearray()
        self.crc_errors = 0
        self.other_messages = 0
        self.garbage_bytes = 0

    def feed(self, data: bytes) -> list[Actuators]:
        """Add received bytes; return the complete actuator messages among them, in order."""
        buf = self._buf
        buf += data
        out: list[Actuators] = []
        for _ in range(len(buf)):
            start = buf.find(b"\xfd")
            if start < 0:
                self.garbage_bytes += len(buf)
                buf.clear()
                break
            if start:
                self.garbage_bytes += start
                del buf[:start]
            if len(buf) < HEADER_LEN:
                break
            length = buf[1]
            total = HEADER_LEN + length + CRC_LEN + (SIGNATURE_LEN if buf[2] & IFLAG_SIGNED else 0)
            if len(buf) < total:
                break
            msgid = buf[7] | (buf[8] << 8) | (buf[9] << 16)
            if msgid != self._msgid:
                self.other_messages += 1
                del buf[:total]
                continue
            body = bytes(buf[1:HEADER_LEN + length])
            crc = buf[HEADER_LEN + length] | (buf[HEADER_LEN + length + 1] << 8)
            if _crc(body, self._crc_extra) != crc or length > self._size:
                self.crc_errors += 1
                del buf[:1]
                continue
            payload = body[HEADER_LEN - 1:] + bytes(self._size - length)
            out.append(Actuators(*self._unpacker.unpack(payload)))
            del buf[:total]
        return out
