"""Station clocks: SimClock moves only when told (and never backwards); WallClock is monotonic."""

from __future__ import annotations

import math

import pytest

from station.clock import Clock, SimClock, WallClock


def test_sim_clock_moves_only_by_advance_set_and_sleep_until() -> None:
    clock = SimClock()
    assert clock.now_s() == 0.0
    assert clock.advance(0.05) == pytest.approx(0.05)
    clock.set(1.0)
    clock.sleep_until(0.5)  # in the past: nothing happens
    assert clock.now_s() == 1.0
    clock.sleep_until(2.5)
    assert clock.now_s() == 2.5


@pytest.mark.parametrize("bad", [-0.01, math.nan, math.inf, "1", True])
def test_sim_clock_refuses_to_go_backwards_or_take_non_numbers(bad: object) -> None:
    clock = SimClock(1.0)
    with pytest.raises(ValueError):
        clock.advance(bad)  # type: ignore[arg-type]
    assert clock.now_s() == 1.0


def test_sim_clock_refuses_an_earlier_time_and_a_negative_start() -> None:
    clock = SimClock(2.0)
    with pytest.raises(ValueError, match="backwards"):
        clock.set(1.0)
    with pytest.raises(ValueError, match="start_s"):
        SimClock(-1.0)


def test_sim_clock_signing_timestamps_follow_simulated_time_and_repeat_from_run_to_run() -> None:
    a, b = SimClock(), SimClock()
    first = a.signing_timestamp_10us()
    assert first == b.signing_timestamp_10us() and first > 0
    a.advance(0.25)
    assert a.signing_timestamp_10us() - first == 25_000


def test_wall_clock_is_monotonic_and_both_clocks_satisfy_the_protocol() -> None:
    clock = WallClock()
    readings = [clock.now_s() for _ in range(100)]
    assert readings == sorted(readings) and readings[0] >= 0.0
    clock.sleep_until(clock.now_s() - 1.0)  # in the past: returns at once
    assert isinstance(clock, Clock) and isinstance(SimClock(), Clock)
    with pytest.raises(ValueError):
        clock.sleep_until(math.nan)
