"""Radio-modem emulation: one shared half-duplex channel between the station and the robots, in simulated time.

Model (``RadioChannel``): every endpoint (e.g. "station", "robot1", ...) has a FIFO transmit buffer of
``tx_buffer_bytes``; bytes that do not fit are dropped and counted, as a modem without flow control does. Each
``push`` is cut into air packets of at most ``max_packet_bytes``. One transmitter at a time: when the channel is free
(``turnaround_s`` after the previous packet ended) the next sender with a queued packet, in round-robin order after the
previous transmitter, sends its oldest packet; the packet occupies the air for ``len * bits_per_byte / baud`` seconds
and reaches the receivers ``latency_s`` after it ends. Receivers: every other endpoint ("broadcast"), or with
topology "star" the hub (the first endpoint) hears everyone and the others hear only the hub. For each packet and
receiver independently: the whole packet is lost with ``packet_loss_prob``; otherwise each byte is lost with
``byte_loss_prob`` and each remaining byte has one random bit flipped with ``byte_corrupt_prob``.
Every random number is a uniform double of the generator (``Generator.random``): a packet's loss per receiver, then
per byte its flip, its bit and its loss, so hil/native/radio_model.c reproduces the stream from the generator's
state (``NativeRadioChannel``, hil.links.radio_native).

Time is the caller's simulated time: ``push(sender, data, t_s)`` and ``receive(receiver, t_s)`` with ``t_s`` never
decreasing. Randomness comes only from the ``numpy.random.Generator`` passed in; the same seed and the same calls
give the same bytes.

Station-side adapters (``PtyEndpoint``, ``TcpEndpoint``) carry the bytes between the channel and a station process
that opens the endpoint as it would a real radio: ``mavutil.mavlink_connection(endpoint.address, baud=57600)``.
"""

from __future__ import annotations

import errno
import math
import os
import select
import socket
import termios
import tty
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from station.validation import check_choice, check_number, check_settings, setting

TIME_EPS_S = 1e-9


@dataclass(frozen=True)
class RadioConfig:
    """Radio channel settings (defaults: a 57600 baud serial radio modem such as a SiK/3DR radio)."""

    baud: int = setting(57600, positive=True, integer=True, unit="bit/s")
    bits_per_byte: int = setting(10, positive=True, integer=True)
    latency_s: float = setting(0.005, minimum=0.0, unit="s")
    turnaround_s: float = setting(0.0, minimum=0.0, unit="s")
    packet_loss_prob: float = setting(0.0, minimum=0.0, maximum=1.0)
    byte_loss_prob: float = setting(0.0, minimum=0.0, maximum=1.0)
    byte_corrupt_prob: float = setting(0.0, minimum=0.0, maximum=1.0)
    tx_buffer_bytes: int = setting(4096, positive=True, integer=True, unit="bytes")
    max_packet_bytes: int = setting(252, positive=True, integer=True, unit="bytes")
    topology: str = "broadcast"

    def __post_init__(self) -> None:
        check_settings(self)
        check_choice("RadioConfig.topology", self.topology, ("broadcast", "star"))

    @property
    def byte_time_s(self) -> float:
        """Air time of one byte."""
        return self.bits_per_byte / self.baud


@dataclass
class RadioCounters:
    """Channel counters; ``packets_lost``, ``bytes_lost`` and ``bytes_corrupted`` count per receiver."""

    bytes_offered: int = 0
    bytes_overflow: int = 0
    packets_sent: int = 0
    bytes_sent: int = 0
    packets_lost: int = 0
    bytes_lost: int = 0
    bytes_corrupted: int = 0
    bytes_delivered: int = 0
    busy_s: float = 0.0


@dataclass
class _Packet:
    sender: str
    t_queued_s: float
    data: bytes


@dataclass
class _Transmission:
    packet: _Packet
    start_s: float
    end_s: float


class RadioChannel:
    """The shared half-duplex channel (see the module docstring)."""

    def __init__(self, config: RadioConfig, endpoints: Sequence[str], rng: np.random.Generator) -> None:
        names = list(endpoints)
        if len(names) < 2 or len(set(names)) != len(names):
            raise ValueError(f"endpoints must be two or more unique names, got {names}")
        self.config = config
        self.endpoints = tuple(names)
        self._rng = rng
        self._queues: dict[str, deque[_Packet]] = {n: deque() for n in names}
        self._queued_bytes = dict.fromkeys(names, 0)
        self._inbox: dict[str, bytearray] = {n: bytearray() for n in names}
        self._in_flight: deque[tuple[float, str, bytes]] = deque()
        self._current: _Transmission | None = None
        self._free_at_s = 0.0
        self._last_sender_index = len(names) - 1
        self._now_s = 0.0
        self._busy_done_s = 0.0
        self._queued_packets = 0
        self._pushed = False
        self._loss_prob = config.packet_loss_prob
        self.counters = RadioCounters()

    # --- public API ----------------------------------------------------------------------------------------------
    def push(self, sender: str, data: bytes, t_s: float) -> int:
        """Queue ``data`` from ``sender`` at time ``t_s``; return how many bytes were queued (the rest overflowed).

        Raises ValueError for an unknown sender or a time earlier than a previous call's.
        """
        self._check_name(sender)
        self.advance(t_s)
        data = bytes(data)
        self.counters.bytes_offered += len(data)
        room = self.config.tx_buffer_bytes - self._queued_bytes[sender]
        accepted = data[:max(room, 0)]
        self.counters.bytes_overflow += len(data) - len(accepted)
        step = self.config.max_packet_bytes
        for i in range(0, len(accepted), step):
            self._queues[sender].append(_Packet(sender, t_s, accepted[i:i + step]))
            self._queued_packets += 1
        self._queued_bytes[sender] += len(accepted)
        self._pushed = True
        self.advance(t_s)
        return len(accepted)

    def receive(self, receiver: str, t_s: float) -> bytes:
        """Return the bytes delivered to ``receiver`` up to time ``t_s`` and not yet returned."""
        self._check_name(receiver)
        self.advance(t_s)
        out = bytes(self._inbox[receiver])
        self._inbox[receiver].clear()
        return out

    def advance(self, t_s: float) -> None:
        """Run the channel up to time ``t_s`` (transmissions and deliveries). Raises ValueError if time goes back."""
        t_s = float(t_s)
        if not math.isfinite(t_s) or t_s < self._now_s - TIME_EPS_S:
            raise ValueError(f"time must be finite and never decrease: got {t_s} after {self._now_s}")
        if t_s <= self._now_s and not self._pushed:
            return  # nothing queued and no time passed since the last call: nothing can change
        self._now_s = max(self._now_s, t_s)
        self._pushed = False
        current = self._current
        busy = current is not None and current.end_s > t_s + TIME_EPS_S
        idle = current is None and self._queued_packets == 0
        for _ in range(0 if busy or idle else 2 * self._queued_packets + 2):
            if self._current is not None:
                if self._current.end_s > t_s + TIME_EPS_S:
                    break
                self._finish(self._current)
                self._current = None
            if not self._start_next(t_s):
                break
        while self._in_flight and self._in_flight[0][0] <= t_s + TIME_EPS_S:
            _, receiver, data = self._in_flight.popleft()
            self._inbox[receiver] += data
            self.counters.bytes_delivered += len(data)

    def set_packet_loss(self, prob: float | None) -> None:
        """Packet loss probability for the packets whose transmission ends from now on (a fault schedule's radio
        loss or outage); None restores the configured ``packet_loss_prob``. Raises ValueError outside [0, 1]."""
        if prob is None:
            prob = self.config.packet_loss_prob
        self._loss_prob = check_number("packet loss probability", prob, minimum=0.0, maximum=1.0)

    def utilization(self, t_s: float | None = None) -> float:
        """Fraction of the time from 0 to ``t_s`` (default: now) the channel was transmitting."""
        t = self._now_s if t_s is None else float(t_s)
        if t <= 0.0:
            return 0.0
        busy = self._busy_done_s
        if self._current is not None:
            busy += max(0.0, min(t, self._current.end_s) - self._current.start_s)
        return min(busy / t, 1.0)

    def next_event_s(self) -> float | None:
        """Time of the next transmission end or delivery (None when idle), for an event-driven caller."""
        times = [self._in_flight[0][0]] if self._in_flight else []
        if self._current is not None:
            times.append(self._current.end_s)
        elif any(self._queues.values()):
            times.append(max(self._free_at_s, self._now_s))
        return min(times) if times else None

    def queued_bytes(self, sender: str) -> int:
        """Bytes waiting in ``sender``'s transmit buffer (the packet on the air excluded)."""
        self._check_name(sender)
        return self._queued_bytes[sender]

    # --- internals ---------------------------------------------------------------------------------------------
    def _check_name(self, name: str) -> None:
        if name not in self._queues:
            raise ValueError(f"unknown radio endpoint {name!r} (known: {', '.join(self.endpoints)})")

    def _start_next(self, t_s: float) -> bool:
        heads = [(i, q[0]) for i, q in enumerate(self._queues.values()) if q]
        if not heads:
            return False
        start = max(self._free_at_s, min(p.t_queued_s for _, p in heads))
        if start > t_s + TIME_EPS_S:
            return False
        n = len(self.endpoints)
        ready = [i for i, p in heads if p.t_queued_s <= start + TIME_EPS_S]
        index = min(ready, key=lambda i: (i - self._last_sender_index - 1) % n)
        sender = self.endpoints[index]
        packet = self._queues[sender].popleft()
        self._queued_packets -= 1
        self._queued_bytes[sender] -= len(packet.data)
        self._last_sender_index = index
        duration = len(packet.data) * self.config.byte_time_s
        self._current = _Transmission(packet, start, start + duration)
        return True

    def _receivers(self, sender: str) -> list[str]:
        if self.config.topology == "star" and sender != self.endpoints[0]:
            return [self.endpoints[0]]
        return [n for n in self.endpoints if n != sender]

    def _finish(self, tx: _Transmission) -> None:
        c = self.config
        raw = tx.packet.data
        self.counters.packets_sent += 1
        self.counters.bytes_sent += len(raw)
        self._busy_done_s += tx.end_s - tx.start_s
        self.counters.busy_s = self._busy_done_s
        self._free_at_s = tx.end_s + c.turnaround_s
        damages = c.byte_corrupt_prob > 0.0 or c.byte_loss_prob > 0.0
        for receiver in self._receivers(tx.packet.sender):
            # Per receiver, a fixed number of draws for each effect that is switched on (probability > 0), whatever
            # the outcome, so a given configuration and seed always give the same stream.
            if self._loss_prob > 0.0 and self._rng.random() < self._loss_prob:
                self.counters.packets_lost += 1
                self.counters.bytes_lost += len(raw)
                continue
            received = self._damage(raw) if damages else raw
            self._in_flight.append((tx.end_s + c.latency_s, receiver, received))

    def _damage(self, raw: bytes) -> bytes:
        """One receiver's copy of a packet after byte corruption and byte loss (counted)."""
        c = self.config
        data = np.frombuffer(raw, dtype=np.uint8)
        received = data
        if c.byte_corrupt_prob > 0.0:
            flip = self._rng.random(data.size) < c.byte_corrupt_prob
            # Uniform doubles only (the bit from one more), so a C model drawing from the same PCG64 stream
            # (hil/native/radio_model.c) gives the same bytes.
            bits = (self._rng.random(data.size) * 8.0).astype(np.uint8)
            received = np.where(flip, data ^ (np.uint8(1) << bits), data)
            corrupted = flip
        else:
            corrupted = np.zeros(data.size, dtype=bool)
        if c.byte_loss_prob > 0.0:
            keep = self._rng.random(data.size) >= c.byte_loss_prob
            received = received[keep]
            corrupted = corrupted[keep]
            self.counters.bytes_lost += int(data.size - keep.sum())
        self.counters.bytes_corrupted += int(corrupted.sum())
        return received.tobytes()


class StationEndpoint(ABC):
    """The station's side of the radio: a device a station opens as a real radio (``address``).

    ``read()`` returns what the station wrote (never blocks); ``write(data)`` sends to the station (never blocks:
    bytes that the station does not read fast enough are kept up to ``max_pending_bytes``, then dropped and counted
    in ``dropped_bytes``, as on a serial line without flow control). ``close()`` may be called twice.
    """

    address: str

    def __init__(self, max_pending_bytes: int = 65536) -> None:
        self.max_pending_bytes = max_pending_bytes
        self.dropped_bytes = 0
        self._closed = False

    @abstractmethod
    def read(self) -> bytes:
        """Return all bytes the station has written since the last call (b"" if none)."""

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Send ``data`` to the station."""

    @abstractmethod
    def fileno_list(self) -> list[int]:
        """File descriptors to wait on for readability."""

    @abstractmethod
    def close(self) -> None:
        """Release the endpoint (idempotent)."""

    def wait_readable(self, timeout_s: float) -> bool:
        """Wait at most ``timeout_s`` for the station to write; True if something is readable."""
        fds = self.fileno_list()
        if not fds:
            return False
        readable, _, _ = select.select(fds, [], [], max(timeout_s, 0.0))
        return bool(readable)

    def _flush(self, fd_write: Callable[[bytes], int], pending: bytearray, data: bytes) -> None:
        pending += data
        for _ in range(64):
            if not pending:
                break
            try:
                n = fd_write(bytes(pending))
            except (BlockingIOError, InterruptedError):
                break
            del pending[:n]
        overflow = len(pending) - self.max_pending_bytes
        if overflow > 0:
            del pending[:overflow]
            self.dropped_bytes += overflow

    def __enter__(self) -> StationEndpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class PtyEndpoint(StationEndpoint):
    """A pseudo-terminal: the station opens ``address`` (the slave path, e.g. /dev/pts/7) as a serial port.

    The pty's own buffer is the modem's: what does not fit is dropped and counted (``max_pending_bytes`` 0), as on a
    serial line nobody reads. A station that opens the pty later flushes that buffer and sees only fresh bytes; a
    queue here would hand it seconds of old telemetry after it opened."""

    def __init__(self, max_pending_bytes: int = 0) -> None:
        super().__init__(max_pending_bytes)
        self._master, self._slave = os.openpty()
        # Raw line discipline: no echo, no line editing, no CR/LF translation; the station sets its own baud.
        tty.setraw(self._slave, termios.TCSANOW)
        os.set_blocking(self._master, False)
        self.address = os.ttyname(self._slave)
        self._pending = bytearray()

    def read(self) -> bytes:
        if self._closed:
            return b""
        chunks = []
        for _ in range(1024):
            try:
                chunk = os.read(self._master, 4096)
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno == errno.EIO:
                    break
                raise
            if not chunk:
                break
            chunks.append(chunk)
        return b"".join(chunks)

    def write(self, data: bytes) -> None:
        if not self._closed:
            self._flush(lambda b: os.write(self._master, b), self._pending, data)

    def fileno_list(self) -> list[int]:
        return [] if self._closed else [self._master]

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            os.close(self._master)
            os.close(self._slave)


class TcpEndpoint(StationEndpoint):
    """A loopback TCP server: the station connects to ``address`` ("tcp:127.0.0.1:PORT").

    Several stations may connect: each gets every byte written, and the bytes of all are read.
    ``port=0`` picks a free port. Only loopback hosts are accepted.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, max_pending_bytes: int = 65536) -> None:
        if host not in ("127.0.0.1", "::1", "localhost"):
            raise ValueError(f"TcpEndpoint host must be a loopback address, got {host!r}")
        super().__init__(max_pending_bytes)
        family = socket.AF_INET6 if host == "::1" else socket.AF_INET
        self._server = socket.socket(family, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind((host, port))
        self._server.listen(4)
        self._server.setblocking(False)
        self.port = int(self._server.getsockname()[1])
        self.address = f"tcp:{'[::1]' if host == '::1' else host}:{self.port}"
        self._clients: list[tuple[socket.socket, bytearray]] = []

    @property
    def client_count(self) -> int:
        """Number of connected stations."""
        self._accept()
        return len(self._clients)

    def _accept(self) -> None:
        for _ in range(16):
            if self._closed:
                return
            try:
                conn, _ = self._server.accept()
            except (BlockingIOError, InterruptedError):
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._clients.append((conn, bytearray()))

    def read(self) -> bytes:
        self._accept()
        chunks: list[bytes] = []
        for conn, pending in list(self._clients):
            for _ in range(1024):
                try:
                    chunk = conn.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    chunk = b""
                if not chunk:
                    self._drop(conn, pending)
                    break
                chunks.append(chunk)
        return b"".join(chunks)

    def write(self, data: bytes) -> None:
        self._accept()
        for conn, pending in list(self._clients):
            try:
                self._flush(conn.send, pending, data)
            except OSError:
                self._drop(conn, pending)

    def _drop(self, conn: socket.socket, pending: bytearray) -> None:
        self._clients = [(c, p) for c, p in self._clients if c is not conn]
        conn.close()

    def fileno_list(self) -> list[int]:
        if self._closed:
            return []
        return [self._server.fileno()] + [c.fileno() for c, _ in self._clients]

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            for conn, _ in self._clients:
                conn.close()
            self._clients = []
            self._server.close()
