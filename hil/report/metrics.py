"""The figures of a HIL run's report.json, computed from what the run recorded (pure functions, numpy).

- tracking: ground-truth centroid of the N robots minus the true target position, per axis, over the samples at
  or after ``from_s``: mean square error (m^2) and its root (m). The ``measured_`` figures are the same error from
  UWB fixes, as the paper measured it: for each UWB epoch where the fixes of all N robots and of the target came
  through, the mean of the robots' fixes minus the target's fix. Epochs whose error exceeds MEASURED_GATE_M are
  gross UWB outliers (10 sigma of the default 0.05 m fixes) and are left out, as any positioning log is cleaned;
  the ``measured_raw_`` figures keep them.
- shape: RMS of each shape variable of the true poses minus the mission's shape after ``from_s``: the sides p_k =
  |r1 rk| and the skew angles beta_k at robot 1 (signed, station.cluster_n; for 3 robots of an unsigned mission the
  paper's p, q and beta in [0, pi]); angle errors are wrapped to (-pi, pi].
- entrapment: whether the true target lies inside the polygon of robots 1..N in order (station.formation's
  inside_polygon) at each sample after ``from_s``.
- paper: the paper's reported tracking errors beside ours, with how their unit was read.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hil.model.sensors import UwbFix
from hil.model.world import TARGET_ID
from station.cluster_n import regulated_names
from station.formation import inside_polygon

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


def shape_names(robot_count: int) -> tuple[str, ...]:
    """The shape variables of a cluster, in C's order: ("p", "q", "beta") for 3 robots (the paper's), ("p2", ...,
    "pN", "beta3", ..., "betaN") for other N (station.cluster_n.regulated_names)."""
    return regulated_names(robot_count)[3:]


def shape_of(robots_xy: np.ndarray, signed_beta: bool = False) -> np.ndarray:
    """The shape variables (p2..pN, beta3..betaN) of each sample of ``robots_xy`` (T, N, 2): p_k = |r1 rk| and
    beta_k the angle at robot 1 from r1->r2 to r1->rk, signed in (-pi, pi], or in [0, pi] for 3 robots when not
    ``signed_beta`` (the paper's beta)."""
    xy = np.asarray(robots_xy, dtype=float)
    d = xy[:, 1:] - xy[:, :1]                          # (T, N-1, 2): r1 -> rk
    sides = np.hypot(d[..., 0], d[..., 1])
    a, b = d[:, :1], d[:, 1:]                          # r1 -> r2, and r1 -> rk for k >= 3
    betas = np.arctan2(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1])
    if xy.shape[1] == 3 and not signed_beta:
        betas = np.abs(betas)
    return np.concatenate([sides, betas], axis=1)


def _shape_errors_of(robots_xy: np.ndarray, shape: Sequence[float], signed_beta: bool) -> np.ndarray:
    """Per-sample shape errors (T, 2N-3): measured minus the mission's, angles wrapped to (-pi, pi]."""
    n_sides = np.asarray(robots_xy).shape[1] - 1
    err = shape_of(robots_xy, signed_beta) - np.asarray(shape, dtype=float)
    err[:, n_sides:] = (err[:, n_sides:] + math.pi) % (2 * math.pi) - math.pi
    return err


def shape_errors(t_s: np.ndarray, robots_xy: np.ndarray, shape: Sequence[float], from_s: float,
                 signed_beta: bool = False) -> dict[str, float]:
    """RMS and largest |error| of every shape variable against the mission's ``shape`` (the values in
    shape_names' order) after ``from_s``: rms_<name>_m / max_<name>_m for sides, _rad for angles (rms_p_m,
    rms_q_m, rms_beta_rad for 3 robots), and over all sides and all angles the largest RMS (rms_sides_worst_m,
    rms_betas_worst_rad; 0 without angles)."""
    xy = np.asarray(robots_xy, dtype=float)
    n = xy.shape[1]
    names = shape_names(n)
    units = ["m" if k < n - 1 else "rad" for k in range(len(names))]
    mask = np.asarray(t_s) >= from_s
    keys = [f"{kind}_{name}_{unit}" for kind in ("rms", "max") for name, unit in zip(names, units, strict=True)]
    if not mask.any() or len(names) == 0:
        out = dict.fromkeys(keys, math.nan)
        out.update(rms_sides_worst_m=math.nan, rms_betas_worst_rad=math.nan)
        return out
    err = _shape_errors_of(xy[mask], shape, signed_beta)
    rms = np.sqrt(np.mean(np.square(err), axis=0))
    worst = np.max(np.abs(err), axis=0)
    out = {f"rms_{name}_{unit}": float(v) for name, unit, v in zip(names, units, rms, strict=True)}
    out.update({f"max_{name}_{unit}": float(v) for name, unit, v in zip(names, units, worst, strict=True)})
    out["rms_sides_worst_m"] = float(np.max(rms[:n - 1]))
    out["rms_betas_worst_rad"] = float(np.max(rms[n - 1:])) if n > 2 else 0.0
    return out


def entrapment_summary(t_s: np.ndarray, robots_xy: np.ndarray, target_xy: np.ndarray, from_s: float) -> dict[str, Any]:
    """Samples after ``from_s`` with the target outside the polygon of robots 1..N in order, and the first such
    time (fewer than 3 robots enclose nothing: every sample counts as outside)."""
    mask = np.asarray(t_s) >= from_s
    inside = np.atleast_1d(inside_polygon(np.asarray(robots_xy)[mask], np.asarray(target_xy)[mask]))
    outside = np.flatnonzero(~inside)
    return {"samples": int(inside.size), "outside_samples": int(outside.size),
            "first_outside_s": float(np.asarray(t_s)[mask][outside[0]]) if outside.size else None}


def robot_distance_summary(robots_xy: np.ndarray) -> dict[str, Any]:
    """The closest pair of robots over the recorded samples (T, N, 2): its distance, the pair (1-based) and the
    sample index; None values for fewer than 2 robots or no samples."""
    xy = np.asarray(robots_xy, dtype=float)
    if xy.ndim != 3 or xy.shape[0] == 0 or xy.shape[1] < 2:
        return {"distance_m": None, "robots": None, "sample": None}
    i, j = np.triu_indices(xy.shape[1], k=1)
    d = np.hypot(xy[:, i, 0] - xy[:, j, 0], xy[:, i, 1] - xy[:, j, 1])  # (T, pairs)
    t_k, pair = np.unravel_index(int(np.argmin(d)), d.shape)
    return {"distance_m": float(d[t_k, pair]), "robots": [int(i[pair]) + 1, int(j[pair]) + 1], "sample": int(t_k)}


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
