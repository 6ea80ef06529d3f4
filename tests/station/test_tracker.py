"""Target tracker: noise reduction, outlier gating, dropout ride-through, re-acquisition."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station.tracker import TargetTracker, TrackerConfig

SIGMA_M = 0.05
VEL = np.array([0.2, -0.1])


def truth(t_s: float) -> np.ndarray:
    return np.array([1.0, 2.0]) + VEL * t_s


def feed(tracker: TargetTracker, t0: float, t1: float, rng: np.random.Generator, every_s: float = 0.1):
    """Feed 10 Hz fixes from t0 to t1; return the list of (t, estimate)."""
    out = []
    for t in np.arange(t0, t1, every_s):
        out.append((float(t), tracker.update(float(t), truth(t) + rng.normal(0.0, SIGMA_M, 2))))
    return out


def test_filtered_position_is_much_less_noisy_than_the_fixes_and_velocity_is_estimated() -> None:
    rng = np.random.default_rng(0)
    tracker = TargetTracker()
    est = feed(tracker, 0.0, 60.0, rng)[100:]
    pos_err = np.array([np.hypot(*(np.array(e.position) - truth(t))) for t, e in est])
    vel_err = np.array([np.hypot(*(np.array(e.velocity) - VEL)) for _, e in est])
    raw_rms = SIGMA_M * math.sqrt(2.0)
    assert math.sqrt(np.mean(pos_err**2)) < 0.5 * raw_rms
    assert math.sqrt(np.mean(vel_err**2)) < 0.08  # target speed 0.22 m/s
    assert tracker.rejected <= 3  # 99.9 % gate: good fixes pass


def test_outliers_are_rejected_and_do_not_pull_the_estimate() -> None:
    rng = np.random.default_rng(1)
    tracker = TargetTracker()
    feed(tracker, 0.0, 10.0, rng)
    before = tracker.rejected
    worst = 0.0
    for k, t in enumerate(np.arange(10.0, 20.0, 0.1)):
        fix = truth(t) + rng.normal(0.0, SIGMA_M, 2)
        if k % 5 == 0:
            fix = fix + np.array([2.0, -1.5])  # multipath outlier
        est = tracker.update(float(t), fix)
        worst = max(worst, float(np.hypot(*(np.array(est.position) - truth(t)))))
    assert tracker.rejected - before >= 20
    assert worst < 0.1


def test_dropout_is_ridden_through_by_prediction_with_growing_uncertainty() -> None:
    rng = np.random.default_rng(2)
    tracker = TargetTracker()
    feed(tracker, 0.0, 10.0, rng)
    sigmas, errors = [], []
    for t in np.arange(10.1, 11.6, 0.1):  # 1.5 s without fixes
        est = tracker.update(float(t), None)
        sigmas.append(est.position_sigma_m)
        errors.append(np.hypot(*(np.array(est.position) - truth(t))))
    assert all(b > a for a, b in zip(sigmas, sigmas[1:], strict=False))
    assert max(errors) < 0.2
    accepted = tracker.accepted
    est = tracker.update(11.6, truth(11.6))
    assert tracker.accepted == accepted + 1 and est.restarts == 1 and est.age_s == 0.0


def test_target_is_reacquired_after_a_long_gap_even_far_from_the_prediction() -> None:
    rng = np.random.default_rng(3)
    tracker = TargetTracker(TrackerConfig(reacquire_after_s=3.0))
    feed(tracker, 0.0, 5.0, rng)
    jumped = np.array([20.0, -7.0])
    est = tracker.update(15.0, jumped)
    assert est.restarts == 2 and np.allclose(est.position, jumped)
    for t in np.arange(15.1, 17.0, 0.1):
        est = tracker.update(float(t), jumped + rng.normal(0.0, SIGMA_M, 2))
    assert np.hypot(*(np.array(est.position) - jumped)) < 0.05 and np.hypot(*est.velocity) < 0.3


def test_an_outlier_as_the_first_fix_does_not_capture_the_filter() -> None:
    rng = np.random.default_rng(4)
    tracker = TargetTracker()
    tracker.update(0.0, truth(0.0) + np.array([3.0, 3.0]))
    est = feed(tracker, 0.1, 3.0, rng)[-1][1]
    assert np.hypot(*(np.array(est.position) - truth(2.9))) < 0.1


def test_no_estimate_before_the_first_fix() -> None:
    tracker = TargetTracker()
    est = tracker.update(0.0, None)
    assert not est.valid and est.position_sigma_m == math.inf


@pytest.mark.parametrize(("fix", "words"), [((1.0,), "fix"), ((1.0, math.inf), "finite"), ("ab", "fix")])
def test_malformed_fix_is_rejected_and_changes_nothing(fix: object, words: str) -> None:
    tracker = TargetTracker()
    tracker.update(0.0, (1.0, 1.0))
    before = tracker.estimate()
    with pytest.raises(ValueError, match=words):
        tracker.update(0.1, fix)
    assert tracker.estimate() == before


def test_time_going_backwards_is_rejected() -> None:
    tracker = TargetTracker()
    tracker.update(1.0, (0.0, 0.0))
    with pytest.raises(ValueError, match="backwards"):
        tracker.update(0.5, (0.0, 0.0))


def test_bad_tracker_config_names_the_field() -> None:
    with pytest.raises(ValueError, match="fix_sigma_m"):
        TrackerConfig(fix_sigma_m=0.0)
    with pytest.raises(ValueError, match="confirm_fixes"):
        TrackerConfig(confirm_fixes=2.5)  # type: ignore[arg-type]
