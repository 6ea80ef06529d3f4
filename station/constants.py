"""Facts shared by the firmware, the station and the HIL, read at import from the protocol's two source files.

``protocol/constants.toml`` holds what the MAVLink dialect cannot (the control period, the robot model, list
capacities, which message takes which CAN priority, the HIL world's bounds, the C error codes);
``protocol/clusterspace.xml`` holds the CS_* enums (robot status bits, system and component ids, CAN priority
classes) and the messages. The firmware gets the same values from ``build/generated/c/cs_constants.h``
(protocol/tools/gen_constants.py) and from mavgen's headers, so there is nothing to keep in step by hand. An
installed package carries both files (``station/protocol/``); a checkout reads them from ``protocol/``.

Raises ``ProtocolFilesError`` at import when the files are missing or malformed (a broken installation).
"""

from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from station.validation import Table, ValidationError

__all__ = [
    "CAN_PRIORITY", "CAN_PRIORITY_CLASS", "CONTROL_PERIOD_US", "CONTROL_PERIOD_S", "CONTROL_RATE_HZ", "ERRORS",
    "FIRMWARE_MAX_SPIN_US", "HEADING_UNIT_RAD", "HIL_NATIVE", "MAX_COMMANDED_ROBOTS", "OBSTACLE_LIST_CAPACITY",
    "POSITIONING_COMPONENT_ID", "POSITIONING_SYSTEM_ID", "PROTOCOL_DIR", "ROBOT", "ROBOT_STATUS",
    "STATION_COMPONENT_ID", "STATION_RATE_HZ", "STATION_SYSTEM_ID", "STATUS_ARMED", "STATUS_ESTIMATOR_DEGRADED",
    "STATUS_FAILSAFE", "STATUS_INSIDE_COLLISION_RADIUS", "VELOCITY_UNIT_MPS", "ErrorCode", "HilNativeBounds",
    "ProtocolFilesError", "RobotModel", "can_priority", "find_protocol_dir",
]


class ProtocolFilesError(RuntimeError):
    """protocol/constants.toml or protocol/clusterspace.xml is missing or malformed."""


class _FileError(ValidationError):
    pass


@dataclass(frozen=True)
class RobotModel:
    """The robot model (a Pioneer P3-DX-like differential-drive robot) shared by the firmware and the HIL world."""

    wheel_radius_m: float
    track_width_m: float
    encoder_counts_per_wheel_rev: int
    max_wheel_speed_radps: float
    motor_time_constant_s: float
    body_radius_m: float


@dataclass(frozen=True)
class HilNativeBounds:
    """What one call of the HIL's native core (hil/native) takes at most; the C refuses more.

    ``lockstep_max_robots`` is MAX_COMMANDED_ROBOTS (the velocity broadcast's robots, clusterspace.xml); the world's
    bounds are protocol/constants.toml [hil_native]."""

    lockstep_max_robots: int
    world_max_robots: int
    world_max_bodies: int
    world_max_substeps: int
    world_max_pairs: int


@dataclass(frozen=True)
class ErrorCode:
    """One entry of the C error table: ``code`` (negative; C's CS_ERR_<name>) and what it means."""

    code: int
    meaning: str


def find_protocol_dir() -> Path:
    """The directory holding constants.toml and clusterspace.xml: the installed copy, else the checkout's protocol/."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "protocol", here.parent / "protocol"):
        if (candidate / "constants.toml").is_file() and (candidate / "clusterspace.xml").is_file():
            return candidate
    raise ProtocolFilesError(f"no protocol/constants.toml and clusterspace.xml beside {here} (a broken installation: "
                             "reinstall clusterspace)")


def _read_constants(path: Path) -> dict[str, Any]:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ProtocolFilesError(f"{path}: {exc}") from None
    top = Table(str(path), "", data, _FileError, "constants")
    timing, robot, limits, prio, native, errors = (top.table(k) for k in (
        "timing", "robot", "limits", "can_priority", "hil_native", "errors"))
    out: dict[str, Any] = {
        "control_period_us": timing.whole("control_period_us", 1, 1_000_000, "period in us"),
        "station_rate_hz": timing.whole("station_rate_hz", 1, 1000, "rate in Hz"),
        "firmware_max_spin_us": timing.whole("firmware_max_spin_us", 0, 10_000_000, "time in us"),
        "robot": RobotModel(
            wheel_radius_m=robot.number("wheel_radius_m", positive=True),
            track_width_m=robot.number("track_width_m", positive=True),
            encoder_counts_per_wheel_rev=robot.whole("encoder_counts_per_wheel_rev", 1, 1 << 30, "count"),
            max_wheel_speed_radps=robot.number("max_wheel_speed_radps", positive=True),
            motor_time_constant_s=robot.number("motor_time_constant_s", positive=True),
            body_radius_m=robot.number("body_radius_m", positive=True)),
        "obstacle_list_capacity": limits.whole("obstacle_list_capacity", 1, 255, "count"),
        "hil_native": {k: native.whole(k, 1, 1 << 30, "count") for k in (
            "world_max_robots", "world_max_bodies", "world_max_substeps", "world_max_pairs")},
        "errors": _read_errors(errors),
        "can_priority": {},
    }
    for cls in list(prio.data):
        prio.used.add(cls)
        names = prio.data[cls]
        if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
            prio.fail(cls, "must be an array of message names")
        for name in names:
            if name in out["can_priority"]:
                prio.fail(cls, f"{name} has a priority class already")
            out["can_priority"][name] = cls
    for table in (top, timing, robot, limits, native, errors):
        table.finish()
    if 1_000_000 % out["control_period_us"] or (1_000_000 // out["control_period_us"]) % out["station_rate_hz"]:
        timing.fail("station_rate_hz", "must divide the control rate, which must be a whole number of Hz")
    return out


def _read_errors(table: Table) -> dict[str, ErrorCode]:
    """[errors]: NAME = { code = -N, meaning = "..." } with N >= 2 (-1 stays unused), each code once."""
    out: dict[str, ErrorCode] = {}
    for name in list(table.data):
        if not (name.isidentifier() and name.isupper()):
            table.fail(name, "must be an upper-case C identifier (it becomes CS_ERR_<NAME>)")
        entry = table.child(table.field(name), table.data[name])
        table.used.add(name)
        code = entry.whole("code", -127, -2, "negative code")
        if code in {e.code for e in out.values()}:
            entry.fail("code", f"{code} is another error's code already")
        out[name] = ErrorCode(code, entry.text("meaning"))
        entry.finish()
    return out


def _read_enums(path: Path) -> tuple[dict[str, dict[str, int]], dict[str, str], dict[str, str]]:
    """The CS_* enums of the dialect ({enum: {entry: value}}), each message field's type ({MSG.field: type}) and
    each field's units ({MSG.field: units}, only for fields that have them)."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ProtocolFilesError(f"{path}: {exc}") from None
    enums = {e.get("name", ""): {x.get("name", ""): int(x.get("value", "0"), 0) for x in e.iter("entry")}
             for e in root.iter("enum")}
    types = {f"{m.get('name')}.{f.get('name')}": f.get("type", "") for m in root.iter("message")
             for f in m.iter("field")}
    units = {f"{m.get('name')}.{f.get('name')}": f.get("units", "") for m in root.iter("message")
             for f in m.iter("field") if f.get("units")}
    return enums, types, units


def _enum(enums: dict[str, dict[str, int]], enum: str, entry: str, path: Path) -> int:
    try:
        return enums[enum][f"{enum}_{entry}"]
    except KeyError:
        raise ProtocolFilesError(f"{path}: no {enum}_{entry} in enum {enum}") from None


def _array_length(types: dict[str, str], field: str, path: Path) -> int:
    kind = types.get(field, "")
    if not kind.endswith("]") or "[" not in kind:
        raise ProtocolFilesError(f"{path}: {field} is not an array field")
    return int(kind[kind.index("[") + 1:-1])


# SI value of one count of a fixed-point field, by its MAVLink units (the dialect's units attribute).
_FIXED_POINT_UNITS = {"mm/s": 1e-3, "cm/s": 1e-2, "cdeg": math.pi / 18000.0, "mm": 1e-3, "cm": 1e-2}


def _unit_scale(units: dict[str, str], field: str, path: Path) -> float:
    unit = units.get(field, "")
    if unit not in _FIXED_POINT_UNITS:
        raise ProtocolFilesError(f"{path}: {field} has units {unit!r}, not a fixed-point unit the code converts "
                                 f"({', '.join(_FIXED_POINT_UNITS)})")
    return _FIXED_POINT_UNITS[unit]


def _integer_bits(types: dict[str, str], field: str, path: Path) -> int:
    kind = types.get(field, "")
    bits = {"uint8_t": 8, "uint16_t": 16, "uint32_t": 32, "uint64_t": 64}.get(kind)
    if bits is None:
        raise ProtocolFilesError(f"{path}: {field} is not an unsigned integer field (got {kind!r})")
    return bits


def _checked_constants(path: Path) -> dict[str, Any]:
    try:
        return _read_constants(path)
    except ValidationError as exc:
        raise ProtocolFilesError(str(exc)) from None


PROTOCOL_DIR = find_protocol_dir()
_CONSTANTS = _checked_constants(PROTOCOL_DIR / "constants.toml")
_XML = PROTOCOL_DIR / "clusterspace.xml"
_ENUMS, _FIELD_TYPES, _FIELD_UNITS = _read_enums(_XML)

CONTROL_PERIOD_US: int = _CONSTANTS["control_period_us"]
CONTROL_PERIOD_S: float = CONTROL_PERIOD_US / 1e6
CONTROL_RATE_HZ: int = 1_000_000 // CONTROL_PERIOD_US
STATION_RATE_HZ: int = _CONSTANTS["station_rate_hz"]
ROBOT: RobotModel = _CONSTANTS["robot"]
OBSTACLE_LIST_CAPACITY: int = _CONSTANTS["obstacle_list_capacity"]
FIRMWARE_MAX_SPIN_US: int = _CONSTANTS["firmware_max_spin_us"]
ERRORS: dict[str, ErrorCode] = _CONSTANTS["errors"]
# The velocity broadcast: two elements (east, north) per robot, a mask bit per robot; robot k is system id k.
MAX_COMMANDED_ROBOTS: int = _array_length(_FIELD_TYPES, "CS_VELOCITY_BROADCAST.velocity_mmps", _XML) // 2
if MAX_COMMANDED_ROBOTS != _integer_bits(_FIELD_TYPES, "CS_VELOCITY_BROADCAST.robot_mask", _XML):
    raise ProtocolFilesError(f"{_XML}: CS_VELOCITY_BROADCAST: robot_mask must have one bit per robot of velocity_mmps")
VELOCITY_UNIT_MPS: float = _unit_scale(_FIELD_UNITS, "CS_VELOCITY_BROADCAST.velocity_mmps", _XML)
HEADING_UNIT_RAD: float = _unit_scale(_FIELD_UNITS, "CS_ROBOT_STATE.heading_cdeg", _XML)
# The lockstep table holds every robot one broadcast commands: its bound is the dialect's, not a number of its own.
HIL_NATIVE: HilNativeBounds = HilNativeBounds(lockstep_max_robots=MAX_COMMANDED_ROBOTS, **_CONSTANTS["hil_native"])

ROBOT_STATUS: dict[str, int] = {k.removeprefix("CS_ROBOT_STATUS_"): v for k, v in _ENUMS["CS_ROBOT_STATUS"].items()}
STATUS_FAILSAFE: int = _enum(_ENUMS, "CS_ROBOT_STATUS", "FAILSAFE", _XML)
STATUS_INSIDE_COLLISION_RADIUS: int = _enum(_ENUMS, "CS_ROBOT_STATUS", "INSIDE_COLLISION_RADIUS", _XML)
STATUS_ESTIMATOR_DEGRADED: int = _enum(_ENUMS, "CS_ROBOT_STATUS", "ESTIMATOR_DEGRADED", _XML)
STATUS_ARMED: int = _enum(_ENUMS, "CS_ROBOT_STATUS", "ARMED", _XML)

STATION_SYSTEM_ID: int = _enum(_ENUMS, "CS_SYSTEM_ID", "STATION", _XML)
STATION_COMPONENT_ID: int = _enum(_ENUMS, "CS_COMPONENT_ID", "STATION", _XML)
POSITIONING_SYSTEM_ID: int = _enum(_ENUMS, "CS_SYSTEM_ID", "POSITIONING", _XML)
POSITIONING_COMPONENT_ID: int = _enum(_ENUMS, "CS_COMPONENT_ID", "POSITIONING", _XML)

CAN_PRIORITY: dict[str, int] = {k.removeprefix("CS_CAN_PRIORITY_"): v for k, v in _ENUMS["CS_CAN_PRIORITY"].items()}


def _message_priorities(classes: dict[str, str], known: dict[str, int]) -> dict[str, int]:
    out = {}
    for name, cls in classes.items():
        if cls not in known:
            raise ProtocolFilesError(f"{PROTOCOL_DIR / 'constants.toml'}: can_priority.{cls}: not a CS_CAN_PRIORITY "
                                     f"class (known: {', '.join(known)})")
        out[name] = known[cls]
    return out


_MESSAGE_PRIORITY: dict[str, int] = _message_priorities(_CONSTANTS["can_priority"], CAN_PRIORITY)
CAN_PRIORITY_CLASS: dict[str, str] = dict(_CONSTANTS["can_priority"])  # message name -> class, e.g. "COMMAND"


def can_priority(message_name: str | None) -> int:
    """The CAN FD priority (CS_CAN_PRIORITY value, 0 highest) of a message by its MAVLink name; BULK for any other."""
    return _MESSAGE_PRIORITY.get(message_name or "", CAN_PRIORITY["BULK"])
