"""Target tracking: constant-velocity Kalman filter on noisy UWB position fixes.

State (x, y, vx, vy) in the global frame; process noise is white acceleration of accel_sigma_mps2.
Each fix is gated by its Mahalanobis distance (innovation' S^-1 innovation > gate_chi2 -> rejected as an outlier).
Without fixes the filter predicts, so its covariance grows. After reacquire_after_s without an accepted fix the
filter restarts from the next fix (re-acquisition). While acquiring (fewer than confirm_fixes accepted since the
start) a fix that fails the gate replaces the start, so a single outlier cannot capture the filter.
The x and y axes never couple, so the filter runs as two 2-state filters in plain floats (no matrices, no
eigen-decomposition: this is on the station's per-cycle path).
Plausibility: once a track has been confirmed, a fix is refused (counted implausible, the filter untouched) when it
lies farther from any fix accepted in the last PLAUSIBILITY_WINDOW_S (and from the last one accepted) than the
target can have moved at max_target_speed_mps, plus the noise of two fixes (fix_sigma_m * sqrt(2 gate_chi2)): a fake
fix that jumps, or a train of them faster than the bound, never reaches the filter, whatever a forged feed sends.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields

from station.cluster import finite_vector

__all__ = ["PLAUSIBILITY_WINDOW_S", "TargetEstimate", "TargetTracker", "TrackerConfig"]

PLAUSIBILITY_WINDOW_S = 2.0  # accepted fixes kept to judge a new one against (the speed bound at every scale)
MAX_ANCHORS = 64  # at most this many of them (fixes come at ~10 Hz)


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker settings (all > 0; confirm_fixes an integer >= 1).

    fix_sigma_m: standard deviation of one UWB fix per axis. accel_sigma_mps2: target acceleration noise.
    gate_chi2: Mahalanobis gate (chi-square, 2 degrees of freedom; 13.8 keeps 99.9 % of good fixes).
    reacquire_after_s: restart from the next fix after this long without an accepted fix.
    initial_speed_sigma_mps: velocity uncertainty at a (re)start.
    max_target_speed_mps: the fastest the target can move; fixes implying more are refused (see the module doc).
    """

    fix_sigma_m: float = 0.05
    accel_sigma_mps2: float = 0.1
    gate_chi2: float = 13.8
    reacquire_after_s: float = 3.0
    initial_speed_sigma_mps: float = 1.0
    confirm_fixes: int = 3
    max_target_speed_mps: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"tracker.{f.name}: must be a finite number > 0, got {value!r}")
        if not isinstance(self.confirm_fixes, int):
            raise ValueError(f"tracker.confirm_fixes: must be an integer >= 1, got {self.confirm_fixes!r}")


@dataclass(frozen=True)
class TargetEstimate:
    """The tracker's answer at time t_s.

    valid: False until the first fix. position (x, y) m and velocity (vx, vy) m/s; position_sigma_m: the larger
    standard deviation of the position estimate, velocity_sigma_mps the same for the velocity.
    age_s: time since the last accepted fix. fixes_since_start: fixes used since the last (re)start.
    accepted (fixes fused into a running filter; a start fix is not counted), rejected (gated out), restarts
    (acquisitions), implausible (refused for the speed bound): counts since the tracker was made.
    """

    t_s: float
    valid: bool
    position: tuple[float, float]
    velocity: tuple[float, float]
    position_sigma_m: float
    velocity_sigma_mps: float
    age_s: float
    fixes_since_start: int
    accepted: int
    rejected: int
    restarts: int
    implausible: int = 0


@dataclass
class _Axis:
    """One axis of the filter: position and velocity with their 2x2 covariance [[pp, pv], [pv, vv]].

    The x and y axes never couple (the motion model, the process noise and the isotropic fix noise act on each axis
    alone and the covariance starts diagonal), so the 4-state filter is exactly two of these, in plain floats.
    """

    pos: float = 0.0
    vel: float = 0.0
    pp: float = 1.0
    pv: float = 0.0
    vv: float = 1.0

    def propagated(self, dt_s: float, q11: float, q12: float, q22: float) -> _Axis:
        # F P F^T + Q with F = [[1, dt], [0, 1]], in the order (F P) F^T.
        fp_pp = self.pp + dt_s * self.pv
        fp_pv = self.pv + dt_s * self.vv
        return _Axis(self.pos + dt_s * self.vel, self.vel, fp_pp + dt_s * fp_pv + q11, fp_pv + q12, self.vv + q22)

    def fused(self, z: float, r: float) -> _Axis:
        """The Kalman update with a position fix z of variance r (Joseph form)."""
        inv_s = 1.0 / (self.pp + r)
        k0, k1 = self.pp * inv_s, self.pv * inv_s
        innovation = z - self.pos
        # (I - K H) P (I - K H)^T + K r K^T with H = [1, 0].
        a00 = (1.0 - k0) * self.pp
        a10, a11 = self.pv - k1 * self.pp, self.vv - k1 * self.pv
        return _Axis(self.pos + k0 * innovation, self.vel + k1 * innovation,
                     a00 * (1.0 - k0) + k0 * r * k0,
                     a10 * (1.0 - k0) + k0 * r * k1,
                     a11 - a10 * k1 + k1 * r * k1)


class TargetTracker:
    """Constant-velocity Kalman filter with outlier gating, dropout prediction and re-acquisition."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._ax = _Axis()
        self._ay = _Axis()
        self._t: float | None = None
        self._t_accept = -math.inf
        self._since_start = 0
        self.accepted = 0
        self.rejected = 0
        self.restarts = 0
        self.implausible = 0
        self._confirmed = False  # some track reached confirm_fixes: from then on fixes are judged for plausibility
        self._anchors: deque[tuple[float, float, float]] = deque(maxlen=MAX_ANCHORS)  # accepted (t, x, y)
        cfg = self.config
        self._noise_m = cfg.fix_sigma_m * math.sqrt(2.0 * cfg.gate_chi2)
        self._estimate: TargetEstimate | None = None  # the estimate at self._t, kept until the state changes

    def _start(self, t_s: float, x: float, y: float, *, new_acquisition: bool = True) -> None:
        cfg = self.config
        p0, v0 = cfg.fix_sigma_m**2, cfg.initial_speed_sigma_mps**2
        self._ax = _Axis(x, 0.0, p0, 0.0, v0)
        self._ay = _Axis(y, 0.0, p0, 0.0, v0)
        self._t = t_s
        self._t_accept = t_s
        self._since_start = 1
        self._anchors.clear()  # a start is judged against the old track before this (update), never after
        self._anchor(t_s, x, y)
        if new_acquisition:
            self.restarts += 1

    def _anchor(self, t_s: float, x: float, y: float) -> None:
        anchors = self._anchors
        while anchors and anchors[0][0] < t_s - PLAUSIBILITY_WINDOW_S:
            anchors.popleft()
        anchors.append((t_s, x, y))

    def plausible(self, t_s: float, x_m: float, y_m: float) -> bool:
        """Whether a fix (x_m, y_m) at t_s passes the speed bound (always before a track is confirmed); no change."""
        return not self._confirmed or self._plausible(t_s, x_m, y_m)

    def _plausible(self, t_s: float, x: float, y: float) -> bool:
        """Whether (x, y) at t_s is reachable at max_target_speed_mps from every recent accepted fix."""
        v_max, noise = self.config.max_target_speed_mps, self._noise_m
        return all(math.hypot(x - ax, y - ay) <= v_max * (t_s - at) + noise for at, ax, ay in self._anchors)

    def _propagated(self, dt_s: float) -> tuple[_Axis, _Axis]:
        """Both axes dt_s (>= 0) ahead of the filter's time, without changing the filter."""
        qa = self.config.accel_sigma_mps2**2
        q11, q12, q22 = qa * dt_s**3 / 3.0, qa * dt_s**2 / 2.0, qa * dt_s
        return self._ax.propagated(dt_s, q11, q12, q22), self._ay.propagated(dt_s, q11, q12, q22)

    def update(self, t_s: float, fix: object | None = None) -> TargetEstimate:
        """Advance to t_s and use the fix (x, y) in metres if given (None: a dropout, predict only).

        t_s must not go backwards. Raises ValueError for a non-finite time or a malformed fix (nothing changes).
        """
        if not (isinstance(t_s, int | float) and math.isfinite(t_s)):
            raise ValueError(f"t_s: must be a finite number, got {t_s!r}")
        if self._t is not None and t_s < self._t:
            raise ValueError(f"t_s: went backwards from {self._t} to {t_s}")
        z = None if fix is None else finite_vector(fix, 2, "fix")
        self._estimate = None
        if self._t is None:
            if z is not None:
                self._start(t_s, z[0], z[1])
            return self.estimate(t_s)
        self._ax, self._ay = self._propagated(t_s - self._t)
        self._t = t_s
        if z is None:
            return self.estimate(t_s)
        if self._confirmed and not self._plausible(t_s, z[0], z[1]):
            self.implausible += 1
            return self.estimate(t_s)
        if t_s - self._t_accept > self.config.reacquire_after_s:
            self._start(t_s, z[0], z[1])
            return self.estimate(t_s)
        r = self.config.fix_sigma_m**2
        # Mahalanobis distance of the innovation; S = P_pos + r I is diagonal (the axes never couple).
        ix, iy = z[0] - self._ax.pos, z[1] - self._ay.pos
        d2 = ix * ix / (self._ax.pp + r) + iy * iy / (self._ay.pp + r)
        if d2 > self.config.gate_chi2:
            self.rejected += 1
            if self._since_start < self.config.confirm_fixes:
                self._start(t_s, z[0], z[1], new_acquisition=False)
            return self.estimate(t_s)
        self._ax, self._ay = self._ax.fused(z[0], r), self._ay.fused(z[1], r)
        self._t_accept = t_s
        self._since_start += 1
        self._confirmed = self._confirmed or self._since_start >= self.config.confirm_fixes
        self._anchor(t_s, z[0], z[1])
        self.accepted += 1
        return self.estimate(t_s)

    def estimate(self, t_s: float | None = None) -> TargetEstimate:
        """The current estimate, predicted to t_s when given (later than the last update) without changing state."""
        if self._t is None:
            return TargetEstimate(t_s or 0.0, False, (0.0, 0.0), (0.0, 0.0), math.inf, math.inf, math.inf, 0, 0, 0, 0)
        t = self._t if t_s is None or t_s < self._t else t_s
        if t == self._t and self._estimate is not None:
            return self._estimate
        ax, ay = self._propagated(t - self._t) if t > self._t else (self._ax, self._ay)
        # The position (velocity) covariance is diagonal: its larger eigenvalue is the larger diagonal entry.
        est = TargetEstimate(
            t_s=t,
            valid=True,
            position=(ax.pos, ay.pos),
            velocity=(ax.vel, ay.vel),
            position_sigma_m=math.sqrt(max(ax.pp, ay.pp, 0.0)),
            velocity_sigma_mps=math.sqrt(max(ax.vv, ay.vv, 0.0)),
            age_s=t - self._t_accept,
            fixes_since_start=self._since_start,
            accepted=self.accepted,
            rejected=self.rejected,
            restarts=self.restarts,
            implausible=self.implausible,
        )
        if t == self._t:
            self._estimate = est
        return est
