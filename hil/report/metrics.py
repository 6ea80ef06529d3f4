"""The figures of a HIL run's report.json, computed from what the run recorded (pure functions, numpy).

- tracking: ground-truth centroid of the three robots minus the true target position, per axis, over the samples at
  or after ``from_s``: mean square error (m^2) and its root (m). The ``measured_`` figures are the same error from
  UWB fixes, as the paper measured it: for each UWB epoch where the fixes of all three robots and of the target came
  through, the mean of the robots' fixes minus the target's fix. Epochs whose error exceeds MEASURED_GATE_M are
  gross UWB outliers (10 sigma of the default 0.05 m fixes) and are left out, as any positioning log is cleaned;
  the ``measured_raw_`` figures keep them.
- shape: RMS of (p, q, beta) of the true poses minus the mission's shape after ``from_s``.
- entrapment: whether the true target lies inside the robots' triangle at each sample after ``from_s``.
- paper: the paper's reported tracking errors beside ours, with how their unit was read.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hil.model.sensors import UwbFix
from hil.model.world import TARGET_ID

# Mas, Li, Acain, Kitts, section IV: "tracking mean square errors ... in x and y" of the escorting (Fig. 6) and
# patrolling (Fig. 7) missions, "in meters".
MEASURED_GATE_M = 0.5
PAPER_TRACKING_M = {"escort": (0.027, 0.063), "patrol": (0.023, 0.013)}
PAPER_UNITS_NOTE = (
    "The paper gives its tracking 'mean square errors' in metres. A mean square error has units of m^2, so the "
    "figures are read as root-mean-square errors in metres and compared with measured_rms_x_m / measured_rms_y_m "
    "(the square roots of measured_mse_x_m2 / measured_mse_y_m2, from UWB fixes as the paper measured). Read "
    "literally as m^2 they would be RMS errors of 0.16-0.25 m, larger than the robots' 2 m formation suggests.")


def _axis_errors(err: np.ndarray) -> dict[str, float]:
    if err.shape[0] == 0:
        nan = math.nan
        return {"mse_x_m2": nan, "mse_y_m2": nan, "rms_x_m": nan, "rms_y_m": nan}
    mse = np.mean(np.square(err), axis=0)
    return {"mse_x_m2": float(mse[0]), "mse_y_m2": float(mse[1]),
            "rms_x_m": float(math.sqrt(mse[0])), "rms_y_m": float(math.sqrt(mse[1]))}


def tracking_errors(t_s: np.ndarray, robots_xy: np.ndarray, target_xy: np.ndarray, from_s: float) -> dict[str, float]:
    """Ground-truth centroid minus target after ``from_s``: mse_x_m2, mse_y_m2, rms_x_m, rms_y_m, max_error_m.

    ``t_s`` (T,), ``robots_xy`` (T, n, 2), ``target_xy`` (T, 2).
    """
    mask = np.asarray(t_s) >= from_s
    err = np.asarray(robots_xy)[mask].mean(axis=1) - np.asarray(target_xy)[mask]
    out = _axis_errors(err)
    out["max_error_m"] = float(np.max(np.hypot(err[:, 0], err[:, 1]))) if err.shape[0] else math.nan
    out["samples"] = int(err.shape[0])
    return out


def measured_tracking_errors(fixes: Sequence[UwbFix], n_robots: int, from_s: float) -> dict[str, float]:
    """The same error from UWB fixes (see the module docstring); epochs are the fixes' stamps ``t_s``."""
    epochs: dict[float, dict[int | str, tuple[float, float]]] = {}
    for fix in fixes:
        if fix.t_s >= from_s:
            epochs.setdefault(round(fix.t_s, 6), {})[fix.tag] = (fix.x_m, fix.y_m)
    rows = []
    for _, tags in sorted(epochs.items()):
        if TARGET_ID in tags and all(i in tags for i in range(n_robots)):
            centroid = np.mean([tags[i] for i in range(n_robots)], axis=0)
            rows.append(centroid - np.array(tags[TARGET_ID]))
    err = np.array(rows).reshape(-1, 2)
    kept = np.hypot(err[:, 0], err[:, 1]) <= MEASURED_GATE_M
    out = _axis_errors(err[kept])
    raw = _axis_errors(err)
    out.update({f"raw_{k}": v for k, v in raw.items()})
    out["epochs"] = int(kept.sum())
    out["epochs_gated_out"] = int((~kept).sum())
    return out


def shape_of(robots_xy: np.ndarray) -> np.ndarray:
    """(p, q, beta) of each sample of ``robots_xy`` (T, 3, 2): p = |r1 r2|, q = |r1 r3|, beta at robot 1 in [0, pi]."""
    xy = np.asarray(robots_xy)
    a = xy[:, 1] - xy[:, 0]
    b = xy[:, 2] - xy[:, 0]
    p = np.hypot(a[:, 0], a[:, 1])
    q = np.hypot(b[:, 0], b[:, 1])
    beta = np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    return np.column_stack([p, q, beta])


def shape_errors(t_s: np.ndarray, robots_xy: np.ndarray, shape: tuple[float, float, float],
                 from_s: float) -> dict[str, float]:
    """RMS and largest |error| of (p, q, beta) against the mission's ``shape`` after ``from_s``."""
    mask = np.asarray(t_s) >= from_s
    err = shape_of(np.asarray(robots_xy)[mask]) - np.array(shape)
    if err.shape[0] == 0:
        return dict.fromkeys(("rms_p_m", "rms_q_m", "rms_beta_rad", "max_p_m", "max_q_m", "max_beta_rad"), math.nan)
    rms = np.sqrt(np.mean(np.square(err), axis=0))
    worst = np.max(np.abs(err), axis=0)
    return {"rms_p_m": float(rms[0]), "rms_q_m": float(rms[1]), "rms_beta_rad": float(rms[2]),
            "max_p_m": float(worst[0]), "max_q_m": float(worst[1]), "max_beta_rad": float(worst[2])}


def inside_triangle(robots_xy: np.ndarray, point_xy: np.ndarray) -> np.ndarray:
    """For each sample: True when ``point_xy`` (T, 2) lies inside (or on) the triangle ``robots_xy`` (T, 3, 2)."""
    xy = np.asarray(robots_xy)
    pt = np.asarray(point_xy)
    signs = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        e = xy[:, j] - xy[:, i]
        w = pt - xy[:, i]
        signs.append(e[:, 0] * w[:, 1] - e[:, 1] * w[:, 0])
    s = np.column_stack(signs)
    return np.all(s >= 0, axis=1) | np.all(s <= 0, axis=1)


def entrapment_summary(t_s: np.ndarray, robots_xy: np.ndarray, target_xy: np.ndarray, from_s: float) -> dict[str, Any]:
    """Samples after ``from_s`` with the target outside the robots' triangle, and the first such time."""
    mask = np.asarray(t_s) >= from_s
    inside = inside_triangle(np.asarray(robots_xy)[mask], np.asarray(target_xy)[mask])
    outside = np.flatnonzero(~inside)
    return {"samples": int(inside.size), "outside_samples": int(outside.size),
            "first_outside_s": float(np.asarray(t_s)[mask][outside[0]]) if outside.size else None}


def paper_comparison(kind: str, measured: dict[str, float], truth: dict[str, float]) -> dict[str, Any]:
    """The paper's reported tracking errors for this mission kind (None for kinds it did not report)."""
    reported = PAPER_TRACKING_M.get(kind)
    block: dict[str, Any] = {"units": PAPER_UNITS_NOTE, "mission_kind": kind}
    if reported is None:
        block["reported"] = None
        return block
    block["reported"] = {"x_m": reported[0], "y_m": reported[1]}
    block["measured_rms_x_m"] = measured["rms_x_m"]
    block["measured_rms_y_m"] = measured["rms_y_m"]
    block["ground_truth_rms_x_m"] = truth["rms_x_m"]
    block["ground_truth_rms_y_m"] = truth["rms_y_m"]
    return block


def json_safe(value: Any) -> Any:
    """The value with NaN and infinities as None (strict JSON), recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value
