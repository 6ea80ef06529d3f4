"""Per-point statistics of a sweep: DIR/summary.json and DIR/summary.md.

For every point: the trials planned, finished and failed; for each metric (tracking and shape errors, smallest
distances) over the trials that finished, ``hil.report.stats.describe`` (mean, standard deviation, 95 % confidence
interval of the mean from the t-distribution, percentiles); for each event (collision, failsafe, station pause,
avoidance radius entered) the share of trials with at least one, with its 95 % Wilson interval, and the same for
failed trials. ``tracking.rms_m`` and ``tracking.measured_rms_m`` are derived here: the centroid-to-target distance
RMS, sqrt(mse_x + mse_y), from ground truth and from the UWB fixes.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil.report.stats import PERCENTILES, describe, wilson_interval
from hil.sweep.results import flatten
from hil.sweep.spec import Sweep

__all__ = ["METRICS", "RATES", "Metric", "metric_values", "point_summaries", "write_summary"]


@dataclass(frozen=True)
class Metric:
    key: str
    label: str


METRICS = (
    Metric("tracking.rms_m", "tracking RMS (m)"),
    Metric("tracking.rms_x_m", "tracking RMS x (m)"),
    Metric("tracking.rms_y_m", "tracking RMS y (m)"),
    Metric("tracking.measured_rms_m", "tracking RMS from UWB fixes (m)"),
    Metric("tracking.measured_rms_x_m", "from UWB fixes x (m)"),
    Metric("tracking.measured_rms_y_m", "from UWB fixes y (m)"),
    Metric("tracking.max_error_m", "largest tracking error (m)"),
    Metric("shape.rms_p_m", "shape RMS p (m)"),
    Metric("shape.rms_q_m", "shape RMS q (m)"),
    Metric("shape.rms_beta_rad", "shape RMS beta (rad)"),
    Metric("shape.rms_sides_worst_m", "worst side RMS (m)"),  # any cluster size: p2..pN, or p and q
    Metric("shape.rms_betas_worst_rad", "worst skew angle RMS (rad)"),
    Metric("min_robot_distance_m", "min robot-robot (m)"),
    Metric("min_target_distance_m", "min robot-target (m)"),
)
# (name, report field counted, label): the share of trials where the field is above 0.
RATES = (("collision", "collisions", "collisions"), ("failsafe", "failsafe_events", "failsafe"),
         ("station_pause", "station_pauses", "station paused"),
         ("avoidance_violation", "avoidance_violations", "inside an avoidance radius"))
_OTHER_SHAPE = re.compile(r"^shape\.rms_\w+$")  # the shape errors of other cluster sizes, whatever their names
TABLE_METRICS = ("tracking.rms_m", "tracking.measured_rms_m", "shape.rms_p_m", "shape.rms_q_m", "shape.rms_beta_rad",
                 "shape.rms_sides_worst_m")


def _derived(flat: dict[str, Any]) -> dict[str, Any]:
    for name, x, y in (("tracking.rms_m", "tracking.mse_x_m2", "tracking.mse_y_m2"),
                       ("tracking.measured_rms_m", "tracking.measured_mse_x_m2", "tracking.measured_mse_y_m2")):
        a, b = flat.get(x), flat.get(y)
        flat[name] = math.sqrt(a + b) if isinstance(a, int | float) and isinstance(b, int | float) else None
    return flat


def metric_values(report: dict[str, Any]) -> dict[str, Any]:
    """The report's scalars by dotted path with the derived metrics added."""
    return _derived(flatten(report))


def _metrics_present(flats: list[dict[str, Any]]) -> list[Metric]:
    keys = {k for f in flats for k, v in f.items() if v is not None}
    out = [m for m in METRICS if m.key in keys]
    known = {m.key for m in METRICS}
    out += [Metric(k, k) for k in sorted(keys) if _OTHER_SHAPE.match(k) and k not in known]
    return out


def _rate(count: int, n: int) -> dict[str, Any]:
    if n == 0:
        return {"count": count, "n": 0, "rate": None, "wilson95": None}
    lo, hi = wilson_interval(count, n)
    return {"count": count, "n": n, "rate": count / n, "wilson95": [lo, hi]}


def point_summaries(sweep: Sweep, records: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One entry per point of the plan (``records``: the finished trials by key)."""
    by_point: dict[int, list[dict[str, Any]]] = {p.index: [] for p in sweep.points}
    for trial in sweep.trials:
        if trial.key in records:
            by_point[trial.point].append(records[trial.key])
    all_flats = [metric_values(r["report"]) for rs in by_point.values() for r in rs if r["status"] == "ok"]
    metrics = _metrics_present(all_flats)
    out = []
    for point in sweep.points:
        rs = by_point[point.index]
        ok = [r for r in rs if r["status"] == "ok"]
        flats = [metric_values(r["report"]) for r in ok]
        entry: dict[str, Any] = {
            "point": point.index, "params": point.values, "trials": sweep.seeds, "finished": len(rs),
            "ok": len(ok), "failed": len(rs) - len(ok),
            "metrics": {m.key: describe([f.get(m.key) for f in flats]) for m in metrics},
            "rates": {name: _rate(sum(1 for f in flats if (f.get(field) or 0) > 0), len(flats))
                      for name, field, _ in RATES},
        }
        entry["rates"]["trial_failed"] = _rate(len(rs) - len(ok), len(rs))
        out.append(entry)
    return out


def _num(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.4f}"


def _pct(rate: dict[str, Any]) -> str:
    if rate["rate"] is None:
        return "n/a"
    lo, hi = rate["wilson95"]
    return f"{rate['rate']:.0%} [{lo:.0%}, {hi:.0%}]"


def _mean_ci(d: dict[str, Any]) -> str:
    if d["mean"] is None:
        return "n/a"
    return _num(d["mean"]) + (f" [{_num(d['ci'][0])}, {_num(d['ci'][1])}]" if d["ci"] is not None else "")


def _value(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def markdown(sweep: Sweep, points: list[dict[str, Any]], failed: list[dict[str, Any]], out_dir: Path,
             sweep_file: str) -> str:
    """summary.md: the setup, a table of means with confidence intervals and rates, percentiles, failed trials."""
    params = [p for axis in sweep.axes for p in axis.paths]
    labels = {m.key: m.label for m in METRICS}
    shown = [k for k in TABLE_METRICS if any(k in p["metrics"] for p in points)]
    total = sum(p["finished"] for p in points)
    ok = sum(p["ok"] for p in points)
    fixed = ", ".join(f"{k} = {_value(v)}" for k, v in sweep.fixed) or "nothing"
    lines = [f"# Sweep {sweep.name}", ""]
    if sweep.description:
        lines += [sweep.description, ""]
    lines += [f"Scenario `{sweep.scenario_path.stem}`, {sweep.seeds} seeds per point ({sweep.seeding} seeding, sweep "
              f"seed {sweep.seed}), {sweep.firmware} firmware, {sweep.link} link. Fixed: {fixed}. Swept: "
              f"{', '.join(params) or 'nothing'}.", "",
              f"{len(sweep.trials)} trials planned, {total} finished: {ok} ok, {total - ok} failed.", "",
              "## Means with 95 % confidence intervals (t-distribution); rates with 95 % Wilson intervals", ""]
    head = params + ["ok / trials"] + [labels.get(k, k) for k in shown] + [label for _, _, label in RATES[:2]]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in points:
        cells = [_value(p["params"].get(k)) for k in params] + [f"{p['ok']} / {p['trials']}"]
        cells += [_mean_ci(p["metrics"][k]) if k in p["metrics"] else "n/a" for k in shown]
        cells += [_pct(p["rates"][name]) for name, _, _ in RATES[:2]]
        lines.append("| " + " | ".join(cells) + " |")
    qs = " / ".join(f"p{q}" for q in PERCENTILES)
    lines += ["", f"## Percentiles ({qs}) and standard deviation", ""]
    head = params + [f"{labels.get(k, k)}: {qs} (std)" for k in shown]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in points:
        cells = [_value(p["params"].get(k)) for k in params]
        for k in shown:
            d = p["metrics"].get(k)
            cells.append("n/a" if d is None or d["mean"] is None else
                         " / ".join(_num(d[f"p{q}"]) for q in PERCENTILES) + f" ({_num(d['std'])})")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "## Other events (share of trials with at least one, 95 % Wilson interval)", ""]
    head = params + [label for _, _, label in RATES[2:]] + ["trial failed"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in points:
        cells = [_value(p["params"].get(k)) for k in params]
        cells += [_pct(p["rates"][name]) for name, _, _ in RATES[2:]] + [_pct(p["rates"]["trial_failed"])]
        lines.append("| " + " | ".join(cells) + " |")
    if failed:
        lines += ["", "## Failed trials", ""]
        for r in failed:
            lines.append(f"- `{r['id']}` (seed {r['seed']}): {r['error']}; alone: `python -m hil sweep {sweep_file} "
                         f"--out {out_dir} --only {r['id']}`")
    pictures = sorted(out_dir.glob("*.png"))
    if pictures:
        lines += ["", "## Pictures", ""] + [f"- [{p.name}]({p.name})" for p in pictures]
    return "\n".join(lines) + "\n"


def write_summary(sweep: Sweep, records: dict[str, dict[str, Any]], out_dir: Path, sweep_file: str) -> dict[str, Any]:
    """Write summary.json and summary.md into ``out_dir``; return the summary."""
    points = point_summaries(sweep, records)
    failed = [records[t.key] for t in sweep.trials if t.key in records and records[t.key]["status"] != "ok"]
    summary = {
        "version": 1, "sweep": sweep.name, "description": sweep.description, "scenario": str(sweep.scenario_path),
        "seeds": sweep.seeds, "seed": sweep.seed, "seeding": sweep.seeding, "firmware": sweep.firmware,
        "link": sweep.link, "fixed": dict(sweep.fixed),
        "axes": [{"label": a.label, "paths": list(a.paths), "kind": a.kind} for a in sweep.axes],
        "confidence": 0.95, "percentiles": list(PERCENTILES),
        "trials": len(sweep.trials), "finished": sum(p["finished"] for p in points),
        "ok": sum(p["ok"] for p in points), "points": points,
        "failed_trials": [{"id": r["id"], "seed": r["seed"], "error": r["error"]} for r in failed],
    }
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    (out_dir / "summary.md").write_text(markdown(sweep, points, failed, out_dir, sweep_file), encoding="utf-8")
    return summary
