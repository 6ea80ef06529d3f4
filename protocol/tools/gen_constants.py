"""Generate build/generated/c/cs_constants.h: the shared facts of protocol/constants.toml and clusterspace.xml as C.

    python protocol/tools/gen_constants.py --out build/generated/c/cs_constants.h

The values come from station.constants, which reads the same two files, so the firmware and the Python side cannot
differ. The macro names are the firmware's (robot.h, avoidance.h, canfd_stream.h and scheduler.h use them); the
CS_* enums themselves reach C through mavgen's headers (cs_mavlink.h), so only the CAN priority classes, which the
transport layer needs without the dialect, are repeated here under the CS_CANFD_PRIO_ names. The message table of
[can_priority] is an X macro over message names, which the link expands into MAVLINK_MSG_ID_* cases; [errors] gives
the CS_ERR_* codes every C function returns (firmware/core/cs_common.h includes this header).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from station import constants as c


def _float(value: float) -> str:
    text = repr(float(value))
    return text + "f" if "e" in text or "." in text else text + ".0f"


def header() -> str:
    r = c.ROBOT
    lines = [
        "/// clusterspace: facts shared by the firmware, the station and the HIL. GENERATED at build time from",
        "/// protocol/constants.toml and protocol/clusterspace.xml by protocol/tools/gen_constants.py: do not edit.",
        "#ifndef CS_CONSTANTS_H",
        "#define CS_CONSTANTS_H",
        "",
        "/* [timing] */",
        f"#define CS_CONTROL_PERIOD_US {c.CONTROL_PERIOD_US}u  ///< One control tick, microseconds.",
        f"#define CS_CONTROL_RATE_HZ {c.CONTROL_RATE_HZ}u  ///< Control ticks per second.",
        f"#define CS_STATION_RATE_HZ {c.STATION_RATE_HZ}u  ///< The station's default control rate, Hz.",
        f"#define CS_FIRMWARE_MAX_SPIN_US {c.FIRMWARE_MAX_SPIN_US}u  ///< The most a host firmware polls for a "
        "lockstep step.",
        "",
        "/* [robot]: the robot model */",
        f"#define CS_WHEEL_RADIUS_M {_float(r.wheel_radius_m)}",
        f"#define CS_TRACK_WIDTH_M {_float(r.track_width_m)}",
        f"#define CS_ENCODER_COUNTS_PER_WHEEL_REV {_float(r.encoder_counts_per_wheel_rev)}",
        f"#define CS_MAX_WHEEL_SPEED_RADPS {_float(r.max_wheel_speed_radps)}",
        f"#define CS_MOTOR_TIME_CONSTANT_S {_float(r.motor_time_constant_s)}",
        f"#define CS_ROBOT_BODY_RADIUS_M {_float(r.body_radius_m)}",
        "",
        "/* [limits] and clusterspace.xml */",
        f"#define CS_OBSTACLE_LIST_CAPACITY {c.OBSTACLE_LIST_CAPACITY}u  ///< CS_OBSTACLE entries a robot keeps.",
        f"#define CS_MAX_COMMANDED_ROBOTS {c.MAX_COMMANDED_ROBOTS}u  ///< Robots (system ids 1..) one "
        "CS_VELOCITY_BROADCAST carries.",
        f"#define CS_VELOCITY_UNIT_MPS {_float(c.VELOCITY_UNIT_MPS)}  ///< m/s per count of "
        "CS_VELOCITY_BROADCAST.velocity_mmps.",
        f"#define CS_HEADING_UNIT_RAD {_float(c.HEADING_UNIT_RAD)}  ///< rad per count of CS_ROBOT_STATE.heading_cdeg.",
        "",
        "/* CAN FD priority classes: enum CS_CAN_PRIORITY of clusterspace.xml (lower wins arbitration) */",
    ]
    lines += [f"#define CS_CANFD_PRIO_{name} {value}u" for name, value in c.CAN_PRIORITY.items()]
    lines += [
        "",
        "/* [can_priority]: X(MESSAGE, CLASS) for each message with a class of its own (MAVLINK_MSG_ID_<MESSAGE>,",
        "   CS_CANFD_PRIO_<CLASS>); every other message is BULK. */",
    ]
    entries = [f"X({name}, {cls})" for name, cls in c.CAN_PRIORITY_CLASS.items()]
    lines += [" \\\n    ".join(["#define CS_CAN_PRIORITY_TABLE(X)", *entries])]
    lines += [
        "",
        "/* [hil_native]: what one call of the HIL's native core takes at most (int, as its arguments); the lockstep",
        "   table holds CS_MAX_COMMANDED_ROBOTS links */",
    ]
    lines += [f"#define CS_HIL_{name.upper()} {value}" for name, value in vars(c.HIL_NATIVE).items()]
    lines += [
        "",
        "/* [errors]: the one table of error codes (cs_common.h states the rule; -1 is left unused) */",
    ]
    lines += [f"#define CS_ERR_{name} ({e.code})  ///< {e.meaning}" for name, e in c.ERRORS.items()]
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gen_constants.py", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="the header to write")
    args = parser.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(header(), encoding="ascii")
    return 0


if __name__ == "__main__":
    sys.exit(main())
