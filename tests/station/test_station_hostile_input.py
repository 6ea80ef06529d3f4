"""The station's side of bad input, as the robot's is tested: NaN, the infinities and out-of-range values in every
field of every message the station reads (CS_ROBOT_STATE, CS_LINK_STATUS, CS_TARGET_FIX, COMMAND_ACK, PARAM_VALUE,
HEARTBEAT), each sent once, correctly signed, over real MAVLink into a flying station (StationRuntime against the
in-process robots of sim_robots.py): refused and counted, and nothing moves (every command the station sends, its
target estimate and the robots' poses are those of the same run without the bad message)."""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pytest

from station.constants import STATION_SYSTEM_ID, STATUS_ARMED
from station.fleet import RobotTrack
from station.inbound import FIELD_RULES, problem
from station.link.codec import Parser, dialect
from station.params import ParamDownload
from tests.station.sim_robots import DT_S, Run

INJECT_AT_S = 5.0  # the robots are armed and the cluster is forming around the target by then
END_S = 6.5
ROBOT = 2  # the robot whose link sends the bad message (the fixes come from the positioning system's link)
_PACK = {"float": "<f", "double": "<d", "uint8_t": "<B", "int8_t": "<b", "uint16_t": "<H", "int16_t": "<h",
         "uint32_t": "<I", "int32_t": "<i", "uint64_t": "<Q", "int64_t": "<q"}


def _fits(field_type: str, value: Any) -> bool:
    fmt = _PACK.get(field_type)
    if fmt is None:
        return True  # char arrays
    try:
        struct.pack(fmt, value)
    except (struct.error, OverflowError):
        return False
    return True


def _good(kind: str, run: Run) -> dict[str, Any]:
    """A message of this kind that the station would take, from robot ROBOT (or the positioning system) now."""
    d = dialect()
    t_us = int(run.clock.now_s() * 1e6)
    robot = run.bed.robots[ROBOT - 1]
    if kind == "CS_ROBOT_STATE":
        x, y, th = (float(v) for v in robot.pose)
        return dict(x_m=x, y_m=y, heading_cdeg=round(math.degrees(math.remainder(th, 2 * math.pi)) * 100),
                    status=STATUS_ARMED, cmd_seq=1)
    if kind == "CS_LINK_STATUS":
        return dict(time_us=t_us, session_time_us=0, boot_nonce=robot.boot_nonce,
                    **dict.fromkeys(("rx_crc_errors", "rx_unsigned", "rx_bad_signature", "rx_replayed", "rx_stale",
                                     "rx_old_session", "rx_unknown_msgid", "rx_bad_flags", "rx_bad_length",
                                     "rx_can_gaps", "rx_streams_full", "fixes_rejected"), 0), cpu_load=100)
    if kind == "CS_TARGET_FIX":
        x, y = run.target(run.clock.now_s())
        return dict(time_us=t_us, x_m=float(x), y_m=float(y), valid=1, quality=100)
    if kind == "COMMAND_ACK":
        return dict(command=d.MAV_CMD_COMPONENT_ARM_DISARM, result=d.MAV_RESULT_ACCEPTED, progress=0,
                    result_param2=0, target_system=STATION_SYSTEM_ID, target_component=0)
    if kind == "PARAM_VALUE":
        return _param_value()
    assert kind == "HEARTBEAT"
    return dict(type=d.MAV_TYPE_GROUND_ROVER, autopilot=d.MAV_AUTOPILOT_GENERIC, base_mode=0, custom_mode=0,
                system_status=d.MAV_STATE_ACTIVE, mavlink_version=3)


def _param_value() -> dict[str, Any]:
    return dict(param_id=b"WD_TIMEOUT", param_value=0.5, param_type=dialect().MAV_PARAM_TYPE_REAL32, param_count=24,
                param_index=3)


def _message(kind: str, fields: dict[str, Any]) -> Any:
    cls = getattr(dialect(), f"MAVLink_{kind.lower()}_message")
    return cls(**fields)


def _cases() -> list[tuple[str, str, Any]]:
    cases = []
    for kind, rules in FIELD_RULES.items():
        cls = getattr(dialect(), f"MAVLink_{kind.lower()}_message")
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        for field, rule in rules.items():
            cases += [(kind, field, v) for v in rule.bad() if _fits(types[field], v)]
    # Two fields together: a lost fix with a quality, an index past the table's count.
    cases += [("CS_TARGET_FIX", "quality+valid", {"valid": 0, "quality": 50}),
              ("PARAM_VALUE", "param_index+param_count", {"param_index": 24, "param_count": 24})]
    return cases


CASES = _cases()


def test_every_field_of_every_message_the_station_reads_has_a_rule() -> None:
    d = dialect()
    for kind, rules in FIELD_RULES.items():
        assert list(rules) == getattr(d, f"MAVLink_{kind.lower()}_message").fieldnames, kind
        for field, rule in rules.items():
            assert rule.kind != "any" or rule.why, (kind, field)  # a field without a bound says why
    tested = {(kind, field) for kind, field, _ in CASES}
    bounded = {(kind, field) for kind, rules in FIELD_RULES.items() for field, rule in rules.items()
               if rule.kind != "any"}
    assert bounded <= tested  # every bounded field gets at least one bad value below


def _trace(run: Run, inject: tuple[str, str, Any] | None) -> list[tuple[Any, ...]]:
    """What the station does each cycle until END_S: commands, target estimate, phase; the bad message (if any) is
    sent once at INJECT_AT_S, after the robots' and the positioning system's regular messages of that step."""
    trace = []
    for _ in range(int(round(END_S / DT_S))):
        run.clock.advance(DT_S)
        t = run.clock.now_s()
        fix = run.target(t) + run.rng.normal(0.0, 0.05, 2) if run.k % 2 == 0 else None
        run.k += 1
        run.bed.step(t, DT_S, fix)
        if inject is not None and abs(t - INJECT_AT_S) < DT_S / 2:
            kind, field, value = inject
            fields = _good(kind, run)
            fields.update(value if isinstance(value, dict) else {field: value})
            link = run.bed.positioning if kind == "CS_TARGET_FIX" else run.bed.robots[ROBOT - 1].link
            link.send(_message(kind, fields))
        status = run.runtime.cycle()
        trace.append((status.commands, status.target_valid, status.target_position, status.phase,
                      tuple(r.pose for r in status.robots), tuple(r.arm_state for r in status.robots)))
    return trace


@pytest.fixture(scope="module")
def clean() -> list[tuple[Any, ...]]:
    run = Run("escort")
    try:
        trace = _trace(run, None)
        status = run.runtime.status()
        assert status.phase in ("forming", "tracking") and all(r.arm_state == "armed" for r in status.robots)
        assert not any(r.refused for r in status.robots) and "invalid" not in status.fixes_rejected
        return trace
    finally:
        run.close()


@pytest.mark.parametrize(("kind", "field", "value"), CASES, ids=[f"{k}.{f}={v!r}" for k, f, v in CASES])
def test_a_bad_value_is_refused_counted_and_moves_nothing(clean, kind: str, field: str, value: Any) -> None:
    run = Run("escort")
    try:
        trace = _trace(run, (kind, field, value))
        status = run.runtime.status()
    finally:
        run.close()
    assert trace == clean  # nothing the station commands, estimates or believes changed
    if kind == "CS_TARGET_FIX":
        assert status.fixes_rejected.get("invalid") == 1, status.fixes_rejected
    else:  # a PARAM_VALUE too (the runtime has no use for good ones; ParamDownload judges them, below)
        robot = status.robots[ROBOT - 1]
        assert robot.refused == {kind: 1}, robot.refused
        assert (robot.invalid_states == 1) == (kind == "CS_ROBOT_STATE")
        said = [text for _, text in run.messages if text.startswith(f"robot {ROBOT}: refused its {kind}")]
        name = field.split("+")[0]
        assert len(said) == 1 and f"{kind}.{name}" in said[0], run.messages[-5:]


def _decoded(kind: str, fields: dict[str, Any], src: int) -> Any:
    """The message as the station's parser decodes it from real bytes (unsigned: the Parser does not judge that)."""
    mav = dialect().MAVLink(None, srcSystem=src, srcComponent=1)
    raw = _message(kind, fields).pack(mav)
    (msg,) = Parser().feed(raw)
    return msg


@pytest.mark.parametrize(("field", "value"), [(f, v) for k, f, v in CASES if k == "PARAM_VALUE"])
def test_the_parameter_download_refuses_and_counts_a_bad_param_value(field: str, value: Any) -> None:
    download = ParamDownload(ROBOT)
    good = _param_value()
    assert download.take(_decoded("PARAM_VALUE", good, ROBOT), 0.0) and download.values == {"WD_TIMEOUT": 0.5}
    bad = dict(good, param_id=b"CMD_MAX_AGE", param_index=4)
    bad.update(value if isinstance(value, dict) else {field: value})
    assert download.take(_decoded("PARAM_VALUE", bad, ROBOT), 0.1)
    assert download.refused == 1 and download.values == {"WD_TIMEOUT": 0.5} and download.missing == [
        i for i in range(24) if i != 3]


def test_a_parameter_table_that_changes_its_size_is_refused() -> None:
    download = ParamDownload(ROBOT)
    good = _param_value()
    assert download.take(_decoded("PARAM_VALUE", good, ROBOT), 0.0)
    assert download.take(_decoded("PARAM_VALUE", dict(good, param_count=30, param_index=25), ROBOT), 0.1)
    assert download.refused == 1 and download.count == 24


def test_robot_track_refuses_a_state_whose_pose_is_not_finite_on_its_own() -> None:
    """RobotTrack is pure bookkeeping and usable without the runtime: it keeps its own finite check."""
    track = RobotTrack(1)
    d = dialect()
    for bad in ({"x_m": math.nan}, {"y_m": math.inf}, {"heading_cdeg": -32768}):
        fields = dict(x_m=0.0, y_m=0.0, heading_cdeg=0, status=0, cmd_seq=0)
        fields.update(bad)
        assert not track.update_state(1.0, d.MAVLink_cs_robot_state_message(**fields))
    assert track.invalid_states == 3 and track.pose is None and track.last_rx_s is None


def test_an_ack_for_another_ground_station_does_not_count_as_the_robots_answer() -> None:
    """A robot answers whoever sent the command: an arm refusal meant for a monitoring station (system 253) must
    not mark the robot refused at the station."""
    run = Run("escort")
    try:
        for _ in range(int(round(0.5 / DT_S))):
            run.step()  # robots heard and armed
        d = dialect()
        link = run.bed.robots[ROBOT - 1].link
        link.send(d.MAVLink_command_ack_message(d.MAV_CMD_COMPONENT_ARM_DISARM, d.MAV_RESULT_DENIED, 0, 0, 253, 0))
        statuses = run.until(1.5)
    finally:
        run.close()
    assert statuses[-1].robots[ROBOT - 1].arm_state == "armed"
    assert not any("refused to arm" in text for _, text in run.messages)


def test_problem_names_the_field_and_accepts_what_the_firmware_sends() -> None:
    d = dialect()
    good = d.MAVLink_cs_robot_state_message(0.5, -0.5, 18000, STATUS_ARMED, 7)
    assert problem(good) is None
    assert problem(d.MAVLink_cs_robot_state_message(0.5, -0.5, 18001, 0, 7)) \
        == "CS_ROBOT_STATE.heading_cdeg: 18001 is not in [-18000, 18000]"
    lost = d.MAVLink_cs_target_fix_message(1, math.nan, math.nan, 0, 0)
    assert problem(lost) is None  # a lost fix carries no position
    assert np.isnan(lost.x_m)
