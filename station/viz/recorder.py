"""A recorder process for the views: the MCAP file of a lockstep run, and the station's .mcap and live Foxglove
server, so that the loop that produces the data only hands records over a pipe and goes on (a lockstep run's loop
runs the station, the world and the firmware library in one thread, docs/lockstep.md; the station's cycle is the
control loop, and the messages' building, the file's compression and the server's threads cost it more than the
cycle's own work would allow).

    sink = RecorderSink()                    # the same interface as VizSink for the views (worker, view_channels)
    sink.open_mcap(Path("out/run.mcap"))     # or start(mcap_path=..., serve=("127.0.0.1", 8765)): returns once open
    ...                                      # StationView / HilViz publish as on any sink
    sink.close()                             # the recorder writes what it was given, finishes the file, ends

What crosses the pipe is plain data: the JSON series as rows, encoded in the recorder by module-level encoders
(station.viz.channels.JsonChannel.log_encoded), the scene frames or their arguments
(station.viz.scene.SceneFrame, ViewChannels.publish_scene_of), and the calls of ViewChannels that build the messages
in the SDK's schemas (scene, transform, trails, obstacles, log), run here by the same ViewChannels code a view in
process runs (a test checks the files are the same byte for byte). Records go over the recorder's standard input as
pickled batches, each prefixed with its length (both ends are this package, one parent and its own child); the
recorder reads until the end of its input, then prints one line of JSON: records, failures, the first error, its
CPU time. A record that fails does not stop the recording (counted, the first error kept), as for PublishWorker. The
recorder ends with its input: when its parent ends, so does it; it has a session of its own and ignores SIGINT, so
a Ctrl-C reaches its parent, which then closes the sink (the file is finished).

``python -m hil.run.bench_viz`` measures what the views cost with the recorder.
"""

from __future__ import annotations

import argparse
import fcntl
import importlib
import json
import os
import pickle
import selectors
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any

from foxglove.messages import LogLevel

from station.validation import host_port
from station.viz.channels import Encoder, JsonChannel, ViewChannels
from station.viz.scene import Disc, SceneFrame
from station.viz.sinks import BindError, PublishWorker, VizSink

__all__ = ["RecorderError", "RecorderSink", "RemoteViewChannels", "main"]

BATCH_RECORDS = 64  # records sent in one write (about a scene period of a lockstep run)
PIPE_BYTES = 1 << 20  # the pipe's buffer: the loop seldom waits for the recorder
START_TIMEOUT_S = 60.0
END_TIMEOUT_S = 120.0
READY = b"recorder: ready"  # then the server's port (0: none) and a new line
SERVE_FAILED = "cannot start the Foxglove server"
HEADER = struct.Struct("<I")
F_SETPIPE_SZ = getattr(fcntl, "F_SETPIPE_SZ", 1031)


class RecorderError(OSError):
    """The recorder could not start (its file cannot be written, say); str() is one line."""


class _RemoteJsonChannel:
    """A JSON channel of the recorder (station.viz.channels.JsonChannel's methods): log() and log_many() hand the
    encoded documents over, log_encoded() the encoder (pickled by its name) and its arguments."""

    def __init__(self, sink: RecorderSink, key: int) -> None:
        self._sink = sink
        self._key = key

    def has_sinks(self) -> bool:
        return True

    def log(self, data: bytes, t_ns: int) -> None:
        self._sink.add(("log", self._key, data, t_ns))

    def log_many(self, documents: Iterable[tuple[bytes, int]]) -> None:
        self._sink.add(("log_many", self._key, list(documents)))

    def log_encoded(self, encode: Encoder, *args: Any) -> None:
        self._sink.add(("log_encoded", self._key, encode, args))


class RemoteViewChannels:
    """ViewChannels of one view whose messages the recorder builds: the same methods, handing their arguments over."""

    def __init__(self, sink: RecorderSink, prefix: str, robot_count: int, namespace: str = "") -> None:
        self.prefix = prefix
        self._sink = sink
        sink.add(("view", prefix, robot_count, namespace))

    def json_channel(self, name: str, properties: dict[str, Any]) -> _RemoteJsonChannel:
        key = self._sink.new_key()
        self._sink.add(("channel", key, self.prefix, name, properties))
        return _RemoteJsonChannel(self._sink, key)

    def message(self, text: str, t_ns: int, level: LogLevel = LogLevel.Info) -> None:
        self._sink.add(("call", self.prefix, "message", (text, t_ns, level.name)))

    def publish_scene(self, frame: SceneFrame, t_ns: int) -> None:
        self._sink.add(("call", self.prefix, "publish_scene", (frame, t_ns)))

    def publish_scene_of(self, make_frame: Callable[..., SceneFrame], t_ns: int, *args: Any) -> None:
        self._sink.add(("call", self.prefix, "publish_scene_of", (make_frame, t_ns, *args)))

    def publish_transform(self, t_ns: int) -> None:
        self._sink.add(("call", self.prefix, "publish_transform", (t_ns,)))

    def publish_trails(self, t_ns: int) -> None:
        self._sink.add(("call", self.prefix, "publish_trails", (t_ns,)))

    def publish_obstacles(self, obstacles: tuple[Disc, ...], t_ns: int) -> None:
        self._sink.add(("call", self.prefix, "publish_obstacles", (obstacles, t_ns)))


class RecorderSink:
    """A sink for the views (see the module docstring): an MCAP file written by a recorder process. The views'
    jobs run in the caller's thread (a lockstep run's loop, as VizSink(threaded=False)). close() is safe to call
    twice; after it, ``summary`` holds the recorder's line (records, failures, error, cpu_s)."""

    def __init__(self, *, preload: tuple[str, ...] = (), threaded: bool = False) -> None:
        """preload: the modules of the encoders the views hand over (JsonChannel.log_encoded), imported by the
        recorder before it says it is ready (the loop would otherwise wait for the imports at the first batch).
        threaded: the views' jobs (what is handed over) run in a thread of their own or where PublishWorker.run_in
        puts them (a loop on the wall clock: the station), else in the caller's (a lockstep run's loop)."""
        self.worker = PublishWorker(threaded=threaded)
        self._preload = preload
        self.mcap_path: Path | None = None
        self.summary: dict[str, Any] = {}
        self.port: int | None = None
        self._proc: subprocess.Popen[bytes] | None = None
        self._pipe: IO[bytes] | None = None
        self._records: list[tuple[Any, ...]] = []
        self._keys = 0
        self._gone = False  # the recorder ended (or failed): records are dropped
        self.sent_bytes = 0
        self.error: str | None = None  # the first failure on this side (the recorder gone)

    # -- the views' side -----------------------------------------------------------------------------------------
    def view_channels(self, prefix: str, robot_count: int, namespace: str = "") -> RemoteViewChannels:
        return RemoteViewChannels(self, prefix, robot_count, namespace)

    def new_key(self) -> int:
        self._keys += 1
        return self._keys

    def add(self, record: tuple[Any, ...]) -> None:
        records = self._records
        records.append(record)
        if len(records) >= BATCH_RECORDS:
            self.flush()

    def flush(self) -> None:
        """Hand the records collected so far to the recorder (one write)."""
        if self._pipe is None:
            if self._gone:
                self._records.clear()  # nothing listens any more
            return  # not open yet: they go with the first batch
        records, self._records = self._records, []
        if not records:
            return
        data = pickle.dumps(records, protocol=pickle.HIGHEST_PROTOCOL)
        try:
            self._pipe.write(HEADER.pack(len(data)))
            self._pipe.write(data)
        except OSError as exc:  # the recorder ended: what follows is lost, the run goes on
            self.error = self.error or f"the recorder is gone: {exc}"
            self._pipe, self._gone = None, True
            return
        self.sent_bytes += HEADER.size + len(data)

    # -- the owner's side ----------------------------------------------------------------------------------------
    def open_mcap(self, path: Path) -> Path:
        """Start the recorder writing ``path`` alone (see start)."""
        self.start(mcap_path=path)
        return path

    def start(self, *, mcap_path: Path | None = None, serve: tuple[str, int] | None = None,
              name: str = "clusterspace") -> int | None:
        """Start the recorder writing ``mcap_path`` (replaced if it exists) and/or serving the live Foxglove server
        on ``serve`` (host, port; port 0: any free one) under ``name``; returns once both are open, with the server's
        port (None without one). Raises BindError (a port in use, a bad address) or RecorderError (a file that
        cannot be written), one line, and nothing is left running then."""
        if self._proc is not None:
            raise RecorderError("the recorder is open already")
        if mcap_path is None and serve is None:
            raise RecorderError("the recorder needs a file or a server")
        args: list[str] = []
        if mcap_path is not None:
            mcap_path.parent.mkdir(parents=True, exist_ok=True)
            args += ["--mcap", str(mcap_path)]
        if serve is not None:
            args += ["--serve", f"{serve[0]}:{serve[1]}" if ":" not in serve[0] else f"[{serve[0]}]:{serve[1]}",
                     "--name", name]
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])  # the directory holding the station package
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        preload = [arg for module in self._preload for arg in ("--preload", module)]
        # A session of its own: a Ctrl-C in the terminal reaches the run, which then closes this sink (the file is
        # finished), not the recorder in the middle of a chunk.
        proc = subprocess.Popen([sys.executable, "-m", "station.viz.recorder", *args, *preload], env=env,
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0,
                                start_new_session=True)
        assert proc.stdin is not None and proc.stdout is not None
        try:
            fcntl.fcntl(proc.stdin.fileno(), F_SETPIPE_SZ, PIPE_BYTES)
        except OSError:
            pass  # a smaller pipe (the system's limit): the loop waits for the recorder a little more often
        self._proc = proc
        line = _read_line(proc.stdout, START_TIMEOUT_S)
        if not line.startswith(READY):
            self._end(kill=True)
            why = _last_line(proc)
            if why.startswith(SERVE_FAILED):
                raise BindError(why)
            raise RecorderError(f"the recorder did not start on {mcap_path or 'its server'}: {why}")
        self._pipe = proc.stdin
        self.mcap_path = mcap_path
        port = int(line[len(READY):].strip() or 0)
        self.port = port if serve is not None else None
        return self.port

    @property
    def failures(self) -> int:
        """Records the recorder could not write, and 1 more when it was lost or ended badly (after close())."""
        return int(self.summary.get("failures", 0)) + (1 if self.error else 0)

    def problem(self) -> str | None:
        """After close(): one line on what went wrong (None when every record was written)."""
        if self.worker.failures:
            return f"{self.worker.failures} publishing jobs failed (first: {self.worker.error})"
        if self.error:
            return self.error
        if self.failures:
            return f"{self.failures} records not written (first: {self.summary.get('error')})"
        return None

    def close(self) -> None:
        """Hand over the last records, let the recorder finish the file and wait for it (ended by its PID after
        END_TIMEOUT_S); ``summary`` is its last line."""
        self.worker.close()  # the jobs handed over run (and hand their records over) first
        if self._proc is None:
            return
        self.flush()
        self._end(kill=False)

    def _end(self, *, kill: bool) -> None:
        proc, self._proc, self._pipe, self._gone = self._proc, None, None, True
        assert proc is not None
        if kill:
            proc.kill()
        try:
            out, err = proc.communicate(timeout=END_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate(timeout=10.0)
            self.error = self.error or f"the recorder did not finish within {END_TIMEOUT_S:g} s"
        lines = [ln for ln in out.splitlines() if ln.strip()]
        try:
            self.summary = json.loads(lines[-1]) if lines else {}
        except ValueError:
            self.summary = {}
        if proc.returncode != 0 and not kill:
            tail = err.decode(errors="replace")[-300:]
            self.error = self.error or f"the recorder ended with {proc.returncode}: {tail}"


def _read_line(stream: IO[bytes], timeout_s: float) -> bytes:
    """One line of ``stream`` within timeout_s (b"" at its end or after the timeout)."""
    deadline = time.monotonic() + timeout_s
    buf = b""
    with selectors.DefaultSelector() as sel:
        sel.register(stream, selectors.EVENT_READ)
        while not buf.endswith(b"\n") and (remaining := deadline - time.monotonic()) > 0:
            if not sel.select(remaining):
                break
            chunk = os.read(stream.fileno(), 256)
            if not chunk:
                break
            buf += chunk
    return buf


def _last_line(proc: subprocess.Popen[bytes]) -> str:
    try:
        _, err = proc.communicate(timeout=10.0)
    except (subprocess.TimeoutExpired, ValueError):
        return "no answer"
    lines = [ln for ln in (err or b"").decode(errors="replace").splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit status {proc.returncode}"


class _Recorder:
    """The recorder's side: the views' ViewChannels on one VizSink writing the file, and the JSON channels."""

    def __init__(self, sink: VizSink) -> None:
        self.sink = sink
        self.views: dict[str, ViewChannels] = {}
        self.channels: dict[int, JsonChannel] = {}
        self.records = 0
        self.failures = 0
        self.error: str | None = None

    def apply(self, record: tuple[Any, ...]) -> None:
        self.records += 1
        try:
            kind = record[0]
            if kind == "log":
                _, key, data, t_ns = record
                self.channels[key].log(data, t_ns)
            elif kind == "log_many":
                _, key, documents = record
                self.channels[key].log_many(documents)
            elif kind == "log_encoded":
                _, key, encode, args = record
                self.channels[key].log_encoded(encode, *args)
            elif kind == "call":
                _, prefix, method, args = record
                if method == "message":
                    text, t_ns, level = args
                    args = (text, t_ns, getattr(LogLevel, level))
                getattr(self.views[prefix], method)(*args)
            elif kind == "view":
                _, prefix, count, namespace = record
                self.views[prefix] = ViewChannels(self.sink.context, prefix, count, namespace)
            elif kind == "channel":
                _, key, prefix, name, properties = record
                self.channels[key] = self.views[prefix].json_channel(name, properties)
            else:
                raise ValueError(f"unknown record {kind!r}")
        except Exception as exc:  # a bad record must not end the recording; the first is kept
            self.failures += 1
            self.error = self.error or f"{type(exc).__name__}: {exc}"


def main(argv: list[str] | None = None) -> int:
    """``python -m station.viz.recorder PATH [--preload MODULE]...``: record what comes on standard input into
    PATH (see the module docstring). Started by RecorderSink, not by hand."""
    parser = argparse.ArgumentParser(prog="python -m station.viz.recorder",
                                     description="the recorder of a lockstep run's MCAP file (started by RecorderSink)")
    parser.add_argument("--mcap", type=Path, metavar="PATH", help="the file to write")
    parser.add_argument("--serve", type=host_port, metavar="HOST:PORT", help="the Foxglove server to run")
    parser.add_argument("--name", default="clusterspace", help="the server's name")
    parser.add_argument("--preload", action="append", default=[], metavar="MODULE")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent ends the recording (it closes the pipe)
    try:
        for module in args.preload:
            importlib.import_module(module)
    except ImportError as exc:
        print(f"cannot import {exc.name}: {exc}", file=sys.stderr)
        return 1
    sink = VizSink(threaded=False)
    port = 0
    try:
        if args.mcap is not None:
            sink.open_mcap(args.mcap)
    except Exception as exc:  # a path that cannot be written: the parent shows this line
        print(f"cannot write {args.mcap}: {exc}", file=sys.stderr)
        return 1
    if args.serve is not None:
        try:
            port = sink.serve(*args.serve, name=args.name)
        except BindError as exc:  # the parent raises it as a BindError
            print(f"{SERVE_FAILED} on {args.serve[0]}:{args.serve[1]}: {str(exc).split(': ', 1)[-1]}",
                  file=sys.stderr)
            sink.close()
            return 1
    recorder = _Recorder(sink)
    out = sys.stdout.buffer
    out.write(READY + f" {port}\n".encode())
    out.flush()
    inp = sys.stdin.buffer
    truncated = False
    while len(head := inp.read(HEADER.size)) == HEADER.size:  # ends with the parent's end of the pipe
        (size,) = HEADER.unpack(head)
        data = inp.read(size)
        if len(data) != size:
            truncated = True
            break
        for record in pickle.loads(data):
            recorder.apply(record)
    sink.close()
    if truncated:
        recorder.failures += 1
        recorder.error = recorder.error or "the input ended inside a batch"
    out.write(json.dumps({"records": recorder.records, "failures": recorder.failures, "error": recorder.error,
                          "cpu_s": time.process_time()}).encode() + b"\n")
    out.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
