"""Target tracker: noise reduction, outlier gating, dropout ride-through, re-acquisition."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from station.tracker import TargetEstimate, TargetTracker, TrackerConfig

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
    assert tracker.rejected + tracker.implausible - before == 20  # a 2.5 m jump in 0.1 s: refused before the gate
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
    tracker = TargetTracker(TrackerConfig(reacquire_after_s=3.0, max_target_speed_mps=3.0))
    feed(tracker, 0.0, 5.0, rng)
    jumped = np.array([20.0, -7.0])  # 21 m in 10 s: within the bound of 3 m/s
    est = tracker.update(15.0, jumped)
    assert est.restarts == 2 and np.allclose(est.position, jumped)
    for t in np.arange(15.1, 17.0, 0.1):
        est = tracker.update(float(t), jumped + rng.normal(0.0, SIGMA_M, 2))
    assert np.hypot(*(np.array(est.position) - jumped)) < 0.05 and np.hypot(*est.velocity) < 0.3


def test_fixes_beyond_the_speed_bound_are_refused_at_every_scale_and_change_nothing() -> None:
    rng = np.random.default_rng(8)
    tracker = TargetTracker(TrackerConfig(max_target_speed_mps=0.5))
    feed(tracker, 0.0, 5.0, rng)
    before = tracker.estimate(5.0)
    # A jump of 3 m, then a fake target walking away at 2 m/s in steps each within one fix's noise of the last.
    fakes = [(5.1, truth(5.1) + np.array([3.0, 0.0]))]
    fakes += [(5.0 + 0.1 * k, truth(5.0) + np.array([0.2 * k, 0.0])) for k in range(2, 12)]
    for t, fix in fakes:
        tracker.update(t, fix)
    assert tracker.implausible >= len(fakes) - 2  # the first steps are within two fixes' noise
    est = tracker.update(6.2, truth(6.2))
    assert np.hypot(*(np.array(est.position) - truth(6.2))) < 0.1, (est.position, before.position)
    # After a gap the bound widens with the time the target had: 10 s at 0.5 m/s reach 5 m, not 8.
    far = tracker.update(16.2, truth(16.2) + np.array([8.0, 0.0]))
    assert far.implausible == tracker.implausible and tracker.implausible >= len(fakes) - 1
    near = tracker.update(16.3, truth(16.3) + np.array([3.0, 0.0]))
    assert near.restarts == est.restarts + 1  # a re-acquisition where the target can be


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


@pytest.mark.parametrize(("fix", "words"), [
    ((1.0,), "^fix: must hold 2 numbers"), ((1.0, math.inf), "^fix: must be finite"), ("ab", "^fix: must be 2 numbers"),
])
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
    with pytest.raises(ValueError, match="^t_s: went backwards from 1.0 to 0.5$"):
        tracker.update(0.5, (0.0, 0.0))


@pytest.mark.parametrize("name", [f.name for f in dataclasses.fields(TrackerConfig)])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan, True, "1"])
def test_bad_tracker_config_names_the_field(name: str, bad: object) -> None:
    with pytest.raises(ValueError, match=f"^tracker\\.{name}: must be a finite number > 0, got "):
        TrackerConfig(**{name: bad})


def test_confirm_fixes_must_be_a_whole_number() -> None:
    with pytest.raises(ValueError, match="^tracker\\.confirm_fixes: must be an integer >= 1, got 2.5$"):
        TrackerConfig(confirm_fixes=2.5)  # type: ignore[arg-type]
    assert TargetTracker(TrackerConfig(confirm_fixes=1)).config.confirm_fixes == 1


@pytest.mark.parametrize("t_s", [math.nan, math.inf, "1.0", None])
def test_a_time_that_is_no_finite_number_is_refused_naming_it(t_s: object) -> None:
    tracker = TargetTracker()
    tracker.update(0.0, (1.0, 1.0))
    before = tracker.estimate()
    with pytest.raises(ValueError, match="^t_s: must be a finite number, got "):
        tracker.update(t_s, (1.0, 1.0))  # type: ignore[arg-type]
    assert tracker.estimate() == before


class _MatrixKalman:
    """The textbook 4-state filter (x, y, vx, vy) with full matrices, numpy solve and eigvalsh: the reference the
    tracker's per-axis plain-float filter must reproduce."""

    def __init__(self, cfg: TrackerConfig) -> None:
        self.cfg = cfg
        self.t: float | None = None
        self.t_accept = -math.inf
        self.since_start = 0
        self.x = np.zeros(4)
        self.p = np.eye(4)

    def start(self, t: float, z: np.ndarray) -> None:
        self.x = np.array([z[0], z[1], 0.0, 0.0])
        self.p = np.diag([self.cfg.fix_sigma_m**2] * 2 + [self.cfg.initial_speed_sigma_mps**2] * 2)
        self.t = self.t_accept = t
        self.since_start = 1

    def update(self, t: float, z: np.ndarray | None) -> tuple[np.ndarray, float, float]:
        cfg = self.cfg
        if self.t is None:
            if z is not None:
                self.start(t, z)
        else:
            dt = t - self.t
            f = np.eye(4)
            f[0, 2] = f[1, 3] = dt
            qa = cfg.accel_sigma_mps2**2
            q11, q12, q22 = qa * dt**3 / 3.0, qa * dt**2 / 2.0, qa * dt
            q = np.array([[q11, 0, q12, 0], [0, q11, 0, q12], [q12, 0, q22, 0], [0, q12, 0, q22]])
            self.x, self.p, self.t = f @ self.x, f @ self.p @ f.T + q, t
            if z is not None and t - self.t_accept > cfg.reacquire_after_s:
                self.start(t, z)
            elif z is not None:
                r = cfg.fix_sigma_m**2
                s = self.p[:2, :2] + np.eye(2) * r
                innovation = z - self.x[:2]
                if float(innovation @ np.linalg.solve(s, innovation)) > cfg.gate_chi2:
                    if self.since_start < cfg.confirm_fixes:
                        self.start(t, z)
                else:
                    gain = self.p[:, :2] @ np.linalg.inv(s)
                    self.x = self.x + gain @ innovation
                    ikh = np.eye(4)
                    ikh[:, :2] -= gain
                    self.p = ikh @ self.p @ ikh.T + gain @ (np.eye(2) * r) @ gain.T
                    self.t_accept = t
                    self.since_start += 1
        pos_sigma = math.sqrt(max(float(np.max(np.linalg.eigvalsh(self.p[:2, :2]))), 0.0))
        vel_sigma = math.sqrt(max(float(np.max(np.linalg.eigvalsh(self.p[2:, 2:]))), 0.0))
        return self.x.copy(), pos_sigma, vel_sigma


def test_per_axis_filter_reproduces_the_full_matrix_kalman_filter_through_outliers_gaps_and_restarts() -> None:
    rng = np.random.default_rng(7)
    cfg = TrackerConfig(max_target_speed_mps=1e9)  # the reference filter has no speed bound
    tracker, reference = TargetTracker(cfg), _MatrixKalman(cfg)
    t = 0.0
    for k in range(3000):
        t += float(rng.choice([0.05, 0.1, 0.1, 0.13]))
        if 1200 <= k < 1260:
            fix = None  # a gap longer than reacquire_after_s: the next fix restarts the filter
        elif rng.random() < 0.05:
            fix = truth(t) + rng.normal(0.0, 2.0, 2)  # an outlier
        elif rng.random() < 0.2:
            fix = None
        else:
            fix = truth(t) + rng.normal(0.0, SIGMA_M, 2)
        est = tracker.update(t, fix)
        x, pos_sigma, vel_sigma = reference.update(t, fix)
        # Plain comparisons (pytest.approx costs more than both filters in a loop of 3000).
        ahead = tracker.estimate(t + 0.5)
        got = (*est.position, *est.velocity, *ahead.position)
        want = (*x, x[0] + 0.5 * x[2], x[1] + 0.5 * x[3])
        assert max(abs(a - b) for a, b in zip(got, want, strict=True)) <= 1e-12, (k, got, want)
        assert math.isclose(est.position_sigma_m, pos_sigma, rel_tol=1e-12), (k, est.position_sigma_m, pos_sigma)
        assert math.isclose(est.velocity_sigma_mps, vel_sigma, rel_tol=1e-12), (k, est.velocity_sigma_mps, vel_sigma)
    assert tracker.rejected > 50 and tracker.restarts >= 2


def test_plausible_judges_a_fix_by_the_speed_bound_once_confirmed_and_changes_nothing() -> None:
    rng = np.random.default_rng(7)
    tracker = TargetTracker()
    assert tracker.plausible(0.0, 50.0, -50.0)  # nothing confirmed yet: every fix may start a track
    feed(tracker, 0.0, 10.0, rng)
    t = 10.0
    near, far = truth(t), truth(t) + np.array([3.0, 0.0])  # 3 m in 0.1 s: far beyond max_target_speed_mps
    before = (tracker.estimate(t), tracker.rejected, tracker.implausible)
    assert tracker.plausible(t, *near) and not tracker.plausible(t, *far)
    assert not tracker.plausible(t, *(truth(t) + np.array([0.0, -3.0])))  # as far along y
    assert (tracker.estimate(t), tracker.rejected, tracker.implausible) == before


def test_a_tracker_without_a_fix_reports_exactly_nothing() -> None:
    tracker = TargetTracker()
    nothing = TargetEstimate(0.0, False, (0.0, 0.0), (0.0, 0.0), math.inf, math.inf, math.inf, 0, 0, 0, 0)
    assert tracker.estimate() == nothing
    assert tracker.estimate(3.5) == dataclasses.replace(nothing, t_s=3.5)
    assert tracker.update(2.0) == dataclasses.replace(nothing, t_s=2.0)  # a dropout before the first fix


def test_the_counts_and_the_start_uncertainty_fix_by_fix() -> None:
    cfg = TrackerConfig(initial_speed_sigma_mps=0.5, confirm_fixes=3)
    tracker = TargetTracker(cfg)
    e = tracker.update(0.0, (1.0, 2.0))  # the start: the fix itself, at rest, the configured uncertainties
    assert e.valid and e.t_s == 0.0 and e.position == (1.0, 2.0) and e.velocity == (0.0, 0.0) and e.age_s == 0.0
    assert e.position_sigma_m == pytest.approx(cfg.fix_sigma_m, rel=1e-12)
    assert e.velocity_sigma_mps == pytest.approx(cfg.initial_speed_sigma_mps, rel=1e-12)
    assert (e.fixes_since_start, e.accepted, e.rejected, e.restarts, e.implausible) == (1, 0, 0, 1, 0)
    e = tracker.update(0.1, (1.0, 2.0))
    assert (e.fixes_since_start, e.accepted, e.rejected, e.restarts) == (2, 1, 0, 1)
    # An outlier while the track is young (2 of confirm_fixes): gated out, counted once, and the track starts again
    # from it, which is no new acquisition.
    e = tracker.update(0.2, (30.0, 2.0))
    assert (e.fixes_since_start, e.accepted, e.rejected, e.restarts) == (1, 1, 1, 1) and e.position == (30.0, 2.0)
    assert e.valid and e.t_s == 0.2


def test_the_track_is_judged_for_plausibility_from_exactly_confirm_fixes_fixes_on() -> None:
    tracker = TargetTracker(TrackerConfig(confirm_fixes=3))
    for k in range(3):
        e = tracker.update(0.1 * k, (1.0, 2.0))
    assert e.fixes_since_start == 3
    e = tracker.update(0.3, (11.0, 2.0))  # 10 m in 0.1 s: refused for the speed bound, not gated
    assert (e.implausible, e.rejected, e.fixes_since_start) == (1, 0, 3) and e.position[0] == pytest.approx(1.0)
