"""The pictures of a sweep (matplotlib, Agg), from the per-point summaries and the trials' metrics.

- ``vs_<axis>.png`` for each swept axis: the metrics against its values, mean with its 95 % confidence band
  (t-distribution); one line per combination of the other axes' values; event rates with Wilson intervals; the
  paper's reported tracking figures (one run) as dashed lines where the reports carry them. A random axis shows
  each point's mean with its interval as an error bar, and every trial as a dot.
- ``box_tracking.png``, ``box_shape.png``: box plots of the trials' values, one box per point.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hil.sweep.spec import Axis, Sweep  # noqa: E402
from hil.sweep.summary import RATES  # noqa: E402

__all__ = ["plot_sweep"]

# (panel title, [(metric key, legend label)])
PANELS = (
    ("tracking RMS, ground truth (m)", [("tracking.rms_x_m", "x"), ("tracking.rms_y_m", "y")]),
    ("tracking RMS from UWB fixes (m)", [("tracking.measured_rms_x_m", "x"), ("tracking.measured_rms_y_m", "y")]),
    ("shape RMS (m)", [("shape.rms_p_m", "p"), ("shape.rms_q_m", "q"), ("shape.rms_sides_worst_m", "worst side")]),
    ("shape RMS skew angle (rad)", [("shape.rms_beta_rad", "beta"), ("shape.rms_betas_worst_rad", "worst angle")]),
    ("smallest distances (m)", [("min_robot_distance_m", "robot-robot"), ("min_target_distance_m", "robot-target")]),
)
BOXES = {"box_tracking.png": [("tracking.rms_m", "tracking RMS, ground truth (m)"),
                              ("tracking.measured_rms_m", "tracking RMS from UWB fixes (m)")],
         "box_shape.png": [("shape.rms_sides_worst_m", "worst side RMS (m)"),
                           ("shape.rms_betas_worst_rad", "worst skew angle RMS (rad)")]}  # any cluster size
MAX_LINES = 6  # more combinations of the other axes than this: points only
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_") or "axis"


def _x_of(axis: Axis, points: list[dict[str, Any]]) -> tuple[np.ndarray, list[str] | None]:
    """The axis's x values per point: its first path with numbers everywhere, else category positions and labels."""
    for path in axis.paths:
        vals = [p["params"].get(path) for p in points]
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
            return np.array(vals, dtype=float), None
    keys = [", ".join(str(p["params"].get(path)) for path in axis.paths) for p in points]
    order = list(dict.fromkeys(keys))
    return np.array([order.index(k) for k in keys], dtype=float), order


def _groups(sweep: Sweep, axis: Axis, points: list[dict[str, Any]]) -> dict[str, list[int]]:
    """Point indices per combination of the other axes' values."""
    others = [p for a in sweep.axes if a is not axis for p in a.paths]
    out: dict[str, list[int]] = {}
    for i, p in enumerate(points):
        label = ", ".join(f"{k} = {p['params'].get(k)}" for k in others)
        out.setdefault(label, []).append(i)
    return out


def _band(ax: Any, x: np.ndarray, d: list[dict[str, Any] | None], label: str, colour: str, lines: bool) -> None:
    mean = np.array([np.nan if v is None or v["mean"] is None else v["mean"] for v in d], dtype=float)
    lo = np.array([np.nan if v is None or v["ci"] is None else v["ci"][0] for v in d], dtype=float)
    hi = np.array([np.nan if v is None or v["ci"] is None else v["ci"][1] for v in d], dtype=float)
    if lines:
        order = np.argsort(x)
        ax.plot(x[order], mean[order], "o-", color=colour, label=label, ms=4)
        ax.fill_between(x[order], lo[order], hi[order], color=colour, alpha=0.2, lw=0)
    else:
        ax.errorbar(x, mean, yerr=[mean - lo, hi - mean], fmt="o", color=colour, label=label, ms=4, capsize=2)


def _paper_lines(ax: Any, paper: dict[str, Any] | None) -> None:
    reported = (paper or {}).get("reported")
    if reported:
        for key, colour in (("x_m", COLOURS[0]), ("y_m", COLOURS[1])):
            ax.axhline(reported[key], ls="--", lw=1, color=colour, label=f"paper {key[0]} (one run)")


def _axis_figure(sweep: Sweep, axis: Axis, points: list[dict[str, Any]], trial_values: list[list[dict[str, Any]]],
                 paper: dict[str, Any] | None, out: Path) -> Path:
    x, categories = _x_of(axis, points)
    log_x = categories is None and len(x) > 1 and bool(np.all(x > 0)) and np.max(x) / np.min(x) >= 20
    groups = _groups(sweep, axis, points)
    lines = axis.kind != "random" and len(groups) <= MAX_LINES
    fig, axes = plt.subplots(2, 3, figsize=(14, 8), dpi=90)
    panels = list(zip(axes.flat, [*PANELS, ("share of trials with the event", [])], strict=True))
    for ax, (title, series) in panels:
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
        rows = [(key, label) for key, label in series if any(key in p["metrics"] for p in points)]
        for s, (key, label) in enumerate(rows):
            for g, (group, idx) in enumerate(groups.items() if lines else [("", list(range(len(points))))]):
                colour = COLOURS[(s * max(1, len(groups) if lines else 1) + g) % len(COLOURS)]
                name = label + (f" ({group})" if group and lines and len(groups) > 1 else "")
                _band(ax, x[idx], [points[i]["metrics"].get(key) for i in idx], name, colour, lines)
                if not lines:
                    for i in idx:
                        ys = [v.get(key) for v in trial_values[i] if v.get(key) is not None]
                        ax.plot([x[i]] * len(ys), ys, ".", color=colour, alpha=0.25, ms=3)
        if title.startswith("tracking RMS from UWB"):
            _paper_lines(ax, paper)
        if title.startswith("share"):
            for r, (name, _, label) in enumerate(RATES):
                rates = [p["rates"][name] for p in points]
                rate = np.array([np.nan if v["rate"] is None else v["rate"] for v in rates]) * 100
                lo = np.array([np.nan if v["wilson95"] is None else v["wilson95"][0] for v in rates]) * 100
                hi = np.array([np.nan if v["wilson95"] is None else v["wilson95"][1] for v in rates]) * 100
                step = (r - 1.5) * 0.012  # side by side: a small shift per event kind
                shifted = x * (1.0 + 2.0 * step) if log_x else x + step * (np.ptp(x) if len(x) > 1 else 1.0)
                ax.errorbar(shifted, rate, yerr=[rate - lo, hi - rate], fmt="o", ms=4, capsize=2,
                            color=COLOURS[r % len(COLOURS)], label=label)
            ax.set_ylabel("% of trials (95 % Wilson)")
            ax.set_ylim(-3, 103)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        if categories is not None:
            ax.set_xticks(range(len(categories)), categories, rotation=30, fontsize=7)
        elif log_x:
            ax.set_xscale("log")
        ax.set_xlabel(axis.label if categories is not None else axis.paths[0] if axis.kind == "linked" else axis.label,
                      fontsize=9)
    fig.suptitle(f"sweep {sweep.name}: {sweep.scenario_path.stem}, {sweep.seeds} seeds per point; mean and 95 % "
                 "confidence (t)", fontsize=11)
    fig.tight_layout()
    path = out / f"vs_{_slug(axis.label)}.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def _box_figure(name: str, series: list[tuple[str, str]], labels: Sequence[str], xlabel: str,
                trial_values: list[list[dict[str, Any]]], title: str, out: Path) -> Path | None:
    present = [(k, t) for k, t in series if any(v.get(k) is not None for vs in trial_values for v in vs)]
    if not present:
        return None
    fig, axes = plt.subplots(len(present), 1, figsize=(max(6.0, 0.6 * len(labels) + 2), 3.2 * len(present)),
                             dpi=90, squeeze=False)
    for ax, (key, ytitle) in zip(axes[:, 0], present, strict=True):
        data = [[v[key] for v in vs if v.get(key) is not None] for vs in trial_values]
        ax.boxplot([d if d else [np.nan] for d in data], showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30 if len(labels) > 4 else 0, fontsize=7,
                      ha="right" if len(labels) > 4 else "center")
        ax.set_ylabel(ytitle, fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0, 0].set_title(title, fontsize=10)
    axes[-1, 0].set_xlabel(xlabel, fontsize=9)
    fig.tight_layout()
    path = out / name
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_sweep(sweep: Sweep, points: list[dict[str, Any]], trial_values: list[list[dict[str, Any]]],
               paper: dict[str, Any] | None, out: Path) -> list[Path]:
    """Draw every picture into ``out``; ``trial_values[i]``: the metric values of point i's finished trials."""
    paths = [_axis_figure(sweep, axis, points, trial_values, paper, out) for axis in sweep.axes]
    labels = [", ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in p["params"].values()) or "all"
              for p in points]
    for name, series in BOXES.items():
        path = _box_figure(name, series, labels, ", ".join(points[0]["params"]) if points else "", trial_values,
                           f"sweep {sweep.name}: one box per point ({sweep.seeds} seeds each)", out)
        if path is not None:
            paths.append(path)
    return paths
