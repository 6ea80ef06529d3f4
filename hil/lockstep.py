"""The HIL link's lockstep messages: CS_HIL_SENSORS out, CS_HIL_ACTUATORS in, through pymavlink.

The HIL link is unsigned and point to point (protocol/README.md, "HIL lockstep totals"). Encoding and framing are
pymavlink's own (the generated clusterspace dialect), so these are exactly the bytes any MAVLink tool produces.
"""

from __future__ import annotations

from dataclasses import dataclass

from station.link.codec import dialect

HIL_SYSTEM_ID = 250  # the HIL and the positioning system speak as system 250
HIL_COMPONENT_ID = 1
UINT32_MASK = 0xFFFFFFFF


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


def _int32(value: int) -> int:
    return (int(value) + 2**31) % 2**32 - 2**31


class SensorEncoder:
    """Encodes CS_HIL_SENSORS frames for one robot's HIL link (its own sequence numbers)."""

    def __init__(self, system_id: int = HIL_SYSTEM_ID, component_id: int = HIL_COMPONENT_ID) -> None:
        d = dialect()
        self._mav = d.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._message = d.MAVLink_cs_hil_sensors_message

    def encode(self, s: SensorSample) -> bytes:
        """The MAVLink 2 frame of ``s`` (32-bit counts wrap as the wire types do)."""
        msg = self._message(
            s.sim_time_us, _int32(s.encoder_left_counts), _int32(s.encoder_right_counts), s.gyro_z_radps,
            s.compass_heading_rad, s.uwb_x_m, s.uwb_y_m, s.uwb_valid, s.radio_rx_bytes_total & UINT32_MASK,
            s.can_rx_frames_total & UINT32_MASK)
        frame = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256  # pack() uses the sequence number; send() would advance it
        return frame


class LinkProtocolError(RuntimeError):
    """The firmware sent something on its HIL link that is not the expected lockstep message."""


class ActuatorParser:
    """Frames the bytes of one robot's HIL link into CS_HIL_ACTUATORS messages (pymavlink's parser).

    Frames with a bad CRC are counted in ``crc_errors``, other messages in ``other_messages``, bytes that belong to
    no frame in ``garbage_bytes``; all are skipped.
    """

    def __init__(self) -> None:
        d = dialect()
        self._mav = d.MAVLink(None)
        self._mav.robust_parsing = True  # damaged input becomes BAD_DATA messages, never an exception
        self._actuators_id = d.MAVLINK_MSG_ID_CS_HIL_ACTUATORS
        self.crc_errors = 0
        self.other_messages = 0
        self.garbage_bytes = 0

    def feed(self, data: bytes) -> list[Actuators]:
        """Add received bytes; return the complete actuator messages among them, in order."""
        out: list[Actuators] = []
        for msg in self._mav.parse_buffer(data) or ():
            if msg.get_type() == "BAD_DATA":
                if "CRC" in msg.reason:
                    self.crc_errors += 1
                else:
                    self.garbage_bytes += len(msg.data)
            elif msg.get_msgId() == self._actuators_id:
                out.append(Actuators(msg.sim_time_us, msg.left_duty, msg.right_duty, msg.status,
                                     msg.radio_tx_bytes_total, msg.can_tx_frames_total))
            else:
                self.other_messages += 1
        return out
