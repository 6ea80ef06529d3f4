"""Build the libFuzzer seed corpora and dictionary of firmware/fuzz/ from the shared vectors (protocol/vectors/*.json).

Usage: make_corpus.py --out build/fuzz/seeds VECTOR.json...

Writes OUT/radio/*, OUT/can/* and OUT/dispatch/* in the operation formats of fuzz_radio.c, fuzz_can.c and
fuzz_dispatch.c, plus OUT/mavlink.dict. The vector files must be given in the order
of build/generated/c/cs_vectors.h (sorted by file name, as protocol.mk passes them), because the packet operations
name a message by its index there. A malformed vector file is rejected with its name and the field.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import struct
import sys
from pathlib import Path

# Operation bytes (the low 2 bits choose; bit 2 asks for an unsigned packet).
RADIO_RAW, RADIO_PACKET, RADIO_REPLAY, RADIO_GAP = 0, 1, 2, 3
CAN_RAW, CAN_ID_FRAME, CAN_PACKET, CAN_REPLAY = 0, 1, 2, 3
D_RADIO, D_CAN, D_TRUSTED, D_REPLAY, D_TICK, D_GAP = 0, 1, 2, 3, 4, 5
# fuzz_dispatch.c tick operation bits: the step drains radio bytes, a CAN frame; the HIL message in 7-byte reads; the
# message's time 1 ms in the past; a CS_VELOCITY_BROADCAST signed with the robot's key first on the step's radio.
D_STEP_RADIO, D_STEP_CAN, D_STEP_SPLIT, D_STEP_BACKWARDS, D_STEP_BROADCAST = 0x08, 0x10, 0x20, 0x40, 0x80
# Its fix-up byte: sent by robot id 1 + (byte >> 3) % 32; the mask as given (else robot 1's bit set); the age.
D_BROADCAST_FROM_ROBOT, D_BROADCAST_KEEP_MASK, D_BROADCAST_50_MS_OLD, D_BROADCAST_1_S_OLD = 0x01, 0x02, 0x04, 0x0C
# fuzz_dispatch.c trusted kinds, and the fix-up byte that keeps the fields as given.
D_KINDS = {"CS_VELOCITY_BROADCAST": 0, "CS_OBSTACLE": 1, "PARAM_SET": 2, "COMMAND_LONG": 3}
D_KIND_SESSION, D_KEEP_FIELDS = 6, 1
D_SESSION_ARMED = 0x04  # fix-up byte of a session opening: quote the boot nonce, arm
UNSIGNED_BIT = 4
RESYNC_BIT = 4  # with RADIO_GAP: garbage, a packet, zeros (fuzz_radio.c)
FAKE_HEADER = bytes([0xFD, 0xFF, 0x00, 0x00, 0x00, 66, 1, 131, 0, 0])  # 255 bytes of ENCAPSULATED_DATA
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
HEADER_LEN = 10


class CorpusError(ValueError):
    """A vector file cannot be turned into seeds; the message names the file and field."""


class Vector:
    """The parts of one vector file the seeds need."""

    def __init__(self, path: Path) -> None:
        try:
            doc = json.loads(path.read_text())
            self.name = str(doc["message"])
            self.msgid = int(doc["msgid"])
            self.unsigned = bytes.fromhex(doc["unsigned_hex"])
            self.signed = bytes.fromhex(doc["signed_hex"])
            header = doc["header"]
            self.sysid, self.compid = int(header["sysid"]), int(header["compid"])
            self.link_id = int(doc["signing"]["link_id"])
            self.timestamp = int(doc["signing"]["timestamp_10us"])
            can = doc["can"]
            self.node_id, self.first_seq = int(can["node_id"]), int(can["first_seq"])
            self.frames = [(int(f["can_id"], 16), int(f["len"]), int(f["flags"]), bytes.fromhex(f["data_hex"]))
                           for f in can["frames"]]
        except (OSError, KeyError, TypeError, ValueError) as exc:
            raise CorpusError(f"{path}: missing or malformed field ({exc!r})") from exc
        if len(self.unsigned) < HEADER_LEN + 2 or self.unsigned[0] != 0xFD:
            raise CorpusError(f"{path}: unsigned_hex is not a MAVLink 2 packet")
        for can_id, length, _flags, data in self.frames:
            if length not in FD_LENGTHS or len(data) != length or not 0 <= can_id < 2**32:
                raise CorpusError(f"{path}: can.frames: bad frame (id {can_id:#x}, len {length})")

    @property
    def payload(self) -> bytes:
        return self.unsigned[HEADER_LEN:HEADER_LEN + self.unsigned[1]]


def radio_raw(data: bytes) -> bytes:
    out = bytearray()
    for start in range(0, len(data), 255):
        chunk = data[start:start + 255]
        out += bytes([RADIO_RAW, len(chunk)]) + chunk
    return bytes(out)


def packet_desc(index: int, v: Vector, timestamp: int, sysid: int | None = None) -> bytes:
    sys_id = v.sysid if sysid is None else sysid
    return (bytes([index, sys_id, v.compid, v.link_id]) + timestamp.to_bytes(6, "little")
            + bytes([len(v.payload)]) + v.payload)


def can_raw(can_id: int, length: int, flags: int, data: bytes) -> bytes:
    return bytes([CAN_RAW]) + can_id.to_bytes(4, "little") + bytes([FD_LENGTHS.index(length), flags]) + data


def radio_seeds(vectors: list[Vector]) -> list[bytes]:
    seeds = []
    for index, v in enumerate(vectors):
        seeds.append(radio_raw(v.unsigned))
        seeds.append(radio_raw(v.signed))
        seeds.append(bytes([RADIO_PACKET]) + packet_desc(index, v, v.timestamp))
        seeds.append(bytes([RADIO_PACKET | UNSIGNED_BIT]) + packet_desc(index, v, v.timestamp))
        damaged = bytearray(v.signed)
        damaged[-1] ^= 0x01  # wrong signature
        seeds.append(radio_raw(bytes(damaged)))
        damaged = bytearray(v.signed)
        damaged[HEADER_LEN] ^= 0x80  # bad CRC
        seeds.append(radio_raw(bytes(damaged)) + radio_raw(v.signed[: len(v.signed) // 2]))  # then truncated
        # Resynchronisation: a fake 255-byte header, a truncated packet, a truncated signature before a packet.
        for garbage in (FAKE_HEADER, v.signed[: len(v.signed) // 2], v.signed[:-5]):
            seeds.append(bytes([RADIO_GAP | RESYNC_BIT, len(garbage)]) + garbage + packet_desc(index, v, v.timestamp))
    # A signed session: every message in time order, a replay, a gap, an old timestamp, a second stream.
    session = bytearray()
    for index, v in enumerate(vectors):
        session += bytes([RADIO_PACKET]) + packet_desc(index, v, v.timestamp + index)
    session += bytes([RADIO_REPLAY, RADIO_GAP])
    session += bytes([RADIO_PACKET]) + packet_desc(0, vectors[0], vectors[0].timestamp - 1)
    session += bytes([RADIO_PACKET]) + packet_desc(0, vectors[0], 1, sysid=(vectors[0].sysid + 1) % 256)
    seeds.append(bytes(session))
    return seeds


def can_seeds(vectors: list[Vector]) -> list[bytes]:
    seeds = []
    for index, v in enumerate(vectors):
        seeds.append(b"".join(can_raw(*frame) for frame in v.frames))
        tail = bytes([v.node_id, v.first_seq])
        seeds.append(bytes([CAN_PACKET]) + packet_desc(index, v, v.timestamp) + tail + b"\x00")
        seeds.append(bytes([CAN_PACKET | UNSIGNED_BIT]) + packet_desc(index, v, v.timestamp) + tail + b"\x00")
        if len(v.frames) > 1:  # the first frame lost
            seeds.append(bytes([CAN_PACKET]) + packet_desc(index, v, v.timestamp) + tail + b"\x01")
    session = bytearray()
    for index, v in enumerate(vectors):
        session += bytes([CAN_PACKET]) + packet_desc(index, v, v.timestamp + index) + bytes([index + 1, 0, 0])
    session += bytes([CAN_REPLAY])
    seeds.append(bytes(session))
    return seeds


def dispatch_tick(flags: int = 0x10, step: int = 0, drained: bytes = b"") -> bytes:
    """A tick with zero encoders, gyro, compass and a UWB fix at the origin (flags as fuzz_dispatch.c); ``step``: the
    operation byte's step bits (D_STEP_*), ``drained``: what they queue for the step in this order (the broadcast as
    step_broadcast, radio bytes with their count, a CAN frame as D_CAN's)."""
    return bytes([D_TICK | step]) + bytes(8) + struct.pack("<ffff", 0.0, 0.0, 0.0, 0.0) + bytes([flags]) + drained


def step_broadcast(fix: int, mask: int, velocities_mmps: list[int]) -> bytes:
    """What a tick with D_STEP_BROADCAST reads for its signed CS_VELOCITY_BROADCAST (fuzz_dispatch.c): the fix-up byte
    (D_BROADCAST_*), the robot mask and the velocity_mmps elements given (int16, east and north per robot)."""
    elements = struct.pack(f"<{len(velocities_mmps)}h", *velocities_mmps)
    return bytes([fix]) + mask.to_bytes(4, "little") + bytes([len(elements)]) + elements


def broadcast_step_seeds(vectors: list[Vector], arm: bytes) -> list[bytes]:
    """Steps whose radio brings a broadcast signed with the robot's key: taken, for others, stale, from a robot id,
    outside a session, and all 32 robots' slots at full scale behind the vectors' (wrongly signed) broadcast."""
    fresh = dispatch_tick(step=D_STEP_BROADCAST, drained=step_broadcast(0, 0x7, [300, 50, -120, 80, 0, -200]))
    seeds = [arm + fresh + dispatch_tick(), fresh + dispatch_tick()]  # armed: taken; no session: dropped
    for fix, mask in ((D_BROADCAST_KEEP_MASK, 0x6), (D_BROADCAST_KEEP_MASK, 0xFFFFFFFE), (D_BROADCAST_1_S_OLD, 0x1),
                      (D_BROADCAST_FROM_ROBOT | (1 << 3), 0x3), (D_BROADCAST_FROM_ROBOT | (31 << 3), 0xFFFFFFFF)):
        seeds.append(arm + dispatch_tick(step=D_STEP_BROADCAST, drained=step_broadcast(fix, mask, [250, -250])))
    full = [32767, -32768] + [(-1) ** k * 500 * k for k in range(62)]
    for v in vectors:
        if v.name == "CS_VELOCITY_BROADCAST":
            untrusted = bytes([len(v.signed)]) + v.signed
            drained = step_broadcast(0, 0xFFFFFFFF, full) + untrusted
            seeds.append(arm + dispatch_tick(step=D_STEP_BROADCAST | D_STEP_RADIO | D_STEP_SPLIT, drained=drained)
                         + dispatch_tick(step=D_STEP_BROADCAST, drained=step_broadcast(D_BROADCAST_50_MS_OLD, 1, [1])))
    return seeds


def dispatch_seeds(vectors: list[Vector]) -> list[bytes]:
    seeds = []
    arm = bytes([D_TRUSTED, D_KIND_SESSION, D_SESSION_ARMED, 0])  # the session opening, armed
    for v in vectors:
        # Validly signed for the vectors' key, wrongly signed for the robot: must change nothing.
        seeds.append(arm + radio_raw(v.signed) + dispatch_tick())
        if v.name in D_KINDS:
            trusted = bytes([D_TRUSTED, D_KINDS[v.name], D_KEEP_FIELDS, len(v.payload)]) + v.payload
            seeds.append(arm + trusted + dispatch_tick() * 3 + bytes([D_REPLAY]) + dispatch_tick())
    can = b"".join(bytes([D_CAN]) + can_id.to_bytes(4, "little") + bytes([FD_LENGTHS.index(length), flags]) + data
                   for v in vectors for can_id, length, flags, data in v.frames)
    seeds.append(arm + can + dispatch_tick())
    seeds.append(arm + bytes([D_TRUSTED, 0, 0, 0]) + dispatch_tick() * 2 + bytes([D_GAP, 250]) + dispatch_tick())
    seeds.append(dispatch_tick(0x0F) * 3)  # every sensor failing
    stale = bytes([D_TRUSTED, 0, 0x80, 0])  # a velocity command 1 s old: stale
    seeds.append(arm + stale + dispatch_tick() + bytes([D_RADIO, len(FAKE_HEADER)]) + FAKE_HEADER + dispatch_tick())
    seeds.append(bytes([D_TRUSTED, D_KIND_SESSION, 0x02, 4, 1, 2, 3, 4]) + dispatch_tick())  # another boot's nonce
    # Steps that drain radio bytes and CAN frames to their totals, read the HIL link in pieces, go back in time.
    for v in vectors[:2]:
        radio = bytes([len(v.signed)]) + v.signed
        seeds.append(arm + dispatch_tick() + dispatch_tick(step=D_STEP_RADIO | D_STEP_SPLIT, drained=radio))
        can_id, length, flags, data = v.frames[0]
        frame = can_id.to_bytes(4, "little") + bytes([FD_LENGTHS.index(length), flags]) + data
        seeds.append(arm + dispatch_tick(step=D_STEP_RADIO | D_STEP_CAN, drained=radio + frame))
    seeds.append(arm + dispatch_tick() * 2 + dispatch_tick(step=D_STEP_BACKWARDS) + dispatch_tick())
    others = bytes([D_TRUSTED, 0, 0x02, 0])  # a broadcast without the robot's bit: for the other robots only
    seeds.append(arm + others + dispatch_tick() * 2)
    seeds += broadcast_step_seeds(vectors, arm)
    return seeds


def dictionary(vectors: list[Vector]) -> str:
    tokens = {b"\xfd", b"\xfe", b"\xfd\x00\x01\x00", bytes([0x01])}
    for v in vectors:
        tokens.add(v.msgid.to_bytes(3, "little"))
        tokens.add(v.unsigned[:HEADER_LEN])
        tokens.add(v.signed[:HEADER_LEN])
        tokens.add(v.signed[-13:-6])  # link id and timestamp
    lines = ["# MAVLink 2 tokens of the clusterspace vectors (generated by firmware/fuzz/make_corpus.py)"]
    for i, token in enumerate(sorted(tokens)):
        lines.append(f'kw{i}="' + "".join(f"\\x{b:02x}" for b in token) + '"')
    return "\n".join(lines) + "\n"


def write_corpus(directory: Path, seeds: list[bytes]) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    for old in directory.iterdir():
        old.unlink()
    for seed in seeds:
        (directory / hashlib.sha1(seed).hexdigest()).write_bytes(seed)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("vectors", nargs="+", type=Path)
    args = parser.parse_args()
    try:
        vectors = [Vector(path) for path in args.vectors]
    except CorpusError as exc:
        print(f"make_corpus: {exc}", file=sys.stderr)
        return 1
    radio = radio_seeds(vectors)
    write_corpus(args.out / "radio", radio)
    write_corpus(args.out / "dispatch", dispatch_seeds(vectors))
    write_corpus(args.out / "can", can_seeds(vectors))
    (args.out / "mavlink.dict").write_text(dictionary(vectors))
    print(f"make_corpus: seeds for radio ({len(radio)}), CAN ({len(can_seeds(vectors))}) and dispatch "
          f"({len(dispatch_seeds(vectors))}) in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
