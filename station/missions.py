"""Missions of the paper's Table I as TOML files: escort, patrol, oriented_escort, entrapment.

load_mission(path) -> Mission (typed, validated; MissionError with "FILE: field: reason" for a bad file).
MissionProfile(mission) turns the target estimate into the reference (xc, yc, thc, p, q, beta) and its rate:
centroid at the target in all kinds; shape constant, or (entrapment) moving from the safe shape to the final
shape at rate_mps once the cluster has formed; thc constant (escort, entrapment), thc0 + omega t (patrol), or
atan2(Vx, Vy) so robot 1 leads along the target's velocity (oriented_escort; held while the estimated target
speed is below min_target_speed_mps or below SPEED_CONFIDENCE times its standard deviation, and until the tracker
has used HEADING_MIN_FIXES fixes since it (re)started).

File layout (angles in degrees in the file, radians in the dataclasses):

    name = "escort"                      # optional, default: the file's stem
    kind = "escort"                      # escort | patrol | oriented_escort | entrapment
    signed_beta = false                  # optional: signed skew angle (tells mirror formations apart)
    [shape]        p_m, q_m, beta_deg    # the (final) formation shape
    [orientation]  thc_deg               # constant, initial (patrol) or held-at-start (oriented_escort) thc
                   omega_degps           # patrol only
                   min_target_speed_mps  # oriented_escort only (default 0.05)
    [entrapment]   safe = {p_m, q_m, beta_deg}, rate_mps      # entrapment only
    [gains]        xc, yc, thc, p, q, beta = {kp, ki, kd, i_limit}
    [limits]       robot_speed_mps, centroid_speed_mps, centroid_accel_mps2, turn_rate_degps, turn_accel_degps2,
                   shape_rate_mps, shape_accel_mps2, beta_rate_degps, beta_accel_degps2 (all but the first optional)
    [tracker]      fix_sigma_m, accel_sigma_mps2, gate_chi2, reacquire_after_s (all optional)
    [avoidance]    target_influence_radius_m (R, default 1.0), target_collision_radius_m (r, default 0.6),
                   target_nu, target_xi (default 1): the target as an obstacle for every robot (optional table);
                   R must stay below the formation's smallest robot-to-centroid distance
    [[obstacles]]  x_m, y_m, influence_radius_m, collision_radius_m, nu (default 1), xi (default 1): static
                   obstacles, at most MAX_STATIC_OBSTACLES (the robots' list holds 8 with the target)
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from station.cluster import REGULATED_NAMES, SingularConfigurationError, check_shape, inverse
from station.constants import OBSTACLE_LIST_CAPACITY, ROBOT
from station.control import PidGains
from station.tracker import TargetEstimate, TrackerConfig
from station.trajectory import TrajectoryLimits
from station.validation import Table, ValidationError

__all__ = [
    "HEADING_MIN_FIXES",
    "KINDS",
    "MAX_STATIC_OBSTACLES",
    "ObstacleSpec",
    "SPEED_CONFIDENCE",
    "Mission",
    "MissionError",
    "MissionProfile",
    "Shape",
    "load_mission",
    "parse_mission",
]

KINDS = ("escort", "patrol", "oriented_escort", "entrapment")
EXAMPLES_DIR = Path(__file__).with_name("missions")
# oriented_escort follows the target's heading only when its speed estimate exceeds this many standard deviations.
SPEED_CONFIDENCE = 4.0
# ... and only after this many fixes since the tracker (re)started (its first velocities are noise).
HEADING_MIN_FIXES = 10
MAX_STATIC_OBSTACLES = OBSTACLE_LIST_CAPACITY - 1  # one entry is the target
DEFAULT_TARGET_INFLUENCE_RADIUS_M = 1.0
DEFAULT_TARGET_COLLISION_RADIUS_M = 0.6
# Formation sides: robots closer than two body radii (protocol/constants.toml) touch; sides beyond a kilometre are
# no formation (and p^2 overflows for absurd values, turning the kinematics into NaN).
MIN_ROBOT_SPACING_M = 2.0 * ROBOT.body_radius_m
MAX_SHAPE_SIDE_M = 1000.0
# Gains: the loop integrates its command once per cycle, so the error shrinks by (1 - kp dt) per cycle: at 20 Hz it
# rings above kp = 20 /s and diverges above 40 /s. 10 /s keeps a factor two for the link's delay and for faster
# loops; ki and kd are bounded alike (kd: at 20 Hz, 1 s multiplies UWB noise by 20), i_limit by any robot's speed.
MAX_KP_PER_S = 10.0
MAX_KI_PER_S2 = 10.0
MAX_KD_S = 1.0
MAX_I_LIMIT = 2.0


class MissionError(ValidationError):
    """A mission file is unreadable or invalid; str() is one line naming the file, the field and the reason."""


@dataclass(frozen=True)
class Shape:
    """Formation shape: p, q in metres, beta in radians."""

    p_m: float
    q_m: float
    beta_rad: float


@dataclass(frozen=True)
class ObstacleSpec:
    """One avoidance field of eq. 27-30: centre (x_m, y_m), influence radius R > collision radius r > 0 (metres),
    axis scales nu, xi > 0 (1 for a circle)."""

    x_m: float
    y_m: float
    influence_radius_m: float
    collision_radius_m: float
    nu: float = 1.0
    xi: float = 1.0


@dataclass(frozen=True)
class Mission:
    """A validated mission (see the module docstring for the file layout)."""

    name: str
    kind: str
    shape: Shape
    thc_rad: float
    omega_radps: float
    min_target_speed_mps: float
    safe_shape: Shape | None
    tighten_rate_mps: float
    signed_beta: bool
    gains: dict[str, PidGains]
    robot_speed_mps: float
    trajectory: TrajectoryLimits
    tracker: TrackerConfig
    target_avoidance: ObstacleSpec = ObstacleSpec(
        0.0, 0.0, DEFAULT_TARGET_INFLUENCE_RADIUS_M, DEFAULT_TARGET_COLLISION_RADIUS_M)  # x_m, y_m unused
    obstacles: tuple[ObstacleSpec, ...] = ()


def _shape(table: Table, signed_beta: bool) -> Shape:
    lo = -180.0 if signed_beta else 0.0
    shape = Shape(
        p_m=table.number("p_m", positive=True, maximum=MAX_SHAPE_SIDE_M),
        q_m=table.number("q_m", positive=True, maximum=MAX_SHAPE_SIDE_M),
        beta_rad=math.radians(table.number("beta_deg", minimum=lo, maximum=180.0)),
    )
    table.finish()
    try:
        check_shape(shape.p_m, shape.q_m, shape.beta_rad, signed_beta=signed_beta)
    except SingularConfigurationError as exc:
        table.fail("", f"singular shape: {exc}")
    p, q, beta = shape.p_m, shape.q_m, shape.beta_rad
    sides = {"1 and 2": p, "1 and 3": q, "2 and 3": math.sqrt(max(p * p + q * q - 2.0 * p * q * math.cos(beta), 0.0))}
    for pair, distance_m in sides.items():
        if distance_m < MIN_ROBOT_SPACING_M - 1e-9:  # rounding of cos(beta) may not refuse the limit itself
            table.fail("", f"robots {pair} would be {distance_m:.3g} m apart, closer than {MIN_ROBOT_SPACING_M:g} m "
                           "(their bodies touch)")
    return shape


def _field_radii(table: Table, prefix: str, influence: float | None, collision: float | None) -> tuple[float, float]:
    big = table.number(f"{prefix}influence_radius_m", default=influence, positive=True)
    small = table.number(f"{prefix}collision_radius_m", default=collision, positive=True)
    if not small < big:
        table.fail(f"{prefix}collision_radius_m", f"must be below {prefix}influence_radius_m ({big:g}), got {small:g}")
    return big, small


def _formation_clearance_m(shape: Shape, signed_beta: bool) -> float:
    """The smallest robot-to-centroid distance of a formation of this shape."""
    r = inverse(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, shape.p_m, shape.q_m, shape.beta_rad]), signed_beta=signed_beta)
    return float(np.min(np.hypot(r[0::3], r[1::3])))


def _avoidance(top: Table, shapes: list[Shape], signed_beta: bool) -> tuple[ObstacleSpec, tuple[ObstacleSpec, ...]]:
    av = top.table("avoidance", required=False)
    big, small = _field_radii(av, "target_", DEFAULT_TARGET_INFLUENCE_RADIUS_M, DEFAULT_TARGET_COLLISION_RADIUS_M)
    target = ObstacleSpec(0.0, 0.0, big, small, av.number("target_nu", default=1.0, positive=True),
                          av.number("target_xi", default=1.0, positive=True))
    clearance = min(_formation_clearance_m(s, signed_beta) for s in shapes)
    if not big < clearance:
        av.fail("target_influence_radius_m", f"must be below the formation's smallest robot-to-centroid distance "
                f"({clearance:.3f} m), or the robots push against the target's field in formation; got {big:g}")
    av.finish()
    obstacles = []
    for ob in top.tables("obstacles"):
        x, y = ob.number("x_m"), ob.number("y_m")
        big, small = _field_radii(ob, "", None, None)
        obstacles.append(ObstacleSpec(x, y, big, small, ob.number("nu", default=1.0, positive=True),
                                      ob.number("xi", default=1.0, positive=True)))
        ob.finish()
    if len(obstacles) > MAX_STATIC_OBSTACLES:
        top.fail("obstacles", f"at most {MAX_STATIC_OBSTACLES} (the robots' list holds {OBSTACLE_LIST_CAPACITY} "
                 f"with the target), got {len(obstacles)}")
    return target, tuple(obstacles)


def parse_mission(data: dict[str, Any], source: str = "mission") -> Mission:
    """Validate a parsed TOML document; source names it in messages. Raises MissionError."""
    top = Table(source, "", data, MissionError, "mission")
    kind = top.text("kind", choices=KINDS)
    name = top.text("name", default=Path(source).stem or kind)
    signed = top.boolean("signed_beta", default=False)
    shape = _shape(top.table("shape"), signed)

    orient = top.table("orientation", required=False)
    thc_rad = math.radians(orient.number("thc_deg", default=0.0, minimum=-180.0, maximum=180.0))
    omega = 0.0
    min_speed = 0.05
    if kind == "patrol":
        omega = math.radians(orient.number("omega_degps"))
        if omega == 0.0:
            orient.fail("omega_degps", "must not be 0 for a patrol (use kind = \"escort\")")
    else:
        orient.forbid("omega_degps", "only a patrol rotates")
    if kind == "oriented_escort":
        min_speed = orient.number("min_target_speed_mps", default=0.05, positive=True)
    else:
        orient.forbid("min_target_speed_mps", "only oriented_escort follows the target's heading")
    orient.finish()

    safe: Shape | None = None
    rate = 0.0
    if kind == "entrapment":
        ent = top.table("entrapment")
        safe = _shape(ent.table("safe"), signed)
        rate = ent.number("rate_mps", positive=True)
        ent.finish()
    else:
        top.forbid("entrapment", "only kind = \"entrapment\" tightens its shape")

    gains_t = top.table("gains")
    gains: dict[str, PidGains] = {}
    for var in REGULATED_NAMES:
        g = gains_t.table(var)
        gains[var] = PidGains(
            kp=g.number("kp", minimum=0.0, maximum=MAX_KP_PER_S),
            ki=g.number("ki", default=0.0, minimum=0.0, maximum=MAX_KI_PER_S2),
            kd=g.number("kd", default=0.0, minimum=0.0, maximum=MAX_KD_S),
            i_limit=g.number("i_limit", default=0.0, minimum=0.0, maximum=MAX_I_LIMIT),
        )
        g.finish()
    gains_t.finish()

    lim = top.table("limits")
    dflt = TrajectoryLimits()
    robot_speed = lim.number("robot_speed_mps", positive=True)

    def opt(key: str, default: float, degrees: bool = False) -> float:
        value = lim.number(key, default=math.degrees(default) if degrees else default, positive=True)
        return math.radians(value) if degrees else value

    trajectory = TrajectoryLimits(
        centroid_speed_mps=opt("centroid_speed_mps", dflt.centroid_speed_mps),
        centroid_accel_mps2=opt("centroid_accel_mps2", dflt.centroid_accel_mps2),
        turn_rate_radps=opt("turn_rate_degps", dflt.turn_rate_radps, True),
        turn_accel_radps2=opt("turn_accel_degps2", dflt.turn_accel_radps2, True),
        shape_rate_mps=opt("shape_rate_mps", dflt.shape_rate_mps),
        shape_accel_mps2=opt("shape_accel_mps2", dflt.shape_accel_mps2),
        beta_rate_radps=opt("beta_rate_degps", dflt.beta_rate_radps, True),
        beta_accel_radps2=opt("beta_accel_degps2", dflt.beta_accel_radps2, True),
    )
    lim.finish()
    if abs(omega) >= trajectory.turn_rate_radps:
        turn_degps = math.degrees(trajectory.turn_rate_radps)
        orient.fail("omega_degps", f"must be below limits.turn_rate_degps ({turn_degps:g})")
    if rate >= trajectory.shape_rate_mps:
        top.fail("entrapment.rate_mps", f"must be below limits.shape_rate_mps ({trajectory.shape_rate_mps:g})")

    trk = top.table("tracker", required=False)
    td = TrackerConfig()
    tracker = TrackerConfig(
        fix_sigma_m=trk.number("fix_sigma_m", default=td.fix_sigma_m, positive=True),
        accel_sigma_mps2=trk.number("accel_sigma_mps2", default=td.accel_sigma_mps2, positive=True),
        gate_chi2=trk.number("gate_chi2", default=td.gate_chi2, positive=True),
        reacquire_after_s=trk.number("reacquire_after_s", default=td.reacquire_after_s, positive=True),
    )
    trk.finish()
    target_avoidance, obstacles = _avoidance(top, [shape] if safe is None else [shape, safe], signed)
    top.finish()
    return Mission(
        name=name, kind=kind, shape=shape, thc_rad=thc_rad, omega_radps=omega, min_target_speed_mps=min_speed,
        safe_shape=safe, tighten_rate_mps=rate, signed_beta=signed, gains=gains, robot_speed_mps=robot_speed,
        trajectory=trajectory, tracker=tracker, target_avoidance=target_avoidance, obstacles=obstacles,
    )


def load_mission(path: str | Path) -> Mission:
    """Read and validate a TOML mission file. Raises MissionError (one line: file, field, reason)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise MissionError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise MissionError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise MissionError(f"{path}: not valid TOML: {exc}") from None
    return parse_mission(data, str(path))


class MissionProfile:
    """The mission's reference for the trajectory generator; holds the held heading and the entrapment clock."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self._t0: float | None = None
        self._held_thc = mission.thc_rad
        self._tighten_t0: float | None = None

    def reference(self, t_s: float, target: TargetEstimate, formed: bool) -> tuple[list[float], list[float]]:
        """Reference (xc, yc, thc, p, q, beta) and its rate at t_s for the target estimate.

        formed: whether the cluster has formed around the target (starts an entrapment's tightening).
        """
        m = self.mission
        if self._t0 is None:
            self._t0 = t_s
        vx, vy = target.velocity
        thc, thc_rate = m.thc_rad, 0.0
        if m.kind == "patrol":
            thc, thc_rate = m.thc_rad + m.omega_radps * (t_s - self._t0), m.omega_radps
        elif m.kind == "oriented_escort":
            speed = math.hypot(vx, vy)
            confident = speed >= SPEED_CONFIDENCE * target.velocity_sigma_mps
            if confident and speed >= m.min_target_speed_mps and target.fixes_since_start >= HEADING_MIN_FIXES:
                self._held_thc = math.atan2(vx, vy)
            thc = self._held_thc
        shape, shape_rate = m.shape, (0.0, 0.0, 0.0)
        if m.kind == "entrapment" and m.safe_shape is not None:
            shape, shape_rate = self._entrapment_shape(t_s, formed)
        ref = [target.position[0], target.position[1], thc, shape.p_m, shape.q_m, shape.beta_rad]
        rate = [vx, vy, thc_rate, *shape_rate]
        return ref, rate

    def _entrapment_shape(self, t_s: float, formed: bool) -> tuple[Shape, tuple[float, float, float]]:
        m = self.mission
        safe, final = m.safe_shape, m.shape
        if safe is None:
            return final, (0.0, 0.0, 0.0)
        if self._tighten_t0 is None and formed:
            self._tighten_t0 = t_s
        span_m = max(abs(final.p_m - safe.p_m), abs(final.q_m - safe.q_m), 1e-9)
        duration_s = span_m / m.tighten_rate_mps
        if self._tighten_t0 is None:
            return safe, (0.0, 0.0, 0.0)
        s = (t_s - self._tighten_t0) / duration_s
        if s >= 1.0:
            return final, (0.0, 0.0, 0.0)
        blend = Shape(*(a + s * (b - a) for a, b in zip(
            (safe.p_m, safe.q_m, safe.beta_rad), (final.p_m, final.q_m, final.beta_rad), strict=True)))
        rates = tuple((b - a) / duration_s for a, b in zip(
            (safe.p_m, safe.q_m, safe.beta_rad), (final.p_m, final.q_m, final.beta_rad), strict=True))
        return blend, rates  # type: ignore[return-value]
