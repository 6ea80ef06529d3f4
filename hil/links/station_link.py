"""The station's end of the emulated radio and of the CAN bus model, in process, on simulated time.

In a lockstep run the station (station.runtime.StationRuntime) runs inside the HIL process. Its Link is one of
these ``station.link.Link`` backends: the same signed MAVLink bytes (the same Encoder, Verifier, counters and .tlog as
every station link), but sent into the radio channel model or the CAN bus model at the SimClock's time, and received
from what the model delivered to the "station" endpoint by then. Nothing here waits: ``recv`` returns what is there.

``inject(packet)`` hands a packet to the station as if it came over a wire at its end of the link (the positioning
system's CS_TARGET_FIX, docs/lockstep.md): it takes no radio airtime and goes through the same signing policy.
``observers`` (callables) see every message the station accepts, in order (the HIL's fault measurements).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hil.links.canbus.frames import decode
from hil.links.canbus.model import CanBusModel
from hil.links.radio import RadioChannel
from station.clock import SimClock
from station.link import canfd
from station.link.base import Link
from station.link.can_stream import priority_for
from station.link.codec import Encoder, Parser, Verifier

STATION_ENDPOINT = "station"


class _SimLink(Link):
    """Shared part: the injected packets (parsed by their own parser: they never split a radio packet)."""

    def __init__(self, clock: SimClock, encoder: Encoder, verifier: Verifier, tlog: str | Path | None) -> None:
        self._clock = clock
        self._inject_parser = Parser(verifier.key_for)
        self._injected: deque[bytes] = deque()
        self.observers: list[Callable[[Any], None]] = []  # called with each message the station accepts
        super().__init__(encoder, verifier, tlog, tlog_time_us=clock.unix_time_us)

    def recv(self, timeout_s: float = 0.0) -> Any | None:
        msg = super().recv(timeout_s)
        if msg is not None:
            for observe in self.observers:
                observe(msg)
        return msg

    def inject(self, packet: bytes) -> None:
        """Deliver ``packet`` (whole MAVLink bytes) to the station at its next recv, without airtime."""
        self._injected.append(bytes(packet))

    def _take_injected(self) -> list[Any]:
        out: list[Any] = []
        for _ in range(len(self._injected)):
            out += self._inject_parser.feed(self._injected.popleft())
        return out

    def _close_internal(self) -> None:
        self._injected.clear()


class RadioStationLink(_SimLink):
    """The station on the shared radio channel (endpoint "station")."""

    def __init__(self, channel: RadioChannel, clock: SimClock, encoder: Encoder, verifier: Verifier,
                 tlog: str | Path | None = None) -> None:
        if STATION_ENDPOINT not in channel.endpoints:
            raise ValueError(f"the radio channel has no {STATION_ENDPOINT!r} endpoint")
        self._channel = channel
        self._parser = Parser(verifier.key_for)
        self.bytes_received = 0
        super().__init__(clock, encoder, verifier, tlog)

    def _send_packet(self, packet: bytes, msgid: int | None) -> None:
        self._channel.push(STATION_ENDPOINT, packet, self._clock.now_s())

    def _recv_internal(self, timeout_s: float) -> list[Any]:
        data = self._channel.receive(STATION_ENDPOINT, self._clock.now_s())
        self.bytes_received += len(data)
        out = self._parser.feed(data) if data else []
        return out + self._take_injected()


class CanStationLink(_SimLink):
    """The station as a node of the CAN bus model (node "station"), MAVLink cut into frames as station.link.canfd."""

    def __init__(self, bus: CanBusModel, clock: SimClock, encoder: Encoder, verifier: Verifier,
                 tlog: str | Path | None = None) -> None:
        if STATION_ENDPOINT not in bus.nodes:
            raise ValueError(f"the CAN bus model has no {STATION_ENDPOINT!r} node")
        self._bus = bus
        self._segmenter = canfd.Segmenter(encoder.system_id)
        self._frames = CanReceiver(verifier.key_for)
        super().__init__(clock, encoder, verifier, tlog)

    def _send_packet(self, packet: bytes, msgid: int | None) -> None:
        now = self._clock.now_s()
        for frame in self._segmenter.segment(packet, priority_for(msgid)):
            self._bus.push(STATION_ENDPOINT, frame.to_canfd_bytes(), now)

    def _recv_internal(self, timeout_s: float) -> list[Any]:
        out: list[Any] = []
        for raw in self._bus.receive(STATION_ENDPOINT, self._clock.now_s()):
            out += self._frames.feed(raw)
        return out + self._take_injected()

    def _transport_counters(self) -> tuple[int, int]:
        c = self._frames.reassembler.counters
        return c.lost, c.foreign + c.malformed + c.unsynced + c.sources_full


class CanReceiver:
    """MAVLink messages out of the CAN frames one node receives: reassembled per source (station.link.canfd), one
    parser per source node (restarted with its stream); key_for as station.link.codec.Parser's."""

    def __init__(self, key_for: Callable[[int], bytes | None] | None = None) -> None:
        self.reassembler = canfd.Reassembler()
        self._parsers: dict[int, Parser] = {}
        self._key_for = key_for

    def feed(self, raw: bytes) -> list[Any]:
        """The messages completed by one frame (Linux canfd_frame bytes that decoded on the bus model)."""
        frame = decode(raw)
        if frame.is_remote:
            return []
        chunk = self.reassembler.accept(frame.can_id, frame.is_extended, frame.data)
        if chunk is None:
            return []
        if chunk.restart or chunk.node_id not in self._parsers:
            self._parsers[chunk.node_id] = Parser(self._key_for)
        return self._parsers[chunk.node_id].feed(chunk.data)
