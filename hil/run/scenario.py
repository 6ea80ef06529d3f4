"""HIL scenarios: one TOML file = the world (robots, target, obstacles), sensors, radio, CAN, the station's mission,
the run's duration and the transient time ``from_s`` after which tracking errors count.

``load_scenario(path) -> Scenario`` (typed, validated; ``ScenarioError`` with one line "FILE: field: reason").

File layout (angles in degrees in the file, radians in the dataclasses; every table but [target] and [[robots]]
optional):

    base = "nominal.toml"           # optional: another scenario file (relative to this one) this file's tables are
                                    # merged over (tables merged key by key, arrays such as [[faults]] replaced)
    name = "fig6_escort"            # optional, default: the file's stem
    description = "..."             # optional
    duration_s = 300.0              # simulated run time
    from_s = 60.0                   # transient: tracking and shape errors count from here (0 <= from_s < duration_s)
    seed = 1                        # default seed (the CLI's --seed overrides it)
    link = "serial"                 # optional: the link the run uses by default, "serial" (the radio modem) or
                                    # "can" (CAN FD); the CLI's --link overrides it
    mission = "escort"              # a mission file: a path relative to this file, or a name in station/missions/,
                                    # or an embedded table [mission] in the mission file layout (station.missions)
    [mission_changes]               # optional: merged into the mission (same layout), e.g. orientation.thc_deg
    [[robots]]  x_m, y_m, heading_deg          # one table per robot of the mission (robots = N; 3 by default),
                                               # robot 1 first; 3 robots of an unsigned mission counter-clockwise
    [robots_start] x_m, y_m, radius_m, thc_deg, heading_deg   # or, instead of [[robots]]: the N robots evenly
                                               # on a circle of radius_m about (x_m, y_m), robot 1 at bearing thc_deg
                                               # (0: due north, as the cluster's thc), numbered counter-clockwise,
                                               # all facing heading_deg
    [target]    kind = "stationary" | "line" | "waypoints" | "arc" | "evasive", with:
                stationary: x_m, y_m, heading_deg
                line:       start = [x, y], heading_deg, speed_mps, start_s, stop_s
                waypoints:  start = [x, y], start_s, waypoints = [{x_m, y_m, speed_mps, stop_s}, ...]
                arc:        start = [x, y], heading_deg, speed_mps, turn_radius_m, start_s, duration_s
                evasive:    start = [x, y], heading_deg, speed_mps, turn_rate_degps, sense_radius_m, start_s
                and for all: body_radius_m; its radii r and R as an obstacle are the mission's [avoidance] ones
    [[obstacles]] name, x_m, y_m, radius_m, avoid_radius_m (r), detect_radius_m (R): in the world, and added to
                the mission's [[obstacles]] (the station's map, sent to the robots)
    [world]     physics_dt_s
    [sensors]   encoder/gyro/compass/uwb tables (hil.model.sensors.SensorConfig.from_dict)
    [radio]     hil.links.radio.RadioConfig fields
    [can]       bitrate, data_bitrate (bit/s; the bus model's arbitration and frame times)
    [station]   rate_hz (20), obstacle_rate_hz (2)
    [firmware]  params = {NAME = value, ...}: set in every robot through the PARAM protocol after each opening of
                its session (the station runtime's robot_params: a restarted robot gets them again)
    [[faults]]  kind, start_s, duration_s, ...: a fault schedule (hil.faults.schedule); [checks] read_params_s
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hil.faults.schedule import Fault, parse_checks, parse_faults
from hil.links.radio import RadioConfig
from hil.model.sensors import SensorConfig
from hil.model.targets import (
    ArcTrajectory,
    EvasiveTarget,
    ScriptedTarget,
    Target,
    Waypoint,
    WaypointTrajectory,
    line_trajectory,
)
from hil.model.world import ROBOT_BODY_RADIUS_M, Obstacle, WorldConfig
from station.cluster import handedness
from station.constants import CONTROL_RATE_HZ, STATION_RATE_HZ
from station.missions import EXAMPLES_DIR, Mission, MissionError, parse_mission
from station.validation import Table, ValidationError

__all__ = ["SCENARIOS_DIR", "CanConfig", "Scenario", "ScenarioError", "StationConfig", "TargetSpec", "load_scenario",
           "parse_scenario", "scenario_document"]

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "scenarios"
TARGET_KINDS = ("stationary", "line", "waypoints", "arc", "evasive")
LINK_CHOICES = ("serial", "can")


class ScenarioError(ValidationError):
    """A scenario file is unreadable or invalid; str() is one line naming the file, the field and the reason."""


@dataclass(frozen=True)
class CanConfig:
    """CAN bus model: nominal bitrate and the data-phase bitrate of frames with bit-rate switch (bit/s)."""

    bitrate: int = 1_000_000
    data_bitrate: int = 5_000_000


@dataclass(frozen=True)
class StationConfig:
    """The station in the loop: control rate and obstacle-list rate (Hz, on simulated time)."""

    rate_hz: float = float(STATION_RATE_HZ)
    obstacle_rate_hz: float = 2.0


@dataclass(frozen=True)
class TargetSpec:
    """The target's motion (kind and its parameters, as in the file) and its radii as an obstacle."""

    kind: str
    params: dict[str, Any]
    body_radius_m: float
    avoid_radius_m: float
    detect_radius_m: float

    def build(self) -> Target:
        """A fresh target object (targets hold state: build one per run)."""
        p = self.params
        radii = {"body_radius_m": self.body_radius_m, "avoid_radius_m": self.avoid_radius_m,
                 "detect_radius_m": self.detect_radius_m}
        start = tuple(p.get("start", (0.0, 0.0)))
        if self.kind == "stationary":
            traj = WaypointTrajectory((p["x_m"], p["y_m"]), [], heading_rad=p["heading_rad"])
            return ScriptedTarget(traj, **radii)
        if self.kind == "line":
            return ScriptedTarget(line_trajectory(start, p["heading_rad"], p["speed_mps"], p["start_s"],  # type: ignore[arg-type]
                                                  p["stop_s"]), **radii)
        if self.kind == "waypoints":
            return ScriptedTarget(WaypointTrajectory(start, p["waypoints"], start_s=p["start_s"]), **radii)  # type: ignore[arg-type]
        if self.kind == "arc":
            return ScriptedTarget(ArcTrajectory(start, p["heading_rad"], p["speed_mps"], p["turn_radius_m"],  # type: ignore[arg-type]
                                                p["start_s"], p["duration_s"]), **radii)
        return EvasiveTarget(start, heading_rad=p["heading_rad"], speed_mps=p["speed_mps"],  # type: ignore[arg-type]
                             turn_rate_radps=p["turn_rate_radps"], sense_radius_m=p["sense_radius_m"],
                             start_s=p["start_s"], **radii)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring)."""

    name: str
    description: str
    source: str
    duration_s: float
    from_s: float
    seed: int
    mission: Mission
    mission_source: str
    robots: tuple[tuple[float, float, float], ...]
    target: TargetSpec
    obstacles: tuple[Obstacle, ...]
    world: WorldConfig
    sensors: SensorConfig
    radio: RadioConfig
    can: CanConfig
    station: StationConfig
    firmware_params: dict[str, float] = field(default_factory=dict)
    mission_data: dict[str, Any] = field(default_factory=dict)  # the mission as TOML data (changes merged)
    faults: tuple[Fault, ...] = ()
    read_params_s: float | None = None
    read_params_every_s: float = 1.0
    link: str = "serial"

    def with_duration(self, duration_s: float, from_s: float | None = None) -> Scenario:
        """A copy with another duration (and transient); raises ValueError when from_s is not below duration_s."""
        new_from = self.from_s if from_s is None else from_s
        if not (duration_s > 0 and 0 <= new_from < duration_s):
            raise ValueError(f"duration_s ({duration_s}) must be > 0 and above from_s ({new_from})")
        return replace(self, duration_s=float(duration_s), from_s=float(new_from))


def _target(top: Table, mission: Mission) -> TargetSpec:
    """The target; its avoidance radii are the mission's (what the station sends the robots)."""
    t = top.table("target")
    kind = t.text("kind", choices=TARGET_KINDS)
    body = t.number("body_radius_m", default=ROBOT_BODY_RADIUS_M, positive=True)
    avoid = mission.target_avoidance.collision_radius_m
    detect = mission.target_avoidance.influence_radius_m
    p: dict[str, Any] = {}
    if kind == "stationary":
        p["x_m"] = t.number("x_m")
        p["y_m"] = t.number("y_m")
        p["heading_rad"] = math.radians(t.number("heading_deg", default=0.0))
    else:
        p["start"] = t.point("start")
        p["start_s"] = t.number("start_s", default=0.0, minimum=0.0)
    if kind in ("line", "arc", "evasive"):
        p["heading_rad"] = math.radians(t.number("heading_deg", default=0.0))
        p["speed_mps"] = t.number("speed_mps", positive=True)
    if kind == "line":
        p["stop_s"] = t.number("stop_s", positive=True)
        if p["stop_s"] <= p["start_s"]:
            t.fail("stop_s", f"must be greater than start_s ({p['start_s']:g})")
    elif kind == "arc":
        p["turn_radius_m"] = t.number("turn_radius_m")
        if p["turn_radius_m"] == 0.0:
            t.fail("turn_radius_m", "must not be 0 (positive: counter-clockwise, negative: clockwise)")
        p["duration_s"] = t.number("duration_s", positive=True)
    elif kind == "evasive":
        p["turn_rate_radps"] = math.radians(t.number("turn_rate_degps", default=30.0, positive=True))
        p["sense_radius_m"] = t.number("sense_radius_m", default=5.0, positive=True)
    elif kind == "waypoints":
        t.used.add("waypoints")
        raw = t.data.get("waypoints")
        if not isinstance(raw, list) or not raw:
            t.fail("waypoints", "must be a non-empty array of tables {x_m, y_m, speed_mps, stop_s}")
        wps = []
        for i, item in enumerate(raw):  # type: ignore[arg-type]
            w = t.child(f"{t.field('waypoints')}[{i}]", item)
            wps.append(Waypoint(w.number("x_m"), w.number("y_m"), w.number("speed_mps", default=0.1, positive=True),
                                w.number("stop_s", default=0.0, minimum=0.0)))
            w.finish()
        p["waypoints"] = wps
    t.finish()
    spec = TargetSpec(kind, p, body, avoid, detect)
    try:
        spec.build()
    except ValueError as exc:
        t.fail("", str(exc))
    return spec


def _robots_on_circle(top: Table, count: int) -> list[tuple[float, float, float]]:
    """[robots_start]: count robots evenly on a circle, numbered counter-clockwise from robot 1 at bearing thc."""
    t = top.table("robots_start")
    x0, y0 = t.number("x_m", default=0.0), t.number("y_m", default=0.0)
    radius = t.number("radius_m", positive=True)
    thc = math.radians(t.number("thc_deg", default=0.0))
    heading = math.radians(t.number("heading_deg", default=0.0))
    t.finish()
    # (sin thc, cos thc) points from the centre to robot 1; counter-clockwise numbering turns the bearing by -2 pi/N
    # in thc's clockwise-from-north sense.
    bearings = [thc - 2 * math.pi * k / count for k in range(count)]
    return [(x0 + radius * math.sin(b), y0 + radius * math.cos(b), heading) for b in bearings]


def _robots(top: Table, mission: Mission) -> tuple[tuple[float, float, float], ...]:
    """The robots' starting poses: one [[robots]] table per robot of the mission, or [robots_start]."""
    count = mission.robot_count
    top.used.add("robots")
    raw = top.data.get("robots")
    if raw is not None and top.has("robots_start"):
        top.fail("robots_start", "give either [[robots]] tables or [robots_start], not both")
    if raw is None and top.has("robots_start"):
        out = _robots_on_circle(top, count)
    else:
        if not isinstance(raw, list) or len(raw) != count:
            got = f"{len(raw)} tables" if isinstance(raw, list) else "none"
            top.fail("robots", f"must be an array of {count} tables [[robots]] with x_m, y_m, heading_deg (the "
                               f"mission {mission.name!r} has {count} robots), got {got}; or give [robots_start]")
        out = []
        for i, item in enumerate(raw):  # type: ignore[arg-type]
            r = top.child(f"robots[{i}]", item)
            out.append((r.number("x_m"), r.number("y_m"), math.radians(r.number("heading_deg", default=0.0))))
            r.finish()
    xy = np.array(out, dtype=float)[:, 0:2]
    gaps = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    gaps[np.tril_indices(count)] = np.inf
    i, j = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
    if gaps[i, j] < 2 * ROBOT_BODY_RADIUS_M:
        top.fail("robots_start" if raw is None else "robots",
                 f"robots {i + 1} and {j + 1} start overlapping (closer than {2 * ROBOT_BODY_RADIUS_M:g} m)")
    if count == 3 and not mission.signed_beta and handedness(np.array(out, dtype=float).reshape(-1)) != 1:
        top.fail("robots", "must be numbered counter-clockwise (seen from robot 1, robot 3 counter-clockwise of "
                           "robot 2; docs/design.md)")
    return tuple(out)


def _obstacles(top: Table) -> tuple[Obstacle, ...]:
    top.used.add("obstacles")
    raw = top.data.get("obstacles", [])
    if not isinstance(raw, list):
        top.fail("obstacles", "must be an array of tables [[obstacles]]")
    out = []
    for i, item in enumerate(raw):  # type: ignore[union-attr]
        o = top.child(f"obstacles[{i}]", item)
        name = o.text("name", default=f"obstacle{i + 1}")
        x, y = o.number("x_m"), o.number("y_m")
        radius = o.number("radius_m", default=0.25, positive=True)
        avoid = o.number("avoid_radius_m", default=0.8, positive=True)
        detect = o.number("detect_radius_m", default=1.6, positive=True)
        o.finish()
        try:
            out.append(Obstacle(x, y, radius, avoid, detect, name))
        except ValueError as exc:
            o.fail("", str(exc))
    names = [ob.name for ob in out]
    if len(set(names)) != len(names):
        top.fail("obstacles", f"names must be unique, got {names}")
    return tuple(out)


def _config(top: Table, key: str, cls: type) -> Any:
    t = top.table(key, required=False)
    known = {f for f in cls.__dataclass_fields__}
    for k in t.data:
        if k not in known:
            t.fail(k, f"unknown key (known here: {', '.join(sorted(known))})")
    try:
        return cls(**t.data)
    except (TypeError, ValueError) as exc:
        t.fail("", str(exc))


def _merge(base: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in changes.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None


def _mission(top: Table, base: Path, obstacles: tuple[Obstacle, ...]) -> tuple[Mission, str, dict[str, Any]]:
    """The mission: a file (relative path or a name in station/missions/) or an embedded table, then the
    scenario's [mission_changes] merged into it (same layout, e.g. orientation = {thc_deg = 120.0})."""
    top.used.update(("mission", "mission_changes"))
    value = top.data.get("mission")
    changes = top.data.get("mission_changes", {})
    if not isinstance(changes, dict):
        top.fail("mission_changes", "must be a table in the mission file layout")
    if isinstance(value, dict):
        data, source = value, f"{top.source} [mission]"
    elif isinstance(value, str) and value:
        for path in (base / value, EXAMPLES_DIR / value, EXAMPLES_DIR / f"{value}.toml"):
            if path.is_file():
                data, source = _read_toml(path), str(path)
                break
        else:
            raise ScenarioError(f"{top.source}: mission: no mission file {value!r} (looked in {base} and "
                                f"{EXAMPLES_DIR})")
    else:
        top.fail("mission", "must be a mission file name/path or an embedded [mission] table")
    if changes:
        source += f" with {top.source} [mission_changes]"
    merged = _merge(data, changes)
    merged["obstacles"] = list(merged.get("obstacles", [])) + [
        {"x_m": ob.x_m, "y_m": ob.y_m, "influence_radius_m": ob.detect_radius_m,
         "collision_radius_m": ob.avoid_radius_m} for ob in obstacles]
    try:
        return parse_mission(merged, source), source, merged
    except MissionError as exc:
        raise ScenarioError(f"{top.source}: mission: {exc}") from None


MAX_BASE_DEPTH = 4


def _with_base(data: dict[str, Any], source: str, base: Path) -> dict[str, Any]:
    """``data`` merged over the scenario files its ``base`` keys name (at most MAX_BASE_DEPTH deep)."""
    for _ in range(MAX_BASE_DEPTH):
        if "base" not in data:
            return data
        name = data["base"]
        if not isinstance(name, str) or not name:
            raise ScenarioError(f"{source}: base: must be the path of a scenario file, got {name!r}")
        path = base / name
        if not path.is_file():
            raise ScenarioError(f"{source}: base: no scenario file {str(path)!r}")
        rest = {k: v for k, v in data.items() if k != "base"}
        data, source, base = _merge(_read_toml(path), rest), str(path), path.parent
    if "base" in data:
        raise ScenarioError(f"{source}: base: more than {MAX_BASE_DEPTH} base files deep (a cycle?)")
    return data


def _check_firmware_params(params: dict[str, float], table: Table) -> None:
    """Each name in the firmware's parameter table and each value in its range, as the robot would judge them
    (float32): the firmware refuses the others, so the scenario does (the table read out of the firmware library,
    hil.native.firmware_params; only when there are params to check)."""
    if not params:
        return
    from hil import native

    try:
        defs = native.firmware_params()
    except native.NativeLibraryError as exc:
        table.fail(next(iter(params)), f"cannot check it against the firmware's parameters: {exc}")
    for name, value in params.items():
        if name not in defs:
            close = difflib.get_close_matches(name, defs, n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            table.fail(name, f"the firmware has no such parameter ({hint}it has {', '.join(sorted(defs))})")
        low, high, _ = defs[name]
        if not low <= float(np.float32(value)) <= high:
            table.fail(name, f"must be in [{low:g}, {high:g}] (the firmware's range; it refuses {value:g})")


def parse_scenario(data: dict[str, Any], source: str = "scenario", base: Path | None = None) -> Scenario:
    """Validate a parsed TOML document; ``source`` names it in messages, ``base`` resolves a relative mission path
    and a ``base`` scenario file.

    Raises ScenarioError (one line: source, field, reason).
    """
    data = _with_base(data, source, base or Path("."))
    try:
        top = Table(source, "", data, ScenarioError, "scenario")
        name = top.text("name", default=Path(source).stem or "scenario")
        description = top.data.get("description", "")
        top.used.add("description")
        if not isinstance(description, str):
            top.fail("description", "must be a string")
        duration = top.number("duration_s", positive=True)
        from_s = top.number("from_s", default=0.0, minimum=0.0)
        if from_s >= duration:
            top.fail("from_s", f"must be below duration_s ({duration:g})")
        link = top.text("link", default="serial", choices=LINK_CHOICES)
        seed_f = top.number("seed", default=1, minimum=0)
        if seed_f != int(seed_f):
            top.fail("seed", f"must be a whole number, got {seed_f!r}")
        obstacles = _obstacles(top)
        mission, mission_source, mission_data = _mission(top, base or Path("."), obstacles)
        robots = _robots(top, mission)
        target = _target(top, mission)
        world_t = top.table("world", required=False)
        world = WorldConfig(physics_dt_s=world_t.number("physics_dt_s", default=0.001, positive=True,
                                                        maximum=0.002))
        world_t.finish()
        top.used.add("sensors")
        try:
            sensors = SensorConfig.from_dict(top.data.get("sensors", {}))
        except ValueError as exc:
            top.fail("sensors", str(exc).removeprefix("sensors."))
        radio = _config(top, "radio", RadioConfig)
        can_t = top.table("can", required=False)
        can_cfg = CanConfig(
            bitrate=int(can_t.number("bitrate", default=CanConfig.bitrate, minimum=10_000, maximum=1_000_000)),
            data_bitrate=int(can_t.number("data_bitrate", default=CanConfig.data_bitrate, minimum=10_000,
                                          maximum=8_000_000)))
        can_t.finish()
        st = top.table("station", required=False)
        station = StationConfig(rate_hz=st.number("rate_hz", default=StationConfig.rate_hz, minimum=1.0,
                                                 maximum=CONTROL_RATE_HZ),
                                obstacle_rate_hz=st.number("obstacle_rate_hz", default=2.0, positive=True,
                                                           maximum=20.0))
        st.finish()
        if abs(CONTROL_RATE_HZ / station.rate_hz - round(CONTROL_RATE_HZ / station.rate_hz)) > 1e-9:
            st.fail("rate_hz", f"must divide the firmware's {CONTROL_RATE_HZ} Hz tick (e.g. 10, 20, 50)")
        fw = top.table("firmware", required=False)
        params_t = fw.table("params", required=False)
        params = {k: params_t.number(k) for k in list(params_t.data)}
        params_t.finish()
        fw.finish()
        for k in params:
            if len(k) > 16:
                params_t.fail(k, "parameter names have at most 16 characters (MAVLink param_id)")
        _check_firmware_params(params, params_t)
        faults = parse_faults(top, duration, len(robots))
        read_params_s, read_params_every_s = parse_checks(top, duration)
        top.finish()
    except MissionError as exc:
        raise ScenarioError(str(exc)) from None
    return Scenario(name=name, description=description, source=source, duration_s=duration, from_s=from_s,
                    seed=int(seed_f), mission=mission, mission_source=mission_source, robots=robots, target=target,
                    obstacles=obstacles, world=world, sensors=sensors, radio=radio, can=can_cfg, station=station,
                    firmware_params=params, mission_data=mission_data, faults=faults,
                    read_params_s=read_params_s, read_params_every_s=read_params_every_s, link=link)


def scenario_document(path: str | Path) -> tuple[dict[str, Any], Path]:
    """The TOML document of a scenario file (a path, or a name in hil/scenarios/) with the base files it names merged
    in (no ``base`` key left), and the file's path: ``parse_scenario(document, str(path), path.parent)`` is
    ``load_scenario(path)``, so a tool may change fields of the document before they are validated. Raises
    ScenarioError."""
    path = Path(path)
    if not path.exists() and (SCENARIOS_DIR / f"{path}.toml").is_file():
        path = SCENARIOS_DIR / f"{path}.toml"
    return _with_base(_read_toml(path), str(path), path.parent), path


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (a path, or a name in hil/scenarios/). Raises ScenarioError."""
    document, path = scenario_document(path)
    return parse_scenario(document, str(path), path.parent)
