"""Tests of hil.links.radio: half-duplex timing, loss, corruption, counters, and real bytes through a pty and TCP."""

import os

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from hil.links.radio import PtyEndpoint, RadioChannel, RadioConfig, TcpEndpoint  # noqa: E402
from station.link.codec import dialect  # noqa: E402

BYTE_S = 10 / 57600


def _channel(**kwargs) -> RadioChannel:
    cfg = RadioConfig(**{"latency_s": 0.0, **kwargs})
    return RadioChannel(cfg, ["station", "robot1", "robot2"], np.random.default_rng(0))


def test_packet_arrives_after_its_air_time_plus_latency():
    ch = _channel(latency_s=0.01)
    ch.push("station", bytes(range(100)), 1.0)
    assert ch.receive("robot1", 1.0 + 100 * BYTE_S + 0.01 - 1e-6) == b""
    assert ch.receive("robot1", 1.0 + 100 * BYTE_S + 0.01 + 1e-6) == bytes(range(100))
    assert ch.receive("robot2", 2.0) == bytes(range(100))  # broadcast: every other endpoint hears it
    assert ch.receive("station", 2.0) == b""  # not back to the sender


def test_one_transmitter_at_a_time_and_fifo_per_sender():
    ch = _channel()
    ch.push("robot1", b"A" * 50, 0.0)
    ch.push("robot2", b"B" * 50, 0.0)
    ch.push("robot1", b"C" * 10, 0.0)
    # robot1 goes first, then robot2 (round robin), then robot1's second packet.
    assert ch.receive("station", 50 * BYTE_S + 1e-7) == b"A" * 50
    assert ch.receive("station", 100 * BYTE_S - 1e-7) == b""
    assert ch.receive("station", 100 * BYTE_S + 1e-7) == b"B" * 50
    assert ch.receive("station", 110 * BYTE_S + 1e-7) == b"C" * 10


def test_saturated_channel_has_full_utilization_and_idle_half_is_half():
    ch = _channel(tx_buffer_bytes=100000)
    ch.push("station", bytes(5760), 0.0)  # exactly 1 s of air time at 57600 baud
    ch.advance(1.0)
    assert ch.utilization() == pytest.approx(1.0)
    ch.advance(2.0)
    assert ch.utilization() == pytest.approx(0.5)
    assert ch.counters.bytes_sent == 5760 and ch.counters.packets_sent == 23  # 252-byte air packets


def test_transmit_buffer_overflow_drops_and_counts():
    ch = _channel(tx_buffer_bytes=300)
    assert ch.push("station", bytes(500), 0.0) == 300
    assert ch.counters.bytes_overflow == 200
    assert len(ch.receive("robot1", 1.0)) == 300


def test_packet_loss_drops_everything_and_is_counted_per_receiver():
    ch = _channel(packet_loss_prob=1.0)
    ch.push("station", bytes(40), 0.0)
    assert ch.receive("robot1", 1.0) == b"" and ch.receive("robot2", 1.0) == b""
    assert ch.counters.packets_lost == 2 and ch.counters.bytes_lost == 80


def test_byte_loss_and_corruption_follow_their_probabilities():
    ch = RadioChannel(RadioConfig(byte_loss_prob=0.1, byte_corrupt_prob=0.05, tx_buffer_bytes=10**6, latency_s=0.0),
                      ["a", "b"], np.random.default_rng(1))
    sent = bytes(np.random.default_rng(2).integers(0, 256, 20000, dtype=np.uint8))
    ch.push("a", sent, 0.0)
    got = ch.receive("b", 10.0)
    assert len(got) / len(sent) == pytest.approx(0.9, abs=0.01)
    assert ch.counters.bytes_lost == len(sent) - len(got)
    assert ch.counters.bytes_corrupted / len(got) == pytest.approx(0.05, abs=0.006)


def test_corruption_flips_exactly_one_bit_per_corrupted_byte():
    ch = RadioChannel(RadioConfig(byte_corrupt_prob=0.5, latency_s=0.0), ["a", "b"], np.random.default_rng(3))
    ch.push("a", bytes(200), 0.0)
    got = np.frombuffer(ch.receive("b", 1.0), dtype=np.uint8)
    assert got.size == 200
    popcount = np.unpackbits(got).reshape(-1, 8).sum(axis=1)
    assert set(popcount.tolist()) == {0, 1}
    assert int((popcount == 1).sum()) == ch.counters.bytes_corrupted


def test_star_topology_robots_hear_only_the_hub():
    ch = _channel(topology="star")
    ch.push("robot1", b"up", 0.0)
    assert ch.receive("station", 1.0) == b"up" and ch.receive("robot2", 1.0) == b""
    ch.push("station", b"down", 1.0)
    assert ch.receive("robot1", 2.0) == b"down" and ch.receive("robot2", 2.0) == b"down"


def test_same_seed_same_bytes():
    def run(seed: int) -> bytes:
        ch = RadioChannel(RadioConfig(byte_corrupt_prob=0.2, byte_loss_prob=0.1), ["a", "b"],
                          np.random.default_rng(seed))
        ch.push("a", bytes(range(256)), 0.0)
        return ch.receive("b", 1.0)

    assert run(5) == run(5) and run(5) != run(6)


def test_bad_use_is_rejected_with_clear_errors():
    ch = _channel()
    ch.advance(2.0)
    with pytest.raises(ValueError, match="never decrease"):
        ch.push("station", b"x", 1.0)
    with pytest.raises(ValueError, match="unknown radio endpoint 'robot9'"):
        ch.push("robot9", b"x", 3.0)
    with pytest.raises(ValueError, match="baud must be > 0 bit/s"):
        RadioConfig(baud=0)
    with pytest.raises(ValueError, match=r"packet_loss_prob must be in \[0, 1\]"):
        RadioConfig(packet_loss_prob=2.0)
    with pytest.raises(ValueError, match="topology"):
        RadioConfig(topology="mesh")
    with pytest.raises(ValueError, match="loopback"):
        TcpEndpoint(host="0.0.0.0")


def _pump_until(endpoint, predicate, rounds: int = 100) -> bytes:
    got = b""
    for _ in range(rounds):
        endpoint.wait_readable(0.02)
        got += endpoint.read()
        if predicate(got):
            break
    return got


@pytest.mark.parametrize("kind", ["pty", "tcp"])
def test_mavlink_station_talks_to_robot_through_endpoint_and_channel(kind):
    endpoint = PtyEndpoint() if kind == "pty" else TcpEndpoint()
    with endpoint:
        dialect()  # registered for mavutil: the MAVLink 2 dialect whatever ran before in this process
        station = mavutil.mavlink_connection(endpoint.address, baud=57600, source_system=255, dialect="clusterspace")
        try:
            robot = mavutil.mavlink.MAVLink(None, srcSystem=1)
            robot.robust_parsing = True
            ch = RadioChannel(RadioConfig(), ["station", "robot1"], np.random.default_rng(0))
            # Station -> radio -> robot.
            station.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            raw = _pump_until(endpoint, lambda b: len(b) >= 21)
            assert raw[0] == 0xFD  # MAVLink 2
            ch.push("station", raw, 0.0)
            msgs = robot.parse_buffer(ch.receive("robot1", 0.1)) or []
            assert [m.get_type() for m in msgs] == ["HEARTBEAT"] and msgs[0].get_srcSystem() == 255
            # Robot -> radio -> station.
            packed = robot.heartbeat_encode(mavutil.mavlink.MAV_TYPE_GROUND_ROVER,
                                            mavutil.mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 4).pack(robot)
            ch.push("robot1", packed, 0.2)
            endpoint.write(ch.receive("station", 0.3))
            msg = station.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0)
            assert msg is not None and msg.get_srcSystem() == 1 and msg.system_status == 4
        finally:
            station.close()
