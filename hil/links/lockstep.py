"""The HIL's end of the robots' lockstep links: CS_HIL_SENSORS out, CS_HIL_ACTUATORS in (protocol/README.md,
"HIL lockstep totals").

The framing runs in the HIL's native core (hil/native/lockstep.c) on the firmware's own MAVLink codec
(firmware/core/mav_codec.c over the mavgen-generated dialect): the bytes are those the firmware parses and produces,
and tests/hil/test_lockstep.py checks them against pymavlink's. The link is unsigned and point to point.
``LockstepLinks`` writes every robot's sensor message and waits for every answer in one call each, so a tick costs two
calls into C however many robots there are.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from hil import native
from station.constants import ERRORS, HIL_NATIVE, POSITIONING_COMPONENT_ID, POSITIONING_SYSTEM_ID

HIL_SYSTEM_ID = POSITIONING_SYSTEM_ID  # the HIL and the positioning system speak as one system
HIL_COMPONENT_ID = POSITIONING_COMPONENT_ID
MAX_ROBOTS = HIL_NATIVE.lockstep_max_robots  # HIL_MAX_ROBOTS: every robot one velocity broadcast commands (32)
SAMPLE_FIELDS = 10        # HIL_SAMPLE_FIELDS: the layout of SensorSample.row
ACTUATOR_FIELDS = 6       # HIL_ACTUATOR_FIELDS: the layout of Actuators.from_row
MAX_FRAME_BYTES = 280

# The native core's answers: the firmware's error codes (protocol/constants.toml [errors]).
HIL_ERR_ARGUMENT = ERRORS["ARGUMENT"].code
HIL_ERR_TIMEOUT = ERRORS["TIMEOUT"].code
HIL_ERR_CLOSED = ERRORS["CLOSED"].code
HIL_ERR_IO = ERRORS["IO"].code
HIL_ERR_PROTOCOL = ERRORS["PROTOCOL"].code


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

    def row(self) -> list[float]:
        """The message as the native core's sample row (SAMPLE_FIELDS numbers, in field order)."""
        return [float(self.sim_time_us), float(self.encoder_left_counts), float(self.encoder_right_counts),
                self.gyro_z_radps, self.compass_heading_rad, self.uwb_x_m, self.uwb_y_m, float(self.uwb_valid),
                float(self.radio_rx_bytes_total), float(self.can_rx_frames_total)]


@dataclass(frozen=True)
class Actuators:
    """One decoded CS_HIL_ACTUATORS message."""

    sim_time_us: int
    left_duty: float
    right_duty: float
    status: int
    radio_tx_bytes_total: int
    can_tx_frames_total: int

    @classmethod
    def from_row(cls, row: np.ndarray) -> Actuators:
        """From one answer row of the native core (ACTUATOR_FIELDS numbers)."""
        t, left, right, status, radio, can = row.tolist()
        return cls(int(t), left, right, int(status), int(radio), int(can))


_REASONS = {HIL_ERR_ARGUMENT: "bad argument", HIL_ERR_TIMEOUT: "timed out", HIL_ERR_CLOSED: "closed by the firmware",
            HIL_ERR_IO: "I/O error", HIL_ERR_PROTOCOL: "answer for another time"}


class LockstepError(RuntimeError):
    """A lockstep send or wait failed: ``robot`` (0-based index) and ``code`` (HIL_ERR_*) say where and how,
    ``reason`` in words."""

    def __init__(self, robot: int, code: int) -> None:
        self.robot = robot
        self.code = code
        self.reason = _REASONS.get(code, f"error {code}")
        super().__init__(f"robot index {robot}: {self.reason}")


class LockstepLinks:
    """Every robot's lockstep link (robot index 0..MAX_ROBOTS-1), each attached to non-blocking file descriptors the
    caller keeps owning: a connected stream socket's, or the two ends of a pair of FIFOs.

    ``samples`` (MAX_ROBOTS, SAMPLE_FIELDS) is what ``send`` writes: row i to robot i, field order as SensorSample;
    ``answers`` (MAX_ROBOTS, ACTUATOR_FIELDS) is what ``collect`` filled in: row i from robot i, field order as
    Actuators. Detached robots are skipped by both.
    """

    def __init__(self) -> None:
        self._lib = native.load()
        self._mem = ctypes.create_string_buffer(self._lib.hil_lockstep_sizeof())
        self._lib.hil_lockstep_init(self._mem)
        self.samples = np.zeros((MAX_ROBOTS, SAMPLE_FIELDS))
        self.answers = np.zeros((MAX_ROBOTS, ACTUATOR_FIELDS))
        self._samples_p = native.double_pointer(self.samples)
        self._answers_p = native.double_pointer(self.answers)
        self._failed = ctypes.c_int(-1)
        self._failed_p = ctypes.pointer(self._failed)

    def _index(self, index: int) -> int:
        if not 0 <= index < MAX_ROBOTS:
            raise ValueError(f"robot index must be in [0, {MAX_ROBOTS}), got {index}")
        return index

    def attach(self, index: int, fd: int, write_fd: int | None = None) -> None:
        """Connect robot ``index`` to ``fd`` (and ``write_fd`` for the sensor messages when it is another descriptor)
        with a fresh sequence number and parser (a new firmware process)."""
        out = fd if write_fd is None else write_fd
        if self._lib.hil_lockstep_attach(self._mem, self._index(index), fd, out) != 0:
            raise ValueError(f"cannot attach robot index {index} to file descriptors {fd}, {out}")

    def detach(self, index: int) -> None:
        """Stop sending to and waiting for robot ``index`` (its firmware was stopped)."""
        self._lib.hil_lockstep_detach(self._mem, self._index(index))

    def encode(self, index: int, sample: SensorSample) -> bytes:
        """Robot ``index``'s next CS_HIL_SENSORS frame of ``sample``, without I/O (its sequence number advances)."""
        row = np.array(sample.row())
        out = ctypes.create_string_buffer(MAX_FRAME_BYTES)
        n = self._lib.hil_lockstep_encode(self._mem, self._index(index), native.double_pointer(row), out,
                                          MAX_FRAME_BYTES)
        if n <= 0:
            raise ValueError(f"cannot encode {sample}")
        return out.raw[:n]

    def feed(self, index: int, data: bytes, max_messages: int = 64) -> list[Actuators]:
        """Parse received bytes of robot ``index`` without I/O; the CS_HIL_ACTUATORS messages completed, in order."""
        rows = np.zeros((max_messages, ACTUATOR_FIELDS))
        n = self._lib.hil_lockstep_feed(self._mem, self._index(index), data, len(data), native.double_pointer(rows),
                                        max_messages)
        return [Actuators.from_row(rows[k]) for k in range(n)]

    def counters(self, index: int) -> dict[str, int]:
        """Robot ``index``'s skipped input: frames with a bad CRC, other messages, bytes outside any frame."""
        out = (ctypes.c_uint32 * 3)()
        self._lib.hil_lockstep_counters(self._mem, self._index(index), out)
        return {"crc_errors": out[0], "other_messages": out[1], "parse_errors": out[2]}

    def send(self, timeout_s: float) -> None:
        """Write row i of ``samples`` to every attached robot i; raises LockstepError (the robot, the code)."""
        rc = self._lib.hil_lockstep_send(self._mem, self._samples_p, _ms(timeout_s), self._failed_p)
        if rc != 0:
            raise LockstepError(self._failed.value, rc)

    def collect(self, sim_time_us: int, timeout_s: float) -> None:
        """Wait until every attached robot answered for ``sim_time_us`` (rows of ``answers``); raises LockstepError."""
        rc = self._lib.hil_lockstep_collect(self._mem, sim_time_us, _ms(timeout_s), self._answers_p, self._failed_p)
        if rc != 0:
            raise LockstepError(self._failed.value, rc)


def _ms(timeout_s: float) -> int:
    return max(0, min(int(timeout_s * 1000.0), 2**31 - 1))
