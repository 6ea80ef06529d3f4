"""Helpers of the sweep tests: small sweep files, and the processes below a PID read from /proc."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SMALL_SWEEP = """
name = "small"
scenario = "{scenario}"
seeds = {seeds}
{firmware}
[set]
duration_s = {duration}
from_s = 3.0
[grid]
"sensors.uwb.sigma_m" = [0.02, 0.1]
"""


def write_small_sweep(path: Path, seeds: int = 2, duration_s: float = 8.0, extra: str = "",
                      firmware: str | None = None) -> Path:
    """A sweep of the faults' nominal escort (robots start in formation): 2 points x ``seeds`` trials, on the
    sweep's default firmware (the library in-process) or ``firmware``."""
    scenario = REPO / "hil" / "scenarios" / "faults" / "nominal.toml"
    line = f'firmware = "{firmware}"' if firmware is not None else ""
    path.write_text(SMALL_SWEEP.format(scenario=scenario, seeds=seeds, duration=duration_s, firmware=line) + extra,
                    encoding="utf-8")
    return path


def _stat(pid: int) -> list[str] | None:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None


def start_time(pid: int) -> int | None:
    """The process's start time in clock ticks (tells a PID reused later apart), None once it is gone."""
    fields = _stat(pid)
    return None if fields is None or fields[0] == "Z" else int(fields[19])


def descendants(pid: int) -> dict[int, int]:
    """Every process below ``pid``: PID -> start time."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            fields = _stat(int(entry))
            if fields is not None:
                children.setdefault(int(fields[1]), []).append(int(entry))
    out: dict[int, int] = {}
    todo = list(children.get(pid, []))
    for _ in range(10_000):
        if not todo:
            break
        p = todo.pop()
        t = start_time(p)
        if t is not None:
            out[p] = t
        todo += children.get(p, [])
    return out


def alive(processes: dict[int, int]) -> list[int]:
    """Those of ``processes`` (PID -> start time) still running."""
    return [p for p, t in processes.items() if start_time(p) == t]


def wait_for(predicate: object, timeout_s: float, what: str, poll_s: float = 0.05) -> None:
    deadline = time.monotonic() + timeout_s
    for _ in range(int(timeout_s / poll_s) + 2):
        if predicate():  # type: ignore[operator]
            return
        if time.monotonic() > deadline:
            break
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")


def result_lines(out_dir: Path) -> list[dict]:
    path = out_dir / "results.jsonl"
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@contextlib.contextmanager
def running_sweep(args: list[str]) -> Iterator[subprocess.Popen[str]]:
    """``python -m hil sweep ARGS`` in the background; killed by its PID on the way out if still running."""
    proc = subprocess.Popen([sys.executable, "-m", "hil", "sweep", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
