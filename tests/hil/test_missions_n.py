"""Clusters of 2 to 12 robots end to end in lockstep HIL: the robots' firmware (the firmware library in-process, one
instance per robot: tests/hil/test_firmware_lib.py holds that it is the very run of the host binaries, 10 and 12
robots included; a QEMU image per robot where the image is the point), the station runtime in the loop, the
scenarios of hil/scenarios/ shortened to 60 s (the transient: the first 30 s).

For N = 2, 4, 5, 8 and 10 on the radio and 12 on CAN FD: no collision between any bodies, no robot inside any
avoidance radius r (the target's, the obstacles' and the station's robot-robot field), ground-truth tracking within
0.05 m RMS per axis after the transient, every shape variable within 0.05 m / 0.05 rad RMS; the 8 robots sharing one
57600-baud radio stay within the link budget (at most 90 % of the channel, no byte overflowed or lost) and every
robot is commanded without a break once the start-up traffic has drained. Each report is computed once.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hil.report.record import EventKind
from hil.run.firmware import ARM_IMAGE
from hil.run.scenario import load_scenario
from hil.run.sim import RunOptions, Simulation
from station.formation import positions
from station.link.budget import link_budget

pytestmark = pytest.mark.slow  # whole missions, QEMU: left out of make test-fast

TRACKING_LIMIT_M = 0.05
SHAPE_LIMIT_M = 0.05
SHAPE_LIMIT_RAD = 0.05
SECONDS = 60.0
STARTUP_S = 5.0  # the radio scenario's start-up traffic (sessions, parameters, their answers) drains by then
RUNS: dict[str, tuple[str, int]] = {  # scenario: (link, robots)
    "escort_2": ("serial", 2),
    "escort_4": ("serial", 4),
    "patrol_5": ("serial", 5),
    "escort_8_radio": ("serial", 8),
    "escort_10": ("serial", 10),
    "escort_12_can": ("can", 12),
}


def _need(path: Path, make_target: str) -> None:
    if not path.is_file():
        pytest.fail(f"{path} is missing: build it with `make {make_target}` (make test does)")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory):
    cache: dict[str, tuple[dict[str, Any], Simulation]] = {}

    def get(name: str) -> tuple[dict[str, Any], Simulation]:
        if name not in cache:
            link, _ = RUNS[name]
            sim = Simulation(load_scenario(name), RunOptions(seed=2, link=link, firmware="lib",
                                                             out_dir=tmp_path_factory.mktemp(name),
                                                             duration_s=SECONDS))
            cache[name] = (sim.run(), sim)
        return cache[name]

    return get


def _assert_safe(report: dict[str, Any], sim: Simulation) -> None:
    assert report["collisions"] == 0, report["collision_list"]
    assert report["avoidance_violations"] == 0, report["avoidance_violation_list"]
    robot_field = sim.scenario.mission.robot_avoidance
    assert robot_field is not None and report["min_robot_distance_m"] > robot_field.collision_radius_m, (
        report["min_robot_distance_m"], report["min_robot_distance_pair"])
    assert report["min_target_distance_m"] > sim.scenario.target.avoid_radius_m
    assert report["station_pauses"] == 0 and report["link"]["rejected"] == 0, report["events"]


@pytest.mark.parametrize("name", sorted(RUNS))
def test_a_cluster_of_n_robots_never_touches_and_keeps_out_of_every_avoidance_radius(runs, name: str) -> None:
    report, sim = runs(name)
    assert report["robot_count"] == RUNS[name][1] == len(sim.scenario.robots)
    assert report["link"]["kind"] == RUNS[name][0]
    _assert_safe(report, sim)


@pytest.mark.parametrize("name", sorted(RUNS))
def test_a_cluster_of_n_robots_tracks_the_target_within_five_centimetres_and_holds_its_shape(runs, name: str) -> None:
    report, sim = runs(name)
    tr, sh = report["tracking"], report["shape"]
    assert tr["from_s"] == SECONDS / 2 and tr["rms_x_m"] <= TRACKING_LIMIT_M and tr["rms_y_m"] <= TRACKING_LIMIT_M, tr
    n = RUNS[name][1]
    assert sh["names"] == [f"p{k}" for k in range(2, n + 1)] + [f"beta{k}" for k in range(3, n + 1)]
    for var in sh["names"]:
        key, limit = (f"rms_{var}_rad", SHAPE_LIMIT_RAD) if var.startswith("beta") else (f"rms_{var}_m", SHAPE_LIMIT_M)
        assert sh[key] <= limit, (var, sh[key])
    assert sh["rms_sides_worst_m"] <= SHAPE_LIMIT_M and sh["rms_betas_worst_rad"] <= SHAPE_LIMIT_RAD
    assert report["station_final_phase"] == "tracking"


def test_every_robot_of_the_cluster_is_commanded_and_reports(runs) -> None:
    report, sim = runs("escort_10")
    status = sim.final_status
    assert status is not None and [r.robot_id for r in status.robots] == list(range(1, 11))
    assert all(r.alive and r.arm_state == "armed" and r.states_received > 5 * SECONDS for r in status.robots)
    assert len(status.commands) == 10 and report["link"]["station_sent"]["CS_VELOCITY_BROADCAST"] == 20 * SECONDS
    # Each robot drove its own way into its own place on the circle around the target: ten commands, not one shared.
    assert min(report["robot_travel_m"]) > 0.5
    mission = sim.scenario.mission
    places = positions(mission.formation, mission.thc_rad) + np.array(sim.timeline.target[-1])
    end = sim.timeline.robots[-1][:, :2]
    assert np.max(np.hypot(*(end - places).T)) < 0.15, np.round(end - places, 3)


def test_eight_robots_share_one_57600_baud_radio_within_the_link_budget(runs) -> None:
    report, sim = runs("escort_8_radio")
    link = report["link"]
    budget = link_budget(baud=57600, robots=8, rate_hz=20.0, telemetry_rate_hz=10.0, obstacle_rate_hz=2.0,
                         link_status_period_s=5.0)
    assert link["baud"] == 57600 and budget.utilization <= 0.9
    # Measured over the run (its start-up traffic included), at most the budget's figure and under 90 %.
    assert 0.8 < link["utilization"] <= budget.utilization + 0.005 and link["utilization"] <= 0.9, link
    assert link["bytes_overflow"] == 0 and link["packets_lost"] == 0 and link["bytes_corrupted"] == 0
    assert all(s["rx_streams_full"] == 0 for s in link["robot_link_status"].values())
    # Once the start-up traffic has drained every robot is commanded without a break: no watchdog stop after it.
    late = [t for t in sim.timeline.times(EventKind.ROBOT_FAILSAFE) if t > STARTUP_S]
    assert late == [], late
    received = link["station_received"]
    assert received["CS_ROBOT_STATE"] >= 8 * 10 * (SECONDS - 1)  # 10 Hz from every robot
    assert received["CS_LINK_STATUS"] <= 8 * (SECONDS / 5 + 3)  # LSTAT_PERIOD 5 after the session opening


def test_twelve_robots_on_can_fd_report_at_20_hz_on_a_lightly_loaded_bus(runs) -> None:
    report, sim = runs("escort_12_can")
    link = report["link"]
    assert link["kind"] == "can" and link["malformed"] == 0 and link["utilization"] < 0.1
    assert report["failsafe_events"] == 0
    assert link["station_received"]["CS_ROBOT_STATE"] >= 12 * 20 * (SECONDS - 1)
    assert all(s["rx_can_gaps"] == 0 for s in link["robot_link_status"].values())


def test_four_robots_with_qemu_firmware_form_a_square_around_the_target(tmp_path: Path) -> None:
    _need(ARM_IMAGE, "firmware-arm")
    sc = load_scenario("escort_4")
    # Start at the corners of the square around the target's start, then follow it for 20 s of guest time.
    shape = sc.mission.formation
    corners = positions(shape, sc.mission.thc_rad)
    sc = replace(sc, robots=tuple((float(x), float(y), 0.0) for x, y in corners), from_s=5.0)
    sim = Simulation(sc, RunOptions(seed=1, firmware="qemu", out_dir=tmp_path / "out", workdir=tmp_path / "work",
                                    duration_s=20.0, step_timeout_s=30.0))
    report = sim.run()
    assert report["firmware"] == "qemu" and report["robot_count"] == 4
    assert report["collisions"] == 0 and report["avoidance_violations"] == 0, report["events"]
    assert report["link"]["station_received"].get("COMMAND_ACK", 0) == 4  # every image armed on its session
    tr, sh = report["tracking"], report["shape"]
    assert tr["rms_x_m"] <= TRACKING_LIMIT_M and tr["rms_y_m"] <= TRACKING_LIMIT_M, tr
    assert sh["rms_sides_worst_m"] <= SHAPE_LIMIT_M and sh["rms_betas_worst_rad"] <= SHAPE_LIMIT_RAD, sh
    for robot_id in range(1, 5):
        assert "HIL lockstep on semihosting FIFOs" in (tmp_path / "work" / f"robot{robot_id}-qemu.log").read_text()
    assert math.isclose(report["sim_time_s"], 20.0)
