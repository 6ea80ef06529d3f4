"""``python -m hil sweep``: Monte Carlo sweeps of a scenario (the file format: hil.sweep.spec; docs/sweep.md).

    python -m hil sweep SWEEP.toml --out DIR [--workers N] [--ray ADDRESS|auto] [--firmware KIND] [--timeout S]
                        [--retry-failed] [--only TRIAL_ID] [--dry-run] [--quiet]

Local worker processes by default (one per core), or tasks on a Ray cluster. A rerun with the same DIR keeps every
finished trial and runs the rest; ``--only ID`` runs one trial alone, says whether its report is the recorded one,
and prints the ``python -m hil run`` line that runs it. Exit status: 0 every trial ok, 1 some trial failed (the
sweep went on), 2 a mistake in the sweep file or the command line (one line), 130 stopped by Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import Any

from station.validation import positive_float, positive_int

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``sweep`` command to the subparsers of ``python -m hil``."""
    p = sub.add_parser("sweep", help="Monte Carlo sweep of a scenario over a grid and random ranges of its fields, "
                                     "locally or on a Ray cluster")
    p.add_argument("sweep", type=Path, help="sweep file (TOML; see docs/sweep.md), or a name in hil/sweeps/")
    p.add_argument("--out", required=True, type=Path, help="output directory (a rerun resumes in it)")
    p.add_argument("--workers", type=positive_int, help="trials at a time (default: one per core; with --ray one per "
                                                        "CPU of the cluster)")
    p.add_argument("--ray", metavar="ADDRESS", help="run the trials as tasks on this Ray cluster (HOST:PORT, "
                                                    "ray://HOST:PORT or auto)")
    p.add_argument("--firmware", help="firmware mode of every trial, instead of the sweep file's (as hil run)")
    p.add_argument("--timeout", type=positive_float, help="wall seconds per trial, instead of the sweep file's")
    p.add_argument("--retry-failed", action="store_true", help="run the trials that failed before again")
    p.add_argument("--only", metavar="TRIAL_ID", help="run this one trial alone (every file) and compare its report "
                                                      "with the recorded one")
    p.add_argument("--dry-run", action="store_true", help="list the points and trials and stop")
    p.add_argument("--no-plots", action="store_true", help="write the tables but no pictures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=main)
    return p


def _dry_run(sweep: Any) -> int:
    print(f"sweep {sweep.name}: {len(sweep.points)} points x {sweep.seeds} seeds = {len(sweep.trials)} trials of "
          f"{sweep.scenario_path} ({sweep.firmware} firmware, {sweep.link} link)")
    for point in sweep.points:
        trials = [t for t in sweep.trials if t.point == point.index]
        print(f"  point {point.index} ({trials[0].id} .. {trials[-1].id}; {sweep.durations_s[point.index]:g} s "
              f"simulated each): {point.label}")
    seeds = ", ".join(str(t.seed) for t in sweep.trials if t.point == 0)
    print(f"  run seeds of point 0: {seeds}")
    return 0


def _only(sweep: Any, args: argparse.Namespace) -> int:
    from hil.sweep.driver import SweepBusy, hil_run_line, rerun_trial, trial_dir

    trial = sweep.trial(args.only)
    try:
        record, differences = rerun_trial(sweep, args.out, args.only)
    except SweepBusy as exc:
        print(f"hil sweep: {exc}", file=sys.stderr)
        return 2
    where = trial_dir(args.out, trial)
    if record["status"] != "ok":
        print(f"sweep: trial {trial.id} failed: {record['error']} (details in {where})", file=sys.stderr)
    elif differences is None:
        print(f"trial {trial.id} (seed {trial.seed}): ran alone into {where}; no earlier report to compare with")
    elif differences:
        print(f"trial {trial.id} (seed {trial.seed}): report DIFFERS from the recorded one in "
              f"{', '.join(differences[:10])}{' ...' if len(differences) > 10 else ''}")
    else:
        print(f"trial {trial.id} (seed {trial.seed}): same report as recorded (wall-clock fields aside); files in "
              f"{where}")
    line = hil_run_line(sweep, args.out, trial)
    if line is not None:
        print(f"  the same run with hil run: {line}")
    return 0 if record["status"] == "ok" and not differences else 1


def _table(summary: dict[str, Any]) -> list[str]:
    lines = []
    for p in summary["points"]:
        m = p["metrics"]

        def mean_ci(key: str, m: dict[str, Any] = m) -> str:
            d = m.get(key)
            if d is None or d["mean"] is None:
                return "n/a"
            return f"{d['mean']:.4f}" + (f" +- {d['mean'] - d['ci'][0]:.4f}" if d["ci"] else "")

        label = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in p["params"].items())
        lines.append(f"  {label or 'all'}: {p['ok']}/{p['trials']} ok; tracking RMS {mean_ci('tracking.rms_m')} m "
                     f"(UWB-measured {mean_ci('tracking.measured_rms_m')}), "
                     f"worst side {mean_ci('shape.rms_sides_worst_m')} m, "
                     f"collisions in {p['rates']['collision']['count']}, failsafe in "
                     f"{p['rates']['failsafe']['count']}")
    return lines


def _stop_on_sigterm(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def main(args: argparse.Namespace) -> int:
    from hil.sweep.driver import SweepBusy, finish, run_sweep
    from hil.sweep.executors import ExecutorUnavailable, make_executor
    from hil.sweep.spec import load_sweep

    sweep = load_sweep(args.sweep, firmware=args.firmware)
    if args.timeout is not None:
        from dataclasses import replace

        sweep = replace(sweep, timeout_s=args.timeout)
    if args.dry_run:
        return _dry_run(sweep)
    if args.only is not None:
        return _only(sweep, args)
    executor = make_executor("ray" if args.ray else "local", workers=args.workers, log_dir=args.out / "workers",
                             address=args.ray)
    previous = signal.signal(signal.SIGTERM, _stop_on_sigterm)
    try:
        run = run_sweep(sweep, args.out, executor, retry_failed=args.retry_failed, progress=not args.quiet)
    except (ExecutorUnavailable, SweepBusy) as exc:
        print(f"hil sweep: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sweep: stopped; every worker and firmware process ended. The finished trials are in {args.out}: "
              f"run the same command again to resume", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    try:
        summary = finish(sweep, args.out, str(args.sweep), plots=not args.no_plots)
    except SweepBusy as exc:
        print(f"hil sweep: {exc}", file=sys.stderr)
        return 2
    print("\n".join(_table(summary)))
    failed = len(summary["failed_trials"])
    print(f"  {summary['ok']} of {summary['trials']} trials ok{f', {failed} failed' if failed else ''} "
          f"({run.ran} run now, {run.kept} kept); {args.out}/trials.csv, summary.json, summary.md"
          f"{'' if args.no_plots else ' and the pictures'}")
    return 1 if failed else 0
