"""Local sweeps end to end with the robots' firmware (the sweeps' default, the library in-process; the host binaries
where the worker and firmware processes' ends are the point): every result file, a rerun that keeps the finished
trials, one trial rerun alone (and as a plain hil run) with the same report, Ctrl-C ending every process, a timed-out
and a crashed trial recorded as failed while the sweep goes on."""

from __future__ import annotations

import csv
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil.report.stats import t_quantile, wilson_interval
from hil.sweep.driver import comparable, locked
from tests.hil.sweep_support import (
    REPO,
    alive,
    descendants,
    result_lines,
    running_sweep,
    wait_for,
    write_small_sweep,
)

SWEEP = [sys.executable, "-m", "hil", "sweep"]


def _sweep(args: list[str], timeout_s: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(SWEEP + args, capture_output=True, text=True, timeout=timeout_s, cwd=REPO)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, subprocess.CompletedProcess[str]]:
    """The small sweep (2 points x 2 seeds, 8 s each) run once on two local workers."""
    tmp = tmp_path_factory.mktemp("sweep")
    sweep = write_small_sweep(tmp / "small.toml")
    out = tmp / "out"
    return sweep, out, _sweep([str(sweep), "--out", str(out), "--workers", "2", "--quiet"])


def _reports(out: Path) -> dict[str, dict]:
    return {d.name: json.loads((d / "report.json").read_text()) for d in sorted((out / "trials").iterdir())}


def test_a_local_sweep_writes_the_table_of_trials_the_summary_and_the_pictures(small) -> None:
    _, out, res = small
    assert res.returncode == 0, res.stderr
    assert "4 of 4 trials ok" in res.stdout and "2 local worker processes" in res.stdout
    reports = _reports(out)
    assert sorted(reports) == ["p0-r0", "p0-r1", "p1-r0", "p1-r1"]
    plan = {t["id"]: t for t in json.loads((out / "plan.json").read_text())["trials"]}
    for tid, report in reports.items():
        assert report["seed"] == plan[tid]["seed"] and report["sim_time_s"] == pytest.approx(8.0)
        files = {p.name for p in (out / "trials" / tid).iterdir()}
        assert files == {"report.json", "nominal.toml"}  # files = "report": no picture, no station log
    assert plan["p0-r0"]["seed"] == plan["p1-r0"]["seed"] != plan["p0-r1"]["seed"]  # common random numbers

    with (out / "trials.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["trial"] for r in rows] == ["p0-r0", "p0-r1", "p1-r0", "p1-r1"]
    for row in rows:
        report = reports[row["trial"]]
        assert float(row["sensors.uwb.sigma_m"]) == plan[row["trial"]]["params"]["sensors.uwb.sigma_m"]
        assert row["status"] == "ok" and int(row["seed"]) == report["seed"]
        assert float(row["tracking.rms_x_m"]) == report["tracking"]["rms_x_m"]
        assert int(row["link.packets_sent"]) == report["link"]["packets_sent"]
        assert float(row["robot_travel_m[2]"]) == report["robot_travel_m"][2]
        assert row["mission"] == "escort" and row["min_obstacle_distance_m"] == ""  # null: an empty cell

    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == summary["ok"] == 4 and summary["failed_trials"] == []
    for point in summary["points"]:
        ids = [f"p{point['point']}-r0", f"p{point['point']}-r1"]
        radial = [math.sqrt(reports[i]["tracking"]["mse_x_m2"] + reports[i]["tracking"]["mse_y_m2"]) for i in ids]
        d = point["metrics"]["tracking.rms_m"]
        assert d["n"] == 2 and d["mean"] == pytest.approx(sum(radial) / 2)
        half = t_quantile(0.975, 1) * abs(radial[0] - radial[1]) / math.sqrt(2) / math.sqrt(2)
        assert d["ci"] == [pytest.approx(d["mean"] - half), pytest.approx(d["mean"] + half)]
        assert d["p50"] == pytest.approx(d["mean"])
        assert point["rates"]["collision"] == {"count": 0, "n": 2, "rate": 0.0,
                                               "wilson95": [0.0, pytest.approx(wilson_interval(0, 2)[1])]}
    low, high = (p["metrics"]["tracking.measured_rms_m"]["mean"] for p in summary["points"])
    assert high > 2 * low  # UWB fixes five times noisier: the error measured from them grows

    md = (out / "summary.md").read_text()
    assert "| sensors.uwb.sigma_m | ok / trials | tracking RMS (m) |" in md and "| 0.1 | 2 / 2 |" in md
    for name in ("vs_sensors_uwb_sigma_m.png", "box_tracking.png", "box_shape.png"):
        data = (out / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000


def test_a_rerun_keeps_the_finished_trials(small) -> None:
    sweep, out, first = small
    assert first.returncode == 0
    before = {p: p.read_bytes() for p in (out / "trials").glob("*/report.json")}
    res = _sweep([str(sweep), "--out", str(out), "--quiet"])
    assert res.returncode == 0 and "4 kept from earlier runs, 0 to run" in res.stdout
    assert len(result_lines(out)) == 4
    assert {p: p.read_bytes() for p in (out / "trials").glob("*/report.json")} == before


def test_one_trial_reruns_alone_with_the_same_report_and_as_a_plain_hil_run(small, tmp_path: Path) -> None:
    sweep, out, first = small
    assert first.returncode == 0
    recorded = json.loads((out / "trials" / "p1-r1" / "report.json").read_text())
    res = _sweep([str(sweep), "--out", str(out), "--only", "p1-r1"])
    assert res.returncode == 0, res.stdout + res.stderr
    assert "same report as recorded (wall-clock fields aside)" in res.stdout
    files = {p.name for p in (out / "trials" / "p1-r1").iterdir()}
    assert {"report.json", "trajectory.png", "station.tlog", "nominal.toml"} <= files
    line = next(ln for ln in res.stdout.splitlines() if "the same run with hil run:" in ln).split(": ", 1)[1]
    args = shlex.split(line)
    assert args[:4] == ["python", "-m", "hil", "run"]
    args[args.index("--out") + 1] = str(tmp_path / "alone")
    run = subprocess.run([sys.executable, *args[1:], "--quiet"], capture_output=True, text=True, timeout=300,
                         cwd=REPO)
    assert run.returncode == 0, run.stderr
    alone = json.loads((tmp_path / "alone" / "report.json").read_text())
    assert comparable(alone) == comparable(recorded)
    missing = _sweep([str(sweep), "--out", str(out), "--only", "p9-r9"])
    assert missing.returncode == 2 and "no trial 'p9-r9' (ids p0-r0 .. p1-r1)" in missing.stderr


@pytest.mark.slow
def test_ctrl_c_ends_every_worker_and_firmware_process_and_a_rerun_resumes(tmp_path: Path) -> None:
    # Host firmware: its processes below the workers are what Ctrl-C must end.
    sweep = write_small_sweep(tmp_path / "long.toml", seeds=3, duration_s=40.0, firmware="host")
    out = tmp_path / "out"
    with running_sweep([str(sweep), "--out", str(out), "--workers", "2"]) as proc:
        wait_for(lambda: len(result_lines(out)) >= 1, 120, "the first finished trial")
        wait_for(lambda: len(descendants(proc.pid)) >= 8, 60, "two workers with three firmware processes each")
        below = descendants(proc.pid)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "run the same command again to resume" in err
    assert "Traceback" not in err
    wait_for(lambda: not alive(below), 10, "the workers and firmware to be gone")
    kept = {r["key"]: r for r in result_lines(out)}
    assert 1 <= len(kept) < 6 and all(r["status"] == "ok" for r in kept.values())
    res = _sweep([str(sweep), "--out", str(out), "--quiet"])
    assert res.returncode == 0 and f"{len(kept)} kept from earlier runs, {6 - len(kept)} to run" in res.stdout
    final = result_lines(out)
    assert len(final) == 6 and {r["key"]: r for r in final[:len(kept)]} == kept


@pytest.mark.slow
def test_a_timed_out_trial_is_recorded_as_failed_and_the_sweep_goes_on(tmp_path: Path) -> None:
    sweep = tmp_path / "timeout.toml"
    # Host firmware: the timed-out trial's firmware processes must end with it.
    sweep.write_text(f'scenario = "{REPO}/hil/scenarios/faults/nominal.toml"\nseeds = 1\ntimeout_s = 15.0\n'
                     'firmware = "host"\n[set]\nfrom_s = 3.0\n[grid]\nduration_s = [6.0, 3000.0, 7.0]\n')
    out = tmp_path / "out"
    seen: dict[int, int] = {}
    with running_sweep([str(sweep), "--out", str(out), "--workers", "1", "--quiet"]) as proc:
        for _ in range(1200):
            seen.update(descendants(proc.pid))
            if proc.poll() is not None:
                break
            time.sleep(0.1)
        stdout, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1
    records = {r["id"]: r for r in result_lines(out)}
    assert records["p0-r0"]["status"] == records["p2-r0"]["status"] == "ok"
    assert records["p1-r0"]["status"] == "failed" and "timed out after 15 s" in records["p1-r0"]["error"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] == 2 and [f["id"] for f in summary["failed_trials"]] == ["p1-r0"]
    assert summary["points"][1]["rates"]["trial_failed"]["count"] == 1
    assert "`p1-r0`" in (out / "summary.md").read_text() and "2 of 3 trials ok, 1 failed" in stdout
    assert not alive(seen)


@pytest.mark.slow
def test_a_worker_that_dies_fails_its_trial_and_a_new_worker_takes_the_next(tmp_path: Path) -> None:
    # Host firmware: a dead worker's firmware processes must end too.
    sweep = write_small_sweep(tmp_path / "crash.toml", seeds=2, duration_s=60.0, firmware="host")
    out = tmp_path / "out"
    with running_sweep([str(sweep), "--out", str(out), "--workers", "1", "--quiet", "--no-plots"]) as proc:
        def worker_with_firmware() -> bool:
            return any(len(descendants(p)) >= 3 for p in descendants(proc.pid))

        wait_for(worker_with_firmware, 120, "a worker running a trial")
        worker = next(p for p in descendants(proc.pid) if len(descendants(p)) >= 3)
        firmware = descendants(worker)
        os.kill(worker, signal.SIGKILL)
        stdout, _ = proc.communicate(timeout=300)
    assert proc.returncode == 1
    records = result_lines(out)
    failed = [r for r in records if r["status"] != "ok"]
    assert len(records) == 4 and len(failed) == 1
    assert failed[0]["error"].startswith("worker exited with status -9")
    wait_for(lambda: not alive(firmware), 10, "the dead worker's firmware to end (its lockstep link closed)")
    assert "3 of 4 trials ok, 1 failed" in stdout


def test_a_second_sweep_into_the_same_directory_is_refused_while_the_first_runs(small) -> None:
    sweep, out, first = small
    assert first.returncode == 0
    with locked(out):  # as a running sweep holds it
        res = _sweep([str(sweep), "--out", str(out), "--quiet"])
    assert res.returncode == 2 and "another sweep is running in" in res.stderr and "Traceback" not in res.stderr
