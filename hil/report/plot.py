"""Trajectory figures like the paper's Figs. 3-8, drawn from recorded arrays with matplotlib's Agg backend.

Robots are circles (body size, numbered) in their own colours with trails, the target a star, obstacles a square with
their detection radius R (dashed) and avoidance radius r (solid) circles, and the formation polygon of robots 1..N in
their order (the triangle of three) at a few instants. Clusters of any size: up to six robots have the colours of the
paper's figures, larger ones those of matplotlib's tab20 map, and a legend of one line per robot up to
LEGEND_MAX_ROBOTS.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from hil.model.world import ROBOT_BODY_RADIUS_M, Obstacle  # noqa: E402

ROBOT_COLOURS = ("tab:red", "tab:green", "tab:blue", "tab:orange", "tab:purple", "tab:brown")
LEGEND_MAX_ROBOTS = 6


def robot_colours(n: int) -> list[object]:
    """One colour per robot: the six of ROBOT_COLOURS up to six robots, tab20's (cycling) beyond."""
    if n <= len(ROBOT_COLOURS):
        return list(ROBOT_COLOURS[:n])
    cmap = matplotlib.colormaps["tab20"]
    return [cmap(i % cmap.N) for i in range(n)]


def _snapshot_indices(t_s: np.ndarray, snapshot_times_s: Sequence[float] | None, count: int) -> list[int]:
    if snapshot_times_s is None:
        snapshot_times_s = np.linspace(t_s[0], t_s[-1], count)
    return sorted({int(np.argmin(np.abs(t_s - t))) for t in snapshot_times_s})


def plot_trajectory(out_path: str | Path, t_s: np.ndarray, robots_xy: np.ndarray, target_xy: np.ndarray | None = None,
                    obstacles: Sequence[Obstacle] = (), target_radii_m: tuple[float, float] | None = None,
                    snapshot_times_s: Sequence[float] | None = None, snapshots: int = 4, title: str = "",
                    body_radius_m: float = ROBOT_BODY_RADIUS_M) -> Path:
    """Draw the figure and write it as a PNG to ``out_path``; return the path.

    ``t_s`` is (T,), ``robots_xy`` (T, n, 2) and ``target_xy`` (T, 2). ``target_radii_m`` = (r, R) draws the
    target's avoidance and detection circles at each snapshot. Snapshots are at ``snapshot_times_s`` (the nearest
    samples), or ``snapshots`` instants evenly spread over the run. Raises ValueError for inconsistent shapes.
    """
    t = np.asarray(t_s, dtype=float)
    xy = np.asarray(robots_xy, dtype=float)
    if t.ndim != 1 or t.size < 1:
        raise ValueError(f"t_s must be a non-empty 1-D array, got shape {t.shape}")
    if xy.ndim != 3 or xy.shape[0] != t.size or xy.shape[2] != 2:
        raise ValueError(f"robots_xy must have shape ({t.size}, n, 2), got {xy.shape}")
    tgt = None if target_xy is None else np.asarray(target_xy, dtype=float)
    if tgt is not None and tgt.shape != (t.size, 2):
        raise ValueError(f"target_xy must have shape ({t.size}, 2), got {tgt.shape}")
    if snapshots < 1:
        raise ValueError(f"snapshots must be >= 1, got {snapshots}")

    fig, ax = plt.subplots(figsize=(7.5, 7.5), dpi=110)
    n = xy.shape[1]
    colours = robot_colours(n)
    for ob in obstacles:
        ax.add_patch(Circle((ob.x_m, ob.y_m), ob.detect_radius_m, fill=False, ls="--", lw=1.0, color="0.45"))
        ax.add_patch(Circle((ob.x_m, ob.y_m), ob.avoid_radius_m, fill=False, ls="-", lw=1.2, color="0.3"))
        ax.plot(ob.x_m, ob.y_m, marker="s", ms=10, color="0.2", ls="none")
    for i in range(n):
        label = f"robot {i + 1}" if n <= LEGEND_MAX_ROBOTS else (f"robots 1..{n} (trails)" if i == 0 else None)
        ax.plot(xy[:, i, 0], xy[:, i, 1], color=colours[i], lw=1.0, alpha=0.8, label=label)
    if tgt is not None:
        ax.plot(tgt[:, 0], tgt[:, 1], color="k", lw=1.0, ls=":", label="target")
    for k in _snapshot_indices(t, snapshot_times_s, snapshots):
        if n >= 3:
            ax.add_patch(Polygon(xy[k], closed=True, fill=False, color="0.5", lw=0.8))
        elif n == 2:
            ax.plot(xy[k, :, 0], xy[k, :, 1], color="0.5", lw=0.8)
        for i in range(n):
            ax.add_patch(Circle(tuple(xy[k, i]), body_radius_m, color=colours[i], alpha=0.6))
            ax.text(xy[k, i, 0], xy[k, i, 1], str(i + 1), ha="center", va="center", fontsize=7, color="white")
        if tgt is not None:
            ax.plot(*tgt[k], marker="*", ms=16, color="gold", mec="k", ls="none")
            if target_radii_m is not None:
                ax.add_patch(Circle(tuple(tgt[k]), target_radii_m[0], fill=False, color="0.6", lw=0.6))
                ax.add_patch(Circle(tuple(tgt[k]), target_radii_m[1], fill=False, color="0.75", lw=0.6, ls="--"))
        anchor = tgt[k] if tgt is not None else xy[k].mean(axis=0)
        ax.annotate(f"t={t[k]:.0f}s", tuple(anchor), xytext=(8, -14), textcoords="offset points", fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    out = Path(out_path)
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return out
