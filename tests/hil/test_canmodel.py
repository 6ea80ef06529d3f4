"""The simulated-time CAN bus: per-node order, arbitration between nodes, frame times, deterministic log."""

from __future__ import annotations

import io

import pytest

from hil.links.canbus.frames import decode, encode, frame_time_s
from hil.links.canbus.model import CanBusModel


def test_a_nodes_frames_keep_their_order_although_later_ids_win_arbitration() -> None:
    bus = CanBusModel(["station", "robot1"], 1_000_000, 5_000_000)
    first, second = encode(0x0A800001, bytes(64), brs=True), encode(0x02000002, bytes(8), brs=True)
    bus.push("station", first, 0.0)
    bus.push("station", second, 0.0)
    got = bus.receive("robot1", 0.01)
    assert got == [first, second]


def test_lowest_id_wins_between_nodes_and_frames_take_their_bus_time() -> None:
    bus = CanBusModel(["a", "b", "c"], 500_000, 2_000_000)
    low, high = encode(0x100, bytes(8), is_extended=False, is_fd=False), encode(0x200, bytes(8), is_extended=False,
                                                                              is_fd=False)
    bus.push("b", high, 0.0)
    bus.push("a", low, 0.0)
    one = frame_time_s(decode(low), 500_000)
    assert bus.receive("c", one * 0.99) == []
    assert bus.receive("c", one * 1.01) == [low]
    assert bus.receive("c", 2 * one * 1.01) == [high]
    assert bus.receive("a", 1.0) == [high] and bus.receive("b", 1.0) == [low]  # never back to the sender
    assert bus.counters.frames_sent == 2 and 0 < bus.utilization() < 1


def test_malformed_datagram_is_dropped_and_counted_and_time_cannot_go_back() -> None:
    bus = CanBusModel(["a", "b"], 1_000_000, 1_000_000)
    assert not bus.push("a", b"\x00" * 10, 0.0)
    assert bus.counters.malformed == 1 and bus.receive("b", 1.0) == []
    with pytest.raises(ValueError):
        bus.receive("b", 0.5)


def test_candump_log_is_stamped_with_simulated_time() -> None:
    def run() -> str:
        log = io.StringIO()
        bus = CanBusModel(["a", "b"], 1_000_000, 5_000_000, log=log)
        for k in range(5):
            bus.push("a", encode(0x12345 + k, bytes([k] * 12), brs=True), 0.01 * k)
        bus.receive("b", 1.0)
        return log.getvalue()
    text = run()
    assert text == run() and len(text.splitlines()) == 5
    assert text.startswith("(0.000073) vcan0 00012345##5") and "(0.010073)" in text
