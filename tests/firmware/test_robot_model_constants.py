"""The firmware's robot model constants (firmware/core/robot.h) match the shared contract the HIL world uses."""

from __future__ import annotations

import re
from pathlib import Path

ROBOT_H = Path(__file__).resolve().parents[2] / "firmware" / "core" / "robot.h"

# The contract (docs of the fwcore and hil parts): Pioneer P3-DX-like robot, 100 Hz control.
CONTRACT = {
    "CS_WHEEL_RADIUS_M": 0.0975,
    "CS_TRACK_WIDTH_M": 0.33,
    "CS_ENCODER_COUNTS_PER_WHEEL_REV": 19150.0,
    "CS_MAX_WHEEL_SPEED_RADPS": 12.0,
    "CS_ROBOT_BODY_RADIUS_M": 0.25,
    "CS_CONTROL_RATE_HZ": 100.0,
}

DEFINE_RE = re.compile(r"^#define\s+(CS_[A-Z0-9_]+)\s+([0-9.]+)[fu]?\s*$", re.MULTILINE)


def firmware_constants() -> dict[str, float]:
    return {name: float(value) for name, value in DEFINE_RE.findall(ROBOT_H.read_text())}


def test_firmware_robot_model_constants_match_the_shared_contract() -> None:
    found = firmware_constants()
    for name, expected in CONTRACT.items():
        assert name in found, f"{name} missing from {ROBOT_H}"
        assert found[name] == expected, f"{name} = {found[name]}, contract says {expected}"
