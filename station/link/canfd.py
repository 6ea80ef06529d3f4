"""A node's MAVLink byte stream over CAN FD: segmentation and per-source reassembly (same layout as the C code in
firmware/core/canfd_stream.c; protocol/README.md is the reference).

29-bit identifier: bits 28..26 priority (0 highest), 25..24 protocol = 1, bit 23 start (first frame of one
segment call, normally one MAVLink packet), 22..16 byte count 1..64, 15..8 source node id, 7..0 frame sequence.
Frames are padded with 0x00 to the next valid CAN FD length (0-8, 12, 16, 20, 24, 32, 48, 64).
"""

from __future__ import annotations

from dataclasses import dataclass, field

CAN_EFF_FLAG = 0x80000000
CANFD_BRS = 0x01
CANFD_FDF = 0x04
PROTOCOL_MAVLINK = 1
MAX_DATA = 64
# Sources a station-side receiver tracks: every node id the 8-bit field can hold, so no source (a robot of a cluster
# of any size, the positioning system, a rogue) ever shares or loses an entry. The firmware's table is small and
# fixed instead (canfd_stream.h), and it reassembles only the station's frames (link.h).
MAX_SOURCES = 256
MAX_PRIORITY = 7
_FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


def make_id(priority: int, start: bool, count: int, node_id: int, seq: int) -> int:
    """29-bit identifier (without CAN_EFF_FLAG) of one stream frame."""
    return (
        ((priority & 0x7) << 26)
        | (PROTOCOL_MAVLINK << 24)
        | ((1 << 23) if start else 0)
        | ((count & 0x7F) << 16)
        | ((node_id & 0xFF) << 8)
        | (seq & 0xFF)
    )


def fd_frame_time_s(data_length: int, nominal_bitrate: float, data_bitrate: float | None = None, *,
                    extended: bool = True, brs: bool = True) -> float:
    """Time on the bus in seconds of one CAN FD frame with data_length bytes (a valid FD length; bit stuffing not
    counted): the arbitration phase (36 bits with a 29-bit id, 17 with 11) and the end (ACK, EOF, intermission: 12
    bits) at the nominal rate; ESI, DLC, data, stuff count and CRC (17 bits up to 16 bytes, 21 above) at the data
    rate when BRS is set (and a data rate is given)."""
    arbitration = 36 if extended else 17
    data_phase = 1 + 4 + 8 * data_length + 4 + (17 if data_length <= 16 else 21) + 1
    rate = data_bitrate if (brs and data_bitrate) else nominal_bitrate
    return (arbitration + 12) / nominal_bitrate + data_phase / rate


def packet_frame_lengths(packet_bytes: int) -> list[int]:
    """The padded data lengths of the frames one packet of packet_bytes becomes (Segmenter's cut)."""
    return [fd_length(min(MAX_DATA, packet_bytes - offset)) for offset in range(0, packet_bytes, MAX_DATA)]


def fd_length(count: int) -> int:
    """Smallest valid CAN FD data length >= count (count <= 64)."""
    for length in _FD_LENGTHS:
        if length >= count:
            return length
    return MAX_DATA


@dataclass(frozen=True)
class StreamFrame:
    """One CAN FD frame: 29-bit id (no flag bit), padded data (len(data) is the frame length), FD flags."""

    arbitration_id: int
    data: bytes
    flags: int = CANFD_FDF | CANFD_BRS

    def to_canfd_bytes(self) -> bytes:
        """The 72-byte Linux struct canfd_frame (can_id little-endian with CAN_EFF_FLAG)."""
        can_id = (self.arbitration_id | CAN_EFF_FLAG).to_bytes(4, "little")
        return can_id + bytes([len(self.data), self.flags, 0, 0]) + self.data.ljust(MAX_DATA, b"\x00")


class Segmenter:
    """Cuts one node's byte stream into frames; the sequence number runs on across calls."""

    def __init__(self, node_id: int, first_seq: int = 0) -> None:
        if not 0 <= node_id <= 255:
            raise ValueError(f"CAN node id must be 0..255, got {node_id}")
        self.node_id = node_id
        self.next_seq = first_seq & 0xFF

    def segment(self, data: bytes, priority: int) -> list[StreamFrame]:
        """Frames for data (empty list for empty data); the first carries the start bit."""
        if not 0 <= priority <= MAX_PRIORITY:
            raise ValueError(f"CAN priority must be 0..{MAX_PRIORITY}, got {priority}")
        frames = []
        for offset in range(0, len(data), MAX_DATA):
            chunk = bytes(data[offset : offset + MAX_DATA])
            frame_id = make_id(priority, offset == 0, len(chunk), self.node_id, self.next_seq)
            frames.append(StreamFrame(frame_id, chunk.ljust(fd_length(len(chunk)), b"\x00")))
            self.next_seq = (self.next_seq + 1) & 0xFF
        return frames


@dataclass
class ReassemblyCounters:
    frames: int = 0
    foreign: int = 0
    malformed: int = 0
    lost: int = 0
    unsynced: int = 0
    sources_full: int = 0


@dataclass(frozen=True)
class Chunk:
    """Stream bytes of one accepted frame; restart: reset this source's parser first."""

    node_id: int
    restart: bool
    data: bytes


@dataclass
class _Source:
    synced: bool = False
    next_seq: int = 0


@dataclass
class Reassembler:
    """Per-source state (at most MAX_SOURCES sources), as cs_canfd_rx_accept; sources_full stays 0 with the
    default capacity (one entry per possible node id)."""

    counters: ReassemblyCounters = field(default_factory=ReassemblyCounters)
    capacity: int = MAX_SOURCES
    _sources: dict[int, _Source] = field(default_factory=dict)

    def accept(self, arbitration_id: int, is_extended_id: bool, data: bytes) -> Chunk | None:
        """Take one received frame; return its stream bytes, or None when it is ignored or dropped (counted)."""
        if not is_extended_id or (arbitration_id >> 24) & 0x3 != PROTOCOL_MAVLINK:
            self.counters.foreign += 1
            return None
        self.counters.frames += 1
        count = (arbitration_id >> 16) & 0x7F
        if count == 0 or count > len(data) or count > MAX_DATA:
            self.counters.malformed += 1
            return None
        node_id = (arbitration_id >> 8) & 0xFF
        seq = arbitration_id & 0xFF
        start = bool(arbitration_id & (1 << 23))
        source = self._sources.get(node_id)
        if source is None:
            if len(self._sources) >= self.capacity:
                self.counters.sources_full += 1
                return None
            source = self._sources[node_id] = _Source()
        if source.synced and seq != source.next_seq:
            self.counters.lost += (seq - source.next_seq) & 0xFF
            source.synced = False
        source.next_seq = (seq + 1) & 0xFF
        restart = False
        if not source.synced:
            if not start:
                self.counters.unsynced += 1
                return None
            source.synced = restart = True
        return Chunk(node_id, restart, bytes(data[:count]))
