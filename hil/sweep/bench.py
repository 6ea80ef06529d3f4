"""Benchmark: sweep throughput in trials per hour on this machine (``make bench``).

``python -m hil.sweep.bench [--scenario fig6_escort] [--duration 60] [--trials 12] [--workers N] [--firmware KIND]
[--spin-us N]`` runs that many trials of the scenario (each ``--duration`` simulated seconds, seeds 0..trials-1 of
the sweep's seeding) on the local executor, as ``python -m hil sweep`` does, and prints the wall time from the
start of the first worker to the last result and the trials per hour it makes. ``--workers`` takes a list
(``1,2``) to compare pool sizes. Nothing here is a pass/fail check.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from hil.run.firmware import DEFAULT_SPIN_US
from hil.sweep.driver import run_sweep
from hil.sweep.local import LocalExecutor, default_workers
from hil.sweep.spec import SweepError, parse_sweep
from station.validation import nonnegative_int, positive_float, positive_int

# The fastest firmware mode there is (python -m hil run --firmware): the firmware library in-process.
FASTEST_FIRMWARE = "lib"


def _workers(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be whole numbers >= 1 separated by commas, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"must be whole numbers >= 1 separated by commas, got {text!r}")
    return values


def bench(scenario: str, duration_s: float, trials: int, workers: int, firmware: str, spin_us: int) -> float:
    """Run the trials and return the wall seconds they took; prints one line."""
    data = {"name": "bench", "scenario": scenario, "seeds": trials, "firmware": firmware, "spin_us": spin_us,
            "set": {"duration_s": duration_s}}
    sweep = parse_sweep(data, "bench", Path("."))
    with tempfile.TemporaryDirectory(prefix="hil-sweep-bench-") as tmp:
        out = Path(tmp)
        with open(os.devnull, "w") as quiet:
            t0 = time.monotonic()
            run = run_sweep(sweep, out, LocalExecutor(workers, out / "workers"), progress=False, stream=quiet)
            wall = time.monotonic() - t0
    per_hour = trials / wall * 3600.0
    failed = f", {run.failed} FAILED" if run.failed else ""
    print(f"sweep of {trials} trials of {sweep.scenario_path.stem} ({duration_s:g} s simulated each, {firmware} "
          f"firmware, spin {spin_us} us) on {workers} worker{'s' if workers != 1 else ''}: {wall:.1f} s wall = "
          f"{per_hour:,.0f} trials per hour ({wall * workers / trials:.2f} s per trial and worker){failed}",
          flush=True)
    return wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.sweep.bench")
    parser.add_argument("--scenario", default="fig6_escort")
    parser.add_argument("--duration", type=positive_float, default=60.0, help="simulated seconds per trial")
    parser.add_argument("--trials", type=positive_int, default=12)
    parser.add_argument("--workers", type=_workers, default=[default_workers()],
                        help="worker processes, or a list to compare (1,2); default: one per core")
    parser.add_argument("--firmware", default=FASTEST_FIRMWARE, help=f"firmware mode (default {FASTEST_FIRMWARE})")
    parser.add_argument("--spin-us", type=nonnegative_int, default=DEFAULT_SPIN_US,
                        help=f"host firmware polling for each step (default {DEFAULT_SPIN_US})")
    args = parser.parse_args(argv)
    try:
        for workers in args.workers:
            bench(args.scenario, args.duration, args.trials, workers, args.firmware, args.spin_us)
    except SweepError as exc:
        parser.error(str(exc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
