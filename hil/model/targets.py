"""The target robot of the HIL world: scripted motions (a pure function of simulated time: standing, lines,
waypoints, arcs) and an evasive target that steers for the widest gap between the robots. The station never sees
these: it only gets the target's UWB fixes. Nothing here reads a clock or draws random numbers."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from station.constants import ROBOT
from station.validation import check_number

__all__ = ["ArcTrajectory", "EvasiveTarget", "ScriptedTarget", "Target", "TargetState", "Trajectory", "Waypoint",
           "WaypointTrajectory", "line_trajectory", "wrap_pi"]

ROBOT_BODY_RADIUS_M = ROBOT.body_radius_m


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.remainder(angle_rad, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


@dataclass(frozen=True)
class TargetState:
    """Pose and velocity of the target at one instant."""

    x_m: float
    y_m: float
    heading_rad: float
    vx_mps: float
    vy_mps: float


class Trajectory(ABC):
    """A scripted target motion: a pure function of simulated time."""

    @abstractmethod
    def state(self, t_s: float) -> TargetState:
        """Return the target's pose and velocity at time ``t_s`` (seconds since the start of the run)."""

    def positions(self, times_s: np.ndarray) -> np.ndarray:
        """Return the target's (x_m, y_m) at each of ``times_s``, shape (K, 2)."""
        states = [self.state(float(t)) for t in times_s]
        return np.array([[st.x_m, st.y_m] for st in states]).reshape(-1, 2)


@dataclass(frozen=True)
class Waypoint:
    """Drive in a straight line to (x_m, y_m) at ``speed_mps``, then stand still for ``stop_s``."""

    x_m: float
    y_m: float
    speed_mps: float = 0.1
    stop_s: float = 0.0


class WaypointTrajectory(Trajectory):
    """Piecewise-linear motion through waypoints, with speeds and stops; stands at the last point afterwards.

    The target starts at ``start`` (x_m, y_m), stands there until ``start_s``, then visits the waypoints in order.
    """

    def __init__(self, start: tuple[float, float], waypoints: Sequence[Waypoint], start_s: float = 0.0,
                 heading_rad: float | None = None) -> None:
        x0 = check_number("start x_m", start[0])
        y0 = check_number("start y_m", start[1])
        t = check_number("start_s", start_s)
        if t < 0.0:
            raise ValueError(f"start_s must be >= 0, got {start_s!r}")
        # Segments: (t0, t1, x0, y0, x1, y1, heading); stands are segments with equal endpoints.
        segments: list[tuple[float, float, float, float, float, float, float]] = []
        heading = check_number("heading_rad", heading_rad) if heading_rad is not None else None
        px, py = x0, y0
        for i, wp in enumerate(waypoints):
            wx = check_number(f"waypoints[{i}].x_m", wp.x_m)
            wy = check_number(f"waypoints[{i}].y_m", wp.y_m)
            speed = check_number(f"waypoints[{i}].speed_mps", wp.speed_mps, positive=True)
            stop = check_number(f"waypoints[{i}].stop_s", wp.stop_s)
            if stop < 0.0:
                raise ValueError(f"waypoints[{i}].stop_s must be >= 0, got {wp.stop_s!r}")
            dist = math.hypot(wx - px, wy - py)
            if dist > 0.0:
                h = math.atan2(wy - py, wx - px)
                heading = h if heading is None else heading
                segments.append((t, t + dist / speed, px, py, wx, wy, h))
                t += dist / speed
            if stop > 0.0:
                segments.append((t, t + stop, wx, wy, wx, wy, segments[-1][6] if segments else 0.0))
                t += stop
            px, py = wx, wy
        self._start = (x0, y0)
        self._start_s = float(start_s)
        self._initial_heading = heading if heading is not None else 0.0
        self._segments = segments
        self._end = (px, py)
        self.end_s = t
        knots = [(self._start_s, x0, y0)] + [(t1, x1, y1) for _, t1, _, _, x1, y1, _ in segments]
        self._knots = np.array(knots)

    def positions(self, times_s: np.ndarray) -> np.ndarray:
        k = self._knots
        t = np.asarray(times_s, dtype=float)
        out = np.empty((t.size, 2))
        out[:, 0] = np.interp(t, k[:, 0], k[:, 1])
        out[:, 1] = np.interp(t, k[:, 0], k[:, 2])
        return out

    def state(self, t_s: float) -> TargetState:
        if t_s < self._start_s or not self._segments:
            return TargetState(self._start[0], self._start[1], self._initial_heading, 0.0, 0.0)
        for t0, t1, x0, y0, x1, y1, h in self._segments:
            if t0 <= t_s < t1:
                frac = (t_s - t0) / (t1 - t0)
                vx = (x1 - x0) / (t1 - t0)
                vy = (y1 - y0) / (t1 - t0)
                return TargetState(x0 + frac * (x1 - x0), y0 + frac * (y1 - y0), h, vx, vy)
        return TargetState(self._end[0], self._end[1], self._segments[-1][6], 0.0, 0.0)


def line_trajectory(start: tuple[float, float], heading_rad: float, speed_mps: float, start_s: float,
                    stop_s: float) -> WaypointTrajectory:
    """A straight line: stand at ``start`` until ``start_s``, drive along ``heading_rad`` until ``stop_s``, stand."""
    if not stop_s > start_s:
        raise ValueError(f"stop_s ({stop_s}) must be greater than start_s ({start_s})")
    length = check_number("speed_mps", speed_mps, positive=True) * (stop_s - start_s)
    end = (start[0] + length * math.cos(heading_rad), start[1] + length * math.sin(heading_rad))
    return WaypointTrajectory(start, [Waypoint(end[0], end[1], speed_mps)], start_s=start_s, heading_rad=heading_rad)


class ArcTrajectory(Trajectory):
    """A curve: a circular arc at constant speed, from ``start_s`` for ``duration_s``, standing before and after.

    The target starts at ``start`` with ``heading_rad`` and turns with curvature ``1 / turn_radius_m``
    (positive radius: counter-clockwise, negative: clockwise).
    """

    def __init__(self, start: tuple[float, float], heading_rad: float, speed_mps: float, turn_radius_m: float,
                 start_s: float, duration_s: float) -> None:
        self._x0 = check_number("start x_m", start[0])
        self._y0 = check_number("start y_m", start[1])
        self._h0 = check_number("heading_rad", heading_rad)
        self._v = check_number("speed_mps", speed_mps, positive=True)
        radius = check_number("turn_radius_m", turn_radius_m)
        if radius == 0.0:
            raise ValueError("turn_radius_m must be non-zero")
        self._k = 1.0 / radius
        self._t0 = check_number("start_s", start_s)
        self._dur = check_number("duration_s", duration_s, positive=True)

    def positions(self, times_s: np.ndarray) -> np.ndarray:
        tau = np.clip(np.asarray(times_s, dtype=float) - self._t0, 0.0, self._dur)
        h = self._h0 + self._k * self._v * tau
        return np.column_stack([self._x0 + (np.sin(h) - math.sin(self._h0)) / self._k,
                                self._y0 - (np.cos(h) - math.cos(self._h0)) / self._k])

    def state(self, t_s: float) -> TargetState:
        tau = min(max(t_s - self._t0, 0.0), self._dur)
        moving = self._t0 <= t_s < self._t0 + self._dur
        s = self._v * tau
        h = self._h0 + self._k * s
        x = self._x0 + (math.sin(h) - math.sin(self._h0)) / self._k
        y = self._y0 - (math.cos(h) - math.cos(self._h0)) / self._k
        v = self._v if moving else 0.0
        return TargetState(x, y, wrap_pi(h), v * math.cos(h), v * math.sin(h))


class Target(ABC):
    """The target robot: the station does not know its motion; it only sees UWB fixes."""

    body_radius_m: float
    avoid_radius_m: float
    detect_radius_m: float
    sees_robots: bool = True  # False: advance_substeps ignores robots_before (the world need not build it)

    def _set_radii(self, body_radius_m: float, avoid_radius_m: float, detect_radius_m: float) -> None:
        self.body_radius_m = check_number("target body_radius_m", body_radius_m, positive=True)
        self.avoid_radius_m = check_number("target avoid_radius_m", avoid_radius_m, positive=True)
        if not detect_radius_m > avoid_radius_m:
            raise ValueError(f"target detect_radius_m ({detect_radius_m}) must be greater than "
                             f"avoid_radius_m ({avoid_radius_m})")
        self.detect_radius_m = float(detect_radius_m)

    @abstractmethod
    def state(self) -> TargetState:
        """Return the target's current pose and velocity."""

    @abstractmethod
    def advance(self, t_s: float, dt_s: float, robots_xy: np.ndarray) -> None:
        """Move the target from time ``t_s`` to ``t_s + dt_s``; ``robots_xy`` is the robots' (n, 2) positions."""

    def advance_substeps(self, t_start_s: float, times_s: np.ndarray,
                         robots_before: np.ndarray | None) -> np.ndarray:
        """Advance from ``t_start_s`` through the sub-step end times ``times_s`` (K,); ``robots_before`` (K, n, 2) are
        the robots at the start of each sub-step (None if ``sees_robots`` is False). Return the target's positions at
        ``times_s``, shape (K, 2)."""
        out = np.empty((len(times_s), 2))
        t_from = float(t_start_s)
        for k, t in enumerate(times_s):
            self.advance(t_from, float(t) - t_from, robots_before[k])
            st = self.state()
            out[k] = (st.x_m, st.y_m)
            t_from = float(t)
        return out


class ScriptedTarget(Target):
    """A target that follows a ``Trajectory`` regardless of the robots."""

    sees_robots = False

    def __init__(self, trajectory: Trajectory, body_radius_m: float = ROBOT_BODY_RADIUS_M,
                 avoid_radius_m: float = 0.8, detect_radius_m: float = 1.6) -> None:
        self.trajectory = trajectory
        self._set_radii(body_radius_m, avoid_radius_m, detect_radius_m)
        self._state = trajectory.state(0.0)

    def state(self) -> TargetState:
        return self._state

    def advance(self, t_s: float, dt_s: float, robots_xy: np.ndarray) -> None:
        self._state = self.trajectory.state(t_s + dt_s)

    def advance_substeps(self, t_start_s: float, times_s: np.ndarray,
                         robots_before: np.ndarray | None) -> np.ndarray:
        self._state = self.trajectory.state(float(times_s[-1]))
        return self.trajectory.positions(times_s)


class EvasiveTarget(Target):
    """An evasive target (entrapment mission): it steers for the widest gap between the robots around it.

    Every step it sorts the bearings of the robots within ``sense_radius_m``, takes the widest angular gap between
    neighbouring bearings, and turns toward the gap's bisector at no more than ``turn_rate_radps`` while driving at
    ``speed_mps``. With fewer than two robots in range it drives straight away from the nearest one (or straight on).
    It stands still until ``start_s``.
    """

    def __init__(self, start: tuple[float, float], heading_rad: float = 0.0, speed_mps: float = 0.1,
                 turn_rate_radps: float = 0.5, sense_radius_m: float = 5.0, start_s: float = 0.0,
                 body_radius_m: float = ROBOT_BODY_RADIUS_M, avoid_radius_m: float = 0.8,
                 detect_radius_m: float = 1.6) -> None:
        self._x = check_number("start x_m", start[0])
        self._y = check_number("start y_m", start[1])
        self._h = wrap_pi(check_number("heading_rad", heading_rad))
        self.speed_mps = check_number("speed_mps", speed_mps, positive=True)
        self.turn_rate_radps = check_number("turn_rate_radps", turn_rate_radps, positive=True)
        self.sense_radius_m = check_number("sense_radius_m", sense_radius_m, positive=True)
        self.start_s = check_number("start_s", start_s)
        self._set_radii(body_radius_m, avoid_radius_m, detect_radius_m)
        self._v = 0.0

    def desired_heading(self, robots_xy: np.ndarray) -> float:
        """Return the bisector of the widest gap between the robots' bearings (the current heading if none)."""
        # Plain floats: called every physics sub-step with a handful of robots.
        points = robots_xy.tolist() if isinstance(robots_xy, np.ndarray) else list(robots_xy)
        x0, y0, sense = self._x, self._y, self.sense_radius_m
        bearings = sorted(math.atan2(py - y0, px - x0) for px, py in points if math.hypot(px - x0, py - y0) <= sense)
        if not bearings:
            return self._h
        if len(bearings) == 1:
            return wrap_pi(bearings[0] + math.pi)
        widest, gap = 0, -1.0
        for k, b in enumerate(bearings):
            nxt = bearings[k + 1] if k + 1 < len(bearings) else bearings[0] + 2.0 * math.pi
            if nxt - b > gap:
                widest, gap = k, nxt - b
        return wrap_pi(bearings[widest] + 0.5 * gap)

    def state(self) -> TargetState:
        return TargetState(self._x, self._y, self._h, self._v * math.cos(self._h), self._v * math.sin(self._h))

    def advance(self, t_s: float, dt_s: float, robots_xy: np.ndarray) -> None:
        if t_s + dt_s <= self.start_s:
            self._v = 0.0
            return
        err = wrap_pi(self.desired_heading(robots_xy) - self._h)
        max_turn = self.turn_rate_radps * dt_s
        self._h = wrap_pi(self._h + min(max(err, -max_turn), max_turn))
        self._v = self.speed_mps
        self._x += self._v * dt_s * math.cos(self._h)
        self._y += self._v * dt_s * math.sin(self._h)
