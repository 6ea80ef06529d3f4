"""Simulated world of the HIL harness: differential-drive robots, the target (hil.model.targets), obstacles, contacts.

The robot model is a Pioneer P3-DX-like differential-drive robot (the paper's testbed, Fig. 5). Its constants are
the firmware's, from protocol/constants.toml [robot] (station.constants.ROBOT): ``WHEEL_RADIUS_M``, ``TRACK_WIDTH_M``
(between the wheel contact points), ``ENCODER_COUNTS_PER_WHEEL_REV`` (a 500-line quadrature encoder behind a 38.3:1
gearbox), ``MAX_WHEEL_SPEED_RADPS`` (at duty 1), ``MOTOR_TIME_CONSTANT_S`` (each wheel follows its command as a
first-order lag; the steady-state wheel speed is ``duty * MAX_WHEEL_SPEED_RADPS`` with ``duty`` in [-1, 1]) and
``ROBOT_BODY_RADIUS_M`` (the body as a disc, for collision detection).

Time is an integer count of microseconds (``t_us``; ``t_s`` is derived from it), so it never drifts however long a
run is; a step is a whole number of microseconds. Integration: ``World.step(dt_s)`` splits ``dt_s`` into equal
sub-steps of at most ``WorldConfig.physics_dt_s``
(1 ms by default, 1 kHz). In each sub-step the lag is integrated exactly (the wheel speed relaxes exponentially to its
steady state), the pose moves along the exact arc of the sub-step's mean wheel speeds, and the wheel angles advance by
the exact integral of the wheel speeds. Encoder counts are the wheel angles quantized (floor) to whole counts.

Bodies do not push each other: contacts are detected and recorded as ``Contact`` events (one event when two bodies
start touching), the motion is not altered. ``SafetyMonitor`` keeps minimum distances and avoidance-radius violations.
Everything runs on simulated time: nothing here reads a clock, and nothing here draws random numbers.

The sub-steps and the contact checks run in the HIL's native core (hil/native/world_core.c, loaded by ``hil.native``),
in the operations and order of the closed forms above; a world holds at most 64 robots and 1024 bodies (robots, the
target, obstacles), and one step at most 100000 sub-steps (100 s at 1 kHz).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hil import native
from hil.model.targets import Target, TargetState, wrap_pi
from station.constants import HIL_NATIVE, ROBOT
from station.validation import check_number, check_settings, setting

WHEEL_RADIUS_M = ROBOT.wheel_radius_m
TRACK_WIDTH_M = ROBOT.track_width_m
ENCODER_COUNTS_PER_WHEEL_REV = ROBOT.encoder_counts_per_wheel_rev
MAX_WHEEL_SPEED_RADPS = ROBOT.max_wheel_speed_radps
MOTOR_TIME_CONSTANT_S = ROBOT.motor_time_constant_s
ROBOT_BODY_RADIUS_M = ROBOT.body_radius_m

TARGET_ID = "target"

# Bounds of the native core (protocol/constants.toml [hil_native]); with these the pairs stay within its bound.
_MAX_ROBOTS = HIL_NATIVE.world_max_robots
_MAX_BODIES = HIL_NATIVE.world_max_bodies
_MAX_SUBSTEPS = HIL_NATIVE.world_max_substeps


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of one differential-drive robot (defaults: the module constants)."""

    wheel_radius_m: float = setting(WHEEL_RADIUS_M, positive=True, unit="m")
    track_width_m: float = setting(TRACK_WIDTH_M, positive=True, unit="m")
    encoder_counts_per_wheel_rev: int = setting(ENCODER_COUNTS_PER_WHEEL_REV, positive=True, integer=True)
    max_wheel_speed_radps: float = setting(MAX_WHEEL_SPEED_RADPS, positive=True, unit="rad/s")
    motor_time_constant_s: float = setting(MOTOR_TIME_CONSTANT_S, positive=True, unit="s")
    body_radius_m: float = setting(ROBOT_BODY_RADIUS_M, positive=True, unit="m")

    def __post_init__(self) -> None:
        check_settings(self)

    @property
    def max_speed_mps(self) -> float:
        """Forward speed with both wheels at their limit."""
        return self.max_wheel_speed_radps * self.wheel_radius_m


@dataclass(frozen=True)
class Obstacle:
    """A static disc obstacle with the firmware's detection radius R and avoidance radius r (R > r > 0).

    ``radius_m`` is the physical body (used for contacts); ``detect_radius_m`` and ``avoid_radius_m`` are measured
    from the obstacle centre to the robot centre, as in eq. 27-30.
    """

    x_m: float
    y_m: float
    radius_m: float = 0.25
    avoid_radius_m: float = 0.8
    detect_radius_m: float = 1.6
    name: str = "obstacle"

    def __post_init__(self) -> None:
        check_number("Obstacle.x_m", self.x_m)
        check_number("Obstacle.y_m", self.y_m)
        check_number("Obstacle.radius_m", self.radius_m, positive=True)
        check_number("Obstacle.avoid_radius_m", self.avoid_radius_m, positive=True)
        if not self.detect_radius_m > self.avoid_radius_m:
            raise ValueError(f"Obstacle.detect_radius_m ({self.detect_radius_m}) must be greater than "
                             f"avoid_radius_m ({self.avoid_radius_m})")


@dataclass(frozen=True)
class Contact:
    """Two bodies started touching at ``t_s``: ``a`` and ``b`` are robot indices (0-based), "target" or an obstacle
    name; ``distance_m`` is the centre distance at detection and ``overlap_m`` how deep the discs overlap."""

    t_s: float
    kind: str  # "robot-robot", "robot-target" or "robot-obstacle"
    a: int | str
    b: int | str
    distance_m: float
    overlap_m: float


@dataclass(frozen=True)
class PairTable:
    """The body pairs a world checks for contacts and the safety monitor watches: ``pairs`` (kind, a, b) as
    ``World.pair_distances`` names them, their bodies' columns (robots 0..n-1, then the target, then the obstacles),
    the centre distance below which they touch and the avoidance radius (NaN for robot-robot pairs)."""

    pairs: tuple[tuple[str, int | str, int | str], ...]
    body_a: np.ndarray
    body_b: np.ndarray
    limit_m: np.ndarray
    avoid_m: np.ndarray

    def contact(self, t_s: float, index: int, distance_m: float) -> Contact:
        """The Contact of pair ``index`` starting at t_s at centre distance distance_m."""
        kind, a, b = self.pairs[index]
        return Contact(t_s, kind, a, b, distance_m, float(self.limit_m[index]) - distance_m)

    def violation(self, t_s: float, index: int, distance_m: float) -> Violation:
        """The Violation of pair ``index`` (a robot and the target or an obstacle) entered at t_s."""
        _, robot, what = self.pairs[index]
        return Violation(t_s, int(robot), str(what), distance_m, float(self.avoid_m[index]))


@dataclass(frozen=True)
class SubstepPlan:
    """How ``World.step(dt_s)`` splits a step: n_sub sub-steps of h_s, the lag's mean weight in each and its decay
    over the step, and each sub-step's end in microseconds from the step's start (as floats)."""

    n_sub: int
    h_s: float
    weights: np.ndarray
    decay_n: float
    offsets_us: np.ndarray


@dataclass(frozen=True)
class WorldConfig:
    """World settings: robot parameters and the physics sub-step (at most 2 ms, i.e. at least 500 Hz)."""

    robot: RobotParams = field(default_factory=RobotParams)
    physics_dt_s: float = setting(0.001, positive=True, maximum=0.002, unit="s")

    def __post_init__(self) -> None:
        check_settings(self)


class World:
    """Robots, a target and obstacles, stepped on simulated time.

    Use like Robotarium: read ``poses()``, ``set_duties(...)``, ``step(dt_s)``. Robot i is index i (0-based) of
    every array; ``poses()`` is (n, 3) with columns x_m, y_m, theta_rad (theta wrapped to (-pi, pi]).
    """

    def __init__(self, initial_poses: np.ndarray, target: Target | None = None,
                 obstacles: Sequence[Obstacle] = (), config: WorldConfig | None = None) -> None:
        poses = np.array(initial_poses, dtype=float, order="C")  # row-major, as the native core reads it
        if poses.ndim != 2 or poses.shape[1] != 3 or poses.shape[0] < 1:
            raise ValueError(f"initial_poses must have shape (n, 3) with n >= 1, got {poses.shape}")
        if not np.all(np.isfinite(poses)):
            raise ValueError("initial_poses must be finite")
        if poses.shape[0] > _MAX_ROBOTS:
            raise ValueError(f"a world holds at most {_MAX_ROBOTS} robots, got {poses.shape[0]}")
        self._native = native.load()
        self.config = config or WorldConfig()
        self.params = self.config.robot
        self.n = poses.shape[0]
        self._pose = poses
        self._pose[:, 2] = [wrap_pi(a) for a in poses[:, 2]]
        self._duty = np.zeros((self.n, 2))  # columns: left, right; set_duties writes into it
        self._duty_p = native.double_pointer(self._duty)
        self._wheel_radps = np.zeros((self.n, 2))
        self._wheel_angle_rad = np.zeros((self.n, 2))
        # Two banks of (wheel_radps, wheel_angle_rad, pose) and their pointers: a step reads the first, writes the
        # second and swaps them once the target has advanced.
        spare = (np.zeros((self.n, 2)), np.zeros((self.n, 2)), np.zeros((self.n, 3)))
        self._banks = tuple((*bank, *(native.double_pointer(a) for a in bank)) for bank in (
            (self._wheel_radps, self._wheel_angle_rad, self._pose), spare))
        self.target = target
        self.obstacles = tuple(obstacles)
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise ValueError(f"obstacle names must be unique, got {names}")
        self._t_us = 0
        self.contacts: list[Contact] = []
        self._substep_cache: tuple[float, tuple[int, float, object, float]] | None = None
        self._sub_offsets_us = np.zeros(1)
        self._build_contact_candidates()
        self._buf: _SubstepBuffers | None = None
        buf = self._buffers(1)
        buf.x[0, :self.n] = self._pose[:, 0]
        buf.y[0, :self.n] = self._pose[:, 1]
        ts = self.target_state()
        self._record_contacts(np.array([0.0]), buf, None if ts is None else np.array([[ts.x_m, ts.y_m]]))

    # --- reading -----------------------------------------------------------------------------------------------
    @property
    def t_us(self) -> int:
        """Simulated time since the start, whole microseconds."""
        return self._t_us

    @property
    def t_s(self) -> float:
        """Simulated time since the start, seconds (``t_us`` / 1e6: never a sum of steps)."""
        return self._t_us / 1e6

    def poses(self) -> np.ndarray:
        """Return a copy of the robot poses, shape (n, 3): x_m, y_m, theta_rad."""
        return self._pose.copy()

    def wheel_speeds_radps(self) -> np.ndarray:
        """Return a copy of the actual wheel speeds, shape (n, 2): left, right (rad/s)."""
        return self._wheel_radps.copy()

    def wheel_angles_rad(self) -> np.ndarray:
        """Return a copy of the wheel angles since the start, shape (n, 2): left, right (rad)."""
        return self._wheel_angle_rad.copy()

    def body_rates(self) -> np.ndarray:
        """Return each robot's forward speed (m/s) and yaw rate (rad/s) now, shape (n, 2)."""
        p = self.params
        wl, wr = self._wheel_radps[:, 0], self._wheel_radps[:, 1]
        return np.column_stack([p.wheel_radius_m * (wl + wr) / 2.0, self.yaw_rates_radps()])

    def yaw_rates_radps(self) -> np.ndarray:
        """Return each robot's yaw rate (rad/s) now, shape (n,): column 1 of ``body_rates()``."""
        p = self.params
        return p.wheel_radius_m * (self._wheel_radps[:, 1] - self._wheel_radps[:, 0]) / p.track_width_m

    def encoder_counts(self) -> np.ndarray:
        """Return the encoder counts since the start, shape (n, 2) int64 (left, right): wheel angle quantized."""
        cpr = self.params.encoder_counts_per_wheel_rev
        return np.floor(self._wheel_angle_rad * (cpr / (2.0 * math.pi))).astype(np.int64)

    def pair_distances(self) -> tuple[tuple[tuple[str, int | str, int | str], ...], np.ndarray, np.ndarray]:
        """Return the body pairs (kind, a, b), each pair's smallest centre distance over the last step's sub-steps,
        and its avoidance radius r (NaN for robot-robot pairs); the arrays have one entry per pair."""
        return self._pairs, self._step_min_dist.copy(), self._avoid_radii.copy()

    def target_state(self) -> TargetState | None:
        """Return the target's pose and velocity, or None when the world has no target."""
        return None if self.target is None else self.target.state()

    # --- commanding --------------------------------------------------------------------------------------------
    def set_duties(self, duties: np.ndarray) -> None:
        """Set the motor duties, shape (n, 2) (left, right), each in [-1, 1]; held until the next call.

        Raises ValueError (and keeps the previous duties) for a wrong shape, a non-finite value or one outside [-1, 1].
        """
        try:
            arr = np.array(duties, dtype=float)
        except (TypeError, ValueError):  # ragged or not numbers
            arr = None
        if arr is None or arr.shape != (self.n, 2):
            got = arr.shape if arr is not None else "rows of different lengths or not numbers"
            raise ValueError(f"duties must have shape ({self.n}, 2), got {got}")
        if not (np.abs(arr) <= 1.0).all():  # NaN compares False
            raise ValueError("duties must be finite and within [-1, 1]")
        self._duty[...] = arr

    def set_robot_duty(self, robot: int, left: float, right: float) -> None:
        """Set one robot's duties (same rules as ``set_duties``)."""
        if not 0 <= robot < self.n:
            raise ValueError(f"robot index must be in [0, {self.n}), got {robot}")
        d = self._duty.copy()
        d[robot] = (left, right)
        self.set_duties(d)

    # --- stepping ----------------------------------------------------------------------------------------------
    def step(self, dt_s: float) -> None:
        """Advance the world by ``dt_s`` seconds (split into sub-steps of at most ``physics_dt_s``).

        The robots' sub-steps run in the native core (``hil_world_substeps``), in the same operations and order as
        the closed form of the lag and the cumulative sums of the arcs; the target advances sub-step by sub-step,
        seeing the robots where they were at the start of each. Raises ValueError for more than 100000 sub-steps or a
        dt_s that is not a whole number of microseconds.
        """
        dt_s = check_number("dt_s", dt_s, positive=True)
        dt_us = round(dt_s * 1e6)
        if dt_us < 1 or abs(dt_s * 1e6 - dt_us) > 1e-3:
            raise ValueError(f"dt_s must be a whole number of microseconds, got {dt_s!r}")
        n_sub, h, weights_p, decay_n = self._substep_constants(dt_s)
        buf = self._buffers(n_sub)
        t0 = self.t_s
        t0_us = self._t_us
        p = self.params
        n = self.n
        before = None
        if self.target is not None and self.target.sees_robots:
            before = np.empty((n_sub, n, 2))
            before[0] = self._pose[:, :2]
        now, after = self._banks
        rc = self._native.hil_world_substeps(n, n_sub, self._n_bodies, h, weights_p, decay_n,
                                             p.max_wheel_speed_radps, p.wheel_radius_m, p.track_width_m,
                                             self._duty_p, *now[3:], *after[3:], buf.x_p, buf.y_p)
        if rc != 0:
            raise RuntimeError(f"hil_world_substeps failed with {rc}")
        times = (t0_us + self._sub_offsets_us) / 1e6  # from the integer clock: sub-step k ends at t0 + k dt / n
        target_xy = None
        if self.target is not None:
            if before is not None:
                before[1:, :, 0] = buf.x[:-1, :n]
                before[1:, :, 1] = buf.y[:-1, :n]
            target_xy = self.target.advance_substeps(t0, times, before)
        self._banks = (after, now)
        self._wheel_radps, self._wheel_angle_rad, self._pose = after[:3]
        self._t_us = t0_us + dt_us
        self._record_contacts(times, buf, target_xy)

    def pair_table(self) -> PairTable:
        """The body pairs (see PairTable); the same objects as the world's own."""
        return PairTable(self._pairs, self._pair_a.copy(), self._pair_b.copy(), self._limits.copy(),
                         self._avoid_radii.copy())

    def substep_plan(self, dt_s: float) -> SubstepPlan:
        """How a step of dt_s is split (see SubstepPlan), as ``step`` does it."""
        n_sub, h, _, decay_n = self._substep_constants(dt_s)
        return SubstepPlan(n_sub, h, self._weights.copy(), decay_n, self._sub_offsets_us.copy())

    def _substep_constants(self, dt_s: float) -> tuple[int, float, object, float]:
        """Sub-step count, length, a pointer to the lag's mean weight of each sub-step and its decay over dt_s, cached
        for the last dt_s (the harness steps with one dt)."""
        cached = self._substep_cache
        if cached is not None and cached[0] == dt_s:
            return cached[1]
        n_sub = max(1, math.ceil(dt_s / self.config.physics_dt_s - 1e-9))
        if n_sub > _MAX_SUBSTEPS:
            raise ValueError(f"dt_s ({dt_s}) is {n_sub} physics sub-steps, a step takes at most {_MAX_SUBSTEPS}")
        h = dt_s / n_sub
        tau = self.params.motor_time_constant_s
        decay = math.exp(-h / tau)
        self._weights = decay ** np.arange(n_sub) * ((tau / h) * (1.0 - decay))  # kept alive for its pointer
        self._sub_offsets_us = round(dt_s * 1e6) * np.arange(1, n_sub + 1) / n_sub
        value = (n_sub, h, native.double_pointer(self._weights), decay ** n_sub)
        self._substep_cache = (dt_s, value)
        return value

    def _build_contact_candidates(self) -> None:
        r_body = self.params.body_radius_m
        self._pair_i, self._pair_j = np.triu_indices(self.n, 1)
        meta: list[tuple[str, int | str, int | str, float]] = [
            ("robot-robot", int(i), int(j), 2.0 * r_body) for i, j in zip(self._pair_i, self._pair_j, strict=True)]
        if self.target is not None:
            meta += [("robot-target", i, TARGET_ID, r_body + self.target.body_radius_m) for i in range(self.n)]
        meta += [("robot-obstacle", i, ob.name, r_body + ob.radius_m) for ob in self.obstacles for i in range(self.n)]
        self._candidates = meta
        self._pairs = tuple((kind, a, b) for kind, a, b, _ in meta)
        self._limits = np.array([m[3] for m in meta])
        avoid = {ob.name: ob.avoid_radius_m for ob in self.obstacles}
        if self.target is not None:
            avoid[TARGET_ID] = self.target.avoid_radius_m
        self._avoid_radii = np.array([avoid[m[2]] if m[0] != "robot-robot" else np.nan for m in meta])
        # Body columns: robots 0..n-1, the target (if any), then the obstacles; pairs index into them.
        target_col = self.n if self.target is not None else None
        first_ob = self.n + (1 if self.target is not None else 0)
        self._n_bodies = first_ob + len(self.obstacles)
        if self._n_bodies > _MAX_BODIES:
            raise ValueError(f"a world holds at most {_MAX_BODIES} bodies (robots, target, obstacles), "
                             f"got {self._n_bodies}")
        self._first_obstacle = first_ob
        self._obstacle_xy = np.array([(ob.x_m, ob.y_m) for ob in self.obstacles]).reshape(-1, 2)
        ob_col = {ob.name: first_ob + k for k, ob in enumerate(self.obstacles)}
        cols_b = [int(b) if kind == "robot-robot" else (target_col if kind == "robot-target" else ob_col[b])
                  for kind, _, b, _ in meta]
        # The native contact check's arrays (indices as whole doubles, touching as 1.0 / 0.0) and their pointers.
        self._pair_a = np.array([int(a) for _, a, _, _ in meta], dtype=float)
        self._pair_b = np.array(cols_b, dtype=float)
        self._touching = np.zeros(len(meta))
        self._step_min_dist = np.zeros(len(meta))
        self._contact_p = tuple(native.double_pointer(a) for a in (
            self._pair_a, self._pair_b, self._limits, self._step_min_dist, self._touching))

    def _buffers(self, k_steps: int) -> _SubstepBuffers:
        """The bodies' positions and the contact onsets for steps of ``k_steps`` sub-steps (kept for the last one)."""
        buf = self._buf
        if buf is None or buf.k != k_steps:
            buf = self._buf = _SubstepBuffers(k_steps, self._n_bodies, self._first_obstacle, self._obstacle_xy,
                                              len(self._candidates))
        return buf

    def _record_contacts(self, times: np.ndarray, buf: _SubstepBuffers, target_xy: np.ndarray | None) -> None:
        """Record a Contact for every body pair that starts touching in one of the sub-steps.

        ``buf`` holds the robots' positions of each sub-step (columns 0..n-1), ``target_xy`` (K, 2) the target's.
        """
        if target_xy is not None:
            buf.x[:, self.n] = target_xy[:, 0]
            buf.y[:, self.n] = target_xy[:, 1]
        pair_a_p, pair_b_p, limits_p, min_dist_p, touching_p = self._contact_p
        count = self._native.hil_world_contacts(buf.k, self._n_bodies, buf.x_p, buf.y_p, len(self._candidates),
                                                pair_a_p, pair_b_p, limits_p, min_dist_p, touching_p, buf.onsets_p,
                                                buf.max_onsets)
        if count < 0:
            raise RuntimeError(f"hil_world_contacts failed with {count}")
        if count:
            for k, c, dist in buf.onsets[:count].tolist():
                kind, a, b, limit = self._candidates[int(c)]
                self.contacts.append(Contact(float(times[int(k)]), kind, a, b, dist, limit - dist))


class _SubstepBuffers:
    """A step's memory for the native core: the bodies' positions of each of its ``k`` sub-steps, (k, n_bodies) x and
    y with the obstacles' columns filled in, and room for the most contact onsets there can be; with pointers."""

    def __init__(self, k: int, n_bodies: int, first_obstacle: int, obstacle_xy: np.ndarray, n_pairs: int) -> None:
        self.k = k
        self.x = np.zeros((k, n_bodies))
        self.y = np.zeros((k, n_bodies))
        self.x[:, first_obstacle:] = obstacle_xy[:, 0]
        self.y[:, first_obstacle:] = obstacle_xy[:, 1]
        self.max_onsets = n_pairs * ((k + 1) // 2)
        self.onsets = np.zeros((max(1, self.max_onsets), 3))  # sub-step, pair, distance_m
        self.x_p, self.y_p, self.onsets_p = (native.double_pointer(a) for a in (self.x, self.y, self.onsets))


@dataclass(frozen=True)
class Violation:
    """A robot was inside an avoidance radius r at ``t_s`` (``what`` is "target" or an obstacle name)."""

    t_s: float
    robot: int
    what: str
    distance_m: float
    avoid_radius_m: float


class SafetyMonitor:
    """Checks a ``World`` after each step: minimum distances and robots inside an avoidance radius.

    Distances are the smallest over every physics sub-step of the step. One ``Violation`` is recorded each time a
    robot enters an avoidance radius (not every step it stays inside).
    """

    def __init__(self) -> None:
        self.min_robot_distance_m = math.inf
        self.min_target_distance_m = math.inf
        self.min_obstacle_distance_m = math.inf
        self.violations: list[Violation] = []
        self._inside: list[bool] | None = None
        self._pairs: tuple[tuple[str, int | str, int | str], ...] | None = None
        self._groups: list[tuple[list[int], str]] = []

    def update(self, world: World) -> None:
        """Record the world's last-step distances and any new avoidance-radius entries."""
        pairs, dist_a, avoid_a = world.pair_distances()
        if pairs is not self._pairs:
            self._pairs = pairs
            groups = [([c for c, pair in enumerate(pairs) if pair[0] == kind], attr) for kind, attr in (
                ("robot-robot", "min_robot_distance_m"), ("robot-target", "min_target_distance_m"),
                ("robot-obstacle", "min_obstacle_distance_m"))]
            self._groups = [(cols, attr) for cols, attr in groups if cols]
            self._inside = None
        # Plain floats: a handful of pairs per step.
        dist, avoid = dist_a.tolist(), avoid_a.tolist()
        for cols, attr in self._groups:
            setattr(self, attr, min(getattr(self, attr), min(dist[c] for c in cols)))
        inside = [d < r for d, r in zip(dist, avoid, strict=True)]  # NaN radius (robot-robot) compares False
        was = self._inside
        for c, now in enumerate(inside):
            if now and (was is None or not was[c]):
                _, robot, what = pairs[c]
                self.violations.append(Violation(world.t_s, int(robot), str(what), dist[c], avoid[c]))
        self._inside = inside
