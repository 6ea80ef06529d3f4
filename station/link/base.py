"""Transport abstraction of the station link (like python-can's BusABC): one Link per connection.

A backend implements _send_packet (raw MAVLink bytes out), _recv_internal (wait at most timeout_s, return parsed
messages, signing policy not yet applied) and _close_internal. The public loop, the signing policy, counters,
.tlog logging and the closed state live here.
"""

from __future__ import annotations

import struct
import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, BinaryIO

from station.link.codec import Encoder, RxCounters, Verifier

MAX_RECV_POLLS = 100_000  # bound on backend polls in one recv() call, on top of the time bound


class LinkError(Exception):
    """Base of every link failure."""


class LinkTimeout(LinkError):  # noqa: N818 (named as python-can's and the link API's users expect)
    """An awaited message did not arrive in time."""


class LinkClosed(LinkError):  # noqa: N818 (named as python-can's and the link API's users expect)
    """The link was closed (by the caller or by the peer)."""


@dataclass(frozen=True)
class LinkCounters:
    """Snapshot of a link's counters; rx_* as firmware/core/mav_codec.h, can_* as canfd_stream.h."""

    sent_packets: int
    sent_bytes: int
    rx_accepted: int
    rx_crc_errors: int
    rx_unsigned_rejected: int
    rx_bad_signature: int
    rx_replayed: int
    rx_streams_full: int
    rx_garbage: int
    can_lost_frames: int = 0
    can_dropped_frames: int = 0
    rx_unknown_msgid: int = 0
    rx_bad_flags: int = 0
    rx_bad_length: int = 0
    rx_too_old: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


def wall_time_us() -> int:
    """Unix time in microseconds (the .tlog time stamp of a link on wall time)."""
    return int(time.time() * 1e6)


class TlogWriter:
    """Writes packets as a standard .tlog: 8-byte big-endian Unix time in microseconds, then the raw packet.

    time_us gives the stamp: wall time by default; a link on simulated time passes its clock, so a HIL log is
    stamped with the simulated instants (and the same seed gives the same file).
    """

    def __init__(self, path: str | Path, time_us: Callable[[], int] = wall_time_us) -> None:
        self._file: BinaryIO | None = open(path, "ab")  # noqa: SIM115 (closed in close())
        self._time_us = time_us

    def write(self, packet: bytes) -> None:
        if self._file is not None:
            self._file.write(struct.pack(">Q", self._time_us()) + packet)
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class Link(ABC):
    """A signed MAVLink 2 link. send(msg), recv(timeout_s), counters, close(); usable with `with`."""

    def __init__(self, encoder: Encoder, verifier: Verifier, tlog: str | Path | None = None,
                 tlog_time_us: Callable[[], int] = wall_time_us) -> None:
        self._encoder = encoder
        self._verifier = verifier
        self._pending: deque[Any] = deque()
        self._sent_packets = 0
        self._sent_bytes = 0
        self._closed = False
        self._tlog = TlogWriter(tlog, tlog_time_us) if tlog is not None else None

    # -- public API -------------------------------------------------------------------------------------------
    def send(self, msg: Any, timestamp_10us: int | None = None) -> None:
        """Encode (and sign, unless signing is off) one message of the clusterspace dialect and send it."""
        self._check_open()
        packet = self._encoder.encode(msg, timestamp_10us)
        self.send_packet(packet, msg.get_msgId())

    def send_packet(self, packet: bytes, msgid: int | None = None) -> None:
        """Send already-encoded MAVLink bytes unchanged (relays, tools, replay tests)."""
        self._check_open()
        self._send_packet(bytes(packet), msgid)
        self._sent_packets += 1
        self._sent_bytes += len(packet)
        if self._tlog is not None:
            self._tlog.write(bytes(packet))

    def recv(self, timeout_s: float = 0.0) -> Any | None:
        """Return the next accepted message, waiting at most timeout_s seconds (0: do not wait); None if none came.

        Dropped and rejected packets (bad CRC, impossible headers, unsigned, bad signature, replayed, too old) are
        counted and skipped.
        Raises LinkClosed when the link is closed, ValueError for a negative or non-finite timeout.
        """
        if not timeout_s >= 0.0 or timeout_s == float("inf"):
            raise ValueError(f"timeout_s must be a finite number >= 0, got {timeout_s}")
        self._check_open()
        deadline = time.monotonic() + timeout_s
        for _ in range(MAX_RECV_POLLS):
            if self._pending:
                return self._pending.popleft()
            remaining = deadline - time.monotonic()
            for msg in self._recv_internal(max(remaining, 0.0)):
                if self._verifier.accept(msg):
                    self._pending.append(msg)
                    if self._tlog is not None:
                        self._tlog.write(bytes(msg.get_msgbuf()))
            if not self._pending and remaining <= 0.0:
                return None
        return self._pending.popleft() if self._pending else None

    def wait_for(self, msg_type: str, timeout_s: float) -> Any:
        """Return the first accepted message of msg_type (e.g. "CS_ROBOT_STATE"); others are dropped.

        Raises LinkTimeout when none arrives within timeout_s seconds.
        """
        deadline = time.monotonic() + timeout_s
        for _ in range(MAX_RECV_POLLS):
            remaining = deadline - time.monotonic()
            if remaining < 0.0:
                break
            msg = self.recv(remaining)
            if msg is not None and msg.get_type() == msg_type:
                return msg
        raise LinkTimeout(f"no {msg_type} within {timeout_s} s")

    @property
    def counters(self) -> LinkCounters:
        rx: RxCounters = self._verifier.counters
        lost, dropped = self._transport_counters()
        return LinkCounters(
            sent_packets=self._sent_packets, sent_bytes=self._sent_bytes, rx_accepted=rx.accepted,
            rx_crc_errors=rx.crc_errors, rx_unsigned_rejected=rx.unsigned_rejected,
            rx_bad_signature=rx.bad_signature, rx_replayed=rx.replayed, rx_streams_full=rx.streams_full,
            rx_garbage=rx.garbage, can_lost_frames=lost, can_dropped_frames=dropped,
            rx_unknown_msgid=rx.unknown_msgid, rx_bad_flags=rx.bad_flags, rx_bad_length=rx.bad_length,
            rx_too_old=rx.too_old,
        )

    def source_counters(self, system_id: int) -> RxCounters:
        """A copy of the drops counted for a source with a key of its own (Verifier source_keys); zeros otherwise."""
        counters = self._verifier.source_counters.get(system_id)
        return replace(counters) if counters is not None else RxCounters()  # a shallow copy: the fields are ints

    def log_only(self, msg: Any) -> None:
        """Encode msg (signed as if sent) into the .tlog only, without sending it (the station's own diagnostics);
        nothing happens without a .tlog."""
        self._check_open()
        if self._tlog is not None:
            self._tlog.write(self._encoder.encode(msg))

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Release the transport; safe to call more than once."""
        if self._closed:
            return
        self._closed = True
        try:
            self._close_internal()
        finally:
            if self._tlog is not None:
                self._tlog.close()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- backend hooks ----------------------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise LinkClosed("link is closed")

    def _transport_counters(self) -> tuple[int, int]:
        """(frames lost, frames dropped) of a framed transport; 0, 0 for byte streams."""
        return 0, 0

    @abstractmethod
    def _send_packet(self, packet: bytes, msgid: int | None) -> None: ...

    @abstractmethod
    def _recv_internal(self, timeout_s: float) -> list[Any]:
        """Wait at most timeout_s for input; return the parsed messages (signing policy not applied)."""

    @abstractmethod
    def _close_internal(self) -> None: ...
