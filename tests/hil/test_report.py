"""Report figures from recorded arrays: tracking (ground truth and UWB), shape of 3 and of N robots, polygon
containment, the closest robot pair."""

from __future__ import annotations

import math

import numpy as np

from hil.model.sensors import UwbFix
from hil.report import metrics as rep
from station.formation import inside_polygon, positions, regular_formation

FORMATION = np.array([[0.0, 1.1547], [-1.0, -0.57735], [1.0, -0.57735]])  # p = q = 2, beta = 60 deg about (0, 0)


def _run(n: int, offset=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) * 0.01
    target = np.column_stack([0.05 * t, np.zeros(n)])
    robots = FORMATION[None, :, :] + target[:, None, :] + np.array(offset)
    return t, robots, target


def test_tracking_error_is_the_centroid_offset_after_the_transient() -> None:
    t, robots, target = _run(1000, offset=(0.03, -0.04))
    robots[:200] += 5.0  # a transient before from_s does not count
    out = rep.tracking_errors(t, robots, target, from_s=2.0)
    assert math.isclose(out["rms_x_m"], 0.03, abs_tol=1e-9) and math.isclose(out["rms_y_m"], 0.04, abs_tol=1e-9)
    assert math.isclose(out["mse_x_m2"], 0.0009, abs_tol=1e-12) and out["samples"] == 800


def _fix(t: float, tag, x: float, y: float) -> UwbFix:
    return UwbFix(t, t + 0.05, tag, x, y, False)


def test_measured_error_uses_complete_epochs_and_gates_gross_outliers() -> None:
    fixes = []
    for k in range(20):
        t = 1.0 + 0.1 * k
        fixes += [_fix(t, i, FORMATION[i, 0] + 0.02, FORMATION[i, 1]) for i in range(3)]
        fixes.append(_fix(t, "target", 0.0, 0.0))
    fixes = [f for f in fixes if not (f.t_s == 1.5 and f.tag == 1)]  # a dropout: epoch incomplete
    fixes.append(_fix(0.5, "target", 9.0, 9.0))  # before from_s
    fixes[3] = _fix(fixes[3].t_s, "target", 3.0, 0.0)  # a gross outlier epoch
    out = rep.measured_tracking_errors(fixes, 3, from_s=1.0)
    assert out["epochs"] == 18 and out["epochs_gated_out"] == 1
    assert math.isclose(out["rms_x_m"], 0.02, abs_tol=1e-6) and out["rms_y_m"] < 1e-6
    assert out["raw_rms_x_m"] > 0.5


def test_shape_of_equilateral_formation_and_its_errors() -> None:
    t, robots, _ = _run(300)
    shape = rep.shape_of(robots)
    assert np.allclose(shape[:, :2], 2.0, atol=1e-4) and np.allclose(shape[:, 2], math.pi / 3, atol=1e-4)
    robots[:, 1, 0] -= 0.1  # robot 2 0.1 m further west: p longer
    err = rep.shape_errors(t, robots, (2.0, 2.0, math.pi / 3), from_s=0.0)
    assert 0.04 < err["rms_p_m"] < 0.1 and err["rms_q_m"] < 1e-3


def test_target_inside_triangle_is_detected_and_first_exit_reported() -> None:
    t, robots, target = _run(500)
    target[300:] += np.array([0.0, 2.0])  # leaves through robot 1's side
    assert inside_polygon(robots[:1], target[:1])[0]
    out = rep.entrapment_summary(t, robots, target, from_s=1.0)
    assert out["outside_samples"] == 200 and math.isclose(out["first_outside_s"], 3.0)


def test_paper_block_reads_mean_square_errors_as_rms_metres_and_json_is_strict() -> None:
    block = rep.paper_comparison("escort", {"rms_x_m": 0.06, "rms_y_m": 0.07}, {"rms_x_m": 0.02, "rms_y_m": 0.03})
    assert block["reported"] == {"x_m": 0.027, "y_m": 0.063} and "root-mean-square" in block["units"]
    assert rep.paper_comparison("entrapment", {}, {})["reported"] is None
    assert rep.json_safe({"a": [math.nan, 1.0, math.inf]}) == {"a": [None, 1.0, None]}


def _regular_run(n: int, samples: int = 200) -> tuple[np.ndarray, np.ndarray, tuple[float, ...]]:
    shape = regular_formation(n, 2.0)
    xy = positions(shape, thc_rad=0.4)
    return np.arange(samples) * 0.01, np.repeat(xy[None], samples, axis=0), shape.values


def test_shape_names_are_the_papers_for_three_robots_and_p2_to_beta_n_otherwise() -> None:
    assert rep.shape_names(3) == ("p", "q", "beta")
    assert rep.shape_names(2) == ("p2",)
    assert rep.shape_names(5) == ("p2", "p3", "p4", "p5", "beta3", "beta4", "beta5")


def test_shape_of_n_robots_recovers_the_formation_and_names_each_error() -> None:
    t, robots, values = _regular_run(6)
    np.testing.assert_allclose(rep.shape_of(robots), np.repeat([values], len(t), axis=0), atol=1e-12)
    robots[:, 2] *= 1.05  # robot 3 moves out along its radius: p3 and beta3 change, the others do not
    err = rep.shape_errors(t, robots, values, from_s=0.0)
    assert set(err) >= {"rms_p2_m", "rms_p6_m", "rms_beta3_rad", "rms_beta6_rad", "max_p4_m", "rms_sides_worst_m"}
    assert err["rms_p3_m"] > 0.05 and err["rms_p4_m"] < 1e-12 and err["rms_beta5_rad"] < 1e-12
    assert err["rms_sides_worst_m"] == err["rms_p3_m"] and err["rms_betas_worst_rad"] == err["rms_beta3_rad"] > 0
    two_t, two, two_values = _regular_run(2)
    assert rep.shape_errors(two_t, two, two_values, from_s=0.0)["rms_betas_worst_rad"] == 0.0


def test_signed_skew_angles_near_pi_are_compared_across_the_wrap() -> None:
    t = np.zeros(1)
    robots = np.array([[[0.0, 0.0], [1.0, 0.0], [-1.0, -1e-3], [0.0, 1.0]]])  # beta3 just below -pi's mirror
    target = (1.0, math.sqrt(2.0), 1.0, math.pi - 1e-3, math.pi / 2)  # beta3 written near +pi
    err = rep.shape_errors(t, robots, target, from_s=0.0)
    assert err["rms_beta3_rad"] < 3e-3  # wrapped: not 2 pi


def test_entrapment_uses_the_polygon_of_all_n_robots() -> None:
    t, robots, _ = _regular_run(5, samples=10)  # a pentagon of radius 2 m: inradius 1.62 m
    target = np.zeros((10, 2))
    assert rep.entrapment_summary(t, robots, target, from_s=0.0)["outside_samples"] == 0
    target[6:] = [2.5, 0.0]  # outside every vertex's reach
    out = rep.entrapment_summary(t, robots, target, from_s=0.0)
    assert out["outside_samples"] == 4 and math.isclose(out["first_outside_s"], 0.06)
    assert rep.entrapment_summary(t, robots[:, :2], np.zeros((10, 2)), from_s=0.0)["outside_samples"] == 10


def test_the_closest_robot_pair_of_a_run_is_named() -> None:
    t, robots, _ = _regular_run(8, samples=50)
    robots[20, 4] = robots[20, 5] + [0.3, 0.0]  # robots 5 and 6 close at sample 20
    out = rep.robot_distance_summary(robots)
    assert out["robots"] == [5, 6] and out["sample"] == 20 and math.isclose(out["distance_m"], 0.3)
