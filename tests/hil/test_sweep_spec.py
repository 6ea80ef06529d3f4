"""Sweep files: the plan (points, trials, seeds, keys), dotted paths into the scenario, the derived robot count (and
a four-robot trial of the cluster-size sweep on the real firmware), and bad files refused with one line naming the
field and the reason."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hil.run.scenario import ScenarioError, parse_scenario, scenario_document
from hil.sweep.spec import SweepError, assign, load_sweep, parse_sweep, trial_document

REPO = Path(__file__).resolve().parents[2]
SWEEPS = REPO / "hil" / "sweeps"


def _sweep(**extra: object) -> dict:
    data: dict = {"scenario": "fig6_escort", "seeds": 3, "set": {"duration_s": 60.0}}
    data.update(extra)
    return data


def test_the_example_sweeps_plan_their_points_and_trials() -> None:
    uwb = load_sweep(SWEEPS / "uwb_noise.toml")
    assert [p.values["sensors.uwb.sigma_m"] for p in uwb.points] == [0.01, 0.02, 0.05, 0.1, 0.15, 0.2]
    assert len(uwb.trials) == 6 * 20 and len({t.id for t in uwb.trials}) == len({t.key for t in uwb.trials}) == 120
    loss = load_sweep(SWEEPS / "radio_loss.toml")
    assert [p.values["radio.packet_loss_prob"] for p in loss.points] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert loss.durations_s == (300.0,) * 6 and loss.firmware == "lib"
    doc = trial_document(loss.document, loss.points[3].changes)
    assert parse_scenario(doc, str(loss.scenario_path), loss.scenario_path.parent).radio.packet_loss_prob == 0.3


def test_grid_axes_are_crossed_in_order_and_random_samples_with_every_grid_point() -> None:
    sweep = parse_sweep(_sweep(grid={"target.speed_mps": [0.05, 0.1], "sensors.uwb.sigma_m": [0.02, 0.1, 0.2]},
                               random={"samples": 2, "radio.packet_loss_prob": {"uniform": [0.0, 0.3]},
                                       "sensors.uwb.dropout_prob": {"choice": [0.0, 0.5]}}))
    assert len(sweep.points) == 2 * 3 * 2 and len(sweep.trials) == 36
    first = [(p.values["target.speed_mps"], p.values["sensors.uwb.sigma_m"]) for p in sweep.points[::2]]
    assert first == [(0.05, 0.02), (0.05, 0.1), (0.05, 0.2), (0.1, 0.02), (0.1, 0.1), (0.1, 0.2)]
    draws = {(p.values["radio.packet_loss_prob"], p.values["sensors.uwb.dropout_prob"]) for p in sweep.points}
    assert len(draws) == 2 and all(0.0 <= a <= 0.3 and b in (0.0, 0.5) for a, b in draws)
    alone = parse_sweep(_sweep(random={"samples": 2, "radio.packet_loss_prob": {"uniform": [0.0, 0.3]},
                                       "sensors.uwb.dropout_prob": {"choice": [0.0, 0.5]}}))
    drawn = ("radio.packet_loss_prob", "sensors.uwb.dropout_prob")
    # The same draws with or without a grid.
    assert [p.values for p in alone.points] == [{k: p.values[k] for k in drawn} for p in sweep.points[:2]]
    for p in sweep.points:
        assert p.changes[0] == ("duration_s", 60.0)  # [set] first, then the axes


def test_fields_that_change_together_form_one_axis_and_unquoted_dotted_keys_read_the_same() -> None:
    linked = parse_sweep(_sweep(grid={"speed": [{"target.speed_mps": 0.05, "duration_s": 120.0},
                                                {"target.speed_mps": 0.2, "duration_s": 80.0}]}))
    assert [a.kind for a in linked.axes] == ["linked"] and linked.axes[0].paths == ("target.speed_mps", "duration_s")
    assert linked.durations_s == (120.0, 80.0)
    nested = parse_sweep(_sweep(grid={"sensors": {"uwb": {"sigma_m": [0.02, 0.1]}}}))
    quoted = parse_sweep(_sweep(grid={"sensors.uwb.sigma_m": [0.02, 0.1]}))
    assert [t.key for t in nested.trials] == [t.key for t in quoted.trials]


def test_run_seeds_derive_from_the_sweep_seed_and_the_trial_index() -> None:
    common = parse_sweep(_sweep(grid={"sensors.uwb.sigma_m": [0.02, 0.1]}))
    seeds = [[t.seed for t in common.trials if t.point == p] for p in (0, 1)]
    assert seeds[0] == seeds[1] and len(set(seeds[0])) == 3  # common random numbers across points
    again = parse_sweep(_sweep(grid={"sensors.uwb.sigma_m": [0.02, 0.1]}))
    assert [t.seed for t in again.trials] == [t.seed for t in common.trials]
    other = parse_sweep(_sweep(seed=2, grid={"sensors.uwb.sigma_m": [0.02, 0.1]}))
    assert not set(t.seed for t in other.trials) & set(t.seed for t in common.trials)
    independent = parse_sweep(_sweep(seeding="independent", grid={"sensors.uwb.sigma_m": [0.02, 0.1]}))
    ind = [[t.seed for t in independent.trials if t.point == p] for p in (0, 1)]
    assert not set(ind[0]) & set(ind[1])


def test_a_trials_key_survives_a_changed_grid_and_more_seeds() -> None:
    small = parse_sweep(_sweep(grid={"sensors.uwb.sigma_m": [0.02, 0.1]}))
    bigger = parse_sweep(_sweep(seeds=5, grid={"sensors.uwb.sigma_m": [0.01, 0.02, 0.05, 0.1]}))
    assert {t.key for t in small.trials} <= {t.key for t in bigger.trials}
    moved = {t.key: t.id for t in bigger.trials}
    assert moved[small.trials[3].key] == "p3-r0"  # point 1 of the small sweep is point 3 of the bigger one
    other_fw = parse_sweep(_sweep(grid={"sensors.uwb.sigma_m": [0.02, 0.1]}), firmware="qemu")
    assert not {t.key for t in small.trials} & {t.key for t in other_fw.trials}


def test_dotted_paths_set_tables_arrays_and_create_missing_tables() -> None:
    doc, _ = scenario_document("fig6_escort")
    assign(doc, "target.speed_mps", 0.2)
    assign(doc, "robots[1].x_m", -2.5)
    assign(doc, "sensors.uwb.sigma_m", 0.3)
    assert doc["target"]["speed_mps"] == 0.2 and doc["robots"][1]["x_m"] == -2.5
    assert doc["sensors"] == {"uwb": {"sigma_m": 0.3}}
    for path, reason in (("robots[3].x_m", "robots has 3 entries"), ("duration_s.x", "duration_s is not a table"),
                         ("target[0]", "target is not an array"), ("faults[0].loss_prob", "no array to index")):
        with pytest.raises(ValueError, match=reason.replace("[", r"\[")):
            assign(doc, path, 1.0)


def test_robot_count_turns_robots_tables_into_a_ring_and_sets_the_missions_size() -> None:
    doc, path = scenario_document("fig6_escort")  # three [[robots]] tables, the paper's 3-robot mission
    assert trial_document(doc, (("robots.count", 3),)) == doc  # the scenario's own count changes nothing
    four = trial_document(doc, (("robots.count", 4),))
    assert "robots" not in four and four["mission_changes"] == {"robots": 4}
    old = np.array([[r["x_m"], r["y_m"]] for r in doc["robots"]])
    centre = old.mean(axis=0)
    ring = four["robots_start"]
    assert (ring["x_m"], ring["y_m"]) == pytest.approx(tuple(centre), abs=1e-5)
    assert ring["radius_m"] == pytest.approx(np.mean(np.hypot(*(old - centre).T)), abs=1e-5)
    assert ring["heading_deg"] == doc["robots"][0]["heading_deg"]
    # The paper's p, q, beta are for three robots: that mission is refused for four, in one line.
    with pytest.raises(ScenarioError, match="mission") as info:
        parse_scenario(four, str(path), path.parent)
    assert len(str(info.value).splitlines()) == 1
    four["mission"] = "escort_4"  # a mission written for any size
    robots = np.array(parse_scenario(four, str(path), path.parent).robots)[:, :2]
    bearing = np.arctan2(*(old[0] - centre)[::-1])
    assert np.arctan2(*(robots[0] - centre)[::-1]) == pytest.approx(bearing, abs=1e-6)  # robot 1 keeps its bearing
    assert np.allclose(np.hypot(*(robots - centre).T), ring["radius_m"], atol=1e-5)
    angles = np.unwrap(np.arctan2(robots[:, 1] - centre[1], robots[:, 0] - centre[0]))
    assert np.allclose(np.diff(angles), math.pi / 2, atol=1e-5)  # counter-clockwise, evenly


def test_robot_count_leaves_the_placing_of_a_ring_scenario_to_it() -> None:
    doc, path = scenario_document("escort_10")  # [robots_start]: 10 robots on a 4 m ring
    six = trial_document(doc, (("robots.count", 6),))
    assert six["robots_start"] == doc["robots_start"] and six["mission_changes"] == {"robots": 6}
    scenario = parse_scenario(six, str(path), path.parent)
    assert len(scenario.robots) == scenario.mission.robot_count == 6
    assert np.allclose(np.hypot(*np.array(scenario.robots)[:, :2].T), doc["robots_start"]["radius_m"])
    with pytest.raises(ValueError, match=r"needs the scenario's \[robots_start\]"):
        assign({"mission": "escort_4"}, "robots.count", 4)
    with pytest.raises(ValueError, match="whole number of robots"):
        assign(dict(doc), "robots.count", 2.5)


@pytest.mark.slow  # a real firmware run
def test_the_cluster_size_sweep_plans_3_to_10_robots_and_runs_a_four_robot_trial(tmp_path: Path) -> None:
    sweep = load_sweep(SWEEPS / "cluster_size.toml")  # every point's scenario through the scenario loader
    assert [p.values["robots.count"] for p in sweep.points] == list(range(3, 11))
    for point in sweep.points:
        doc = trial_document(sweep.document, point.changes)
        scenario = parse_scenario(doc, str(sweep.scenario_path), sweep.scenario_path.parent)
        assert len(scenario.robots) == scenario.mission.robot_count == point.values["robots.count"]
    # One trial of the file as it is: four robots (point 1), its first seed, 150 s of real firmware in lockstep.
    trial = next(t for t in sweep.trials if t.point == 1 and t.replicate == 0)
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "hil", "sweep", str(SWEEPS / "cluster_size.toml"), "--out", str(out),
                          "--only", trial.id], capture_output=True, text=True, timeout=600, cwd=REPO)
    assert res.returncode == 0, res.stdout + res.stderr
    report = json.loads((out / "trials" / trial.id / "report.json").read_text())
    assert report["seed"] == trial.seed and report["robot_count"] == 4 and report["sim_time_s"] == pytest.approx(150)
    assert report["shape"]["names"] == ["p2", "p3", "p4", "beta3", "beta4"]
    assert report["collisions"] == 0 and report["avoidance_violations"] == 0, report["events"]
    assert report["failsafe_events"] == 0 and report["station_pauses"] == 0, report["events"]
    assert max(report["tracking"]["rms_x_m"], report["tracking"]["rms_y_m"]) < 0.05, report["tracking"]
    assert report["shape"]["rms_sides_worst_m"] < 0.05 and report["shape"]["rms_betas_worst_rad"] < 0.05


@pytest.mark.parametrize(("change", "expected"), [
    ({"seeds": 0}, "seeds: must be in [1, 100000], got 0"),
    ({"seeds": 2.5}, "seeds: must be a whole number of seeds 1..100000, got 2.5"),
    ({"scenario": "no_such_scenario"}, "scenario: no_such_scenario: cannot read"),
    ({"colour": "red"}, "colour: unknown key"),
    ({"firmware": "fpga"}, "firmware: must be one of lib, host, qemu, got 'fpga'"),
    ({"firmware": "qemu", "link": "can"}, "--link can needs --firmware lib or host"),
    ({"seeding": "random"}, "seeding: must be one of common, independent"),
    ({"timeout_s": 0}, "timeout_s: must be > 0"),
    ({"grid": {"target.speed_mps": 0.1}}, "grid.target.speed_mps: must be a non-empty array of values"),
    ({"grid": {"target.speed_mps": []}}, "grid.target.speed_mps: must be a non-empty array"),
    ({"grid": {"target.speed_mps": [-0.1]}}, "point 0 (target.speed_mps = -0.1): "),
    ({"grid": {"target.sped_mps": [0.1]}}, "target.sped_mps: unknown key"),
    ({"grid": {"robots[5].x_m": [0.1]}}, "robots[5].x_m: robots has 3 entries"),
    ({"grid": {"two words": [1]}}, "grid.two words: is not a dotted path"),
    ({"grid": {"s": [{"duration_s": 60.0}, {"from_s": 1.0}]}}, "grid.s: every table must set the same fields"),
    ({"grid": {"s": [{"duration_s": 60.0}, 3]}}, "grid.s: must be an array of values or an array of tables"),
    ({"random": {"radio.packet_loss_prob": {"uniform": [0, 0.5]}}}, "random.samples: is missing"),
    ({"random": {"samples": 2, "radio.packet_loss_prob": {"normal": [0, 1]}}},
     "random.radio.packet_loss_prob: must be one of { uniform = ..."),
    ({"random": {"samples": 2, "radio.packet_loss_prob": {"uniform": [0.5, 0.1]}}}, "low must be below high"),
    ({"random": {"samples": 2, "sensors.uwb.sigma_m": {"log_uniform": [0, 0.1]}}}, "low must be > 0"),
    ({"random": {"samples": 2, "robots.count": {"integers": [2, 3.5]}}}, "must be two whole numbers"),
    ({"random": {"samples": 2}}, "random: names no field to draw"),
    ({"set": {"duration_s": 10.0}}, "from_s: must be below duration_s"),
    ({"set": {"radio.baud": "fast"}}, "RadioConfig.baud must be a number"),
])
def test_a_bad_sweep_is_refused_with_one_line_naming_the_field(change: dict, expected: str) -> None:
    with pytest.raises(SweepError) as info:
        parse_sweep(_sweep(**change), "my_sweep.toml")
    text = str(info.value)
    assert text.startswith("my_sweep.toml: ") and expected in text and len(text.splitlines()) == 1


def test_the_command_line_says_what_is_wrong_in_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('scenario = "fig6_escort"\nseeds = 2\n[grid]\n"target.speed_mps" = [0.1, -1.0]\n')
    res = subprocess.run([sys.executable, "-m", "hil", "sweep", str(bad), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "point 1 (target.speed_mps = -1)" in res.stderr and "target.speed_mps: must be > 0" in res.stderr
    assert not (tmp_path / "out").exists()  # nothing was written
    broken = tmp_path / "broken.toml"
    broken.write_text("seeds = [\n")
    res = subprocess.run([sys.executable, "-m", "hil", "sweep", str(broken), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "not valid TOML" in res.stderr and "Traceback" not in res.stderr


def test_a_sweep_is_found_by_its_name_in_the_sweeps_directory() -> None:
    assert load_sweep("radio_loss").name == "radio_loss"
    with pytest.raises(SweepError, match="no_such_sweep: cannot read"):
        load_sweep("no_such_sweep")
