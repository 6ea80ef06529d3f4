"""Linux CAN frame layouts, validation, bit time and candump formatting for the user-space CAN FD bus.

A datagram on the bus is exactly one Linux frame, little-endian as on x86 and ARM:

- ``struct canfd_frame`` (72 bytes): u32 can_id, u8 len, u8 flags, u8 __res0, u8 __res1, u8 data[64];
- ``struct can_frame`` (16 bytes): u32 can_id, u8 len, u8 __pad, u8 __res0, u8 len8_dlc, u8 data[8].

``can_id`` carries CAN_EFF_FLAG (29-bit id), CAN_RTR_FLAG (remote frame) and CAN_ERR_FLAG (error frame).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from station.link.canfd import fd_frame_time_s

CAN_EFF_FLAG = 0x80000000
CAN_RTR_FLAG = 0x40000000
CAN_ERR_FLAG = 0x20000000
CAN_SFF_MASK = 0x000007FF
CAN_EFF_MASK = 0x1FFFFFFF
CANFD_BRS = 0x01
CANFD_ESI = 0x02
CANFD_FDF = 0x04
CANFD_FLAGS_MASK = CANFD_BRS | CANFD_ESI | CANFD_FDF

CAN_MTU = 16
CANFD_MTU = 72
CAN_MAX_DLEN = 8
CANFD_MAX_DLEN = 64
CANFD_VALID_LENGTHS = frozenset((*range(9), 12, 16, 20, 24, 32, 48, 64))

_CANFD = struct.Struct("<IBBBB64s")
_CAN = struct.Struct("<IBBBB8s")


class MalformedFrameError(ValueError):
    """A datagram that is not a valid frame; ``reason`` is a short key for counters ("size", "len", ...)."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"malformed CAN datagram ({reason}): {detail}")
        self.reason = reason


@dataclass(frozen=True)
class Frame:
    """A decoded frame. ``can_id`` is the id without flags; ``raw`` is the datagram exactly as received."""

    can_id: int
    is_extended: bool
    is_fd: bool
    is_remote: bool
    flags: int
    data: bytes
    raw: bytes
    len8_dlc: int = 0

    @property
    def brs(self) -> bool:
        return bool(self.flags & CANFD_BRS)

    @property
    def esi(self) -> bool:
        return bool(self.flags & CANFD_ESI)

    def arbitration_key(self) -> tuple[int, int, int, int]:
        """Sort key of CAN arbitration: the lower key wins (base id, then IDE, extension, RTR; dominant = 0)."""
        if self.is_extended:
            return (self.can_id >> 18, 1, self.can_id & 0x3FFFF, int(self.is_remote))
        return (self.can_id, 0, 0, int(self.is_remote))


def decode(raw: bytes) -> Frame:
    """Decode and check one datagram; raise ``MalformedFrameError`` naming what is wrong.

    Rejected: a size other than 16 or 72; error frames; a standard id above 0x7FF; a classic length above 8; an FD
    length not in {0..8, 12, 16, 20, 24, 32, 48, 64}; FD flags other than BRS, ESI, FDF; a remote FD frame.
    """
    raw = bytes(raw)
    if len(raw) == CANFD_MTU:
        can_id, length, flags, _r0, _r1, payload = _CANFD.unpack(raw)
        is_fd, len8 = True, 0
    elif len(raw) == CAN_MTU:
        can_id, length, _pad, _r0, len8, payload = _CAN.unpack(raw)
        is_fd, flags = False, 0
    else:
        raise MalformedFrameError("size", f"{len(raw)} bytes, expected {CAN_MTU} (can_frame) or {CANFD_MTU} "
                                  "(canfd_frame)")
    if can_id & CAN_ERR_FLAG:
        raise MalformedFrameError("error_frame", "error frames are not relayed")
    extended = bool(can_id & CAN_EFF_FLAG)
    remote = bool(can_id & CAN_RTR_FLAG)
    ident = can_id & (CAN_EFF_MASK if extended else 0x1FFFFFFF)
    if not extended and ident > CAN_SFF_MASK:
        raise MalformedFrameError("id", f"standard id 0x{ident:X} above 0x7FF without CAN_EFF_FLAG")
    if is_fd:
        if length not in CANFD_VALID_LENGTHS:
            raise MalformedFrameError("len", f"CAN FD length {length} is not a valid DLC length")
        if flags & ~CANFD_FLAGS_MASK:
            raise MalformedFrameError("flags", f"unknown CAN FD flags 0x{flags:02X}")
        if remote:
            raise MalformedFrameError("rtr", "CAN FD has no remote frames")
    elif length > CAN_MAX_DLEN:
        raise MalformedFrameError("len", f"classic CAN length {length} above 8")
    return Frame(ident, extended, is_fd, remote, flags, b"" if remote else payload[:length], raw, len8)


def encode(can_id: int, data: bytes, *, is_extended: bool = True, is_fd: bool = True, brs: bool = False,
           esi: bool = False, is_remote: bool = False, remote_len: int = 0, fdf: bool = True) -> bytes:
    """Build one datagram: a 72-byte canfd_frame when ``is_fd`` (FDF set unless ``fdf`` is False), else a 16-byte
    can_frame (a remote frame carries ``remote_len`` as its length and no data). Raises ``MalformedFrameError`` for
    an id or length that does not fit."""
    limit = CAN_EFF_MASK if is_extended else CAN_SFF_MASK
    if not 0 <= can_id <= limit:
        raise MalformedFrameError("id", f"id 0x{can_id:X} out of range for a {'29' if is_extended else '11'}-bit id")
    raw_id = can_id | (CAN_EFF_FLAG if is_extended else 0) | (CAN_RTR_FLAG if is_remote else 0)
    data = bytes(data)
    if is_fd:
        if len(data) not in CANFD_VALID_LENGTHS:
            raise MalformedFrameError("len", f"CAN FD length {len(data)} is not a valid DLC length")
        flags = (CANFD_BRS if brs else 0) | (CANFD_ESI if esi else 0) | (CANFD_FDF if fdf else 0)
        raw = _CANFD.pack(raw_id, len(data), flags, 0, 0, data)
    else:
        if len(data) > CAN_MAX_DLEN:
            raise MalformedFrameError("len", f"classic CAN length {len(data)} above 8")
        if is_remote and (data or not 0 <= remote_len <= CAN_MAX_DLEN):
            raise MalformedFrameError("rtr", f"a remote frame has no data and a length 0..8, got {remote_len}")
        raw = _CAN.pack(raw_id, remote_len if is_remote else len(data), 0, 0, 0, data)
    decode(raw)
    return raw


def frame_time_s(frame: Frame, nominal_bitrate: int, data_bitrate: int | None = None) -> float:
    """Time on the bus in seconds of ``frame`` (bit stuffing not counted).

    Classic frames: 47 (11-bit id) or 67 (29-bit id) overhead bits plus 8 per data byte, all at ``nominal_bitrate``.
    FD frames: the arbitration phase (17 or 36 bits) and the end (ACK, EOF, intermission: 12 bits) at the nominal
    rate; ESI, DLC, data, stuff count and CRC (17 bits up to 16 bytes, 21 above) at ``data_bitrate`` when BRS is set.
    """
    if not frame.is_fd:
        bits = (67 if frame.is_extended else 47) + 8 * len(frame.data)
        return bits / nominal_bitrate
    return fd_frame_time_s(len(frame.data), nominal_bitrate, data_bitrate, extended=frame.is_extended, brs=frame.brs)


def candump_line(frame: Frame, timestamp_s: float, channel: str = "vcan0") -> str:
    """Format one frame as a ``candump -L`` log line, e.g. ``(1700000000.000000) vcan0 12345678##1DEADBEEF``."""
    ident = f"{frame.can_id:08X}" if frame.is_extended else f"{frame.can_id:03X}"
    if frame.is_fd:
        body = f"#{frame.flags & 0x0F:X}{frame.data.hex().upper()}"
    elif frame.is_remote:
        length = frame.raw[4]
        body = "R" + (f"{length:X}" if length else "")
    else:
        body = frame.data.hex().upper()
        if len(frame.data) == CAN_MAX_DLEN and frame.len8_dlc > CAN_MAX_DLEN:
            body += f"_{frame.len8_dlc:X}"
    return f"({timestamp_s:.6f}) {channel} {ident}#{body}"
