"""The Ray executor: the same trials as Ray tasks (``--ray ADDRESS`` or ``--ray auto``), one CPU each.

The driver connects to a running cluster (``ray.init(address=...)``; it starts none), keeps at most one task per
CPU of the cluster in flight (or ``--workers``), so a trial's timeout counts from about when it starts, and collects
the results as they finish. Every node runs ``hil.sweep.trial.run_trial`` of its own installed clusterspace (the
package, built firmware included: ``pip install .[ray]`` on each node) in a temporary directory and sends back the
report; the driver writes each trial's files. A task that raises or whose worker dies fails its trial with the
error; one past its timeout is cancelled (``ray.cancel(force=True)`` ends its worker process, and the firmware
processes end when their lockstep link closes) and fails. Ctrl-C cancels every task in flight the same way and
disconnects; the cluster keeps running.
"""

from __future__ import annotations

import logging
import socket
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hil.sweep.executors import ExecutorUnavailable
from hil.sweep.local import POLL_S, STOP_GRACE_S
from hil.sweep.trial import one_line, run_trial

__all__ = ["RayExecutor"]

PROBE_TIMEOUT_S = 5.0
INSTALL_HINT = "pip install 'clusterspace[ray]' (make setup installs it into .venv)"


def _ray() -> Any:
    try:
        import ray
    except ImportError:
        raise ExecutorUnavailable(f"--ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def _probe(address: str) -> None:
    """A HOST:PORT that takes no connection fails at once (ray.init would retry for minutes)."""
    if address == "auto" or "://" in address:
        return
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=PROBE_TIMEOUT_S):
            pass
    except ValueError:
        raise ExecutorUnavailable(f"--ray {address}: must be HOST:PORT, ray://HOST:PORT or auto") from None
    except OSError as exc:
        raise ExecutorUnavailable(f"cannot connect to the Ray cluster at {address}: {exc.strerror or exc} (is "
                                  "`ray start --head` running there?)") from None


def _failed(spec: dict[str, Any], error: str, wall_s: float) -> dict[str, Any]:
    return {"id": spec["id"], "key": spec["key"], "status": "failed", "error": error, "wall_s": round(wall_s, 3),
            "report": None}


class RayExecutor:
    """Runs trials as tasks on the Ray cluster at ``address`` ("auto": the one started on this machine)."""

    name = "ray"

    def __init__(self, address: str, workers: int | None = None) -> None:
        if not address:
            raise ValueError("a Ray address is needed (HOST:PORT, ray://HOST:PORT or auto)")
        self.address = address
        self.workers = workers
        self.slots = workers or 0

    @classmethod
    def create(cls, *, workers: int | None, log_dir: Path, address: str | None = None) -> RayExecutor:
        return cls(address or "auto", workers)

    def describe(self, trials: int) -> str:
        return f"Ray cluster at {self.address}"

    def run(self, specs: list[dict[str, Any]], timeouts_s: list[float],
            on_result: Callable[[dict[str, Any]], None], on_tick: Callable[[int], None]) -> None:
        ray = _ray()
        _probe(self.address)
        try:
            ray.init(address=self.address, log_to_driver=False, logging_level=logging.WARNING)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ExecutorUnavailable(f"cannot connect to the Ray cluster at {self.address}: {one_line(exc)}") from None
        inflight: dict[Any, tuple[dict[str, Any], float, float]] = {}
        try:
            self.slots = self.workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
            task = ray.remote(num_cpus=1, max_retries=0)(run_trial)
            pending = deque(zip(specs, timeouts_s, strict=True))
            passes = int(sum(t + 2 * STOP_GRACE_S for t in timeouts_s) / POLL_S) + 4 * len(specs) + 10
            for _ in range(passes):
                while pending and len(inflight) < self.slots:
                    spec, timeout_s = pending.popleft()
                    now = time.monotonic()
                    inflight[task.remote({**spec, "out_dir": None})] = (spec, now + timeout_s, now)
                if not inflight:
                    return
                ready, _ = ray.wait(list(inflight), num_returns=1, timeout=POLL_S)
                for ref in ready:
                    spec, _, started = inflight.pop(ref)
                    try:
                        result = ray.get(ref)
                    except Exception as exc:  # the task raised, or its worker or node died
                        result = _failed(spec, f"Ray task failed: {one_line(exc)}", time.monotonic() - started)
                    on_result(result)
                now = time.monotonic()
                for ref, (spec, deadline, started) in list(inflight.items()):
                    if now > deadline:
                        ray.cancel(ref, force=True)
                        del inflight[ref]
                        on_result(_failed(spec, f"timed out after {now - started:.0f} s of wall time (timeout_s)",
                                          now - started))
                on_tick(len(inflight))
            raise RuntimeError("Ray executor: the wait loop ran out of passes (a bug)")
        finally:
            for ref in inflight:
                ray.cancel(ref, force=True)
            ray.shutdown()
