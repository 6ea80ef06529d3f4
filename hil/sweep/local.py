"""The local executor: a pool of worker processes (hil.sweep.worker), one trial at a time each.

Each worker is a process of its own session (the terminal's Ctrl-C reaches only the sweep, which then stops the
workers itself). A trial that takes longer than its timeout is stopped (its worker gets SIGTERM, which ends the run
and its firmware processes by their PIDs; SIGKILL after STOP_GRACE_S) and recorded as failed; a worker that dies
(a crash in the native code, killed from outside) fails its trial with its exit status and the end of its log; in
both cases a fresh worker takes the next trial. On Ctrl-C (KeyboardInterrupt) every worker is stopped the same way
before the exception goes on; the trials in progress are not recorded.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

__all__ = ["STOP_GRACE_S", "LocalExecutor", "default_workers"]

STOP_GRACE_S = 10.0  # a stopped run ends its firmware (up to 5 s each for a stuck one) before SIGKILL
POLL_S = 0.25  # how often the progress line is redrawn while nothing finishes
LOG_TAIL_BYTES = 600
IDLE_EXIT_S = 2.0
RECYCLE_AFTER = 500  # trials per worker process before a fresh one takes over (whatever a long life accumulates)


def default_workers() -> int:
    """One worker per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


@dataclass
class _Slot:
    """One worker process and the trial it runs."""

    number: int
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    log: BinaryIO | None = None
    spec: dict[str, Any] | None = None
    deadline: float = 0.0
    started: float = 0.0
    trials: int = 0  # handed to this worker process
    buffer: bytearray = field(default_factory=bytearray)

    def start(self) -> None:
        self.trials = 0
        self.log = self.log_path.open("ab")
        self.proc = subprocess.Popen([sys.executable, "-m", "hil.sweep.worker"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self.log, start_new_session=True)
        os.set_blocking(self.proc.stdout.fileno(), False)  # type: ignore[union-attr]
        self.buffer.clear()

    def assign(self, spec: dict[str, Any], timeout_s: float) -> None:
        """Hand the worker a trial; a worker that has run RECYCLE_AFTER trials, or died while idle, is replaced."""
        if self.proc is not None and (self.trials >= RECYCLE_AFTER or self.proc.poll() is not None):
            self.stop()
        for attempt in range(2):
            if self.proc is None:
                self.start()
            assert self.proc is not None and self.proc.stdin is not None
            try:
                self.proc.stdin.write((json.dumps(spec) + "\n").encode("utf-8"))
                self.proc.stdin.flush()
                break
            except BrokenPipeError:  # it died just now: a fresh one takes the trial (a second death: its exit
                if attempt == 0:     # status and log tail fail the trial when its output closes)
                    self.stop()
        self.spec, self.started = spec, time.monotonic()
        self.deadline = self.started + timeout_s
        self.trials += 1

    def read(self) -> tuple[list[dict[str, Any]], bool]:
        """The result lines that arrived, and whether the worker closed its end (exited)."""
        assert self.proc is not None and self.proc.stdout is not None
        closed = False
        for _ in range(64):
            try:
                chunk = os.read(self.proc.stdout.fileno(), 1 << 16)
            except BlockingIOError:
                break
            if not chunk:
                closed = True
                break
            self.buffer += chunk
        results = []
        while b"\n" in self.buffer:
            line, _, rest = self.buffer.partition(b"\n")
            self.buffer = bytearray(rest)
            results.append(json.loads(line))
        return results, closed

    def stop(self) -> int | None:
        """End the worker by its PID: close its input, SIGTERM (it ends its run and firmware), SIGKILL after
        STOP_GRACE_S. Returns its exit status."""
        proc, self.proc = self.proc, None
        status = None
        if proc is not None:
            if proc.stdin is not None:
                try:
                    proc.stdin.close()
                except BrokenPipeError:
                    pass
            if self.spec is None:  # idle: it exits at the end of its input
                try:
                    proc.wait(timeout=IDLE_EXIT_S)
                except subprocess.TimeoutExpired:
                    pass
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            try:
                status = proc.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                status = proc.wait(timeout=STOP_GRACE_S)
            if proc.stdout is not None:
                proc.stdout.close()
        if self.log is not None:
            self.log.close()
            self.log = None
        self.spec = None
        return status

    def log_tail(self) -> str:
        try:
            data = self.log_path.read_bytes()[-LOG_TAIL_BYTES:]
        except OSError:
            return ""
        lines = [ln.strip() for ln in data.decode("utf-8", "replace").splitlines() if ln.strip()]
        return " | ".join(lines[-3:])


class LocalExecutor:
    """Runs trials on ``workers`` local worker processes; their logs go to ``log_dir``/worker-N.log."""

    name = "local"

    def __init__(self, workers: int, log_dir: Path) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = workers
        self.log_dir = log_dir

    @classmethod
    def create(cls, *, workers: int | None, log_dir: Path, address: str | None = None) -> LocalExecutor:
        return cls(default_workers() if workers is None else workers, log_dir)

    def describe(self, trials: int) -> str:
        n = min(self.workers, trials)
        return f"{n} local worker process{'es' if n != 1 else ''}"

    def run(self, specs: list[dict[str, Any]], timeouts_s: list[float],
            on_result: Callable[[dict[str, Any]], None], on_tick: Callable[[int], None]) -> None:
        """Run every spec (timeouts_s[i] wall seconds for specs[i]); ``on_result`` gets each result as it comes,
        ``on_tick`` the number of trials running, at least every POLL_S."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        pending = deque(zip(specs, timeouts_s, strict=True))
        slots = [_Slot(n, self.log_dir / f"worker-{n}.log") for n in range(min(self.workers, len(specs)))]
        # Bound on the loop: every pass either waits POLL_S or finishes a trial.
        passes = int(sum(t + 2 * STOP_GRACE_S for t in timeouts_s) / POLL_S) + 4 * len(specs) + 10
        try:
            for _ in range(passes):
                for slot in slots:
                    if slot.spec is None and pending:
                        spec, timeout_s = pending.popleft()
                        slot.assign(spec, timeout_s)
                busy = [s for s in slots if s.spec is not None]
                if not busy:
                    return
                now = time.monotonic()
                wait = max(0.0, min(POLL_S, min(s.deadline for s in busy) - now))
                fds = {s.proc.stdout.fileno(): s for s in busy}  # type: ignore[union-attr]
                readable, _, _ = select.select(list(fds), [], [], wait)
                for fd in readable:
                    self._collect(fds[fd], on_result)
                now = time.monotonic()
                for slot in busy:
                    if slot.spec is not None and now > slot.deadline:
                        spec = slot.spec
                        slot.stop()
                        on_result(_failed(spec, f"timed out after {now - slot.started:.0f} s of wall time "
                                                f"(timeout_s)", now - slot.started))
                on_tick(sum(1 for s in slots if s.spec is not None))
            raise RuntimeError("local executor: the wait loop ran out of passes (a bug)")
        finally:
            for slot in slots:
                slot.stop()

    @staticmethod
    def _collect(slot: _Slot, on_result: Callable[[dict[str, Any]], None]) -> None:
        results, closed = slot.read()
        for result in results:
            slot.spec = None
            on_result(result)
        if closed:
            spec, started = slot.spec, slot.started
            status = slot.stop()
            if spec is not None:
                tail = slot.log_tail()
                on_result(_failed(spec, f"worker exited with status {status}" + (f": {tail}" if tail else ""),
                                  time.monotonic() - started))


def _failed(spec: dict[str, Any], error: str, wall_s: float) -> dict[str, Any]:
    return {"id": spec["id"], "key": spec["key"], "status": "failed", "error": error, "wall_s": round(wall_s, 3),
            "report": None}
