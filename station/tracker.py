"""Target tracking: constant-velocity Kalman filter on noisy UWB position fixes.

State (x, y, vx, vy) in the global frame; process noise is white acceleration of accel_sigma_mps2.
Each fix is gated by its Mahalanobis distance (innovation' S^-1 innovation > gate_chi2 -> rejected as an outlier).
Without fixes the filter predicts, so its covariance grows. After reacquire_after_s without an accepted fix the
filter restarts from the next fix (re-acquisition). While acquiring (fewer than confirm_fixes accepted since the
start) a fix that fails the gate replaces the start, so a single outlier cannot capture the filter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from station.cluster import finite_vector

__all__ = ["TargetEstimate", "TargetTracker", "TrackerConfig"]


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker settings (all > 0; confirm_fixes an integer >= 1).

    fix_sigma_m: standard deviation of one UWB fix per axis. accel_sigma_mps2: target acceleration noise.
    gate_chi2: Mahalanobis gate (chi-square, 2 degrees of freedom; 13.8 keeps 99.9 % of good fixes).
    reacquire_after_s: restart from the next fix after this long without an accepted fix.
    initial_speed_sigma_mps: velocity uncertainty at a (re)start.
    """

    fix_sigma_m: float = 0.05
    accel_sigma_mps2: float = 0.1
    gate_chi2: float = 13.8
    reacquire_after_s: float = 3.0
    initial_speed_sigma_mps: float = 1.0
    confirm_fixes: int = 3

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
    (acquisitions): counts since the tracker was made.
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


class TargetTracker:
    """Constant-velocity Kalman filter with outlier gating, dropout prediction and re-acquisition."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._x = np.zeros(4)
        self._p = np.eye(4)
        self._t: float | None = None
        self._t_accept = -math.inf
        self._since_start = 0
        self.accepted = 0
        self.rejected = 0
        self.restarts = 0

    def _start(self, t_s: float, z: np.ndarray, *, new_acquisition: bool = True) -> None:
        cfg = self.config
        self._x = np.array([z[0], z[1], 0.0, 0.0])
        self._p = np.diag([cfg.fix_sigma_m**2] * 2 + [cfg.initial_speed_sigma_mps**2] * 2)
        self._t = t_s
        self._t_accept = t_s
        self._since_start = 1
        if new_acquisition:
            self.restarts += 1

    def _propagate(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """State and covariance dt_s (>= 0) ahead of the filter's time, without changing the filter."""
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt_s
        qa = self.config.accel_sigma_mps2**2
        q11, q12, q22 = qa * dt_s**3 / 3.0, qa * dt_s**2 / 2.0, qa * dt_s
        q = np.array([[q11, 0, q12, 0], [0, q11, 0, q12], [q12, 0, q22, 0], [0, q12, 0, q22]])
        return f @ self._x, f @ self._p @ f.T + q

    def update(self, t_s: float, fix: object | None = None) -> TargetEstimate:
        """Advance to t_s and use the fix (x, y) in metres if given (None: a dropout, predict only).

        t_s must not go backwards. Raises ValueError for a non-finite time or a malformed fix (nothing changes).
        """
        if not (isinstance(t_s, int | float) and math.isfinite(t_s)):
            raise ValueError(f"t_s: must be a finite number, got {t_s!r}")
        if self._t is not None and t_s < self._t:
            raise ValueError(f"t_s: went backwards from {self._t} to {t_s}")
        z = None if fix is None else np.array(finite_vector(fix, 2, "fix"))
        if self._t is None:
            if z is not None:
                self._start(t_s, z)
            return self.estimate(t_s)
        self._x, self._p = self._propagate(t_s - self._t)
        self._t = t_s
        if z is None:
            return self.estimate(t_s)
        if t_s - self._t_accept > self.config.reacquire_after_s:
            self._start(t_s, z)
            return self.estimate(t_s)
        r = self.config.fix_sigma_m**2
        s = self._p[:2, :2] + np.eye(2) * r
        innovation = z - self._x[:2]
        d2 = float(innovation @ np.linalg.solve(s, innovation))
        if d2 > self.config.gate_chi2:
            self.rejected += 1
            if self._since_start < self.config.confirm_fixes:
                self._start(t_s, z, new_acquisition=False)
            return self.estimate(t_s)
        gain = self._p[:, :2] @ np.linalg.inv(s)
        self._x = self._x + gain @ innovation
        ikh = np.eye(4)
        ikh[:, :2] -= gain
        self._p = ikh @ self._p @ ikh.T + gain @ (np.eye(2) * r) @ gain.T  # Joseph form
        self._t_accept = t_s
        self._since_start += 1
        self.accepted += 1
        return self.estimate(t_s)

    def estimate(self, t_s: float | None = None) -> TargetEstimate:
        """The current estimate, predicted to t_s when given (later than the last update) without changing state."""
        if self._t is None:
            return TargetEstimate(t_s or 0.0, False, (0.0, 0.0), (0.0, 0.0), math.inf, math.inf, math.inf, 0, 0, 0, 0)
        t = self._t if t_s is None or t_s < self._t else t_s
        x, p = self._propagate(t - self._t)
        pos_var = float(np.max(np.linalg.eigvalsh(p[:2, :2])))
        vel_var = float(np.max(np.linalg.eigvalsh(p[2:, 2:])))
        return TargetEstimate(
            t_s=t,
            valid=True,
            position=(float(x[0]), float(x[1])),
            velocity=(float(x[2]), float(x[3])),
            position_sigma_m=math.sqrt(max(pos_var, 0.0)),
            velocity_sigma_mps=math.sqrt(max(vel_var, 0.0)),
            age_s=t - self._t_accept,
            fixes_since_start=self._since_start,
            accepted=self.accepted,
            rejected=self.rejected,
            restarts=self.restarts,
        )
