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
MAX_SOURCES = 8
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
    """Per-source state (at most MAX_SOURCES sources), as cs_canfd_rx_accept."""

    counters: ReassemblyCounters = field(default_factory=ReassemblyCounters)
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
            if len(self._sources) >= MAX_SOURCES:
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
