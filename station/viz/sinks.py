"""Where the visualization goes: one foxglove Context with two kinds of sink, an MCAP file and the live Foxglove
WebSocket server. Every channel logged on the context reaches every sink opened on it.

    viz = VizSink()
    viz.open_mcap(Path("out/run.mcap"))          # simulated or wall time stamps, as the publishers log them
    viz.serve("127.0.0.1", 8765)                 # Foxglove: open connection, ws://127.0.0.1:8765
    ...
    viz.close()                                  # finishes the MCAP file, stops the server

The messages are built and encoded by the sink's PublishWorker: in a thread of its own, or where a lockstep loop
has time to spare.
Addresses come parsed (station.validation.host_port); a non-loopback address is allowed but warned about, since the
Foxglove protocol authenticates no one.
"""

from __future__ import annotations

import ipaddress
import queue
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from station.viz.channels import ViewChannels

__all__ = ["BindError", "PublishWorker", "ViewSink", "VizSink", "is_loopback", "url_host", "warn_if_exposed"]

MCAP_CHUNK_BYTES = 1 << 20


class BindError(ValueError):
    """A HOST:PORT that cannot be used; str() is one line."""


def url_host(host: str) -> str:
    """``host`` as it goes into a URL (an IPv6 address in brackets)."""
    return f"[{host}]" if ":" in host else host


def is_loopback(host: str) -> bool:
    """True for a loopback address or a name that resolves only to loopback addresses (localhost)."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(info[4][0]).is_loopback for info in infos)


def warn_if_exposed(what: str, host: str, port: int, warn: Callable[[str], None]) -> None:
    """Warn (one line through ``warn``) when ``host`` is not a loopback address."""
    if not is_loopback(host):
        warn(f"warning: {what} listens on {host}:{port}, not on loopback: anyone who can reach this address "
             "can connect (bind to 127.0.0.1 unless that is what you want)")


class PublishWorker:
    """Runs the publishing jobs of a run in order. The loop that produces the data only hands over immutable
    snapshots (a RuntimeStatus, a copy of the poses); building and encoding the messages is a job.

    threaded: the jobs run in a thread of their own (a loop on the wall clock, which has time to spare between
    cycles). Otherwise (a lockstep run, whose loop would wait for the interpreter lock at every step) they wait in a
    queue until the owner runs them with run_next(), where its loop would otherwise wait, or drain(). A failing job
    does not stop the run: ``failures`` counts them, ``error`` keeps the first.
    drain() runs or waits for what was handed over; close() drains and ends the thread.

    run_in(post): a threaded worker's jobs run where ``post(fn, *args)`` puts them (the console's event loop,
    which wakes for every batch anyway to send it: one thread woken a batch instead of two) while post accepts
    them; a job post refuses (False: that loop ended) runs in the worker's thread as before."""

    def __init__(self, name: str = "viz-publish", *, threaded: bool = True) -> None:
        self.threaded = threaded
        self._jobs: queue.SimpleQueue[tuple[Callable[..., None], tuple[object, ...]] | None] = queue.SimpleQueue()
        self._queued: deque[tuple[Callable[..., None], tuple[object, ...]]] = deque()
        self._idle = threading.Condition()
        self._pending = 0
        self.error: str | None = None
        self.failures = 0
        self.busy_s = 0.0  # wall time spent in jobs (for make bench-viz)
        self.job_cpu_s = 0.0  # CPU time of the thread that ran them, spent in jobs (for make bench-viz)
        self.cpu_s = 0.0   # threaded: the CPU time of the worker's thread, known once it ended (close())
        self.jobs = 0
        self._post: Callable[..., bool] | None = None
        self._thread = threading.Thread(target=self._main, name=name, daemon=True)
        if threaded:
            self._thread.start()

    @property
    def backlog(self) -> int:
        """Jobs handed over and not run yet."""
        return self._pending if self.threaded else len(self._queued)

    def submit(self, job: Callable[..., None], *args: object) -> None:
        if not self.threaded:
            self._queued.append((job, args))
            return
        with self._idle:
            self._pending += 1
        post = self._post
        if post is None or not post(self._run_posted, job, args):
            self._jobs.put((job, args))

    def run_in(self, post: Callable[..., bool] | None) -> None:
        """Threaded: run the jobs where ``post`` puts them from now on (None: in the worker's thread again)."""
        if self.threaded:
            self._post = post

    def _run_posted(self, job: Callable[..., None], args: tuple[object, ...]) -> None:
        self._run(job, args)
        self._done()

    def run_next(self) -> bool:
        """Not threaded: run the oldest queued job now (in the caller's thread); False when none was queued."""
        if not self._queued:
            return False
        self._run(*self._queued.popleft())
        return True

    def _run(self, job: Callable[..., None], args: tuple[object, ...]) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        self._call(job, args)
        self.busy_s += time.perf_counter() - t0
        self.job_cpu_s += time.thread_time() - c0

    def _call(self, job: Callable[..., None], args: tuple[object, ...]) -> None:
        try:
            job(*args)
        except Exception as exc:  # a publishing bug must not stop the run; the first is kept
            self.failures += 1
            self.error = self.error or f"{type(exc).__name__}: {exc}"
        self.jobs += 1

    def _main(self) -> None:
        try:
            while (item := self._jobs.get()) is not None:
                self._run(*item)
                self._done()
        finally:
            self.cpu_s = time.thread_time()  # the thread's whole life

    def _done(self) -> None:
        with self._idle:
            self._pending -= 1
            if self._pending == 0:
                self._idle.notify_all()

    def drain(self, timeout_s: float = 30.0) -> None:
        if not self.threaded:
            queued = self._queued
            if queued:  # timed as a whole (the clocks cost as much as a small job)
                t0, c0 = time.perf_counter(), time.thread_time()
                while queued:
                    self._call(*queued.popleft())
                self.busy_s += time.perf_counter() - t0
                self.job_cpu_s += time.thread_time() - c0
            return
        with self._idle:
            self._idle.wait_for(lambda: self._pending == 0, timeout_s)

    def close(self, timeout_s: float = 30.0) -> None:
        self.drain(timeout_s)
        if self._thread.is_alive():
            self._jobs.put(None)
            self._thread.join(timeout_s)


class ViewSink(Protocol):
    """What the views (StationView, HilViz) need of a sink: its worker, their channels, problem(), close(). VizSink
    (MCAP and the live server in this process) and station.viz.recorder.RecorderSink (the same in a recorder
    process: a lockstep run's run.mcap, the station's .mcap and Foxglove server) are the two."""

    worker: PublishWorker

    def view_channels(self, prefix: str, robot_count: int, namespace: str = "") -> Any: ...

    def problem(self) -> str | None: ...

    def close(self) -> None: ...


class VizSink:
    """A foxglove Context and the sinks opened on it (see the module docstring). close() is safe to call twice."""

    def __init__(self, *, threaded: bool = True) -> None:
        """threaded: build the messages in the worker's thread (a loop on the wall clock: the station), or in the
        caller's (a lockstep run, whose loop would otherwise wait for the interpreter lock at every step)."""
        self.context = foxglove.Context()
        self.worker = PublishWorker(threaded=threaded)
        self._mcap: foxglove.MCAPWriter | None = None
        self._server: foxglove.WebSocketServer | None = None
        self.mcap_path: Path | None = None

    def view_channels(self, prefix: str, robot_count: int, namespace: str = "") -> ViewChannels:
        """The channels of one view (station.viz.channels.ViewChannels) on this sink's context."""
        return ViewChannels(self.context, prefix, robot_count, namespace)

    def open_mcap(self, path: Path) -> Path:
        """Write every channel of the context to ``path`` (replaced if it exists). Compression: zstd in the
        logging thread (no compression threads competing with the run for the CPUs)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=MCAP_CHUNK_BYTES,
                                   compression_threads=0, profile="")
        self._mcap = foxglove.open_mcap(path, allow_overwrite=True, context=self.context, writer_options=options)
        self.mcap_path = path
        return path

    def serve(self, host: str, port: int, *, name: str = "clusterspace") -> int:
        """Start the Foxglove WebSocket server on host:port (port 0: any free one); returns the port."""
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port, context=self.context)
        except Exception as exc:  # the SDK raises its own error type for a port in use or a bad address
            raise BindError(f"cannot start the Foxglove server on {host}:{port}: {exc}") from None
        return int(self._server.port)

    @property
    def port(self) -> int | None:
        return int(self._server.port) if self._server is not None else None

    def problem(self) -> str | None:
        """One line on what went wrong in publishing (None when nothing did)."""
        if self.worker.failures:
            return f"{self.worker.failures} publishing jobs failed (first: {self.worker.error})"
        return None

    def close(self) -> None:
        self.worker.close()  # everything handed over is written before the file is finished
        if self._mcap is not None:
            self._mcap.close()
            self._mcap = None
        if self._server is not None:
            self._server.stop()
            self._server = None
