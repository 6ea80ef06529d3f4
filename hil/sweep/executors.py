"""Sweep executors chosen by name, each imported only when chosen (Ray is an optional dependency):

- ``local``: worker processes on this machine (hil.sweep.local.LocalExecutor)
- ``ray``: tasks on a Ray cluster (hil.sweep.ray_backend.RayExecutor)

An executor has ``name``, ``describe(trials)`` and ``run(specs, timeouts_s, on_result, on_tick)``: it runs each trial
spec with ``hil.sweep.trial.run_trial``, hands every result to ``on_result`` as it arrives, calls ``on_tick`` with the
number of trials running at least every second, records a trial past its timeout as failed, and on Ctrl-C stops
what it started before the KeyboardInterrupt goes on.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

__all__ = ["EXECUTORS", "ExecutorUnavailable", "make_executor"]

class ExecutorUnavailable(RuntimeError):  # noqa: N818 (its message says what to install or fix)
    """The executor cannot run here (Ray not installed, its cluster not reachable); str() is one line."""


EXECUTORS = {"local": ("hil.sweep.local", "LocalExecutor"), "ray": ("hil.sweep.ray_backend", "RayExecutor")}


def make_executor(name: str, *, workers: int | None, log_dir: Path, address: str | None = None) -> Any:
    """The executor ``name`` with ``workers`` trials at a time (None: one per core, or per CPU of the Ray cluster);
    ``address`` is the Ray cluster's. Raises ValueError for an unknown name."""
    if name not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {name!r}")
    module, cls = EXECUTORS[name]
    return getattr(importlib.import_module(module), cls).create(workers=workers, log_dir=log_dir, address=address)
