"""The station's parser resynchronises as the firmware's does (firmware/tests/test_mav_resync.c): fake and
impossible headers are dropped at once or searched again, a truncated packet (or signature) never takes the next
genuine packet with it, every drop is counted once by its reason; fixes are checked against their own key; and
keygen --passphrase derives MAVProxy's key."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from hil.faults.spoofer import FAKE_HEADER
from station.constants import POSITIONING_COMPONENT_ID, POSITIONING_SYSTEM_ID
from station.link.codec import Encoder, Parser, Verifier, dialect
from station.link.keys import load_key_file

KEY = bytes(range(1, 33))
FIX_KEY = bytes(range(40, 72))


def _states(first: int, count: int, ts0: int = 1000) -> list[bytes]:
    enc = Encoder(1, 1, key=KEY)
    d = dialect()
    return [enc.encode(d.MAVLink_cs_robot_state_message(1.0, 2.0, 0, 16, first + k),  # cmd_seq numbers them
                       timestamp_10us=ts0 + 100 * k) for k in range(count)]


def _run(stream: bytes, chunk: int = 7) -> tuple[list[int], Verifier]:
    verifier = Verifier(KEY)
    parser = Parser(verifier.key_for)
    times = []
    for i in range(0, len(stream), chunk):
        for msg in parser.feed(stream[i:i + chunk]):
            if verifier.accept(msg):
                times.append(int(msg.cmd_seq))
    return times, verifier


@pytest.mark.parametrize("chunk", [1, 7, 64, 4096])
def test_a_fake_255_byte_header_loses_no_genuine_packet_and_counts_one_crc_error(chunk: int) -> None:
    packets = _states(10, 8)
    times, verifier = _run(FAKE_HEADER + b"".join(packets) + FAKE_HEADER + b"".join(_states(18, 8, 5000)), chunk)
    assert times == list(range(10, 26))
    assert verifier.counters.crc_errors == 2 and verifier.counters.garbage == 0


def test_impossible_headers_are_dropped_at_once_and_counted_by_reason() -> None:
    d = dialect()
    hb = d.MAVLINK_MSG_ID_HEARTBEAT
    headers = [bytes([0xFD, 200, 0, 0, 0, 9, 9, hb, 0, 0]), bytes([0xFD, 0, 0, 0, 0, 9, 9, hb, 0, 0]),
               bytes([0xFD, 9, 0x02, 0, 0, 9, 9, hb, 0, 0]), bytes([0xFD, 9, 0, 0, 0, 9, 9, 0xEF, 0xCD, 0xAB])]
    packets = _states(20, 4)
    verifier = Verifier(KEY)
    parser = Parser(verifier.key_for)
    for k, (header, packet) in enumerate(zip(headers, packets, strict=True)):
        got = [m for m in parser.feed(header + packet) if verifier.accept(m)]
        assert [int(m.cmd_seq) for m in got] == [20 + k]  # taken with its own last byte: not a frame later
    c = verifier.counters
    assert (c.bad_length, c.bad_flags, c.unknown_msgid, c.crc_errors) == (2, 1, 1, 0)


def test_a_truncated_packet_or_signature_never_takes_the_next_packet_with_it() -> None:
    first, *rest = _states(40, 3)
    times, verifier = _run(first[: len(first) // 2] + b"".join(rest))
    assert times == [41, 42] and verifier.counters.crc_errors == 1
    first, *rest = _states(50, 3)
    times, verifier = _run(first[:-5] + b"".join(rest))
    assert times == [51, 52] and verifier.counters.bad_signature == 1 and verifier.counters.crc_errors == 0


def test_a_chance_header_in_a_bad_signature_is_no_crc_error_alone_or_before_damage_it_is() -> None:
    # As firmware/tests/test_mav_resync.c: a header that passes every check, 20 payload bytes long, in place of the
    # signature block (link id, timestamp, signature) of a packet whose CRC still matches.
    d = dialect()
    planted = bytes([0xFD, 20, 0, 0, 0, 9, 9, d.MAVLINK_MSG_ID_SYS_STATUS, 0, 0, 0x5A, 0xA5, 0x3C])
    first, *rest = _states(120, 3)
    times, verifier = _run(first[:-len(planted)] + planted + b"".join(rest))
    assert times == [121, 122] and verifier.counters.bad_signature == 1 and verifier.counters.crc_errors == 0
    times, verifier = _run(planted + b"".join(_states(130, 2)))
    assert times == [130, 131] and verifier.counters.crc_errors == 1
    first, damaged, last = _states(140, 3)
    damaged = damaged[:12] + bytes([damaged[12] ^ 1]) + damaged[13:]  # a payload bit flipped
    times, verifier = _run(first[:-len(planted)] + planted + damaged + last)
    assert times == [142] and verifier.counters.crc_errors == 1  # it starts where the signature block ended


def test_a_source_with_a_key_of_its_own_is_verified_with_that_key_and_counted_apart() -> None:
    d = dialect()
    fix = d.MAVLink_cs_target_fix_message(1, 2.0, 3.0, 1, 100)
    positioning = (POSITIONING_SYSTEM_ID, POSITIONING_COMPONENT_ID)
    good = Encoder(*positioning, key=FIX_KEY).encode(fix, timestamp_10us=500)
    with_link_key = Encoder(*positioning, key=KEY).encode(fix, timestamp_10us=600)  # a robot's key is not enough
    verifier = Verifier(KEY, source_keys={POSITIONING_SYSTEM_ID: FIX_KEY})
    parser = Parser(verifier.key_for)
    assert [m.get_type() for m in parser.feed(good + with_link_key) if verifier.accept(m)] == ["CS_TARGET_FIX"]
    counted = verifier.source_counters[POSITIONING_SYSTEM_ID]
    assert counted.bad_signature == 1 and counted.accepted == 1
    assert verifier.counters.bad_signature == 1


def test_a_new_stream_older_than_the_window_of_the_receivers_clock_is_refused() -> None:
    now = [10_000_000]
    verifier = Verifier(KEY, clock_10us=lambda: now[0], max_age_10us=500_000)
    old = _states(1, 1, ts0=now[0] - 600_000)[0]
    fresh = _states(2, 1, ts0=now[0] - 100_000)[0]
    got = [m for m in Parser().feed(old + fresh) if verifier.accept(m)]
    assert [int(m.cmd_seq) for m in got] == [2] and verifier.counters.too_old == 1


def test_keygen_passphrase_derives_mavproxys_key(tmp_path: Path) -> None:
    path = tmp_path / "link.key"
    run = subprocess.run([sys.executable, "-m", "station.link.keygen", "--passphrase", str(path)],
                         input="correct-horse-battery\n", capture_output=True, text=True, timeout=60, check=False)
    assert run.returncode == 0, run.stderr
    assert "correct-horse" not in run.stdout + run.stderr and "MAVProxy" in run.stdout
    # MAVProxy's signing module: hashlib.sha256 of the passphrase (MAVProxy/modules/mavproxy_signing.py).
    assert load_key_file(path) == hashlib.sha256(b"correct-horse-battery").digest()
    assert path.stat().st_mode & 0o777 == 0o600
    short = subprocess.run([sys.executable, "-m", "station.link.keygen", "--passphrase", str(tmp_path / "s.key")],
                           input="short\n", capture_output=True, text=True, timeout=60, check=False)
    assert short.returncode == 1 and "at least 8 characters" in short.stderr
    assert not (tmp_path / "s.key").exists()
    accented = subprocess.run([sys.executable, "-m", "station.link.keygen", "--passphrase", str(tmp_path / "a.key")],
                              input="caf\u00e9 au lait\n", capture_output=True, text=True, timeout=60, check=False)
    assert accented.returncode == 1 and "ASCII" in accented.stderr
    spaced = subprocess.run([sys.executable, "-m", "station.link.keygen", "--passphrase", str(tmp_path / "b.key")],
                            input="two words here\n", capture_output=True, text=True, timeout=60, check=False)
    assert spaced.returncode == 1 and "one word" in spaced.stderr
