"""The shared facts have one source (protocol/constants.toml and the CS_* enums of protocol/clusterspace.xml): the
firmware's compiled view, the generated pymavlink dialect, the HIL and the station all hold the values read from it,
and on the bus the firmware and the station send every message at the CAN priority the table gives it."""

from __future__ import annotations

import subprocess
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hil.links.lockstep import HIL_COMPONENT_ID, HIL_ERR_PROTOCOL, HIL_ERR_TIMEOUT, HIL_SYSTEM_ID
from hil.links.lockstep import MAX_ROBOTS as LOCKSTEP_MAX_ROBOTS
from hil.model.world import RobotParams
from hil.run.firmware import MAX_SPIN_US
from hil.run.scenario import load_scenario
from hil.run.sim import TICK_US, RunOptions, Simulation
from station import constants as c
from station.link.can_stream import priority_for
from station.link.codec import dialect

REPO = Path(__file__).resolve().parents[2]
GENERATED_C = REPO / "build" / "generated" / "c"
PROBE = r"""
#include <stdio.h>
#include "avoidance.h"
#include "canfd_stream.h"
#include "cs_mavlink.h"
#include "link.h"
#include "robot.h"
#include "scheduler.h"
#define PRINT_ERROR(name) printf("err_" #name " %d\n", CS_ERR_##name);
#define PRINT_PRIORITY(message, priority_class) \
    printf("msgprio_" #message " %u\n", (unsigned)CS_CANFD_PRIO_##priority_class);
int main(void) {
    printf("wheel_radius_m %.17g\n", (double)CS_WHEEL_RADIUS_M);
    printf("track_width_m %.17g\n", (double)CS_TRACK_WIDTH_M);
    printf("encoder_counts_per_wheel_rev %.17g\n", (double)CS_ENCODER_COUNTS_PER_WHEEL_REV);
    printf("max_wheel_speed_radps %.17g\n", (double)CS_MAX_WHEEL_SPEED_RADPS);
    printf("body_radius_m %.17g\n", (double)CS_ROBOT_BODY_RADIUS_M);
    printf("control_rate_hz %u\n", (unsigned)CS_CONTROL_RATE_HZ);
    printf("scheduler_base_hz %u\n", (unsigned)CS_SCHEDULER_BASE_HZ);
    printf("control_period_us %u\n", (unsigned)CS_CONTROL_PERIOD_US);
    printf("obstacles %u\n", (unsigned)CS_AVOIDANCE_MAX_OBSTACLES);
    printf("prio_hil %u\nprio_command %u\nprio_telemetry %u\nprio_bulk %u\n", (unsigned)CS_CANFD_PRIO_HIL,
           (unsigned)CS_CANFD_PRIO_COMMAND, (unsigned)CS_CANFD_PRIO_TELEMETRY, (unsigned)CS_CANFD_PRIO_BULK);
    printf("station %u\npositioning %u\n", (unsigned)CS_SYSTEM_ID_STATION, (unsigned)CS_SYSTEM_ID_POSITIONING);
    printf("failsafe %u\narmed %u\n", (unsigned)CS_ROBOT_STATUS_FAILSAFE, (unsigned)CS_ROBOT_STATUS_ARMED);
    printf("max_robot_id %u\nmax_spin_us %u\n", (unsigned)CS_LINK_MAX_ROBOT_ID, (unsigned)CS_FIRMWARE_MAX_SPIN_US);
    printf("broadcast_elements %u\n", (unsigned)MAVLINK_MSG_CS_VELOCITY_BROADCAST_FIELD_VELOCITY_MMPS_LEN);
    printf("velocity_unit_mps %.17g\nheading_unit_rad %.17g\n", (double)CS_VELOCITY_UNIT_MPS,
           (double)CS_HEADING_UNIT_RAD);
    printf("lockstep_max_robots %d\nworld_max_robots %d\nworld_max_bodies %d\n", CS_HIL_LOCKSTEP_MAX_ROBOTS,
           CS_HIL_WORLD_MAX_ROBOTS, CS_HIL_WORLD_MAX_BODIES);
    printf("world_max_substeps %d\nworld_max_pairs %d\n", CS_HIL_WORLD_MAX_SUBSTEPS, CS_HIL_WORLD_MAX_PAIRS);
    ERRORS(PRINT_ERROR)
    CS_CAN_PRIORITY_TABLE(PRINT_PRIORITY)
    return 0;
}
"""


def _firmware_view(tmp_path: Path) -> dict[str, float]:
    if not (GENERATED_C / "cs_constants.h").is_file():
        pytest.fail("build/generated/c/cs_constants.h is missing: run `make protocol-generate` (make test does)")
    src = tmp_path / "probe.c"
    errors = " ".join(f"X({name})" for name in c.ERRORS)  # every code of the table, by its C name
    src.write_text(f"#define ERRORS(X) {errors}\n" + PROBE)
    exe = tmp_path / "probe"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-Ifirmware/core", "-Ifirmware/hal", f"-I{GENERATED_C}",
                    str(src), "-o", str(exe)], cwd=REPO, check=True, capture_output=True, timeout=120)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True, timeout=30).stdout
    return {name: float(value) for name, value in (line.split() for line in out.splitlines())}


def test_the_compiled_firmware_sees_the_values_of_the_protocol_files(tmp_path: Path) -> None:
    fw = _firmware_view(tmp_path)
    toml = tomllib.loads((REPO / "protocol" / "constants.toml").read_text())
    for name, value in toml["robot"].items():
        if name != "motor_time_constant_s":  # the firmware does not model its motors
            assert fw[name] == float(np.float32(value)), name
    assert fw["control_period_us"] == toml["timing"]["control_period_us"] == c.CONTROL_PERIOD_US == TICK_US
    assert fw["control_rate_hz"] == fw["scheduler_base_hz"] == c.CONTROL_RATE_HZ == 100
    assert fw["obstacles"] == c.OBSTACLE_LIST_CAPACITY == toml["limits"]["obstacle_list_capacity"]
    assert [fw[f"prio_{k}"] for k in ("hil", "command", "telemetry", "bulk")] == [1, 2, 4, 6]
    assert (fw["station"], fw["positioning"]) == (c.STATION_SYSTEM_ID, c.POSITIONING_SYSTEM_ID) == (255, 250)
    assert (fw["failsafe"], fw["armed"]) == (c.STATUS_FAILSAFE, c.STATUS_ARMED)
    assert fw["max_robot_id"] == c.MAX_COMMANDED_ROBOTS == fw["broadcast_elements"] / 2 == 32
    assert fw["velocity_unit_mps"] == float(np.float32(c.VELOCITY_UNIT_MPS)) == float(np.float32(0.001))
    assert fw["heading_unit_rad"] == float(np.float32(c.HEADING_UNIT_RAD)) == float(np.float32(np.pi / 18000))
    assert fw["max_spin_us"] == c.FIRMWARE_MAX_SPIN_US == toml["timing"]["firmware_max_spin_us"] == MAX_SPIN_US
    # The world's bounds are the table's; the lockstep table holds every robot one broadcast commands.
    assert {k: fw[k] for k in toml["hil_native"]} == toml["hil_native"]
    assert {k: fw[k] for k in vars(c.HIL_NATIVE)} == vars(c.HIL_NATIVE) == {
        **toml["hil_native"], "lockstep_max_robots": c.MAX_COMMANDED_ROBOTS}
    assert "lockstep_max_robots" not in toml["hil_native"]  # one source: the dialect
    assert {name: fw[f"err_{name}"] for name in c.ERRORS} == {k: v["code"] for k, v in toml["errors"].items()}
    assert -1 not in {e.code for e in c.ERRORS.values()}  # everyone's generic error stays unused
    table = {name: fw[f"msgprio_{name}"] for name in c.CAN_PRIORITY_CLASS}
    assert table == {name: c.can_priority(name) for names in toml["can_priority"].values() for name in names}


def test_python_sides_read_the_same_values() -> None:
    d = dialect()
    assert c.ROBOT_STATUS == {k.removeprefix("CS_ROBOT_STATUS_"): v for k, v in vars(d).items()
                              if k.startswith("CS_ROBOT_STATUS_") and k != "CS_ROBOT_STATUS_ENUM_END"}
    assert c.CAN_PRIORITY == {"HIL": d.CS_CAN_PRIORITY_HIL, "COMMAND": d.CS_CAN_PRIORITY_COMMAND,
                              "TELEMETRY": d.CS_CAN_PRIORITY_TELEMETRY, "BULK": d.CS_CAN_PRIORITY_BULK}
    assert (c.STATION_SYSTEM_ID, c.STATION_COMPONENT_ID) == (d.CS_SYSTEM_ID_STATION, d.MAV_COMP_ID_MISSIONPLANNER)
    assert (HIL_SYSTEM_ID, HIL_COMPONENT_ID) == (d.CS_SYSTEM_ID_POSITIONING, d.CS_COMPONENT_ID_POSITIONING)
    assert LOCKSTEP_MAX_ROBOTS == c.HIL_NATIVE.lockstep_max_robots == c.MAX_COMMANDED_ROBOTS
    assert (HIL_ERR_TIMEOUT, HIL_ERR_PROTOCOL) == (c.ERRORS["TIMEOUT"].code, c.ERRORS["PROTOCOL"].code)
    assert 2 * c.MAX_COMMANDED_ROBOTS == len(d.MAVLink_cs_velocity_broadcast_message(0, 0, 0, [0] * 64).velocity_mmps)
    model = RobotParams()
    assert (model.wheel_radius_m, model.track_width_m, model.encoder_counts_per_wheel_rev,
            model.max_wheel_speed_radps, model.motor_time_constant_s, model.body_radius_m) == (
        c.ROBOT.wheel_radius_m, c.ROBOT.track_width_m, c.ROBOT.encoder_counts_per_wheel_rev,
        c.ROBOT.max_wheel_speed_radps, c.ROBOT.motor_time_constant_s, c.ROBOT.body_radius_m)
    table = {"CS_HIL_SENSORS": 1, "CS_HIL_ACTUATORS": 1, "CS_VELOCITY_BROADCAST": 2, "COMMAND_LONG": 2,
             "CS_ROBOT_STATE": 4,
             "CS_OBSTACLE": 4, "COMMAND_ACK": 6, "HEARTBEAT": 6, "PARAM_VALUE": 6, "PARAM_SET": 6, "CS_TARGET_FIX": 6}
    for name, prio in table.items():
        assert priority_for(getattr(d, f"MAVLINK_MSG_ID_{name}")) == prio == c.can_priority(name), name
    assert priority_for(None) == priority_for(123456) == c.CAN_PRIORITY["BULK"]


def _frames_by_message(can_log: Path) -> dict[tuple[int, str], set[int]]:
    """(source node, message name) -> the priorities of the start frames that carried it, from a candump -L log."""
    d = dialect()
    out: dict[tuple[int, str], set[int]] = {}
    for line in can_log.read_text().splitlines():
        ident, body = line.split()[2].split("##")
        can_id, data = int(ident, 16), bytes.fromhex(body[1:])
        if not can_id & (1 << 23) or data[0] != 0xFD:
            continue  # a continuation frame, or not a MAVLink 2 packet start
        msgid = int.from_bytes(data[7:10], "little")
        out.setdefault(((can_id >> 8) & 0xFF, d.mavlink_map[msgid].msgname), set()).add((can_id >> 26) & 0x7)
    return out


def test_firmware_and_station_send_each_message_at_its_priority_on_the_bus(tmp_path: Path) -> None:
    scenario = replace(load_scenario("fig6_escort"), firmware_params={"TELEM_HZ": 10.0})  # a PARAM_SET to answer
    # The firmware library in-process: its core is the binaries' (tests/hil/test_firmware_lib.py).
    Simulation(scenario, RunOptions(seed=1, link="can", firmware="lib", out_dir=tmp_path, duration_s=3.0)).run()
    seen = _frames_by_message(tmp_path / "can.log")
    robots = {name for node, name in seen if node in (1, 2, 3)}
    station = {name for node, name in seen if node == c.STATION_SYSTEM_ID}
    assert {"CS_ROBOT_STATE", "CS_LINK_STATUS", "HEARTBEAT", "COMMAND_ACK", "PARAM_VALUE"} <= robots, robots
    # The station arms with CS_SESSION_OPEN (a COMMAND_LONG arm quotes no boot nonce and is refused).
    assert {"CS_VELOCITY_BROADCAST", "CS_OBSTACLE", "CS_SESSION_OPEN", "HEARTBEAT", "PARAM_SET"} <= station, station
    for (node, name), priorities in seen.items():
        assert priorities == {c.can_priority(name)}, (node, name, priorities)


def test_the_error_table_refuses_minus_one_and_a_code_given_twice(tmp_path: Path) -> None:
    text = (REPO / "protocol" / "constants.toml").read_text()
    path = tmp_path / "constants.toml"
    for bad, reason in ((text.replace("code = -3,", "code = -1,"), r"errors\.CAPACITY\.code: must be in \[-127, -2\]"),
                        (text.replace("code = -3,", "code = -2,"), r"errors\.CAPACITY\.code: -2 is another error's")):
        path.write_text(bad)
        with pytest.raises(c.ProtocolFilesError, match=reason):
            c._checked_constants(path)


def test_the_world_moves_as_the_firmwares_robot_model_counts_it() -> None:
    """Odometry with the shared robot model (what the firmware compiles: wheel radius, track width, counts per
    revolution, the wheel speed at duty 1) over the world's encoder counts follows the world's true motion, and the
    wheels settle at duty x MAX_WHEEL_SPEED_RADPS: a world whose robot differs from the firmware's drifts from it."""
    from hil.model.world import World

    model = c.ROBOT
    world = World(np.array([[0.0, 0.0, 0.3]]))
    world.set_duties(np.array([[0.35, 0.55]]))
    pose = np.array([0.0, 0.0, 0.3])
    counts = world.encoder_counts()[0].astype(float)
    metres_per_count = 2.0 * np.pi * model.wheel_radius_m / model.encoder_counts_per_wheel_rev
    for _ in range(300):  # 3 s in firmware ticks: a curve of about 1.5 m, turning by about 2 rad
        world.step(c.CONTROL_PERIOD_S)
        now = world.encoder_counts()[0].astype(float)
        left, right = (now - counts) * metres_per_count
        counts = now
        ds, dth = (left + right) / 2.0, (right - left) / model.track_width_m
        pose += [ds * np.cos(pose[2] + dth / 2.0), ds * np.sin(pose[2] + dth / 2.0), dth]
    true = world.poses()[0]
    assert np.hypot(*(true[:2] - pose[:2])) < 0.002 and abs(true[2] - pose[2]) < 0.002, (true, pose)
    assert np.allclose(world.wheel_speeds_radps()[0], [0.35 * model.max_wheel_speed_radps,
                                                        0.55 * model.max_wheel_speed_radps], rtol=1e-6)
