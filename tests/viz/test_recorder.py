"""The recorder process of a lockstep run's MCAP file (station.viz.recorder): it writes what the same views would
write in the run's own process, byte for byte; a bad path is refused at the start with one line; a lost recorder
or a bad record costs the file, never the run."""

from __future__ import annotations

import json
import os
import signal
from collections import defaultdict
from pathlib import Path

import pytest
from mcap.reader import make_reader

from hil.run.scenario import load_scenario
from hil.run.sim import RunOptions, Simulation
from hil.run.viz import FILE_SCENE_RATE_HZ, FILE_TRAIL_RATE_HZ, HilViz, attach, truth_documents
from station.cluster_n import shape_values
from station.viz.recorder import RecorderError, RecorderSink
from station.viz.scene import Disc, SceneFrame
from station.viz.sinks import VizSink

SCENARIO = "fig8_escort_obstacle"
DURATION_S = 15.0


def _messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            out[channel.topic].append((message.log_time, message.data))
    return {topic: sorted(rows) for topic, rows in out.items()}


def _run(out: Path, *, recorder: bool) -> HilViz:
    sc = load_scenario(SCENARIO)
    sim = Simulation(sc, RunOptions(seed=sc.seed, out_dir=out, duration_s=DURATION_S, step_timeout_s=60.0))
    if recorder:
        viz = attach(sim, mcap_path=out / "run.mcap", log=lambda text: None)
        assert viz is not None and isinstance(viz.sink, RecorderSink)
    else:  # the same views in this process, as a live run or a lockstep run with a Foxglove server builds them
        viz = HilViz(VizSink(threaded=False), sc, scene_rate_hz=FILE_SCENE_RATE_HZ, trail_rate_hz=FILE_TRAIL_RATE_HZ)
        viz.sink.open_mcap(out / "run.mcap")
        sim.observers.append(viz)
    try:
        sim.run()
    finally:
        viz.close()
    return viz


def test_the_recorder_writes_what_the_views_write_in_process(tmp_path: Path) -> None:
    recorded = _run(tmp_path / "recorder", recorder=True)
    assert recorded.sink.problem() is None
    summary = recorded.sink.summary  # type: ignore[attr-defined]
    assert summary["failures"] == 0 and summary["records"] > 0 and summary["cpu_s"] > 0
    _run(tmp_path / "inline", recorder=False)
    ours, theirs = _messages(tmp_path / "recorder" / "run.mcap"), _messages(tmp_path / "inline" / "run.mcap")
    assert sorted(ours) == sorted(theirs) and len(ours) >= 16
    for topic in theirs:  # the same messages at the same times, byte for byte (scene, truth, status, log, ...)
        assert ours[topic] == theirs[topic], topic
    assert len(ours["/hil/truth"]) == round(DURATION_S * 20)


def test_truth_documents_give_the_shape_of_the_station_kinematics() -> None:
    poses = [0.0, 0.0, 0.1, 2.0, 0.0, 0.2, 1.0, -1.5, 0.3, -0.5, 1.0, 0.4, 3.0, 2.0, -0.5]  # five robots
    (signed, t_ns), = [(json.loads(data), t) for data, t in truth_documents([1.25], 5, poses, [(0.5, 0.25)], True)]
    (unsigned, _), = [(json.loads(data), t) for data, t in truth_documents([1.25], 5, poses, [(0.5, 0.25)], False)]
    shape = shape_values(poses, 5)
    assert t_ns == 1_250_000_000 and signed["sides_m"] == shape[:4] and signed["betas_rad"] == shape[4:]
    assert unsigned["betas_rad"] == [abs(b) for b in shape[4:]] and any(b < 0 for b in shape[4:])
    assert signed["centroid_error_x_m"] == pytest.approx(5.5 / 5 - 0.5)
    assert signed["x_m"] == poses[0::3] and signed["heading_rad"] == poses[2::3]


def test_a_path_that_cannot_be_written_is_refused_at_the_start_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "run.mcap").mkdir()  # the recorder cannot open a directory as its file
    sink = RecorderSink()
    with pytest.raises(RecorderError) as caught:
        sink.open_mcap(tmp_path / "run.mcap")
    text = str(caught.value)
    assert "\n" not in text and "run.mcap" in text and "cannot write" in text
    sink.close()  # nothing open: nothing to do, safe


def _frame(t_s: float) -> SceneFrame:
    return SceneFrame(t_s=t_s, robots=((0.0, 0.0, 0.0), (1.0, 0.0, 0.5), None), alerts=(False, True, False),
                      target=Disc(0.5, 0.5, 0.2, 0.6, 1.2), obstacles=(Disc(3.0, 1.0, 0.0, 0.4, 0.9),),
                      cluster=(0.5, 0.0, 0.1), desired=((0.0, 0.1), (1.0, 0.1), (0.5, -0.8)))


def test_a_bad_record_is_counted_and_the_rest_is_written(tmp_path: Path) -> None:
    sink = RecorderSink()
    sink.open_mcap(tmp_path / "run.mcap")
    view = sink.view_channels("/x", 3)
    view.publish_scene(_frame(0.5), 500_000_000)
    sink.add(("call", "/nowhere", "publish_scene", (_frame(1.0), 1_000_000_000)))  # a view never declared
    view.publish_scene(_frame(1.5), 1_500_000_000)
    view.publish_transform(1_500_000_000)
    sink.close()
    sink.close()  # twice: nothing more happens
    assert sink.summary["failures"] == 1 and "/nowhere" in sink.summary["error"]
    assert sink.problem() is not None and "1 records not written" in sink.problem()
    messages = _messages(tmp_path / "run.mcap")
    assert [t for t, _ in messages["/x/scene"]] == [500_000_000, 1_500_000_000] and len(messages["/x/tf"]) == 1


def test_a_lost_recorder_costs_the_file_not_the_run(tmp_path: Path) -> None:
    sink = RecorderSink()
    sink.open_mcap(tmp_path / "run.mcap")
    view = sink.view_channels("/x", 3)
    assert sink._proc is not None
    os.kill(sink._proc.pid, signal.SIGKILL)  # the recorder dies (by its PID)
    sink._proc.wait(timeout=30)
    for k in range(200):  # more than a pipe's worth after it: the writes fail, quietly, and stop being tried
        view.publish_scene(_frame(0.05 * k), 50_000_000 * k)
    sink.flush()
    sink.close()
    assert sink.problem() is not None and "gone" in sink.problem()
