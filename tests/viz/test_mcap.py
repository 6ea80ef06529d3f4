"""`python -m hil run` (the firmware library in-process, its default) writes DIR/run.mcap: every channel read back
with the mcap package's own reader, its counts and values checked against the run's report.json (simulated time
stamps, the scene, the truth, the station's view)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from hil.report import metrics
from hil.run.scenario import load_scenario
from hil.run.viz import FILE_SCENE_RATE_HZ, FILE_TRAIL_RATE_HZ
from station.constants import STATUS_ARMED
from station.fleet import LINK_STATUS_COUNTERS
from station.viz.channels import SLOW_RATE_HZ

pytestmark = pytest.mark.slow  # a whole run: left out of make test-fast

REPO = Path(__file__).resolve().parents[2]
SCENARIO = "fig8_escort_obstacle"  # an obstacle, a moving target, a detour: every part of the scene has content
DURATION_S = 60.0
FROM_S = 30.0
STATION_RATE_HZ = 20.0
FOXGLOVE_SCHEMAS = {"scene": "foxglove.SceneUpdate", "obstacles": "foxglove.SceneUpdate",
                    "trails": "foxglove.SceneUpdate", "tf": "foxglove.FrameTransform", "log": "foxglove.Log"}


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("mcap") / "out"
    subprocess.run([sys.executable, "-m", "hil", "run", SCENARIO, "--out", str(out), "--duration", str(DURATION_S),
                    "--quiet"], cwd=REPO, check=True, timeout=300)
    report = json.loads((out / "report.json").read_text())
    messages: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    schemas: dict[str, tuple[str, str]] = {}
    with (out / "run.mcap").open("rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            messages[channel.topic].append((message.log_time, message.data))
            schemas[channel.topic] = (schema.name, schema.encoding)
        summary = reader.get_summary()
    return {"out": out, "report": report, "messages": messages, "schemas": schemas, "summary": summary}


def _json(run: dict[str, Any], topic: str) -> list[dict[str, Any]]:
    return [json.loads(data) for _, data in run["messages"][topic]]


def test_every_channel_is_there_with_foxglove_schemas_and_simulated_time_stamps(run) -> None:
    messages, schemas = run["messages"], run["schemas"]
    for prefix in ("/station", "/hil"):
        for name, schema in FOXGLOVE_SCHEMAS.items():
            assert schemas[f"{prefix}/{name}"] == (schema, "protobuf"), f"{prefix}/{name}"
            assert messages[f"{prefix}/{name}"], f"{prefix}/{name} is empty"
    for topic in ("/station/status", "/station/robots", "/station/link", "/hil/truth", "/hil/robots", "/hil/link"):
        assert schemas[topic][1] == "jsonschema" and messages[topic], topic
    # Simulated time: stamps from 0 to the run's end, nanoseconds; the summary counts what the reader read.
    sim_ns = run["report"]["sim_time_s"] * 1e9
    for topic, rows in messages.items():
        assert all(0 <= t <= sim_ns + 1 for t, _ in rows), topic
    stats = run["summary"].statistics
    assert stats.message_count == sum(len(rows) for rows in messages.values())


def test_station_status_has_one_message_per_cycle_and_ends_in_the_reported_phase(run) -> None:
    report, status = run["report"], _json(run, "/station/status")
    assert len(status) == report["link"]["station_sent"]["CS_VELOCITY_BROADCAST"]  # one command per cycle
    assert [s["cycle"] for s in status] == list(range(1, len(status) + 1))
    assert status[-1]["phase"] == report["station_final_phase"]
    stamps = [t for t, _ in run["messages"]["/station/status"]]
    assert all(t == round(s["t_s"] * 1e9) for t, s in zip(stamps, status, strict=True))
    assert np.allclose(np.diff(stamps), 1e9 / STATION_RATE_HZ, atol=1e3)
    tracking = [s["tracking_error_m"] for s in status if s["phase"] == "tracking" and s["t_s"] >= FROM_S]
    assert tracking and max(tracking) < 0.5


def test_truth_series_gives_the_reports_tracking_error_and_distances(run) -> None:
    report, truth = run["report"], _json(run, "/hil/truth")
    n_robots = len(load_scenario(SCENARIO).robots)
    assert all(len(row["x_m"]) == len(row["y_m"]) == len(row["heading_rad"]) == n_robots for row in truth)
    # One row per station cycle after the first (the world at t = 0 is not in the run's timeline) and the last state.
    assert len(truth) == round(DURATION_S * STATION_RATE_HZ)
    assert truth[0]["t_s"] == pytest.approx(1.0 / STATION_RATE_HZ) and truth[-1]["t_s"] == pytest.approx(DURATION_S)
    t = np.array([row["t_s"] for row in truth])
    robots = np.array([list(zip(row["x_m"], row["y_m"], strict=True)) for row in truth])
    target = np.array([(row["target_x_m"], row["target_y_m"]) for row in truth])
    from_s = report["tracking"]["from_s"]
    ours = metrics.tracking_errors(t, robots, target, from_s)
    # The report samples every 10 ms tick, the channel every station cycle (50 ms): the same error, sampled less.
    for axis in ("rms_x_m", "rms_y_m"):
        assert ours[axis] == pytest.approx(report["tracking"][axis], rel=0.1), axis
    err = robots.mean(axis=1) - target
    assert np.allclose(err[:, 0], [row["centroid_error_x_m"] for row in truth])
    d_target = np.min(np.hypot(*(robots - target[:, None, :]).transpose(2, 0, 1)))
    assert report["min_target_distance_m"] - 1e-9 <= d_target <= report["min_target_distance_m"] + 0.05
    shape = report["shape"]
    assert all(len(row["sides_m"]) == n_robots - 1 and len(row["betas_rad"]) == n_robots - 2 for row in truth)
    p = np.array([row["sides_m"][0] for row in truth])[t >= from_s]
    assert math.sqrt(np.mean(np.square(p - shape["target"]["p_m"]))) == pytest.approx(shape["rms_p_m"], rel=0.15)


def test_scene_and_log_carry_what_the_report_says(run) -> None:
    messages, report = run["messages"], run["report"]
    # The scene and the trails at the FILE_ rates from both views (a lockstep run's file), the obstacles at 1 Hz.
    for prefix in ("/station", "/hil"):
        assert len(messages[f"{prefix}/scene"]) == pytest.approx(DURATION_S * FILE_SCENE_RATE_HZ, abs=2)
        assert len(messages[f"{prefix}/trails"]) == pytest.approx(DURATION_S * FILE_TRAIL_RATE_HZ, abs=2)
        assert len(messages[f"{prefix}/obstacles"]) == pytest.approx(DURATION_S * SLOW_RATE_HZ, abs=2)
    # Every event of the report is on /hil/log at its time (the report keeps the first 50).
    logged = [(t, data) for t, data in messages["/hil/log"]]
    for event in report["events"]:
        assert any(abs(t - event["t_s"] * 1e9) < 1e3 and event["text"].encode() in data for t, data in logged), event
    # The obstacle's and the target's radii are in the scene (protobuf doubles: the obstacle's circles pass through
    # (radius, 0); the target's zones are discs of diameter 2 r and 2 R).
    sc = load_scenario(SCENARIO)
    last_scene, last_obstacles = messages["/hil/scene"][-1][1], messages["/hil/obstacles"][-1][1]
    for size in (sc.obstacles[0].avoid_radius_m, sc.obstacles[0].detect_radius_m):
        assert np.float64(size).tobytes() in last_obstacles, size
    for size in (2 * sc.target.avoid_radius_m, 2 * sc.target.detect_radius_m):
        assert np.float64(size).tobytes() in last_scene, size


def test_robot_health_counts_every_robot_and_the_links_counters(run) -> None:
    robots = _json(run, "/station/robots")
    n_robots = len(load_scenario(SCENARIO).robots)
    last = robots[-1]["robots"]
    assert [r["id"] for r in last] == list(range(1, n_robots + 1))
    for r in last:
        assert r["alive"] and r["armed"] and not r["failsafe"] and r["arm_state"] == "armed"
        assert set(r["rx_rejected"]) >= {"crc", "unsigned", "bad_signature", "replayed"}
        # Every drop counter of the robot's CS_LINK_STATUS by name, and their sum; the report's, at the end, are at
        # least as high (counters only grow), and their kinds are those that a clean run has (old session, fixes).
        final = run["report"]["link"]["robot_link_status"][str(r["id"])]
        assert set(r["drops"]) == set(LINK_STATUS_COUNTERS) == set(final)
        assert all(0 <= r["drops"][k] <= final[k] for k in final) and r["rejected"] == sum(r["drops"].values())
        assert {k for k, v in r["drops"].items() if v} <= {"rx_old_session", "fixes_rejected"}, r["drops"]
        assert 5.0 <= r["rate_hz"] <= 15.0  # telemetry at 10 Hz
    link = _json(run, "/station/link")[-1]
    assert link["counters"]["rx_accepted"] > 0 and link["rejected"] == 0
    final = run["report"]["link"]
    assert 0 < link["fixes_used"] <= final["fixes_used"]
    assert all(0 < n <= final["fixes_rejected"][why] for why, n in link["fixes_rejected"].items())
    # The ground truth's side: every robot's firmware armed, not in failsafe, not down, its duties in [-1, 1].
    outputs = _json(run, "/hil/robots")
    assert len(outputs) == pytest.approx(DURATION_S * FILE_SCENE_RATE_HZ, abs=2)
    for r in outputs[-1]["robots"]:
        assert r["armed"] and not r["failsafe"] and not r["down"] and r["status_flags"] & STATUS_ARMED
        assert -1.0 <= r["duty_left"] <= 1.0 and -1.0 <= r["duty_right"] <= 1.0
    hil_link = _json(run, "/hil/link")[-1]
    assert hil_link["kind"] == "serial"
    assert hil_link["counters"]["packets_sent"] == run["report"]["link"]["packets_sent"]


def test_the_foxglove_layout_names_only_channels_the_run_has(run) -> None:
    layout = json.loads((REPO / "docs/foxglove/clusterspace.json").read_text())
    paths: list[str] = []

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                if isinstance(key, str) and key.startswith("/"):
                    paths.append(key)
                walk(value)
        elif isinstance(node, list):
            for item in node:
                walk(item)
        elif isinstance(node, str) and node.startswith("/"):
            paths.append(node)

    walk(layout)
    topics = {p.split(".")[0] for p in paths}
    assert {"/station/scene", "/hil/scene", "/station/status", "/hil/truth"} <= topics
    assert topics <= set(run["messages"]), topics - set(run["messages"])
    status, truth = _json(run, "/station/status")[-1], _json(run, "/hil/truth")[-1]
    for path in paths:
        topic, _, field = path.partition(".")
        doc = {"/station/status": status, "/hil/truth": truth}.get(topic)
        if doc is not None and field:
            for part in field.split("."):
                doc = doc[part]  # a field the layout plots exists in the messages
