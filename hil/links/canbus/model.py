"""The CAN FD bus on simulated time, for lockstep runs: arbitration, frame times, delivery and a candump log.

Every node ("station", "robot1", ...) queues whole Linux frames (``hil.links.canbus.frames``) at a simulated time in its
own transmit FIFO (a controller sends its frames in order, so a MAVLink packet cut into several frames stays in order).
One frame is on the bus at a time: when the bus is free, of the nodes' oldest frames the one with the lowest
arbitration key wins, occupies the bus for ``frame_time_s`` at the nominal / data bitrate, and at its end reaches every
other node. ``candump -L`` lines are stamped with the simulated time of the frame's end (seconds since the start), so
the same run gives the same log. Malformed datagrams are dropped and counted. No clocks, no randomness.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TextIO

from hil.links.canbus.frames import Frame, MalformedFrameError, candump_line, decode, frame_time_s

TIME_EPS_S = 1e-9


@dataclass
class CanModelCounters:
    frames_sent: int = 0
    deliveries: int = 0
    malformed: int = 0
    busy_s: float = 0.0
    sent_by_node: dict[str, int] = field(default_factory=dict)


class CanBusModel:
    """The simulated bus between named nodes (see the module docstring)."""

    def __init__(self, nodes: Sequence[str], bitrate: int, data_bitrate: int, log: TextIO | None = None,
                 channel_name: str = "vcan0") -> None:
        names = list(nodes)
        if len(names) < 2 or len(set(names)) != len(names):
            raise ValueError(f"nodes must be two or more unique names, got {names}")
        if bitrate <= 0 or data_bitrate <= 0:
            raise ValueError(f"bitrates must be > 0, got {bitrate} and {data_bitrate}")
        self.nodes = tuple(names)
        self.bitrate = int(bitrate)
        self.data_bitrate = int(data_bitrate)
        self._log = log
        self._channel = channel_name
        self._queues: dict[str, deque[tuple[float, Frame]]] = {n: deque() for n in names}
        self._queued = 0
        self._inbox: dict[str, list[bytes]] = {n: [] for n in names}
        self._free_at_s = 0.0
        self._now_s = 0.0
        self.counters = CanModelCounters(sent_by_node=dict.fromkeys(names, 0))

    def push(self, sender: str, raw: bytes, t_s: float) -> bool:
        """Queue one datagram from ``sender`` at ``t_s``; False (counted) when it is not a valid frame."""
        if sender not in self._inbox:
            raise ValueError(f"unknown CAN node {sender!r} (known: {', '.join(self.nodes)})")
        self.advance(t_s)
        try:
            frame = decode(raw)
        except MalformedFrameError:
            self.counters.malformed += 1
            return False
        self._queues[sender].append((t_s, frame))
        self._queued += 1
        self.counters.sent_by_node[sender] += 1
        return True

    def receive(self, node: str, t_s: float) -> list[bytes]:
        """The datagrams delivered to ``node`` up to ``t_s`` and not yet returned, in bus order."""
        self.advance(t_s)
        out = self._inbox[node]
        self._inbox[node] = []
        return out

    def advance(self, t_s: float) -> None:
        """Run the bus up to ``t_s``; every frame whose transmission ends by then is delivered."""
        if t_s < self._now_s - TIME_EPS_S:
            raise ValueError(f"time must never decrease: got {t_s} after {self._now_s}")
        self._now_s = max(self._now_s, t_s)
        for _ in range(self._queued + 1):
            heads = [(q[0][0], name) for name, q in self._queues.items() if q]
            if not heads:
                return
            start = max(self._free_at_s, min(t for t, _ in heads))
            if start > t_s + TIME_EPS_S:
                return
            # Arbitration among the nodes' oldest frames queued by the time the bus is free.
            sender = min((self._queues[name][0][1].arbitration_key(), name) for t, name in heads
                         if t <= start + TIME_EPS_S)[1]
            frame = self._queues[sender][0][1]
            duration = frame_time_s(frame, self.bitrate, self.data_bitrate)
            end = start + duration
            if end > t_s + TIME_EPS_S:
                return
            self._queues[sender].popleft()
            self._queued -= 1
            self._free_at_s = end
            self._deliver(sender, frame, end, duration)

    def _deliver(self, sender: str, frame: Frame, end_s: float, duration_s: float) -> None:
        c = self.counters
        c.frames_sent += 1
        c.busy_s += duration_s
        for node, box in self._inbox.items():
            if node != sender:
                box.append(frame.raw)
                c.deliveries += 1
        if self._log is not None:
            self._log.write(candump_line(frame, end_s, self._channel) + "\n")

    def utilization(self) -> float:
        """Fraction of the time so far the bus carried frames."""
        return min(self.counters.busy_s / self._now_s, 1.0) if self._now_s > 0 else 0.0
