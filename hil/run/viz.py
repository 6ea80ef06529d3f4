"""The HIL's live views: the ground truth under ``/hil`` (scene, trails, truth series, radio or CAN counters, the
run's events) and, when the station runs in the process (``hil run``), the station's own view under ``/station``
(station.viz.StationView), on one foxglove context with its sinks: ``DIR/run.mcap`` stamped with simulated time,
and/or the live Foxglove server. A Simulation observer (hil.run.sim.RunObserver) that reads the run's public state
only: its timeline (true poses and target), robot_outputs(), link_record(), the scenario; nothing here reads the
signing key.

    viz = attach(sim, mcap_path=out / "run.mcap")   # or HilViz(VizSink(threaded=False), sim.scenario), ...
    sim.run()                                       # on_end finishes the file
    viz.close()

Rates: truth at the station's rate (every station cycle's tick, 20 Hz), the scene and the robots' outputs at
SCENE_RATE_HZ live and FILE_SCENE_RATE_HZ in the run.mcap of a lockstep run, the trails at TRAIL_RATE_HZ live and
FILE_TRAIL_RATE_HZ in that file, the obstacles and the link counters at SLOW_RATE_HZ. A lockstep run whose only sink is
run.mcap hands its records to a recorder process (station.viz.recorder.RecorderSink): the loop collects each cycle's
sample and, once a scene period, hands over plain data (the series' rows, encoded into JSON in the recorder by
truth_documents, robot_documents and station.viz.station_view.status_documents; the scene frames; the views' calls), and
the recorder builds the Foxglove messages with the same ViewChannels code as a live view, on another core. A lockstep
run with a live sink too (hil run --foxglove) builds them in the loop's own thread (a publishing thread would make the
loop wait for the interpreter lock): one small job on each tick without a station cycle, or, when the engine runs the
ticks between two station cycles in one call (no fault schedule), at the station cycles. A run paced to the wall clock
(hil serve) builds them in a publishing thread, or in the console's event loop when it serves one. ``make bench-viz``
measures what it costs the run.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from hil.run.scenario import Scenario
from hil.run.sim import TICK_S, RobotOutput
from station.cluster_n import frame_values, shape_values
from station.constants import ROBOT, STATUS_ARMED, STATUS_FAILSAFE
from station.runtime import RuntimeStatus
from station.viz.channels import (
    NUMBER,
    SCENE_RATE_HZ,
    SLOW_RATE_HZ,
    TRAIL_RATE_HZ,
    dumps,
    status_flag_names,
)
from station.viz.recorder import RecorderSink
from station.viz.scene import Disc, SceneFrame, frame_state
from station.viz.sinks import ViewSink, VizSink, url_host, warn_if_exposed
from station.viz.station_view import StationView

if TYPE_CHECKING:
    from hil.run.sim import Simulation
    from station.viz.console import ConsoleServer

__all__ = ["FILE_SCENE_RATE_HZ", "FILE_TRAIL_RATE_HZ", "HilViz", "TruthSample", "attach", "scenario_obstacles",
           "robot_documents", "truth_documents", "truth_frame", "truth_scene", "truth_scene_args"]

# run.mcap of a lockstep run: the scene and the trails decimated (the trails still hold a point a second).
FILE_SCENE_RATE_HZ = 2.0
FILE_TRAIL_RATE_HZ = 0.5
ENCODERS = ("hil.run.viz", "station.viz.station_view")  # the modules of the encoders a recorder runs
EVENTS_SHOWN = 12
MAX_TRUTH_BATCH = 20  # truth samples handed over in one job at most (a scene's worth, or less)
MAX_BACKLOG = 16  # a lockstep run runs more than one job on a tick when this many wait


class TruthSample(NamedTuple):  # a tuple: one is made at every station cycle
    """The ground truth at t_s: poses (N x 3, x_m, y_m, heading_rad, as the run's timeline holds them; never
    changed after), the target's position (NaN when there is none) and each robot's output (empty in a sample
    for the truth series alone). wall_time_s: the Unix
    time at which a run paced to the wall clock was at t_s (NaN otherwise): a console client maps its own clock
    onto simulated time with it."""

    t_s: float
    poses: np.ndarray
    target_xy: tuple[float, float]
    outputs: tuple[RobotOutput, ...]
    wall_time_s: float = math.nan


def scenario_obstacles(scenario: Scenario) -> tuple[Disc, ...]:
    """The scenario's obstacles in the world, with their body, avoidance (r) and detection (R) radii."""
    return tuple(Disc(o.x_m, o.y_m, o.radius_m, o.avoid_radius_m, o.detect_radius_m) for o in scenario.obstacles)


def truth_frame(scenario: Scenario, sample: TruthSample, obstacles: tuple[Disc, ...] | None = None) -> SceneFrame:
    """The ground-truth scene: true poses (red: failsafe or firmware down), the true target with its scenario
    radii, the obstacles (``obstacles``: scenario_obstacles made already), the true cluster frame (centroid and thc
    of station.cluster_n, any N)."""
    return truth_scene(*truth_scene_args(scenario, sample, scenario_obstacles(scenario) if obstacles is None
                                         else obstacles))


def truth_scene_args(scenario: Scenario, sample: TruthSample, obstacles: tuple[Disc, ...]) -> tuple[Any, ...]:
    """What truth_scene needs of a sample, as plain data."""
    spec = scenario.target
    alerts = tuple(bool(o.status_flags & STATUS_FAILSAFE) or o.down for o in sample.outputs)
    return (sample.t_s, sample.poses.ravel().tolist(), alerts, sample.target_xy,
            (spec.body_radius_m, spec.avoid_radius_m, spec.detect_radius_m), obstacles)


def truth_scene(t_s: float, flat: list[float], alerts: tuple[bool, ...], target_xy: tuple[float, float],
                radii: tuple[float, float, float], obstacles: tuple[Disc, ...]) -> SceneFrame:
    """The ground-truth frame of truth_scene_args: poses (x_m, y_m, heading_rad of each robot in one list), the
    target's position (NaN: none) and radii (body, r, R). A module-level function of plain data: a recorder process
    runs it (ViewChannels.publish_scene_of)."""
    robots = tuple((flat[k], flat[k + 1], flat[k + 2]) for k in range(0, len(flat), 3))
    tx, ty = target_xy
    target = Disc(tx, ty, *radii) if math.isfinite(tx) else None
    xc, yc, thc = frame_values(flat, len(robots))
    return SceneFrame(t_s=t_s, robots=robots, alerts=alerts, target=target, obstacles=obstacles,
                      cluster=(xc, yc, thc), desired=None, body_radius_m=ROBOT.body_radius_m)


def truth_documents(times_s: list[float], n: int, poses: list[float], targets: list[tuple[float, float]],
                    signed: bool) -> Iterator[tuple[bytes, int]]:
    """The /hil/truth documents of samples at times_s: the poses of the n robots (x_m, y_m, heading_rad of each,
    sample after sample, in one list), the target's position (NaN: none); the shape (sides p2..pN, angles
    beta3..betaN: station.cluster_n.shape_values, the angles' magnitudes unless ``signed``) and the centroid's
    error. A module-level function of plain data: a recorder process runs it
    (station.viz.channels.JsonChannel.log_encoded)."""
    width = 3 * n
    for k, (t_s, (tx, ty)) in enumerate(zip(times_s, targets, strict=True)):
        row = poses[k * width:(k + 1) * width]
        xs, ys = row[0::3], row[1::3]
        shape = shape_values(row, n)
        betas = shape[n - 1:] if signed else [abs(b) for b in shape[n - 1:]]
        yield dumps({"t_s": t_s, "x_m": xs, "y_m": ys, "heading_rad": row[2::3], "target_x_m": tx, "target_y_m": ty,
                     "centroid_error_x_m": sum(xs) / n - tx, "centroid_error_y_m": sum(ys) / n - ty,
                     "sides_m": shape[:n - 1], "betas_rad": betas}), int(round(t_s * 1e9))


def robot_documents(t_s: float, t_ns: int, outputs: list[tuple[int, tuple[float, float], bool]],
                    flags: dict[int, str]) -> Iterator[tuple[bytes, int]]:
    """The /hil/robots document at t_s: each robot's wheel duties, CS_ROBOT_STATUS flags (and by name: ``flags``,
    bit -> name), firmware down (``outputs``: RobotOutput's fields). A module-level function of plain data (see
    truth_documents)."""
    robots = []
    for k, (status_flags, duties, down) in enumerate(outputs):
        entry: dict[str, Any] = {"id": k + 1, "duty_left": duties[0], "duty_right": duties[1],
                                 "status_flags": status_flags, "down": down}
        for bit, name in flags.items():
            entry[name] = bool(status_flags & bit)
        robots.append(entry)
    yield dumps({"t_s": t_s, "robots": robots}), t_ns


class HilViz:
    """A Simulation observer publishing the ground truth and the in-process station (see the module docstring)."""

    def __init__(self, sink: ViewSink, scenario: Scenario, *, station: bool = True,
                 scene_rate_hz: float = SCENE_RATE_HZ, trail_rate_hz: float = TRAIL_RATE_HZ) -> None:
        self.sink = sink
        self._inline = not sink.worker.threaded
        self.scenario = scenario
        n = self.robot_count = len(scenario.robots)
        self.channels = sink.view_channels("/hil", n, namespace="hil/")
        per_robot = {"type": "array", "items": NUMBER}
        self.truth = self.channels.json_channel("truth", {
            "t_s": NUMBER, **{k: per_robot for k in ("x_m", "y_m", "heading_rad", "sides_m", "betas_rad")},
            "target_x_m": NUMBER, "target_y_m": NUMBER, "centroid_error_x_m": NUMBER, "centroid_error_y_m": NUMBER})
        self.robots = self.channels.json_channel("robots", {"t_s": NUMBER, "robots": {"type": "array"}})
        self._flags = status_flag_names()
        self.link = self.channels.json_channel("link", {"t_s": NUMBER, "kind": {"type": "string"},
                                                        "counters": {"type": "object"}})
        self._obstacles = scenario_obstacles(scenario)
        self.with_station = station
        self.station_view: StationView | None = None
        self.scene_rate_hz = scene_rate_hz
        self.trail_rate_hz = trail_rate_hz
        self._signed = scenario.mission.signed_beta or n != 3
        # In ticks, each a whole number of station cycles: the truth every cycle, the scene and the slow parts
        # (obstacles, link counters; the trails) every few.
        self._truth_every = every = max(1, round(1.0 / (scenario.station.rate_hz * TICK_S)))
        self._scene_every = every * max(1, round(1.0 / (scene_rate_hz * TICK_S * every)))
        self._slow_every = every * max(1, round(1.0 / (SLOW_RATE_HZ * TICK_S * every)))
        self._trail_every = every * max(1, round(1.0 / (trail_rate_hz * TICK_S * every)))
        self._events_seen = 0
        self._events_shown: deque[list[Any]] = deque(maxlen=EVENTS_SHOWN)
        self._truths: list[TruthSample] = []  # the truth series' samples not handed over yet
        self.latest: dict[str, Any] | None = None  # the last truth scene as console state (see console_state)
        self.console_enabled = False  # build the console's state at the scene rate (hil serve --console)
        self.console: ConsoleServer | None = None

    # -- RunObserver ---------------------------------------------------------------------------------------------
    def on_start(self, sim: Simulation) -> None:
        if self.with_station and sim.runtime is not None:
            self.station_view = StationView(self.sink, sim.runtime, scene_rate_hz=self.scene_rate_hz,
                                            trail_rate_hz=self.trail_rate_hz)
        sc = self.scenario
        self.sink.worker.submit(self.channels.message, f"scenario {sc.name}: {sc.description}", 0)

    def on_station(self, sim: Simulation, status: RuntimeStatus) -> None:
        if self.station_view is not None:
            self.station_view.publish(status)

    def on_tick(self, sim: Simulation, k: int) -> None:
        """Decide what is due, take the sample out of the timeline and hand it over; in a lockstep run, then build
        one message while the firmware computes (see the module docstring)."""
        worker = self.sink.worker
        if k % self._truth_every:
            # No station cycle on this tick, so nothing to overlap the firmware's work with but one job: a station
            # cycle's jobs spread over the ticks up to the next one.
            if self._inline:
                worker.run_next()
            return
        events = sim.timeline.events
        if len(events) > self._events_seen:
            worker.submit(self._messages, events[self._events_seen:])
            self._events_seen = len(events)
        if k > 0:
            tl = sim.timeline
            scene = k % self._scene_every == 0
            # The robots' outputs only go out with the scene (the truth series has none).
            sample = TruthSample(tl.t_s[-1], tl.robots[-1], tl.target[-1], sim.robot_outputs() if scene else (),
                                 time.time() if sim.paced else math.nan)
            self._truths.append(sample)
            if scene or len(self._truths) >= MAX_TRUTH_BATCH:  # the series go out in one job, a scene's worth
                worker.submit(self._publish_truths, self._truths)
                self._truths = []
            if scene:  # small jobs: a lockstep loop runs one a tick
                t_ns = int(round(sample.t_s * 1e9))
                worker.submit(self._publish_scene, sample)
                worker.submit(self.channels.publish_transform, t_ns)
                worker.submit(self._publish_robots, sample, t_ns)
                if k % self._trail_every == 0:
                    worker.submit(self.channels.publish_trails, t_ns)
                if k % self._slow_every == 0:
                    worker.submit(self.channels.publish_obstacles, self._obstacles, t_ns)
                    worker.submit(self._publish_link, sample.t_s, asdict(sim.link_record()))
        if self._inline and worker.backlog:
            if not sim.tick_by_tick:
                worker.drain()  # the engine runs the ticks up to the next station cycle in one call: nothing overlaps
            while worker.backlog > MAX_BACKLOG:
                worker.run_next()

    def on_end(self, sim: Simulation) -> None:
        if self.station_view is not None:
            self.station_view.flush()
        world = sim.world
        ts = world.target_state()
        sample = TruthSample(sim.sim_time_s, world.poses(), (ts.x_m, ts.y_m) if ts is not None else (math.nan,) * 2,
                             sim.robot_outputs())
        self._truths.append(sample)
        self.sink.worker.submit(self._publish_truths, self._truths)
        self._truths = []
        self.sink.worker.submit(self._publish_link, sample.t_s, asdict(sim.link_record()))
        self.sink.worker.submit(self.channels.message, f"run ended at {sim.sim_time_s:.2f} s",
                                int(round(sim.sim_time_s * 1e9)))
        self.sink.worker.drain()

    # -- the publishing (the worker's thread, or the loop's) -----------------------------------------------------
    def _messages(self, events: list[Any]) -> None:
        for e in events:
            self.channels.message(e.text, int(round(e.t_s * 1e9)))
            self._events_shown.append([e.t_s, e.text])

    def _publish_truths(self, samples: list[TruthSample]) -> None:
        """The truth series, one message per sample (a batch of the station's cycles in one job: one call rather
        than one a cycle, the run's loop in between), encoded where the file is written (truth_documents)."""
        if samples and self.truth.has_sinks():
            self.truth.log_encoded(truth_documents, [s.t_s for s in samples], self.robot_count,
                                   np.concatenate([s.poses.ravel() for s in samples]).tolist(),
                                   [s.target_xy for s in samples], self._signed)

    def _publish_robots(self, sample: TruthSample, t_ns: int) -> None:
        """What each robot's firmware puts out (robot_documents), encoded where the messages are written."""
        if self.robots.has_sinks():
            self.robots.log_encoded(robot_documents, sample.t_s, t_ns, [tuple(o) for o in sample.outputs],
                                    self._flags)

    def _publish_scene(self, sample: TruthSample) -> None:
        t_ns = int(round(sample.t_s * 1e9))
        if not self.console_enabled:  # the frame is made where the scene is built (a recorder process, or here)
            self.channels.publish_scene_of(truth_scene, t_ns, *truth_scene_args(self.scenario, sample, self._obstacles))
            return
        frame = truth_frame(self.scenario, sample, self._obstacles)  # the console's state needs it here too
        self.channels.publish_scene(frame, t_ns)
        self.latest = self._console_state(frame, sample)
        if self.console is not None:
            self.console.push(self.latest)

    def _publish_link(self, t_s: float, link: dict[str, Any]) -> None:
        if self.link.has_sinks():
            kind = link.pop("kind")
            self.link.log(dumps({"t_s": t_s, "kind": kind, "counters": link}), int(round(t_s * 1e9)))

    def _console_state(self, frame: SceneFrame, sample: TruthSample) -> dict[str, Any]:
        robots = []
        for k, (pose, out) in enumerate(zip(frame.robots, sample.outputs, strict=True)):
            x, y, th = pose if pose is not None else (None, None, None)
            robots.append({"id": k + 1, "x": x, "y": y, "th": th, "alive": not out.down, "age_s": 0.0,
                           "armed": bool(out.status_flags & STATUS_ARMED),
                           "failsafe": bool(out.status_flags & STATUS_FAILSAFE), "rate_hz": None, "rejected": 0})
        mission = self.scenario.mission.name
        return {**frame_state(frame), "phase": "ground truth", "fault": None, "robots": robots,
                "tracking_error_m": None, "errors": {}, "missions": [mission], "mission": mission, "estopped": False,
                "source": "truth", "events": list(self._events_shown), "wall_time_s": sample.wall_time_s}

    def close(self) -> None:
        """Stop the console, finish the MCAP file, stop the Foxglove server; safe to call twice."""
        if self.console is not None:
            self.sink.worker.drain()  # what the console's loop was given runs there, in order
            self.sink.worker.run_in(None)
            self.console.stop()
            self.console = None
        self.sink.close()

    def console_state(self) -> dict[str, Any]:
        """The ground truth as the console's state message (view only; the latest scene)."""
        return self.latest or {"t_s": 0.0, "phase": "starting", "fault": None, "robots": [], "target": None,
                               "obstacles": [], "desired": None, "cluster": None, "missions": [], "mission": "",
                               "estopped": False, "source": "truth", "events": []}


def attach(sim: Simulation, *, mcap_path: Path | None = None, foxglove: tuple[str, int] | None = None,
           console: tuple[str, int] | None = None, log: Callable[[str], None] = print) -> HilViz | None:
    """Observe ``sim`` with the sinks asked for: an MCAP file, the live Foxglove server at (host, port), the console
    at (host, port; view only: the ground truth). None when nothing is asked for. A run paced to the wall clock
    (hil serve) builds the messages in a publishing thread, a lockstep run in its loop (see the module docstring).
    Raises BindError or ConsoleError (one line) and leaves nothing open then; close() the result after the run."""
    if mcap_path is None and foxglove is None and console is None:
        return None
    live = foxglove is not None or console is not None
    # A file of a lockstep run: the scene and the trails at the FILE_ rates (the series keep the station's rate),
    # written by a recorder process when it is the only sink (station.viz.recorder: the loop only hands records over).
    sink: ViewSink = RecorderSink(preload=ENCODERS) if mcap_path is not None and not live and not sim.paced \
        else VizSink(threaded=sim.paced)
    viz = HilViz(sink, sim.scenario,
                 scene_rate_hz=SCENE_RATE_HZ if live else FILE_SCENE_RATE_HZ,
                 trail_rate_hz=TRAIL_RATE_HZ if live else FILE_TRAIL_RATE_HZ)
    try:
        if mcap_path is not None:
            viz.sink.open_mcap(mcap_path)
        if foxglove is not None:
            warn_if_exposed("the Foxglove server", *foxglove, log)
            port = viz.sink.serve(*foxglove, name=f"clusterspace hil {sim.scenario.name}")
            log(f"hil: Foxglove: open a connection to ws://{url_host(foxglove[0])}:{port} "
                "(layout docs/foxglove/clusterspace.json)")
        if console is not None:
            from station.viz.console import ConsoleServer, describe  # aiohttp loads only for a console

            warn_if_exposed("the console", *console, log)
            viz.console_enabled = True
            viz.console = ConsoleServer(*console, token=None, state=viz.console_state, control=None,
                                        title=f"clusterspace HIL ground truth: {sim.scenario.name}", log=log)
            viz.console.start()
            viz.sink.worker.run_in(viz.console.post)  # the publishing jobs run in its loop (PublishWorker.run_in)
            log(f"hil: {describe(viz.console)} (ground truth; the controls are on the station's console)")
    except BaseException:
        viz.close()
        raise
    sim.observers.append(viz)
    return viz
