"""The HIL's live views: the ground truth under ``/hil`` (scene, trails, truth series, radio or CAN counters, the
run's events) and, when the station runs in the process (``hil run``), the station's own view under ``/station``
(station.viz.StationView), on one foxglove context with its sinks: ``DIR/run.mcap`` stamped with simulated time,
and/or the live Foxglove server. A Simulation observer (hil.sim.RunObserver); nothing here reads the signing key.

    viz = HilViz(VizSink(), robot_count=len(scenario.robots))
    viz.sink.open_mcap(out / "run.mcap")
    sim.observers.append(viz)
    sim.run()              # on_end finishes the file

Rates: truth at the station's rate (every station cycle's tick, 20 Hz), the scene at 10 Hz, the trails and the link
counters at 1 Hz; ``make bench`` measures what it costs a run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from station.runtime import RuntimeStatus
from station.viz.channels import NUMBER, SCENE_RATE_HZ, TRAIL_RATE_HZ, ViewChannels, dumps, json_number
from station.viz.console import ConsoleServer, describe
from station.viz.scene import Disc, SceneBuilder, SceneFrame, TrailRecorder, frame_state
from station.viz.sinks import VizSink, parse_bind, warn_if_exposed
from station.viz.station_view import StationView

if TYPE_CHECKING:
    from hil.sim import Simulation

__all__ = ["HilViz", "attach", "truth_frame"]

CS_ROBOT_STATUS_FAILSAFE = 1
CS_ROBOT_STATUS_ARMED = 16
TICK_S = 0.01


def truth_frame(sim: Simulation) -> SceneFrame:
    """The ground-truth scene of a running Simulation: true poses (red: failsafe or firmware down), the true target
    with its scenario radii, the obstacles, the true cluster frame (three robots or more)."""
    sc = sim.scenario
    poses = sim.world.poses()
    robots = tuple((float(p[0]), float(p[1]), float(p[2])) for p in poses)
    outputs = sim.robot_outputs()
    alerts = tuple(bool(status & CS_ROBOT_STATUS_FAILSAFE) or down for status, _, down in outputs)
    ts = sim.world.target_state()
    spec = sc.target
    target = None if ts is None else Disc(ts.x_m, ts.y_m, spec.body_radius_m, spec.avoid_radius_m,
                                          spec.detect_radius_m)
    obstacles = tuple(Disc(o.x_m, o.y_m, o.radius_m, o.avoid_radius_m, o.detect_radius_m) for o in sc.obstacles)
    cluster = None
    if len(robots) >= 3:
        xc = sum(p[0] for p in robots) / len(robots)
        yc = sum(p[1] for p in robots) / len(robots)
        x1, y1 = robots[0][0], robots[0][1]
        others = robots[1:]
        cluster = (xc, yc, math.atan2((len(robots) - 1) * x1 - sum(p[0] for p in others),
                                      (len(robots) - 1) * y1 - sum(p[1] for p in others)))
    return SceneFrame(t_s=sim.sim_time_s, robots=robots, alerts=alerts, target=target, obstacles=obstacles,
                      cluster=cluster, desired=None, body_radius_m=sim.world.params.body_radius_m)


def _counters(obj: Any) -> dict[str, Any]:
    """Every counter an object exposes (a dataclass's fields, else its public numeric attributes)."""
    if is_dataclass(obj):
        return {f.name: getattr(obj, f.name) for f in fields(obj)}
    return {k: v for k, v in vars(obj).items() if not k.startswith("_") and isinstance(v, int | float)}


def _shape(robots: tuple[tuple[float, float, float], ...]) -> tuple[float, float, float]:
    """(p, q, beta) of the first three robots (NaN with fewer)."""
    if len(robots) < 3:
        return math.nan, math.nan, math.nan
    (x1, y1, _), (x2, y2, _), (x3, y3, _) = robots[:3]
    p, q = math.hypot(x2 - x1, y2 - y1), math.hypot(x3 - x1, y3 - y1)
    ax, ay, bx, by = x2 - x1, y2 - y1, x3 - x1, y3 - y1
    return p, q, abs(math.atan2(ax * by - ay * bx, ax * bx + ay * by))


class HilViz:
    """A Simulation observer publishing the ground truth and the in-process station (see the module docstring)."""

    def __init__(self, sink: VizSink, robot_count: int, *, station: bool = True) -> None:
        self.sink = sink
        self.channels = ViewChannels(sink.context, "/hil")
        robot = {"type": "object", "properties": {k: NUMBER for k in (
            "x_m", "y_m", "heading_rad", "duty_left", "duty_right", "status_flags")}}
        self.truth = self.channels.json_channel("truth", {
            "t_s": NUMBER, "robots": {"type": "array", "items": robot}, "target_x_m": NUMBER, "target_y_m": NUMBER,
            "centroid_error_x_m": NUMBER, "centroid_error_y_m": NUMBER, "p_m": NUMBER, "q_m": NUMBER,
            "beta_rad": NUMBER})
        self.link = self.channels.json_channel("link", {"t_s": NUMBER, "kind": {"type": "string"},
                                                        "counters": {"type": "object"}})
        self.builder = SceneBuilder(robot_count, namespace="hil/")
        self.trails = TrailRecorder(robot_count)
        self.target_trail = TrailRecorder(1)
        self.with_station = station
        self.station_view: StationView | None = None
        self._scene_every = max(1, round(1.0 / (SCENE_RATE_HZ * TICK_S)))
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
            self.station_view = StationView(self.sink.context, runtime)
        self.channels.message(f"scenario {sim.scenario.name}: {sim.scenario.description}", 0)

    def on_station(self, sim: Simulation, status: RuntimeStatus) -> None:
        if self.station_view is not None:
            self.station_view.publish(status)

    def on_tick(self, sim: Simulation) -> None:
        k = self._ticks
        self._ticks += 1
        t_ns = int(round(sim.sim_time_s * 1e9))
        if k % self._truth_every == 0:
            self._publish_truth(sim, t_ns)
        if len(sim.recording.events) > self._events_seen:
            for t_s, text in sim.recording.events[self._events_seen:]:
                self.channels.message(text, int(round(t_s * 1e9)))
            self._events_seen = len(sim.recording.events)
        if k % self._scene_every == 0:
            frame = truth_frame(sim)
            self.trails.sample(frame.t_s, [(p[0], p[1]) for p in frame.robots if p is not None])
            self.target_trail.sample(frame.t_s, [None if frame.target is None else (frame.target.x_m,
                                                                                      frame.target.y_m)])
            ch = self.channels
            if ch.scene.has_sinks():
                ch.scene.log(self.builder.scene(frame, t_ns), log_time=t_ns)
            if frame.cluster is not None and ch.tf.has_sinks():
                ch.tf.log(self.builder.cluster_transform(frame.cluster, t_ns), log_time=t_ns)
            if self.console_enabled:
                self.latest = self._console_state(sim, frame)
        if k % self._trail_every == 0:
            if self.channels.trails.has_sinks():
                self.channels.trails.log(self.builder.trails(self.trails, self.target_trail, t_ns), log_time=t_ns)
            self._publish_link(sim, t_ns)

    def on_end(self, sim: Simulation) -> None:
        t_ns = int(round(sim.sim_time_s * 1e9))
        self._publish_truth(sim, t_ns)
        self._publish_link(sim, t_ns)
        self.channels.message(f"run ended at {sim.sim_time_s:.2f} s", t_ns)

    # -- parts ---------------------------------------------------------------------------------------------------
    def _publish_truth(self, sim: Simulation, t_ns: int) -> None:
        if not self.truth.has_sinks():
            return
        poses = sim.world.poses()
        outputs = sim.robot_outputs()
        robots = tuple((float(p[0]), float(p[1]), float(p[2])) for p in poses)
        rows = ",".join(
            f'{{"x_m":{json_number(p[0])},"y_m":{json_number(p[1])},"heading_rad":{json_number(p[2])},'
            f'"duty_left":{json_number(duties[0])},"duty_right":{json_number(duties[1])},"status_flags":{status},'
            f'"down":{"true" if down else "false"}}}' for p, (status, duties, down) in zip(robots, outputs,
                                                                                         strict=False))
        ts = sim.world.target_state()
        tx, ty = (ts.x_m, ts.y_m) if ts is not None else (math.nan, math.nan)
        xc = sum(p[0] for p in robots) / len(robots)
        yc = sum(p[1] for p in robots) / len(robots)
        p, q, beta = _shape(robots)
        line = (f'{{"t_s":{json_number(sim.sim_time_s)},"robots":[{rows}],"target_x_m":{json_number(tx)},'
                f'"target_y_m":{json_number(ty)},"centroid_error_x_m":{json_number(xc - tx)},'
                f'"centroid_error_y_m":{json_number(yc - ty)},"p_m":{json_number(p)},"q_m":{json_number(q)},'
                f'"beta_rad":{json_number(beta)}}}')
        self.truth.log(line.encode(), log_time=t_ns)

    def _publish_link(self, sim: Simulation, t_ns: int) -> None:
        if not self.link.has_sinks():
            return
        model = sim.radio if sim.radio is not None else sim.canbus
        if model is None:
            return
        self.link.log(dumps({"t_s": sim.sim_time_s, "kind": sim.options.link, "utilization": model.utilization(),
                             "counters": _counters(model.counters)}), log_time=t_ns)

    def _console_state(self, sim: Simulation, frame: SceneFrame) -> dict[str, Any]:
        robots = []
        for k, (pose, (status, _, down)) in enumerate(zip(frame.robots, sim.robot_outputs(), strict=False)):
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
           console: str | None = None, log: Callable[[str], None] = print) -> HilViz | None:
    """Observe ``sim`` with the sinks asked for: an MCAP file, the live Foxglove server (HOST:PORT), the console
    (HOST:PORT; view only: the ground truth). None when nothing is asked for. Raises BindError or ConsoleError (one
    line) and leaves nothing open then; close() the result after the run."""
    if mcap_path is None and not foxglove and not console:
        return None
    foxglove_at = parse_bind(foxglove, "--foxglove") if foxglove else None
    console_at = parse_bind(console, "--console") if console else None
    viz = HilViz(VizSink(), robot_count=len(sim.scenario.robots))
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
