"""The Python codec against the shared vectors of protocol/vectors/ (the C side: firmware/tests/test_vectors.c)."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from station.command_pack import decode_velocities, pack_velocity_commands
from station.link.canfd import CAN_EFF_FLAG, Reassembler, Segmenter
from station.link.codec import Encoder, Parser, Verifier, dialect

VECTOR_DIR = Path(__file__).resolve().parents[2] / "protocol" / "vectors"
VECTORS = sorted(VECTOR_DIR.glob("*.json"))


def load(path: Path) -> dict:
    return json.loads(path.read_text())


def make_message(vec: dict):
    d = dialect()
    cls = d.mavlink_map[vec["msgid"]]
    fields = vec["fields"]
    values = [fields[n].encode() if isinstance(fields[n], str) else fields[n] for n in cls.fieldnames]
    return cls(*values)


def encoder(vec: dict, signed: bool) -> Encoder:
    h, s = vec["header"], vec["signing"]
    key = bytes.fromhex(s["key_hex"]) if signed else None
    return Encoder(h["sysid"], h["compid"], key=key, link_id=s["link_id"], first_seq=h["seq"])


def decode_all(data: bytes, verifier: Verifier, parser: Parser | None = None) -> list:
    parser = parser or Parser()
    return [m for m in parser.feed(data) if verifier.accept(m)]


def assert_fields(msg, vec: dict) -> None:
    assert msg.get_type() == vec["message"]
    for name, value in vec["fields"].items():
        got = getattr(msg, name)
        if isinstance(value, str):
            got = got.decode() if isinstance(got, bytes) else got
        assert got == value, name


def test_vectors_cover_at_least_six_message_kinds():
    kinds = {load(p)["message"] for p in VECTORS}
    assert len(kinds) >= 6
    assert {"CS_ROBOT_STATE", "CS_VELOCITY_BROADCAST", "CS_OBSTACLE", "CS_HIL_SENSORS", "CS_HIL_ACTUATORS"} <= kinds


@pytest.mark.parametrize("path", VECTORS, ids=lambda p: p.stem)
def test_encoder_reproduces_unsigned_and_signed_bytes(path):
    vec = load(path)
    assert encoder(vec, signed=False).encode(make_message(vec)).hex() == vec["unsigned_hex"]
    ts = vec["signing"]["timestamp_10us"]
    assert encoder(vec, signed=True).encode(make_message(vec), timestamp_10us=ts).hex() == vec["signed_hex"]


@pytest.mark.parametrize("path", VECTORS, ids=lambda p: p.stem)
def test_signed_bytes_decode_to_the_field_values(path):
    vec = load(path)
    verifier = Verifier(bytes.fromhex(vec["signing"]["key_hex"]))
    (msg,) = decode_all(bytes.fromhex(vec["signed_hex"]), verifier)
    assert_fields(msg, vec)
    assert (msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq()) == (
        vec["header"]["sysid"], vec["header"]["compid"], vec["header"]["seq"])


@pytest.mark.parametrize("path", VECTORS, ids=lambda p: p.stem)
def test_unsigned_bytes_need_the_policy_to_allow_their_id(path):
    vec = load(path)
    key = bytes.fromhex(vec["signing"]["key_hex"])
    strict = Verifier(key, unsigned_msgids=())
    assert decode_all(bytes.fromhex(vec["unsigned_hex"]), strict) == []
    assert strict.counters.unsigned_rejected == 1
    lenient = Verifier(key, unsigned_msgids={vec["msgid"]})
    (msg,) = decode_all(bytes.fromhex(vec["unsigned_hex"]), lenient)
    assert_fields(msg, vec)


@pytest.mark.parametrize("path", VECTORS, ids=lambda p: p.stem)
def test_signed_bytes_become_the_vector_can_frames_and_reassemble(path):
    vec = load(path)
    can = vec["can"]
    frames = Segmenter(can["node_id"], first_seq=can["first_seq"]).segment(bytes.fromhex(vec["signed_hex"]),
                                                                            can["priority"])
    expected = [(int(f["can_id"], 16), f["len"], f["flags"], f["data_hex"]) for f in can["frames"]]
    assert [(f.arbitration_id | CAN_EFF_FLAG, len(f.data), f.flags, f.data.hex()) for f in frames] == expected
    assert all(len(f.to_canfd_bytes()) == 72 for f in frames)
    reassembler = Reassembler()
    parser = Parser()
    verifier = Verifier(bytes.fromhex(vec["signing"]["key_hex"]))
    got = []
    for f in can["frames"]:
        chunk = reassembler.accept(int(f["can_id"], 16) & ~CAN_EFF_FLAG, True, bytes.fromhex(f["data_hex"]))
        assert chunk is not None and chunk.node_id == can["node_id"]
        if chunk.restart:
            parser = Parser()
        got += decode_all(chunk.data, verifier, parser)
    assert len(got) == 1
    assert_fields(got[0], vec)


@pytest.mark.parametrize("path", VECTORS, ids=lambda p: p.stem)
def test_damaged_signed_bytes_are_rejected_by_reason(path):
    vec = load(path)
    key = bytes.fromhex(vec["signing"]["key_hex"])
    good = bytes.fromhex(vec["signed_hex"])
    verifier = Verifier(key)
    bad_crc = bytearray(good)
    bad_crc[10] ^= 0x01
    bad_sig = bytearray(good)
    bad_sig[-1] ^= 0x80
    bad_ts = bytearray(good)
    bad_ts[-8] ^= 0x01
    for damaged in (bad_crc, bad_sig, bad_ts):
        assert decode_all(bytes(damaged), verifier) == []
    assert verifier.counters.crc_errors == 1
    assert verifier.counters.bad_signature == 2
    wrong_key = Verifier(bytes(b ^ 0xFF for b in key))
    assert decode_all(good, wrong_key) == [] and wrong_key.counters.bad_signature == 1
    assert verifier.counters.accepted == 0


def test_replayed_packet_is_rejected_and_counted():
    vec = load(VECTORS[0])
    verifier = Verifier(bytes.fromhex(vec["signing"]["key_hex"]))
    good = bytes.fromhex(vec["signed_hex"])
    assert len(decode_all(good + good, verifier)) == 1
    assert verifier.counters.replayed == 1


def test_truncated_input_and_garbage_yield_nothing_then_a_good_packet_parses():
    vec = load(VECTORS[1])
    verifier = Verifier(bytes.fromhex(vec["signing"]["key_hex"]))
    good = bytes.fromhex(vec["signed_hex"])
    for cut in range(len(good)):
        assert decode_all(good[:cut], verifier) == []
    rng = random.Random(12345)
    parser = Parser()
    garbage = bytes(rng.randrange(256) for _ in range(20000))
    assert decode_all(garbage, verifier, parser) == []
    assert len(decode_all(bytes(280) + good, verifier, parser)) == 1


def test_the_broadcast_vector_decodes_to_the_commands_the_station_packed():
    vec = load(next(p for p in VECTORS if p.stem == "cs_velocity_broadcast"))
    msg = make_message(vec)
    velocities = decode_velocities(msg)
    assert sorted(velocities) == list(range(1, 13))  # robot_mask 0xFFF: robots 1..12
    assert velocities[4] == pytest.approx((32.767, -32.768))  # both ends of the int16 fixed point
    [again] = pack_velocity_commands(dialect(), msg.station_time_us, msg.seq, sorted(velocities),
                                     [velocities[k] for k in sorted(velocities)])
    assert list(again.velocity_mmps) == list(msg.velocity_mmps) and again.robot_mask == msg.robot_mask
    # Robot 12 moves only east: its zero north element is trimmed from the wire (14 + 4 x 12 - 2 payload bytes).
    assert bytes.fromhex(vec["unsigned_hex"])[1] == 14 + 4 * 12 - 2


def test_the_station_reassembles_the_frames_of_every_robot_of_the_largest_cluster_at_once():
    d = dialect()
    reassembler, parsers = Reassembler(), {}
    senders = {node: (Segmenter(node), Encoder(node, 1)) for node in range(1, 33)}
    got = []
    for round_ in range(3):  # interleaved: one frame of each robot's packet after the other
        frames = {node: seg.segment(enc.encode(d.MAVLink_cs_link_status_message(round_, 0, node, *([7] * 13))), 4)
                  for node, (seg, enc) in senders.items()}
        for k in range(max(len(f) for f in frames.values())):
            for fs in frames.values():
                if k < len(fs):
                    chunk = reassembler.accept(fs[k].arbitration_id, True, fs[k].data)
                    assert chunk is not None
                    parser = parsers.setdefault(chunk.node_id, Parser())
                    got += parser.feed(chunk.data)
    assert sorted((m.get_srcSystem(), m.time_us) for m in got) == sorted(
        (node, r) for node in senders for r in range(3))
    assert reassembler.counters.sources_full == reassembler.counters.lost == 0
