"""Missions of the paper's Table I as TOML files: escort, patrol, oriented_escort, entrapment, for 3 robots (the
paper's cluster) or any N = 2..64 (``robots = N``).

load_mission(path) -> Mission (typed, validated; MissionError with "FILE: field: reason" for a bad file).
MissionProfile(mission) turns the target estimate into the reference (xc, yc, thc, p, q, beta) and its rate (for N
robots the 2N regulated variables (xc, yc, thc, p2..pN, beta3..betaN)):
centroid at the target in all kinds; shape constant, or (entrapment) moving from the safe shape to the final
shape at rate_mps once the cluster has formed; thc constant (escort, entrapment), thc0 + omega t (patrol), or
atan2(Vx, Vy) so robot 1 leads along the target's velocity (oriented_escort; held while the estimated target
speed is below min_target_speed_mps or below SPEED_CONFIDENCE times its standard deviation, and until the tracker
has used HEADING_MIN_FIXES fixes since it (re)started).

File layout (angles in degrees in the file, radians in the dataclasses):

    name = "escort"                      # optional, default: the file's stem
    kind = "escort"                      # escort | patrol | oriented_escort | entrapment
    robots = 3                           # optional: the cluster's size N, 2..64 (default 3)
    signed_beta = false                  # optional: signed skew angle (tells mirror formations apart); N robots
                                         # other than 3 always have signed skew angles (false is refused for N >= 4)
    [shape]        p_m, q_m, beta_deg    # the (final) formation shape (3 robots); for any N either
                   p_m = [p2..pN], beta_deg = [beta3..betaN]   (explicit; beta_deg left out for N = 2), or
                   form = "regular", radius_m                  (the robots evenly on a circle around the target,
                                                                numbered counter-clockwise from robot 1)
    [orientation]  thc_deg               # constant, initial (patrol) or held-at-start (oriented_escort) thc
                   omega_degps           # patrol only
                   min_target_speed_mps  # oriented_escort only (default 0.05)
    [entrapment]   safe = {p_m, q_m, beta_deg} (or any [shape] form), rate_mps      # entrapment only; the target
                   (the centroid) must lie inside the polygon of robots 1..N in order (no escape window) for the
                   safe shape, the final shape and every shape in between
    [gains]        xc, yc, thc, p, q, beta = {kp, ki, kd, i_limit}   (N robots: xc, yc, thc, p (every p_k),
                   beta (every beta_k; none for N = 2); this shared form serves N = 3 too, q taking p's gains,
                   so one file can be swept over the cluster size from 3 robots up)
    [limits]       robot_speed_mps, centroid_speed_mps, centroid_accel_mps2, turn_rate_degps, turn_accel_degps2,
                   shape_rate_mps, shape_accel_mps2, beta_rate_degps, beta_accel_degps2 (all but the first optional)
    [tracker]      fix_sigma_m, accel_sigma_mps2, gate_chi2, reacquire_after_s, max_target_speed_mps (all
                   optional; fixes implying a faster target are refused, default 1.0 m/s, at most 10)
    [avoidance]    target_influence_radius_m (R, default 1.0), target_collision_radius_m (r, default 0.6),
                   target_nu, target_xi (default 1): the target as an obstacle for every robot (optional table);
                   R must stay below the formation's smallest robot-to-centroid distance;
                   robot_influence_radius_m (R, default the smaller of 1.0 and the tightest robot spacing of the
                   mission's shapes less 0.1), robot_collision_radius_m (r, default the smaller of 0.6 and R - 0.1),
                   robot_gain_m2ps (k, default 0.05; 0 switches it off), robot_max_speed_mps (default 10.0): the
                   station's robot-robot avoidance (station.avoidance); R must stay below the tightest spacing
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

from station.avoidance import RobotAvoidanceConfig
from station.cluster import REGULATED_NAMES, SingularConfigurationError, check_shape, inverse
from station.cluster_n import MAX_CLUSTER_ROBOTS, MIN_CLUSTER_ROBOTS, regulated_names
from station.constants import OBSTACLE_LIST_CAPACITY, ROBOT
from station.control import PidGains
from station.formation import Formation, closest_pair, inside_polygon, polygon_crossing, positions, regular_formation
from station.tracker import TargetEstimate, TrackerConfig
from station.trajectory import TrajectoryLimits
from station.validation import Table, ValidationError

__all__ = [
    "Formation",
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
# Robot-robot avoidance defaults (station.avoidance): its field ends this far inside the tightest spacing.
ROBOT_FIELD_MARGIN_M = 0.1
DEFAULT_ROBOT_INFLUENCE_RADIUS_M = 1.0
DEFAULT_ROBOT_COLLISION_RADIUS_M = 0.6
DEFAULT_ROBOT_GAIN_M2PS = 0.05
DEFAULT_ROBOT_MAX_SPEED_MPS = 10.0
ENTRAPMENT_PATH_SAMPLES = 20  # shapes checked between the safe and the final entrapment shape
MAX_TARGET_SPEED_MPS = 10.0  # a plausibility bound above this (36 km/h) refuses nothing a ground target does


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


def as_formation(shape: Shape | Formation) -> Formation:
    """The Formation of a shape: a 3-robot Shape (p, q, beta) is sides (p, q) and betas (beta,)."""
    if isinstance(shape, Formation):
        return shape
    return Formation((shape.p_m, shape.q_m), (shape.beta_rad,))


@dataclass(frozen=True)
class Mission:
    """A validated mission (see the module docstring for the file layout).

    shape, safe_shape: a Shape for 3 robots (the paper's p, q, beta), a Formation for any other N (robot_count);
    formation and safe_formation give either as a Formation. robot_avoidance: the station's robot-robot avoidance,
    or None when switched off.
    """

    name: str
    kind: str
    shape: Shape | Formation
    thc_rad: float
    omega_radps: float
    min_target_speed_mps: float
    safe_shape: Shape | Formation | None
    tighten_rate_mps: float
    signed_beta: bool
    gains: dict[str, PidGains]
    robot_speed_mps: float
    trajectory: TrajectoryLimits
    tracker: TrackerConfig
    target_avoidance: ObstacleSpec = ObstacleSpec(
        0.0, 0.0, DEFAULT_TARGET_INFLUENCE_RADIUS_M, DEFAULT_TARGET_COLLISION_RADIUS_M)  # x_m, y_m unused
    obstacles: tuple[ObstacleSpec, ...] = ()
    robot_avoidance: RobotAvoidanceConfig | None = None

    @property
    def robot_count(self) -> int:
        """N, the number of robots of the cluster."""
        return 3 if isinstance(self.shape, Shape) else self.shape.robot_count

    @property
    def formation(self) -> Formation:
        return as_formation(self.shape)

    @property
    def safe_formation(self) -> Formation | None:
        return None if self.safe_shape is None else as_formation(self.safe_shape)


def _shape(table: Table, signed_beta: bool) -> Shape:
    lo = -180.0 if signed_beta else 0.0
    shape = Shape(
        p_m=table.number("p_m", positive=True, maximum=MAX_SHAPE_SIDE_M),
        q_m=table.number("q_m", positive=True, maximum=MAX_SHAPE_SIDE_M),
        beta_rad=math.radians(table.number("beta_deg", minimum=lo, maximum=180.0)),
    )
    table.finish()
    return _checked_shape(table, shape, signed_beta)


def _checked_shape(table: Table, shape: Shape, signed_beta: bool) -> Shape:
    """The 3-robot shape's singularity and spacing checks (table names the field in messages)."""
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


def _integer(table: Table, key: str, default: int, minimum: int, maximum: int) -> int:
    value = table.number(key, default=default, minimum=minimum, maximum=maximum)
    if not value.is_integer():
        table.fail(key, f"must be an integer, got {table.data[key]!r}")
    return int(value)


def _number_list(table: Table, key: str, count: int, minimum: float, maximum: float, positive: bool,
                 what: str) -> tuple[float, ...]:
    """The list `key` of `count` numbers (what: their meaning, for the message)."""
    table.used.add(key)
    value = table.data.get(key, [] if count == 0 else None)
    if value is None:
        table.fail(key, f"is missing ({count} numbers: {what})")
    if not isinstance(value, list) or len(value) != count:
        got = f"{len(value)} numbers" if isinstance(value, list) else repr(value)
        table.fail(key, f"must be a list of {count} numbers ({what}), got {got}")
    items = table.child(table.path, {f"{key}[{k}]": v for k, v in enumerate(value)})  # shape.p_m[1]
    return tuple(items.number(f"{key}[{k}]", minimum=minimum, maximum=maximum, positive=positive)
                 for k in range(count))


def _formation(table: Table, robots: int, signed_beta: bool) -> Shape | Formation:
    """A [shape]-like table for `robots` robots: the 3-robot (p_m, q_m, beta_deg) form, explicit lists or
    form = "regular" with radius_m. 3 robots give a Shape (and the paper's checks), other N a Formation."""
    if table.has("form"):
        table.text("form", choices=("regular",))
        radius = table.number("radius_m", positive=True, maximum=MAX_SHAPE_SIDE_M / 2.0)
        table.finish()
        formation = regular_formation(robots, radius)
    elif robots == 3 and (table.has("q_m") or not isinstance(table.data.get("p_m"), list)):
        return _shape(table, signed_beta)
    else:
        if not isinstance(table.data.get("p_m", []), list):
            table.fail("p_m", f"must be a list of the {robots - 1} sides p2..p{robots} for {robots} robots "
                              "(or give form = \"regular\" and radius_m)")
        lo = -180.0 if signed_beta else 0.0
        sides = _number_list(table, "p_m", robots - 1, 0.0, MAX_SHAPE_SIDE_M, True, f"p2..p{robots}")
        betas = _number_list(table, "beta_deg", robots - 2, lo, 180.0, False, f"beta3..beta{robots}, degrees")
        table.finish()
        formation = Formation(sides, tuple(math.radians(b) for b in betas))
    if robots == 3:
        (p, q), (beta,) = formation.sides_m, formation.betas_rad
        return _checked_shape(table, Shape(p, q, beta), signed_beta)
    return _checked_formation(table, formation)


def _checked_formation(table: Table, formation: Formation) -> Formation:
    """An N-robot shape's singularity and spacing checks (table names the field in messages)."""
    try:
        xy = positions(formation)
    except SingularConfigurationError as exc:
        table.fail("", f"singular shape: {exc}")
    distance_m, i, j = closest_pair(xy)
    if distance_m < MIN_ROBOT_SPACING_M - 1e-9:
        table.fail("", f"robots {i + 1} and {j + 1} would be {round(distance_m, 6):.3g} m apart, closer than "
                       f"{MIN_ROBOT_SPACING_M:g} m (their bodies touch)")
    return formation


def _shape_xy(shape: Shape | Formation, signed_beta: bool) -> np.ndarray:
    """Robot positions (N x 2) of a shape about the origin (thc = 0)."""
    if isinstance(shape, Shape):
        r = inverse(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, shape.p_m, shape.q_m, shape.beta_rad]),
                    signed_beta=signed_beta)
        return r.reshape(3, 3)[:, 0:2]
    return positions(shape)


def _enclosure_problem(xy: np.ndarray) -> str | None:
    """Why robots at xy (N x 2, centroid at the origin) do not entrap a target at their centroid, or None."""
    n = len(xy)
    crossing = polygon_crossing(xy)
    if crossing is not None:
        e1, e2 = (f"{k % n + 1}-{(k + 1) % n + 1}" for k in crossing)
        return (f"the polygon of robots 1..{n} crosses itself (edges {e1} and {e2}): an entrapment needs the robots "
                "in order around the target")
    if not inside_polygon(xy, np.zeros(2)):
        return f"the target (the centroid) is outside the polygon of robots 1..{n} in order: an escape window"
    closest_m, i, j = closest_pair(xy)
    if closest_m < MIN_ROBOT_SPACING_M - 1e-9:
        return (f"robots {i + 1} and {j + 1} would be {round(closest_m, 6):.3g} m apart, closer than "
                f"{MIN_ROBOT_SPACING_M:g} m (their bodies touch)")
    return None


def _entrapment_path(table: Table, final_table: Table, safe: Shape | Formation, final: Shape | Formation,
                     signed_beta: bool) -> None:
    """The escape-window check: the target (the centroid) inside the polygon of robots 1..N, in order, for the safe
    shape (messages name table.safe), the final shape (final_table) and the shapes MissionProfile passes through
    between them (sampled; named as the safe shape, where the tightening starts)."""
    a, b = as_formation(safe).values, as_formation(final).values
    n_sides = len(as_formation(final).sides_m)
    for step in (0, ENTRAPMENT_PATH_SAMPLES, *range(1, ENTRAPMENT_PATH_SAMPLES)):  # the two ends first
        s = step / ENTRAPMENT_PATH_SAMPLES
        blend = [x + s * (y - x) for x, y in zip(a, b, strict=True)]
        shape: Shape | Formation = (Shape(*blend) if isinstance(final, Shape)
                                    else Formation(tuple(blend[:n_sides]), tuple(blend[n_sides:])))
        try:
            problem = _enclosure_problem(_shape_xy(shape, signed_beta))
        except SingularConfigurationError as exc:
            problem = f"the shape is singular: {exc}"
        if problem is None:
            continue
        if step == ENTRAPMENT_PATH_SAMPLES:
            final_table.fail("", f"at the final shape {problem}")
        where = "the safe shape" if step == 0 else f"{s:.0%} of the way to the final shape"
        table.fail("safe", f"at {where} {problem}")


def _gains(top: Table, robots: int) -> dict[str, PidGains]:
    """The [gains] table: one entry per regulated variable (3 robots), or p and beta shared by every p_k, beta_k.
    The shared form serves 3 robots too (q, the side p3, takes p's gains), so one file can be swept over sizes."""
    gains_t = top.table("gains")
    paper_form = robots == 3 and gains_t.has("q")
    keys = REGULATED_NAMES if paper_form else ("xc", "yc", "thc", "p") + (("beta",) if robots > 2 else ())
    read: dict[str, PidGains] = {}
    for var in keys:
        g = gains_t.table(var)
        read[var] = PidGains(
            kp=g.number("kp", minimum=0.0, maximum=MAX_KP_PER_S),
            ki=g.number("ki", default=0.0, minimum=0.0, maximum=MAX_KI_PER_S2),
            kd=g.number("kd", default=0.0, minimum=0.0, maximum=MAX_KD_S),
            i_limit=g.number("i_limit", default=0.0, minimum=0.0, maximum=MAX_I_LIMIT),
        )
        g.finish()
    gains_t.finish()
    if robots == 3:
        return {name: read.get(name, read["p"]) for name in REGULATED_NAMES}  # q: p's in the shared form
    shared = {name: name.rstrip("0123456789") for name in regulated_names(robots)}  # p2..pN -> p, beta3.. -> beta
    return {name: read[key] for name, key in shared.items()}


def _robot_avoidance(av: Table, shapes: list[Shape | Formation], signed_beta: bool) -> RobotAvoidanceConfig | None:
    """The robot-robot avoidance keys of [avoidance]; defaults fit inside the tightest spacing of the shapes."""
    tightest = min(closest_pair(_shape_xy(s, signed_beta))[0] for s in shapes)
    big_default = min(DEFAULT_ROBOT_INFLUENCE_RADIUS_M, tightest - ROBOT_FIELD_MARGIN_M)
    big, small = _field_radii(av, "robot_", big_default, min(DEFAULT_ROBOT_COLLISION_RADIUS_M,
                                                               big_default - ROBOT_FIELD_MARGIN_M))
    if not big < tightest:
        av.fail("robot_influence_radius_m", f"must be below the formation's tightest robot spacing "
                f"({tightest:.3f} m), or the robots push each other apart in formation; got {big:g}")
    gain = av.number("robot_gain_m2ps", default=DEFAULT_ROBOT_GAIN_M2PS, minimum=0.0, maximum=1.0)
    top_speed = av.number("robot_max_speed_mps", default=DEFAULT_ROBOT_MAX_SPEED_MPS, positive=True, maximum=10.0)
    if gain == 0.0:
        return None
    return RobotAvoidanceConfig(big, small, gain, top_speed)


def _field_radii(table: Table, prefix: str, influence: float | None, collision: float | None) -> tuple[float, float]:
    big = table.number(f"{prefix}influence_radius_m", default=influence, positive=True)
    small = table.number(f"{prefix}collision_radius_m", default=collision, positive=True)
    if not small < big:
        table.fail(f"{prefix}collision_radius_m", f"must be below {prefix}influence_radius_m ({big:g}), got {small:g}")
    return big, small


def _formation_clearance_m(shape: Shape | Formation, signed_beta: bool) -> float:
    """The smallest robot-to-centroid distance of a formation of this shape."""
    xy = _shape_xy(shape, signed_beta)
    return float(np.min(np.hypot(xy[:, 0], xy[:, 1])))


def _avoidance(top: Table, shapes: list[Shape | Formation], signed_beta: bool
               ) -> tuple[ObstacleSpec, tuple[ObstacleSpec, ...], RobotAvoidanceConfig | None]:
    av = top.table("avoidance", required=False)
    big, small = _field_radii(av, "target_", DEFAULT_TARGET_INFLUENCE_RADIUS_M, DEFAULT_TARGET_COLLISION_RADIUS_M)
    target = ObstacleSpec(0.0, 0.0, big, small, av.number("target_nu", default=1.0, positive=True),
                          av.number("target_xi", default=1.0, positive=True))
    clearance = min(_formation_clearance_m(s, signed_beta) for s in shapes)
    if not big < clearance:
        av.fail("target_influence_radius_m", f"must be below the formation's smallest robot-to-centroid distance "
                f"({clearance:.3f} m), or the robots push against the target's field in formation; got {big:g}")
    robots = _robot_avoidance(av, shapes, signed_beta)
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
    return target, tuple(obstacles), robots


def parse_mission(data: dict[str, Any], source: str = "mission") -> Mission:
    """Validate a parsed TOML document; source names it in messages. Raises MissionError."""
    top = Table(source, "", data, MissionError, "mission")
    kind = top.text("kind", choices=KINDS)
    name = top.text("name", default=Path(source).stem or kind)
    robots = _integer(top, "robots", 3, MIN_CLUSTER_ROBOTS, MAX_CLUSTER_ROBOTS)
    signed = top.boolean("signed_beta", default=robots != 3)
    if robots >= 4 and not signed:
        top.fail("signed_beta", f"a cluster of {robots} robots has signed skew angles: leave it out or set true")
    signed = signed or robots != 3
    shape_table = top.table("shape")
    shape = _formation(shape_table, robots, signed)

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

    safe: Shape | Formation | None = None
    rate = 0.0
    if kind == "entrapment":
        ent = top.table("entrapment")
        safe = _formation(ent.table("safe"), robots, signed)
        rate = ent.number("rate_mps", positive=True)
        _entrapment_path(ent, shape_table, safe, shape, signed)
        ent.finish()
    else:
        top.forbid("entrapment", "only kind = \"entrapment\" tightens its shape")

    gains = _gains(top, robots)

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
        max_target_speed_mps=trk.number("max_target_speed_mps", default=td.max_target_speed_mps, positive=True,
                                        maximum=MAX_TARGET_SPEED_MPS),
    )
    trk.finish()
    target_avoidance, obstacles, robot_avoidance = _avoidance(top, [shape] if safe is None else [shape, safe], signed)
    top.finish()
    return Mission(
        name=name, kind=kind, shape=shape, thc_rad=thc_rad, omega_radps=omega, min_target_speed_mps=min_speed,
        safe_shape=safe, tighten_rate_mps=rate, signed_beta=signed, gains=gains, robot_speed_mps=robot_speed,
        trajectory=trajectory, tracker=tracker, target_avoidance=target_avoidance, obstacles=obstacles,
        robot_avoidance=robot_avoidance,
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
        self._final = mission.formation.values
        safe = mission.safe_formation
        self._safe = None if safe is None else safe.values
        self._still = (0.0,) * len(self._final)
        self._n_sides = mission.robot_count - 1

    def reference(self, t_s: float, target: TargetEstimate, formed: bool) -> tuple[list[float], list[float]]:
        """Reference (xc, yc, thc, p, q, beta) (N robots: xc, yc, thc, p2..pN, beta3..betaN) and its rate at t_s
        for the target estimate.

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
        shape, shape_rate = self._final, self._still
        if m.kind == "entrapment" and self._safe is not None:
            shape, shape_rate = self._entrapment_shape(t_s, formed)
        ref = [target.position[0], target.position[1], thc, *shape]
        rate = [vx, vy, thc_rate, *shape_rate]
        return ref, rate

    def _entrapment_shape(self, t_s: float, formed: bool) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The shape values (p.., beta..) and their rates: the safe shape until formed, then a straight blend to
        the final shape, its sides moving at most tighten_rate_mps."""
        safe, final = self._safe, self._final
        if safe is None:
            return final, self._still
        if self._tighten_t0 is None and formed:
            self._tighten_t0 = t_s
        span_m = max(*(abs(b - a) for a, b in zip(safe[:self._n_sides], final[:self._n_sides], strict=True)), 1e-9)
        duration_s = span_m / self.mission.tighten_rate_mps
        if self._tighten_t0 is None:
            return safe, self._still
        s = (t_s - self._tighten_t0) / duration_s
        if s >= 1.0:
            return final, self._still
        blend = tuple(a + s * (b - a) for a, b in zip(safe, final, strict=True))
        rates = tuple((b - a) / duration_s for a, b in zip(safe, final, strict=True))
        return blend, rates
