"""One trial of a sweep: the scenario document of its point, validated by the scenario loader, run in lockstep with its
seed, in a fresh working directory (key file, sockets, firmware logs) and its own output directory.

``run_trial(spec)`` is the one function every executor calls (a local worker process, a Ray task): it takes the JSON
data of ``Sweep.trial_spec`` and returns JSON data, ``status`` "ok" with the report, or "failed" with the error in
one line; a failure of the trial never raises. ``TrialStopped`` (raised by a worker's SIGTERM handler) does: the run
ends its firmware processes by their PIDs on the way out and nothing is recorded.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

from hil.report.summary import write_outputs
from hil.run.scenario import parse_scenario
from hil.run.sim import RunOptions, Simulation

__all__ = ["MAX_ERROR_CHARS", "TrialStopped", "one_line", "run_trial", "write_report"]

MAX_ERROR_CHARS = 400


class TrialStopped(BaseException):  # noqa: N818 (not an error: the sweep is being stopped)
    """The sweep is stopping this trial (Ctrl-C, a timeout): a BaseException, so no ``except Exception`` keeps the
    run going; the run's ``finally`` blocks end its firmware processes."""


def one_line(exc: BaseException) -> str:
    """The error as one line of at most MAX_ERROR_CHARS characters: its type and message."""
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    return text if len(text) <= MAX_ERROR_CHARS else text[:MAX_ERROR_CHARS - 3] + "..."


def write_report(out_dir: Path, report: dict[str, Any]) -> None:
    """report.json as ``python -m hil run`` writes it."""
    (out_dir / "report.json").write_text(json.dumps(report, indent=2, sort_keys=False) + "\n", encoding="utf-8")


def _keep_logs(work: Path, out_dir: Path | None) -> None:
    """A failed trial's firmware logs into its output directory."""
    if out_dir is None:
        return
    for log in sorted(work.glob("*.log")):
        shutil.copyfile(log, out_dir / log.name)


def run_trial(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one trial (see the module docstring). ``spec["out_dir"]`` None (a Ray task on any node): the outputs go
    to a temporary directory and only the report comes back."""
    t0 = time.monotonic()
    result: dict[str, Any] = {"id": spec["id"], "key": spec["key"], "status": "failed", "error": None,
                              "wall_s": None, "report": None}
    out_dir = None if spec.get("out_dir") is None else Path(spec["out_dir"])
    with tempfile.TemporaryDirectory(prefix="hil-trial-") as tmp:
        work = Path(tmp) / "run"
        try:
            out = out_dir if out_dir is not None else Path(tmp) / "out"
            if out_dir is not None:  # the trial's own directory: nothing of an earlier attempt stays
                shutil.rmtree(out_dir, ignore_errors=True)
            out.mkdir(parents=True, exist_ok=True)
            scenario = parse_scenario(spec["document"], spec["source"], Path(spec["base_dir"]))
            options = RunOptions(seed=int(spec["seed"]), link=spec["link"], firmware=spec["firmware"], out_dir=out,
                                 workdir=work, firmware_spin_us=int(spec["spin_us"]))
            sim = Simulation(scenario, options)
            report = sim.run()
            if spec.get("files") == "all" and sim.record is not None:
                write_outputs(sim.record, report)
            else:
                write_report(out, report)
                for log in ("station.tlog", "can.log"):
                    (out / log).unlink(missing_ok=True)
            result.update(status="ok", report=report)
        except Exception as exc:  # the trial failed; the sweep goes on
            result["error"] = one_line(exc)
            if out_dir is not None:
                (out_dir / "error.txt").write_text(traceback.format_exc(), encoding="utf-8")
            _keep_logs(work, out_dir)
    result["wall_s"] = round(time.monotonic() - t0, 3)
    return result
