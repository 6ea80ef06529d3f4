"""The user-space CAN FD bus server: a Unix SOCK_SEQPACKET socket that relays every frame to every other client.

Each datagram a client sends must be one Linux ``struct canfd_frame`` (72 bytes) or ``struct can_frame`` (16 bytes);
anything else is dropped and counted (``BusCounters.malformed`` by reason). A valid frame is relayed, byte for byte,
to every other connected client (not back to its sender) and written to the candump log if one is open.

Timing: without a bitrate a frame is relayed as soon as it is read. With ``bitrate`` the bus is shared like a real
one: frames wait until the bus is free, the pending frame with the lowest id wins arbitration, and each frame is
relayed when its bit time (``frames.frame_time_s``) has passed. This runs in real (monotonic) time: the bus links
real processes.

A zero-length read means the client closed its end (SOCK_SEQPACKET cannot tell it from an empty datagram).
A client whose socket buffer is full misses that frame (counted in ``overruns``), as a slow SocketCAN reader does.
Use in-process (``with BusServer(path) as bus:`` runs a background thread; or ``open()`` then ``poll(timeout_s)``
yourself) or as ``python -m hil.links.canbus serve PATH [--bitrate N] [--log FILE]``.
"""

from __future__ import annotations

import heapq
import os
import selectors
import socket
import stat
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TextIO

from hil.links.canbus.frames import CANFD_MTU, Frame, MalformedFrameError, candump_line, decode, frame_time_s

MAX_UNIX_PATH_BYTES = 107
POLL_SLICE_S = 0.05


@dataclass
class BusCounters:
    """Bus counters: frames read from clients, deliveries to clients, and what was dropped."""

    clients_connected: int = 0
    clients_total: int = 0
    frames_received: int = 0
    frames_on_bus: int = 0
    deliveries: int = 0
    overruns: int = 0
    malformed: int = 0
    malformed_by_reason: dict[str, int] = field(default_factory=dict)
    busy_s: float = 0.0


class BusServer:
    """A CAN FD bus on a Unix SOCK_SEQPACKET path (see the module docstring).

    ``bitrate`` (bit/s, None = no delay) and ``data_bitrate`` (bit/s for the data phase of BRS frames, default the
    bitrate). ``log_path`` receives a candump -L log with ``clock()`` timestamps (default: wall-clock seconds).
    """

    def __init__(self, path: str, bitrate: int | None = None, data_bitrate: int | None = None,
                 log_path: str | None = None, channel_name: str = "vcan0",
                 clock: Callable[[], float] = time.time, max_clients: int = 64) -> None:
        if len(os.fsencode(path)) > MAX_UNIX_PATH_BYTES:
            raise ValueError(f"bus path is {len(os.fsencode(path))} bytes, a Unix socket path allows at most "
                             f"{MAX_UNIX_PATH_BYTES}: {path}")
        for name, rate in (("bitrate", bitrate), ("data_bitrate", data_bitrate)):
            if rate is not None and (isinstance(rate, bool) or not isinstance(rate, int) or rate <= 0):
                raise ValueError(f"{name} must be a positive integer (bit/s) or None, got {rate!r}")
        if data_bitrate is not None and bitrate is None:
            raise ValueError("data_bitrate needs a bitrate")
        self.path = path
        self.bitrate = bitrate
        self.data_bitrate = data_bitrate
        self.log_path = log_path
        self.channel_name = channel_name
        self.max_clients = max_clients
        self.counters = BusCounters()
        self._clock = clock
        self._listener: socket.socket | None = None
        self._selector: selectors.BaseSelector | None = None
        self._clients: dict[int, socket.socket] = {}
        self._log: TextIO | None = None
        self._pending: list[tuple[tuple[int, int, int, int], int, int, Frame]] = []  # (key, seq, sender fd, frame)
        self._seq = 0
        self._on_bus: tuple[float, int, Frame] | None = None  # (end time, sender fd, frame)
        self._bus_free_at = 0.0
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()

    # --- life cycle ----------------------------------------------------------------------------------------------
    def open(self) -> None:
        """Bind and listen at ``path`` (a stale socket file left by a dead server is replaced).

        Raises ValueError if ``path`` exists and is not a socket, or another server is listening there.
        """
        if self._listener is not None:
            return
        self._remove_stale_socket()
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            listener.bind(self.path)
            listener.listen(self.max_clients)
            listener.setblocking(False)
        except OSError:
            listener.close()
            raise
        self._listener = listener
        self._selector = selectors.DefaultSelector()
        self._selector.register(listener, selectors.EVENT_READ, None)
        if self.log_path is not None:
            self._log = open(self.log_path, "a", encoding="ascii", buffering=1)  # noqa: SIM115 - closed in close()
        self._stop.clear()

    def _remove_stale_socket(self) -> None:
        try:
            mode = os.stat(self.path).st_mode
        except FileNotFoundError:
            return
        if not stat.S_ISSOCK(mode):
            raise ValueError(f"bus path exists and is not a socket: {self.path}")
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            probe.connect(self.path)
        except OSError:
            os.unlink(self.path)  # nobody listens: a stale file
            return
        finally:
            probe.close()
        raise ValueError(f"another bus server is listening at {self.path}")

    def start(self) -> BusServer:
        """Open (if needed) and run the poll loop in a background thread until ``stop()``."""
        self.open()
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"canbus:{self.path}", daemon=True)
            self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            self.poll(POLL_SLICE_S)

    def stop(self) -> None:
        """Stop the background thread (if any) and close every socket, the log and the path. Safe to call twice."""
        self.close()

    def close(self) -> None:
        """Stop the background thread (if any), close the sockets, the log and remove the path (frames still pending
        are discarded). Safe to call twice; ``stop()`` is the same."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
            self._thread = None
        with self._lock:
            for sock in self._clients.values():
                sock.close()
            self._clients.clear()
            self.counters.clients_connected = 0
            if self._selector is not None:
                self._selector.close()
                self._selector = None
            if self._listener is not None:
                self._listener.close()
                self._listener = None
                try:
                    os.unlink(self.path)
                except FileNotFoundError:
                    pass
            if self._log is not None:
                self._log.close()
                self._log = None

    def __enter__(self) -> BusServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- the loop --------------------------------------------------------------------------------------------------
    def poll(self, timeout_s: float) -> None:
        """Wait at most ``timeout_s`` for activity, then accept clients, read their frames and relay what is due."""
        with self._lock:
            if self._selector is None:
                return
            wait = max(0.0, min(timeout_s, self._time_to_next_delivery()))
            for key, _ in self._selector.select(wait):
                if key.data is None:
                    self._accept()
                else:
                    self._read_client(key.fileobj)  # type: ignore[arg-type]
            self._run_bus()

    def _time_to_next_delivery(self) -> float:
        if self._on_bus is not None:
            return max(0.0, self._on_bus[0] - time.monotonic())
        return 0.0 if self._pending else float("inf")

    def _accept(self) -> None:
        if self._listener is None or self._selector is None:
            return
        for _ in range(16):
            try:
                conn, _ = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            if len(self._clients) >= self.max_clients:
                conn.close()
                continue
            conn.setblocking(False)
            self._clients[conn.fileno()] = conn
            self._selector.register(conn, selectors.EVENT_READ, "client")
            self.counters.clients_connected = len(self._clients)
            self.counters.clients_total += 1

    def _read_client(self, sock: socket.socket) -> None:
        fd = sock.fileno()
        if fd < 0:
            return  # dropped earlier in this poll (a failed delivery to it): its select event is stale
        for _ in range(256):
            try:
                # One byte more than the largest frame: an oversize datagram reads as 73 bytes and is rejected.
                raw = sock.recv(CANFD_MTU + 1)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                raw = b""
            if not raw:
                self._drop_client(sock)
                return
            try:
                frame = decode(raw)
            except MalformedFrameError as exc:
                self.counters.malformed += 1
                self.counters.malformed_by_reason[exc.reason] = self.counters.malformed_by_reason.get(exc.reason, 0) + 1
                continue
            self.counters.frames_received += 1
            if self.bitrate is None:
                self._deliver(fd, frame)
            else:
                heapq.heappush(self._pending, (frame.arbitration_key(), self._seq, fd, frame))
                self._seq += 1

    def _drop_client(self, sock: socket.socket) -> None:
        fd = sock.fileno()
        if self._selector is not None:
            self._selector.unregister(sock)
        self._clients.pop(fd, None)
        sock.close()
        self.counters.clients_connected = len(self._clients)

    def _run_bus(self) -> None:
        if self.bitrate is None:
            return
        now = time.monotonic()
        for _ in range(len(self._pending) + 1):
            if self._on_bus is not None:
                end, sender, frame = self._on_bus
                if end > now:
                    return
                self._on_bus = None
                self._bus_free_at = end
                self._deliver(sender, frame)
            if not self._pending:
                return
            _, _, sender, frame = heapq.heappop(self._pending)
            duration = frame_time_s(frame, self.bitrate, self.data_bitrate)
            start = max(now, self._bus_free_at)
            self.counters.busy_s += duration
            self._on_bus = (start + duration, sender, frame)

    def _deliver(self, sender_fd: int, frame: Frame) -> None:
        self.counters.frames_on_bus += 1
        for fd, sock in list(self._clients.items()):
            if fd == sender_fd:
                continue
            try:
                sock.send(frame.raw)
                self.counters.deliveries += 1
            except (BlockingIOError, InterruptedError):
                self.counters.overruns += 1
            except OSError:
                self._drop_client(sock)
        if self._log is not None:
            self._log.write(candump_line(frame, self._clock(), self.channel_name) + "\n")
