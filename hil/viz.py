"""The HIL's live views: the ground truth under ``/hil`` (scene, trails, truth series, radio or CAN counters, the
run's events) and, when the station runs in the process (``hil run``), the station's own view under ``/station``
(station.viz.StationView), on one foxglove context with its sinks: ``DIR/run.mcap`` stamped with simulated time,
and/or the live Foxglove server. A Simulation observer (hil.sim.RunObserver); nothing here reads the signing key.

    viz = HilViz(VizSink(), robot_count=len(scenario.robots))
    viz.sink.open_mcap(out / "run.mcap")
    sim.observers.append(viz)
    sim.run()              # on_end finishes the file

Rates: truth at the station's rate (every station cycle's tick, 20 Hz), the scene at 10 Hz live and 5 Hz in the run.mcap
of a lockstep run, the trails and the link counters at 1 Hz; ``make bench`` measures what it costs a run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hil.world import TargetState
from station.runtime import RuntimeStatus
from station.viz.channels import NUMBER, SCENE_RATE_HZ, TRAIL_RATE_HZ, ViewChannels, dumps
from station.viz.console import ConsoleServer, describe
from station.viz.scene import Disc, SceneBuilder, SceneFrame, TrailRecorder, frame_state
from station.viz.sinks import VizSink, parse_bind, warn_if_exposed
from station.viz.station_view import StationView

if TYPE_CHECKING:
    from hil.sim import Simulation

__all__ = ["HilViz", "TruthSnapshot", "attach", "snapshot", "truth_frame"]

CS_ROBOT_STATUS_FAILSAFE = 1
CS_ROBOT_STATUS_ARMED = 16
FILE_SCENE_RATE_HZ = 5.0  # run.mcap of a lockstep run: the scene decimated (make bench: it keeps the run's speed)
TICK_S = 0.01


@dataclass(frozen=True)
class TruthSnapshot:
    """The ground truth at one tick, copied out of the Simulation (so a worker thread can use it)."""

    t_s: float
    poses: list[list[float]]
    outputs: list[tuple[int, tuple[float, float], bool]]
    target: TargetState | None


def snapshot(sim: Simulation) -> TruthSnapshot:
    return TruthSnapshot(sim.sim_time_s, sim.world.poses().tolist(), sim.robot_outputs(), sim.world.target_state())


def truth_frame(sim: Simulation, snap: TruthSnapshot | None = None) -> SceneFrame:
    """The ground-truth scene of a running Simulation (now, or at ``snap``): true poses (red: failsafe or firmware
    down), the true target with its scenario radii, the obstacles, the true cluster frame (three robots or more)."""
    snap = snap or snapshot(sim)
    sc = sim.scenario
    robots = tuple((p[0], p[1], p[2]) for p in snap.poses)
    alerts = tuple(bool(status & CS_ROBOT_STATUS_FAILSAFE) or down for status, _, down in snap.outputs)
    ts = snap.target
    spec = sc.target
    target = None if ts is None else Disc(ts.x_m, ts.y_m, spec.body_radius_m, spec.avoid_radius_m,
                                          spec.detect_radius_m)
    obstacles = tuple(Disc(o.x_m, o.y_m, o.radius_m, o.avoid_radius_m, o.detect_radius_m) for o in sc.obstacles)
    cluster = None
    if len(robots) >= 3:
        n = len(robots)
        xc, yc = sum(p[0] for p in robots) / n, sum(p[1] for p in robots) / n
        x1, y1 = robots[0][0], robots[0][1]
        # thc of DESIGN.md, for any number of robots: the direction from the others' mean to robot 1.
        cluster = (xc, yc, math.atan2((n - 1) * x1 - sum(p[0] for p in robots[1:]),
                                      (n - 1) * y1 - sum(p[1] for p in robots[1:])))
    return SceneFrame(t_s=snap.t_s, robots=robots, alerts=alerts, target=target, obstacles=obstacles,
                      cluster=cluster, desired=None, body_radius_m=sim.world.params.body_radius_m)


def _counters(obj: Any) -> dict[str, Any]:
    """Every counter an object exposes (a dataclass's fields, else its public numeric attributes)."""
    if is_dataclass(obj):
        return {f.name: getattr(obj, f.name) for f in fields(obj)}
    return {k: v for k, v in vars(obj).items() if not k.startswith("_") and isinstance(v, int | float)}


def _shape(robots: list[list[float]]) -> tuple[float, float, float]:
    """(p, q, beta) of the first three robots (NaN with fewer)."""
    if len(robots) < 3:
        return math.nan, math.nan, math.nan
    (x1, y1, _), (x2, y2, _), (x3, y3, _) = robots[0], robots[1], robots[2]
    p, q = math.hypot(x2 - x1, y2 - y1), math.hypot(x3 - x1, y3 - y1)
    ax, ay, bx, by = x2 - x1, y2 - y1, x3 - x1, y3 - y1
    return p, q, abs(math.atan2(ax * by - ay * bx, ax * bx + ay * by))


class HilViz:
    """A Simulation observer publishing the ground truth and the in-process station (see the module docstring)."""

    def __init__(self, sink: VizSink, robot_count: int, *, station: bool = True,
                 scene_rate_hz: float = SCENE_RATE_HZ) -> None:
        self.sink = sink
        self.channels = ViewChannels(sink.context, "/hil")
        per_robot = {"type": "array", "items": NUMBER}
        self.truth = self.channels.json_channel("truth", {
            "t_s": NUMBER, **{k: per_robot for k in ("x_m", "y_m", "heading_rad", "duty_left", "duty_right",
                                                       "status_flags", "down")},
            "target_x_m": NUMBER, "target_y_m": NUMBER,
            "centroid_error_x_m": NUMBER, "centroid_error_y_m": NUMBER, "p_m": NUMBER, "q_m": NUMBER,
            "beta_rad": NUMBER})
        self.link = self.channels.json_channel("link", {"t_s": NUMBER, "kind": {"type": "string"},
                                                        "counters": {"type": "object"}})
        self.builder = SceneBuilder(robot_count, namespace="hil/")
        self.trails = TrailRecorder(robot_count)
        self.target_trail = TrailRecorder(1)
        self.with_station = station
        self.station_view: StationView | None = None
        self.scene_rate_hz = scene_rate_hz
        self._scene_every = max(1, round(1.0 / (scene_rate_hz * TICK_S)))
        self._trail_every = max(1, round(1.0 / (TRAIL_RATE_HZ * TICK_S)))
        self._truth_every = 5
        self._ticks = 0
        self._events_seen = 0
        self.latest: dict[str, Any] | None = None  # the last truth scene as console state (see console_state)
        self.console_enabled = False  # build the console's state at the scene rate (hil serve --console)
        self.console: ConsoleServer | None = None

    # -- RunObserver ---------------------------------------------------------------------------------------------
    def on_start(self, sim: Simulation) -> None:
        self._truth_every = max(1, round(1.0 / (sim.scenario.station.rate_hz * TICK_S)))
        runtime = getattr(sim, "runtime", None)
        if self.with_station and runtime is not None:
            self.station_view = StationView(self.sink, runtime, scene_rate_hz=self.scene_rate_hz)
        self.sink.worker.submit(self.channels.message, f"scenario {sim.scenario.name}: {sim.scenario.description}", 0)

    def on_station(self, sim: Simulation, status: RuntimeStatus) -> None:
        if self.station_view is not None:
            self.station_view.publish(status)

    def on_tick(self, sim: Simulation) -> None:
        """Cheap in the run's loop: decide what is due, copy the truth out, hand it to the worker thread."""
        k = self._ticks
        self._ticks += 1
        truth_due, scene_due, slow_due = (k % self._truth_every == 0, k % self._scene_every == 0,
                                          k % self._trail_every == 0)
        events = sim.recording.events
        if len(events) > self._events_seen:
            self.sink.worker.submit(self._messages, events[self._events_seen:])
            self._events_seen = len(events)
        if truth_due or scene_due:
            self.sink.worker.submit(self._publish, sim, snapshot(sim), truth_due, scene_due, slow_due,
                                    self._link_counters(sim) if slow_due else None)

    def on_end(self, sim: Simulation) -> None:
        t_ns = int(round(sim.sim_time_s * 1e9))
        self.sink.worker.submit(self._publish, sim, snapshot(sim), True, False, False, self._link_counters(sim))
        self.sink.worker.submit(self.channels.message, f"run ended at {sim.sim_time_s:.2f} s", t_ns)
        self.sink.worker.drain()

    # -- the worker thread ---------------------------------------------------------------------------------------
    def _messages(self, events: list[tuple[float, str]]) -> None:
        for t_s, text in events:
            self.channels.message(text, int(round(t_s * 1e9)))

    def _publish(self, sim: Simulation, snap: TruthSnapshot, truth_due: bool, scene_due: bool, slow_due: bool,
                 link: dict[str, Any] | None) -> None:
        t_ns = int(round(snap.t_s * 1e9))
        if truth_due:
            self._publish_truth(snap, t_ns)
        if scene_due:
            frame = truth_frame(sim, snap)
            self.trails.sample(frame.t_s, [(p[0], p[1]) for p in frame.robots if p is not None])
            self.target_trail.sample(frame.t_s, [None if frame.target is None else (frame.target.x_m,
                                                                                      frame.target.y_m)])
            ch = self.channels
            if ch.scene.has_sinks():
                ch.scene.log(self.builder.scene(frame, t_ns), log_time=t_ns)
            if frame.cluster is not None and ch.tf.has_sinks():
                ch.tf.log(self.builder.cluster_transform(frame.cluster, t_ns), log_time=t_ns)
            if self.console_enabled:
                self.latest = self._console_state(sim, frame, snap)
        if slow_due and self.channels.trails.has_sinks():
            self.channels.trails.log(self.builder.trails(self.trails, self.target_trail, t_ns), log_time=t_ns)
        if link is not None and self.link.has_sinks():
            self.link.log(dumps({"t_s": snap.t_s, **link}), log_time=t_ns)

    # -- parts ---------------------------------------------------------------------------------------------------
    def _publish_truth(self, snap: TruthSnapshot, t_ns: int) -> None:
        if not self.truth.has_sinks():
            return
        poses = snap.poses
        ts = snap.target
        n = len(poses)
        xs, ys = [p[0] for p in poses], [p[1] for p in poses]
        xc, yc = sum(xs) / n, sum(ys) / n
        p, q, beta = _shape(poses)
        doc = {"t_s": snap.t_s, "x_m": xs, "y_m": ys, "heading_rad": [p[2] for p in poses],
               "duty_left": [o[1][0] for o in snap.outputs], "duty_right": [o[1][1] for o in snap.outputs],
               "status_flags": [o[0] for o in snap.outputs], "down": [o[2] for o in snap.outputs],
               "target_x_m": ts.x_m if ts else None, "target_y_m": ts.y_m if ts else None,
               "centroid_error_x_m": xc - ts.x_m if ts else None, "centroid_error_y_m": yc - ts.y_m if ts else None,
               "p_m": p, "q_m": q, "beta_rad": beta}
        self.truth.log(dumps(doc), log_time=t_ns)

    @staticmethod
    def _link_counters(sim: Simulation) -> dict[str, Any] | None:
        """The radio's or CAN bus's counters now (copied in the run's thread)."""
        model = sim.radio if sim.radio is not None else sim.canbus
        if model is None:
            return None
        return {"kind": sim.options.link, "utilization": model.utilization(), "counters": _counters(model.counters)}

    def _console_state(self, sim: Simulation, frame: SceneFrame, snap: TruthSnapshot) -> dict[str, Any]:
        robots = []
        for k, (pose, (status, _, down)) in enumerate(zip(frame.robots, snap.outputs, strict=False)):
            x, y, th = pose if pose is not None else (None, None, None)
            robots.append({"id": k + 1, "x": x, "y": y, "th": th, "alive": not down, "age_s": 0.0,
                           "armed": bool(status & CS_ROBOT_STATUS_ARMED),
                           "failsafe": bool(status & CS_ROBOT_STATUS_FAILSAFE), "rate_hz": None, "rejected": 0})
        return {**frame_state(frame), "phase": "ground truth", "fault": None, "robots": robots,
                "tracking_error_m": None, "errors": {}, "missions": [sim.scenario.mission.name],
                "mission": sim.scenario.mission.name, "estopped": False, "source": "truth",
                "events": [list(e) for e in sim.recording.events[-12:]]}

    def close(self) -> None:
        """Stop the console, finish the MCAP file, stop the Foxglove server; safe to call twice."""
        if self.console is not None:
            self.console.stop()
            self.console = None
        self.sink.close()

    def console_state(self) -> dict[str, Any]:
        """The ground truth as the console's state message (view only; the latest scene, 10 Hz)."""
        return self.latest or {"t_s": 0.0, "phase": "starting", "fault": None, "robots": [], "target": None,
                               "obstacles": [], "desired": None, "cluster": None, "missions": [], "mission": "",
                               "estopped": False, "source": "truth", "events": []}


def attach(sim: Simulation, *, mcap_path: Path | None = None, foxglove: str | None = None,
           console: str | None = None, log: Callable[[str], None] = print, threaded: bool | None = None
           ) -> HilViz | None:
    """Observe ``sim`` with the sinks asked for: an MCAP file, the live Foxglove server (HOST:PORT), the console
    (HOST:PORT; view only: the ground truth). None when nothing is asked for. threaded (default: only with a
    live sink, i.e. a run paced to the wall clock) builds the messages in a thread of their own (PublishWorker).
    Raises BindError or ConsoleError (one line) and leaves nothing open then; close() the result after the run."""
    if mcap_path is None and not foxglove and not console:
        return None
    foxglove_at = parse_bind(foxglove, "--foxglove") if foxglove else None
    console_at = parse_bind(console, "--console") if console else None
    live = bool(foxglove or console)
    # A file of a lockstep run: the scene at FILE_SCENE_RATE_HZ (the series keep the station's rate); live: 10 Hz.
    viz = HilViz(VizSink(threaded=live if threaded is None else threaded), robot_count=len(sim.scenario.robots),
                 scene_rate_hz=SCENE_RATE_HZ if live else FILE_SCENE_RATE_HZ)
    try:
        if mcap_path is not None:
            viz.sink.open_mcap(mcap_path)
        if foxglove_at is not None:
            warn_if_exposed("the Foxglove server", *foxglove_at, log)
            port = viz.sink.serve(*foxglove_at, name=f"clusterspace hil {sim.scenario.name}")
            log(f"hil: Foxglove: open a connection to ws://{foxglove_at[0]}:{port} "
                "(layout docs/foxglove/clusterspace.json)")
        if console_at is not None:
            warn_if_exposed("the console", *console_at, log)
            viz.console_enabled = True
            viz.console = ConsoleServer(*console_at, token=None, state=viz.console_state, control=None,
                                        title=f"clusterspace HIL ground truth: {sim.scenario.name}", log=log)
            viz.console.start()
            log(f"hil: {describe(viz.console)} (ground truth; the controls are on the station's console)")
    except BaseException:
        viz.close()
        raise
    sim.observers.append(viz)
    return viz
