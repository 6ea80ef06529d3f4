"""Hostile input to station.link: garbage, truncated, bad-CRC, unsigned, wrongly signed and replayed packets, over a
real TCP link, a CAN FD link with a rogue node on the bus, and (many more cases, seeded) the link's own parser and
verifier. Nothing raises, each rejection is counted by its reason, nothing hostile is delivered, and a good packet
sent afterwards still gets through."""

from __future__ import annotations

import itertools
import os
import random
import time

import can
import pytest

from station.constants import CAN_PRIORITY
from station.link import open_link
from station.link.codec import Encoder, Parser, Verifier, dialect
from tests.protocol.test_link import free_port

KEY = bytes(range(1, 33))
ROGUE_KEY = bytes(range(200, 232))
_channels = itertools.count()


def robot_state(seq: int):
    """A robot state numbered by its cmd_seq."""
    return dialect().MAVLink_cs_robot_state_message(1.0, 2.0, 573, 0, seq)


def signed_state(t_us: int, ts: int, key: bytes = KEY) -> bytes:
    return Encoder(1, 1, key=key).encode(robot_state(t_us), timestamp_10us=ts)


def unsigned_state(t_us: int) -> bytes:
    return Encoder(1, 1).encode(robot_state(t_us))


def bad_crc(packet: bytes) -> bytes:
    damaged = bytearray(packet)
    damaged[12] ^= 0x5A  # a payload byte: the CRC no longer matches
    return bytes(damaged)


def hostile_bytes(kind: str) -> list[bytes]:
    """The hostile packets of one kind, as the rogue sends them (each list element is one write)."""
    good = signed_state(1, 1000)
    if kind == "garbage":
        rng = random.Random(6)
        return [bytes(rng.randrange(256) for _ in range(600)), b"\xfd" * 300, b"\xfe\x00" * 50]
    if kind == "truncated":
        return [good[: len(good) // 2], b"\x00" * 300]  # a gap completes (and breaks) the cut frame: counted
    if kind == "bad_crc":
        return [bad_crc(good)]
    if kind == "unsigned":
        return [unsigned_state(1)]
    if kind == "wrongly_signed":
        return [signed_state(1, 1000, key=ROGUE_KEY)]
    if kind == "replayed":
        return [good, good, good]
    raise AssertionError(kind)


COUNTER_OF = {
    "garbage": None,  # bad magic bytes are skipped; partial frames may count as CRC errors or garbage
    "truncated": "rx_crc_errors",
    "bad_crc": "rx_crc_errors",
    "unsigned": "rx_unsigned_rejected",
    "wrongly_signed": "rx_bad_signature",
    "replayed": "rx_replayed",
}


def drain(link, deadline_s: float = 1.0) -> list:
    """Every message the link delivers until it has been quiet for 0.2 s (at most deadline_s)."""
    got = []
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        msg = link.recv(0.2)
        if msg is None:
            break
        got.append(msg)
    return got


@pytest.mark.parametrize("kind", list(COUNTER_OF))
def test_tcp_link_drops_and_counts_hostile_packets_and_still_takes_a_good_one(kind):
    port = free_port()
    with open_link(f"tcpin:127.0.0.1:{port}", key=KEY) as station, \
            open_link(f"tcp:127.0.0.1:{port}", key=KEY, system_id=1, component_id=1) as rogue:
        for chunk in hostile_bytes(kind):
            rogue.send_packet(chunk)
        delivered = drain(station)
        # A replay delivers its first copy (that one is genuine); nothing else hostile is delivered.
        assert len(delivered) == (1 if kind == "replayed" else 0)
        c = station.counters
        if COUNTER_OF[kind] is not None:
            expected = 2 if kind == "replayed" else 1
            assert getattr(c, COUNTER_OF[kind]) == expected, c
        assert c.rx_accepted == len(delivered)
        # A genuine, newer packet after a gap: idle bytes longer than the longest packet (280 bytes) close any frame
        # the hostile bytes left open, so exactly this packet must get through.
        rogue.send_packet(b"\x00" * 300)
        rogue.send_packet(signed_state(77, 10_000))
        msg = station.wait_for("CS_ROBOT_STATE", 2.0)
        assert msg.cmd_seq == 77


def test_can_link_ignores_a_rogue_nodes_broken_and_foreign_frames_and_still_takes_a_good_packet():
    channel = f"hostile{os.getpid()}_{next(_channels)}"
    with open_link(f"can:virtual:{channel}", key=KEY) as station, \
            can.Bus(interface="virtual", channel=channel, fd=True) as rogue_bus, \
            open_link(f"can:virtual:{channel}", key=KEY, system_id=1, component_id=1) as robot:
        rng = random.Random(42)

        def frame(arbitration_id: int, data: bytes, extended: bool = True) -> None:
            rogue_bus.send(can.Message(arbitration_id=arbitration_id, is_extended_id=extended, is_fd=True,
                                       data=data))

        frame(0x123, b"\x01\x02", extended=False)  # 11-bit id: foreign
        frame(0x0200_0000 | 0x1234, bytes(8))  # another protocol
        frame(0x0180_0000 | (0 << 16) | (9 << 8), bytes(8))  # byte count 0: malformed
        frame(0x0180_0000 | (40 << 16) | (9 << 8), bytes(8))  # count above the frame length: malformed
        frame(0x0100_0000 | (8 << 16) | (9 << 8) | 5, bytes(8))  # no start bit, unknown source: unsynced
        for _ in range(200):  # random 29-bit ids and data
            length = rng.choice([0, 1, 8, 12, 64])
            frame(rng.randrange(1 << 29), bytes(rng.randrange(256) for _ in range(length)))
        # Whole hostile packets, framed properly by a rogue node id 9: unsigned, wrongly signed, bad CRC.
        from station.link import canfd

        segmenter = canfd.Segmenter(9)
        for packet in (unsigned_state(1), signed_state(1, 500, key=ROGUE_KEY), bad_crc(signed_state(1, 600))):
            for f in segmenter.segment(packet, CAN_PRIORITY["TELEMETRY"]):
                frame(f.arbitration_id, f.data)
        assert drain(station) == []
        c = station.counters
        assert c.rx_accepted == 0 and c.can_dropped_frames >= 5
        assert c.rx_unsigned_rejected == 1 and c.rx_bad_signature == 1 and c.rx_crc_errors >= 1
        robot.send(robot_state(99))
        assert station.wait_for("CS_ROBOT_STATE", 2.0).cmd_seq == 99
        assert station.counters.rx_accepted == 1


def mutations(rng: random.Random, packets: list[bytes]) -> list[bytes]:
    """Bit flips, truncations, splices, duplications and pure noise of the given packets."""
    out = []
    for _ in range(400):
        p = bytearray(rng.choice(packets))
        op = rng.randrange(6)
        if op == 0:
            p[rng.randrange(len(p))] ^= 1 << rng.randrange(8)
        elif op == 1:
            p = p[: rng.randrange(len(p))]
        elif op == 2:
            q = rng.choice(packets)
            p = p[: rng.randrange(len(p))] + q[rng.randrange(len(q)):]
        elif op == 3:
            p[1] = rng.randrange(256)  # payload length field
        elif op == 4:
            p[2] = rng.randrange(256)  # incompatibility flags
        else:
            p = bytearray(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
        out.append(bytes(p))
    return out


@pytest.mark.parametrize("seed", range(5))
def test_parser_and_verifier_survive_mutated_packets_and_accept_only_genuine_new_ones(seed):
    rng = random.Random(seed)
    genuine = [signed_state(i, 1000 + i) for i in range(8)]
    stream = mutations(rng, genuine + [unsigned_state(5), signed_state(3, 50, key=ROGUE_KEY)])
    parser = Parser()
    verifier = Verifier(KEY)
    accepted: list[bytes] = []
    completed = junk_runs = 0
    for chunk in [*stream, b"\x00" * 300]:  # the zeros close a frame left open
        for msg in parser.feed(chunk):
            completed += 1
            junk_runs += getattr(msg, "reason", None) == "junk"
            if verifier.accept(msg):
                accepted.append(bytes(msg.get_msgbuf()))
    # Only untouched genuine packets get through, each at most once, in increasing timestamp order.
    assert all(p in genuine for p in accepted)
    assert len(set(accepted)) == len(accepted)
    timestamps = [int.from_bytes(p[-12:-6], "little") for p in accepted]
    assert timestamps == sorted(timestamps)
    c = verifier.counters
    rejected = (c.crc_errors + c.unknown_msgid + c.bad_flags + c.bad_length + c.unsigned_rejected + c.bad_signature
                + c.replayed + c.too_old + c.streams_full + junk_runs)
    assert c.accepted == len(accepted) and c.accepted + rejected == completed
    # And afterwards the link still works: a fresh genuine packet is accepted.
    fresh = signed_state(100, 10_000)
    msgs = [m for m in Parser().feed(fresh) if verifier.accept(m)]
    assert len(msgs) == 1 and msgs[0].cmd_seq == 100


def test_a_packet_claiming_the_receivers_own_system_id_is_counted_as_replayed_and_takes_no_stream():
    own = Encoder(255, 190, key=KEY).encode(robot_state(7), timestamp_10us=5_000)
    verifier = Verifier(KEY, own_system_id=255)
    assert not [m for m in Parser().feed(own) if verifier.accept(m)]
    assert verifier.counters.replayed == 1 and verifier.counters.accepted == 0
    # A robot's genuine packet is still taken, and a receiver without an own id takes the station's packet.
    assert len([m for m in Parser().feed(signed_state(8, 6_000)) if verifier.accept(m)]) == 1
    assert len([m for m in Parser().feed(own) if Verifier(KEY).accept(m)]) == 1
