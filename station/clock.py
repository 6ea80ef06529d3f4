"""Clocks of the station loop: WallClock (monotonic time, real sleeps) and SimClock (simulated time, advanced by a
caller such as the HIL harness). Both give seconds as floats; the loop never reads time.time() itself.

    clock = SimClock()                  # t = 0 s
    clock.advance(0.05)                 # the HIL moves simulated time; the station's next cycle sees t = 0.05 s
"""

from __future__ import annotations

import math
import time
from typing import Protocol, runtime_checkable

__all__ = ["MAVLINK_EPOCH_UNIX_S", "MAX_SLEEP_S", "Clock", "SimClock", "WallClock"]

MAX_SLEEP_S = 1.0  # the longest single sleep_until() on the wall clock; a later deadline returns early
MAVLINK_EPOCH_UNIX_S = 1420070400  # 2015-01-01 00:00:00 UTC, the epoch of MAVLink signing timestamps
# SimClock signing timestamps: simulated time 0 maps to this Unix time (2024-01-01 00:00:00 UTC), so signed
# packets of a simulated run are identical from run to run and still look like plausible MAVLink timestamps.
SIM_SIGNING_EPOCH_UNIX_S = 1704067200


def _check_time(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{name}: must be a finite number of seconds, got {value!r}")
    return float(value)


@runtime_checkable
class Clock(Protocol):
    """What the station loop needs from time."""

    def now_s(self) -> float:
        """Current time in seconds (monotonic, arbitrary origin)."""
        ...

    def sleep_until(self, t_s: float) -> None:
        """Wait until now_s() >= t_s (at most MAX_SLEEP_S per call on the wall clock); return at once if past."""
        ...

    def signing_timestamp_10us(self) -> int:
        """A MAVLink signing timestamp for now: 10 us units since 2015-01-01 UTC, never decreasing."""
        ...


class WallClock:
    """Monotonic wall time; sleep_until() really sleeps (bounded by MAX_SLEEP_S per call)."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def sleep_until(self, t_s: float) -> None:
        remaining = _check_time(t_s, "t_s") - self.now_s()
        if remaining > 0.0:
            time.sleep(min(remaining, MAX_SLEEP_S))

    def signing_timestamp_10us(self) -> int:
        return int((time.time() - MAVLINK_EPOCH_UNIX_S) * 100_000)


class SimClock:
    """Simulated time that moves only when the owner calls advance() or set(); sleep_until() jumps forward.

    The HIL harness owns one, advances it by its step and calls StationRuntime.cycle() on the station's schedule.
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = _check_time(start_s, "start_s")
        if self._t < 0.0:
            raise ValueError(f"start_s: must be >= 0, got {start_s!r}")

    def now_s(self) -> float:
        return self._t

    def advance(self, dt_s: float) -> float:
        """Move time forward by dt_s >= 0 seconds; return the new time. Raises ValueError for a bad dt_s."""
        dt = _check_time(dt_s, "dt_s")
        if dt < 0.0:
            raise ValueError(f"dt_s: simulated time cannot go backwards, got {dt_s!r}")
        self._t += dt
        return self._t

    def set(self, t_s: float) -> None:
        """Set the time to t_s (not earlier than now). Raises ValueError otherwise."""
        t = _check_time(t_s, "t_s")
        if t < self._t:
            raise ValueError(f"t_s: simulated time cannot go backwards (now {self._t}, asked {t_s!r})")
        self._t = t

    def sleep_until(self, t_s: float) -> None:
        """Jump to t_s when it is later than now (nothing waits in simulated time)."""
        t = _check_time(t_s, "t_s")
        if t > self._t:
            self._t = t

    def unix_time_us(self) -> int:
        """Simulated time as Unix time in microseconds from SIM_SIGNING_EPOCH_UNIX_S (for .tlog stamps)."""
        return int(round((SIM_SIGNING_EPOCH_UNIX_S + self._t) * 1e6))

    def signing_timestamp_10us(self) -> int:
        """Deterministic signing time: SIM_SIGNING_EPOCH_UNIX_S + simulated time, in 10 us units."""
        return int(round((SIM_SIGNING_EPOCH_UNIX_S - MAVLINK_EPOCH_UNIX_S + self._t) * 100_000))
