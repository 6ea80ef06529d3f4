"""A sweep from plan to pictures: which trials are left (results.jsonl), running them on an executor, each trial's
files, and at the end trials.csv, summary.json, summary.md and the plots. ``rerun_trial`` runs one trial alone and
compares its report with the recorded one.

DIR/trials/ID/ holds a trial's report.json, its scenario (``SCENARIO.toml``: the scenario with every change of the
trial applied, which ``python -m hil run`` takes) and, when it failed, error.txt and the firmware logs; DIR/workers/
the local workers' logs; DIR/plan.json the trials of the plan (id, key, point, replicate, seed, parameters).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import shlex
import sys
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TextIO

from hil.run.scenario import ScenarioError, load_scenario, parse_scenario
from hil.run.tomlwrite import dumps
from hil.sweep.plots import plot_sweep
from hil.sweep.progress import SweepProgress
from hil.sweep.results import ResultStore, write_trials_csv
from hil.sweep.spec import Sweep, Trial, trial_document
from hil.sweep.summary import metric_values, point_summaries, write_summary
from hil.sweep.trial import run_trial, write_report

__all__ = ["WALL_CLOCK_FIELDS", "SweepBusy", "SweepRun", "comparable", "finish", "locked", "rerun_trial", "run_sweep",
           "trial_dir"]

WALL_CLOCK_FIELDS = ("wall_time_s", "real_time_factor", "wall_breakdown_s")


def comparable(report: dict[str, Any]) -> dict[str, Any]:
    """The report without its wall-clock fields: what the same trial reproduces exactly."""
    return {k: v for k, v in report.items() if k not in WALL_CLOCK_FIELDS}


@dataclass
class SweepRun:
    planned: int
    kept: int
    ran: int = 0
    failed: int = 0


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'s' if n != 1 else ''}"


def trial_dir(out_dir: Path, trial: Trial) -> Path:
    return out_dir / "trials" / trial.id


def _scenario_file(sweep: Sweep, out_dir: Path, trial: Trial) -> Path:
    return trial_dir(out_dir, trial) / f"{sweep.scenario_path.stem}.toml"


def _record(sweep: Sweep, trial: Trial, result: dict[str, Any]) -> dict[str, Any]:
    return {"key": trial.key, "id": trial.id, "point": trial.point, "replicate": trial.replicate, "seed": trial.seed,
            "params": sweep.points[trial.point].values, "status": result["status"], "error": result["error"],
            "wall_s": result["wall_s"], "report": result["report"]}


def _write_trial_files(sweep: Sweep, out_dir: Path, trial: Trial, record: dict[str, Any]) -> None:
    d = trial_dir(out_dir, trial)
    d.mkdir(parents=True, exist_ok=True)
    if record["report"] is not None and not (d / "report.json").is_file():  # a Ray task sent it back
        write_report(d, record["report"])
    try:
        text = dumps(trial_document(sweep.document, sweep.points[trial.point].changes))
    except ValueError:  # a value this TOML writer cannot hold: no scenario file for this trial
        return
    _scenario_file(sweep, out_dir, trial).write_text(text, encoding="utf-8")


def _write_plan(sweep: Sweep, out_dir: Path) -> None:
    plan = {"sweep": sweep.name, "source": sweep.source, "scenario": str(sweep.scenario_path),
            "trials": [{"id": t.id, "key": t.key, "point": t.point, "replicate": t.replicate, "seed": t.seed,
                        "params": sweep.points[t.point].values} for t in sweep.trials]}
    (out_dir / "plan.json").write_text(json.dumps(plan, indent=1) + "\n", encoding="utf-8")


class SweepBusy(RuntimeError):  # noqa: N818 (a state, not a bug)
    """Another sweep is running in the same output directory; str() is one line."""


@contextlib.contextmanager
def locked(out_dir: Path) -> Iterator[None]:
    """Hold DIR/sweep.lock (flock) while inside, so two sweeps never write one directory; raises SweepBusy."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with (out_dir / "sweep.lock").open("a+") as lock:
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepBusy(f"another sweep is running in {out_dir} (it holds {out_dir / 'sweep.lock'})") from None
        try:
            yield
        finally:
            fcntl.flock(lock.fileno(), fcntl.LOCK_UN)


def run_sweep(sweep: Sweep, out_dir: Path, executor: Any, *, retry_failed: bool = False, progress: bool = True,
              stream: TextIO | None = None) -> SweepRun:
    """Run the trials of the plan that no earlier run finished (failed ones too with ``retry_failed``). Each result
    is on disk before the next is awaited; KeyboardInterrupt leaves the finished ones for the next run. Raises
    SweepBusy when another sweep runs in ``out_dir``."""
    with locked(out_dir):
        return _run_sweep(sweep, out_dir, executor, retry_failed, progress, sys.stdout if stream is None else stream)


def _run_sweep(sweep: Sweep, out_dir: Path, executor: Any, retry_failed: bool, progress: bool,
               stream: TextIO) -> SweepRun:
    _write_plan(sweep, out_dir)
    store = ResultStore(out_dir)
    store.load()
    todo = [t for t in sweep.trials if store.finished(t.key, retry_failed) is None]
    run = SweepRun(len(sweep.trials), len(sweep.trials) - len(todo))
    print(f"sweep {sweep.name}: {_count(len(sweep.points), 'point')} x {_count(sweep.seeds, 'seed')} = "
          f"{_count(run.planned, 'trial')} of {sweep.scenario_path.stem} ({sweep.firmware} firmware, {sweep.link} "
          f"link); {run.kept} kept from earlier runs, {len(todo)} to run on {executor.describe(len(todo))}",
          file=stream,
          flush=True)
    if not todo:
        return run
    by_key = {t.key: t for t in todo}
    bar = SweepProgress(run.planned, run.kept, enabled=progress)

    def on_result(result: dict[str, Any]) -> None:
        trial = by_key[result["key"]]
        record = _record(sweep, trial, result)
        store.add(record)
        _write_trial_files(sweep, out_dir, trial, record)
        run.ran += 1
        run.failed += record["status"] != "ok"
        bar.finished(record["status"] == "ok")

    documents: dict[int, dict[str, Any]] = {}
    for t in todo:
        if t.point not in documents:
            documents[t.point] = trial_document(sweep.document, sweep.points[t.point].changes)
    specs = [sweep.trial_spec(t, trial_dir(out_dir, t).resolve(), documents[t.point]) for t in todo]
    try:
        executor.run(specs, [sweep.trial_timeout_s(t) for t in todo], on_result, bar.tick)
    finally:
        bar.close()
    return run


def current_records(sweep: Sweep, store: ResultStore) -> dict[str, dict[str, Any]]:
    """The finished trials of this plan by key, with their ids, points and parameters as this plan names them."""
    out = {}
    for t in sweep.trials:
        record = store.records.get(t.key)
        if record is not None:
            out[t.key] = {**record, "id": t.id, "point": t.point, "replicate": t.replicate,
                          "params": sweep.points[t.point].values}
    return out


def finish(sweep: Sweep, out_dir: Path, sweep_file: str, *, plots: bool = True) -> dict[str, Any]:
    """trials.csv, summary.json, summary.md and (``plots``) the pictures from every finished trial of the plan.
    Raises SweepBusy when another sweep runs in ``out_dir``."""
    with locked(out_dir):
        return _finish(sweep, out_dir, sweep_file, plots)


def _finish(sweep: Sweep, out_dir: Path, sweep_file: str, plots: bool) -> dict[str, Any]:
    store = ResultStore(out_dir)
    store.load()
    records = current_records(sweep, store)
    ordered = [records[t.key] for t in sweep.trials if t.key in records]
    write_trials_csv(out_dir / "trials.csv", ordered, [p for a in sweep.axes for p in a.paths])
    if plots:
        points = point_summaries(sweep, records)
        values: list[list[dict[str, Any]]] = [[] for _ in sweep.points]
        paper = None
        for r in ordered:
            if r["status"] == "ok":
                values[r["point"]].append(metric_values(r["report"]))
                paper = paper or r["report"].get("paper")
        plot_sweep(sweep, points, values, paper, out_dir)
    return write_summary(sweep, records, out_dir, sweep_file)


def _differences(a: dict[str, Any], b: dict[str, Any], prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _differences(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else k)
        return out
    return [] if a == b else [prefix]


def hil_run_line(sweep: Sweep, out_dir: Path, trial: Trial) -> str | None:
    """The ``python -m hil run`` command that runs this trial alone, when its scenario file reads back as the same
    scenario (a mission given by a path relative to the sweep's scenario would not); else None."""
    path = _scenario_file(sweep, out_dir, trial)
    try:
        doc = trial_document(sweep.document, sweep.points[trial.point].changes)
        planned = parse_scenario(doc, str(sweep.scenario_path), sweep.scenario_path.parent)
        written = load_scenario(path)
    except (ScenarioError, ValueError, OSError):
        return None
    if replace(written, source=planned.source, mission_source=planned.mission_source) != planned:
        return None
    line = ["python", "-m", "hil", "run", str(path), "--seed", str(trial.seed), "--firmware", sweep.firmware,
            "--link", sweep.link, "--spin-us", str(sweep.spin_us), "--out", str(trial_dir(out_dir, trial) / "alone")]
    return shlex.join(line)


def rerun_trial(sweep: Sweep, out_dir: Path, trial_id: str) -> tuple[dict[str, Any], list[str] | None]:
    """Run one trial alone in this process into DIR/trials/ID/ (every file: report, picture, station log) and
    compare its report with the recorded one: the differing fields (wall-clock ones aside), or None when none was
    recorded. The result is recorded when there was none, or only a failure."""
    trial = sweep.trial(trial_id)
    with locked(out_dir):
        return _rerun_trial(sweep, out_dir, trial)


def _rerun_trial(sweep: Sweep, out_dir: Path, trial: Trial) -> tuple[dict[str, Any], list[str] | None]:
    store = ResultStore(out_dir)
    store.load()
    before = store.records.get(trial.key)
    spec = {**sweep.trial_spec(trial, trial_dir(out_dir, trial).resolve()), "files": "all"}
    result = run_trial(spec)
    record = _record(sweep, trial, result)
    if before is None or (before["status"] != "ok" and record["status"] == "ok"):
        store.add(record)
    _write_trial_files(sweep, out_dir, trial, record)
    if before is None or before["report"] is None or result["report"] is None:
        return record, None
    return record, _differences(comparable(before["report"]), comparable(result["report"]))
