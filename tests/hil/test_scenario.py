"""Scenario files: every shipped scenario loads (clusters of 2 to 12 robots too); a bad field is refused with one
line naming it."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from hil.run.scenario import SCENARIOS_DIR, ScenarioError, load_scenario, parse_scenario

SHIPPED = sorted(p.stem for p in SCENARIOS_DIR.glob("*.toml"))
REPO = Path(__file__).resolve().parents[2]


def _base() -> dict:
    return tomllib.loads((SCENARIOS_DIR / "fig6_escort.toml").read_text())


N_ROBOT_SCENARIOS = {"escort_2": 2, "escort_4": 4, "patrol_5": 5, "escort_6": 6, "obstacle_6": 6,
                     "escort_8_radio": 8, "escort_10": 10, "escort_12_can": 12}


def test_all_paper_scenarios_and_the_n_robot_ones_are_shipped() -> None:
    assert set(SHIPPED) >= {"fig3_obstacle", "fig4_obstacle_split", "fig6_escort", "fig7_patrol",
                            "fig8_escort_obstacle", "oriented_escort", "entrapment"} | set(N_ROBOT_SCENARIOS)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_loads_with_mission_and_consistent_radii(name: str) -> None:
    sc = load_scenario(SCENARIOS_DIR / f"{name}.toml")
    robots = N_ROBOT_SCENARIOS.get(name, 3)
    assert sc.name == name and len(sc.robots) == sc.mission.robot_count == robots and 0 <= sc.from_s < sc.duration_s
    assert sc.link == ("can" if name.endswith("_can") else "serial")
    # The world's target radii are the ones the station sends to the robots.
    assert sc.target.avoid_radius_m == sc.mission.target_avoidance.collision_radius_m
    assert sc.target.detect_radius_m == sc.mission.target_avoidance.influence_radius_m
    # Every world obstacle is on the station's map with the same radii.
    for ob in sc.obstacles:
        assert any(m.x_m == ob.x_m and m.y_m == ob.y_m and m.collision_radius_m == ob.avoid_radius_m
                   and m.influence_radius_m == ob.detect_radius_m for m in sc.mission.obstacles)


def test_robots_start_places_n_robots_counter_clockwise_on_a_circle() -> None:
    sc = load_scenario("escort_10")
    start = sc.robots
    assert len(start) == 10
    for k, (x, y, heading) in enumerate(start):
        assert math.isclose(math.hypot(x, y), 4.0) and heading == 0.0
        bearing = math.atan2(x, y)  # clockwise from north, as thc
        assert math.isclose(math.remainder(bearing - (math.radians(15.0) - 2 * math.pi * k / 10), 2 * math.pi), 0.0,
                            abs_tol=1e-9)


@pytest.mark.parametrize(("change", "field", "reason"), [
    (lambda d: d.update(mission="escort_4"), "robots", "has 4 robots"),
    (lambda d: d.update(robots_start={"radius_m": 0.2}), "robots_start", "not both"),
    (lambda d: (d.pop("robots"), d.update(robots_start={"radius_m": 0.2})), "robots_start", "start overlapping"),
    (lambda d: (d.pop("robots"), d.update(robots_start={"radius_m": -1.0})), "robots_start.radius_m", "> 0"),
    (lambda d: (d.pop("robots"), d.update(robots_start={"radius_m": 2.0, "spin": 1})), "robots_start.spin", ""),
    (lambda d: d.update(link="wifi"), "link", ""),
])
def test_a_robot_count_or_start_that_does_not_fit_the_mission_is_refused(change, field: str, reason: str) -> None:
    data = _base()
    change(data)
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, "bad.toml", SCENARIOS_DIR)
    text = str(err.value)
    assert "\n" not in text and field in text and reason in text, text


def test_scenario_name_resolves_in_the_scenarios_directory() -> None:
    assert load_scenario("fig6_escort").name == "fig6_escort"


def test_mission_changes_are_merged_into_the_referenced_mission() -> None:
    sc = load_scenario("fig4_obstacle_split")
    assert math.isclose(sc.mission.thc_rad, math.radians(120.0))
    assert sc.mission.gains["xc"].kp == load_scenario("fig6_escort").mission.gains["xc"].kp


@pytest.mark.parametrize(("change", "field"), [
    (lambda d: d.update(duration_s=-1.0), "duration_s"),
    (lambda d: d.update(from_s=400.0), "from_s"),
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["target"].update(kind="teleport"), "target.kind"),
    (lambda d: d["target"].update(speed_mps="fast"), "target.speed_mps"),
    (lambda d: d["target"].update(stop_s=1.0), "target.stop_s"),
    (lambda d: d["robots"][0].update(x_m=float("nan")), "robots[0].x_m"),
    (lambda d: d["robots"].pop(), "robots"),
    (lambda d: d.update(robots=[d["robots"][1], d["robots"][0], d["robots"][2]]), "robots"),
    (lambda d: d.update(mission="no_such_mission"), "mission"),
    (lambda d: d.update(mission_changes={"shape": {"p_m": -2.0}}), "shape.p_m"),
    (lambda d: d.update(sensors={"uwb": {"sigma_m": -0.1}}), "uwb"),
    (lambda d: d.update(radio={"baud": 0}), "radio"),
    (lambda d: d.update(station={"rate_hz": 30.0}), "station.rate_hz"),
    (lambda d: d.update(obstacles=[{"x_m": 0.0, "y_m": 0.0, "avoid_radius_m": 2.0, "detect_radius_m": 1.0}]),
     "obstacles[0]"),
    (lambda d: d.update(firmware={"params": {"A_VERY_LONG_PARAMETER_NAME": 1.0}}), "firmware.params"),
    (lambda d: d.update(firmware={"params": {"WD_TIMEOUT": 0.5, "NO_SUCH_PARAM": 1.0}}), "NO_SUCH_PARAM"),
    (lambda d: d.update(firmware={"params": {"WD_TIMEOUT": 5.0}}), "WD_TIMEOUT"),  # the firmware's limit: 1 s
])
def test_bad_field_is_refused_with_one_line_naming_it(change, field: str) -> None:
    data = _base()
    change(data)
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, "bad.toml", SCENARIOS_DIR)
    text = str(err.value)
    assert "\n" not in text and text.startswith("bad.toml") and field in text


def test_firmware_params_are_judged_by_the_firmwares_own_table() -> None:
    from hil.native import firmware_params

    table = firmware_params()
    assert table["WD_TIMEOUT"][1] == pytest.approx(1.0) and "CMD_MAX_AGE" in table and len(table) >= 20
    data = _base()
    low = table["CMD_MAX_AGE"][0]
    data["firmware"] = {"params": {"WD_TIMEOUT": table["WD_TIMEOUT"][1], "CMD_MAX_AGE": 0.05}}
    assert low == pytest.approx(0.05)  # a value at a float32 edge is inside, as the robot judges it
    sc = parse_scenario(data, "ok.toml", SCENARIOS_DIR)
    assert sc.firmware_params == {"WD_TIMEOUT": table["WD_TIMEOUT"][1], "CMD_MAX_AGE": 0.05}
    data["firmware"] = {"params": {"CMD_MAX_AGE": 0.049}}
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, "bad.toml", SCENARIOS_DIR)
    assert "CMD_MAX_AGE" in str(err.value) and "[0.05, 1]" in str(err.value)


def test_cli_reports_a_bad_scenario_in_one_line_with_exit_status_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text((SCENARIOS_DIR / "fig6_escort.toml").read_text().replace("duration_s = 300.0",
                                                                            "duration_s = \"long\""))
    result = subprocess.run([sys.executable, "-m", "hil", "run", str(bad), "--out", str(tmp_path / "out")],
                            capture_output=True, text=True, timeout=60, cwd=REPO, check=False)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert "duration_s" in result.stderr
    assert not (tmp_path / "out" / "report.json").exists()


@pytest.mark.parametrize(("value", "text"), [("-5", "must be a whole number >= 0"),
                                             ("many", "must be a whole number >= 0"),
                                             ("100001", "firmware_spin_us must be in [0, 100000]")])
def test_cli_refuses_a_bad_spin_in_one_line_and_runs_nothing(tmp_path: Path, value: str, text: str) -> None:
    result = subprocess.run([sys.executable, "-m", "hil", "run", "fig6_escort", "--out", str(tmp_path / "out"),
                             "--spin-us", value], capture_output=True, text=True, timeout=60, cwd=REPO, check=False)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and text in result.stderr
    assert not (tmp_path / "out" / "report.json").exists()
