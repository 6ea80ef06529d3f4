"""Tests of hil.report.plot: a trajectory figure from a recorded run of the world."""

import math

import numpy as np
import pytest

from hil.model.targets import ScriptedTarget, line_trajectory
from hil.model.world import Obstacle, World
from hil.report.plot import plot_trajectory

OFFSETS = np.array([[0.0, 1.155], [-1.0, -0.577], [1.0, -0.577]])  # 2 m equilateral triangle about the centroid


def _record_escort(seconds: float = 40.0, dt_s: float = 0.05):
    """Three robots steered (go-to-goal unicycle law) to a triangle around a target on a straight line."""
    target = ScriptedTarget(line_trajectory((0.0, -3.0), math.pi / 2, 0.15, start_s=5.0, stop_s=35.0))
    world = World(np.array([[-2.0, -5.0, 0.0], [0.0, -6.0, 1.0], [2.0, -5.5, 2.0]]), target=target,
                  obstacles=[Obstacle(2.5, 0.0)])
    ts, robots, tgt = [], [], []
    for _ in range(round(seconds / dt_s)):
        st = world.target_state()
        goals = np.array([st.x_m, st.y_m]) + OFFSETS
        duties = []
        for (x, y, th), goal in zip(world.poses(), goals, strict=True):
            dx, dy = goal[0] - x, goal[1] - y
            heading_err = math.remainder(math.atan2(dy, dx) - th, 2 * math.pi)
            v = min(0.5, math.hypot(dx, dy)) * max(math.cos(heading_err), 0.0)
            w = 1.5 * heading_err
            left, right = (v - w * 0.165) / 1.17, (v + w * 0.165) / 1.17
            duties.append(np.clip([left, right], -1.0, 1.0))
        world.set_duties(np.array(duties))
        world.step(dt_s)
        ts.append(world.t_s)
        robots.append(world.poses()[:, :2])
        tgt.append([world.target_state().x_m, world.target_state().y_m])
    return np.array(ts), np.array(robots), np.array(tgt), world.obstacles


def test_trajectory_figure_is_written_as_png(tmp_path):
    t, robots, target, obstacles = _record_escort()
    out = plot_trajectory(tmp_path / "trajectory.png", t, robots, target, obstacles, target_radii_m=(0.8, 1.6),
                          snapshot_times_s=[0.0, 15.0, 40.0], title="escort (test)")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20000


def test_plot_rejects_inconsistent_shapes(tmp_path):
    t = np.arange(5.0)
    with pytest.raises(ValueError, match="robots_xy must have shape"):
        plot_trajectory(tmp_path / "x.png", t, np.zeros((4, 3, 2)))
    with pytest.raises(ValueError, match="target_xy must have shape"):
        plot_trajectory(tmp_path / "x.png", t, np.zeros((5, 3, 2)), np.zeros((5, 3)))
    assert not (tmp_path / "x.png").exists()
