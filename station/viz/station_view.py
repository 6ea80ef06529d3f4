"""The station's view on its channels: what StationRuntime knows after each cycle, published under ``/station``.

    viz = VizSink(); viz.open_mcap(path)
    view = StationView(viz, runtime, time_offset_s=0.0)   # simulated time: stamps = station time
    status = runtime.cycle(); view.publish(status)

The station's loop only hands each cycle's immutable status over; the sink's worker builds and writes the messages (in
its thread, or where a lockstep loop has time to spare), or hands them to a recorder process (station.viz.recorder). Per
cycle only the status series is encoded (one small JSON document); the scene follows at SCENE_RATE_HZ, the robots'
health and the link's counters at HEALTH_RATE_HZ, the trails at TRAIL_RATE_HZ (or the rate given), the obstacles at
SLOW_RATE_HZ (``make bench-viz`` measures the cost). A channel that no sink listens to (a Foxglove server without
clients) costs nothing. The signing key never enters any of it: the view reads the runtime's status, mission and step
result only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import fields
from typing import Any

import numpy as np
from foxglove.messages import LogLevel

from station.cluster import SingularConfigurationError
from station.cluster_n import check_formation, inverse_values, regulated_names, split
from station.constants import ROBOT, STATUS_FAILSAFE
from station.cycle import StepResult
from station.missions import Mission
from station.runtime import RuntimeStatus, StationRuntime
from station.viz.channels import (
    HEALTH_RATE_HZ,
    NUMBER,
    SCENE_RATE_HZ,
    SLOW_RATE_HZ,
    TRAIL_RATE_HZ,
    dumps,
    status_flag_names,
)
from station.viz.scene import Disc, SceneFrame
from station.viz.sinks import ViewSink

MAX_BATCH = 40  # cycles collected before they are handed over (see publish), a scene due or not

__all__ = ["StationView", "desired_positions", "obstacle_discs", "station_frame", "station_scene", "station_scene_args",
           "status_documents", "status_row"]


def desired_positions(desired_c: np.ndarray, robot_count: int) -> tuple[tuple[float, float], ...] | None:
    """The robot positions of a desired cluster C (3N: xc, yc, thc, phi.., p2..pN, beta3..betaN), by the N-robot
    inverse kinematics (station.cluster_n, as station.formation.positions places a formation); None when C is not
    finite or its shape is singular."""
    n = robot_count
    c = np.asarray(desired_c, dtype=float).ravel().tolist()
    if len(c) != 3 * n or not all(map(math.isfinite, c)):
        return None
    try:
        terms = check_formation(*split(c, n))
    except SingularConfigurationError:
        return None
    r = inverse_values(c, n, terms)
    return tuple((r[k], r[k + 1]) for k in range(0, 3 * n, 3))


def obstacle_discs(mission: Mission) -> tuple[Disc, ...]:
    """The mission's obstacles with their collision (r) and influence (R) radii."""
    return tuple(Disc(o.x_m, o.y_m, 0.0, o.collision_radius_m, o.influence_radius_m) for o in mission.obstacles)


SceneArgs = tuple[Any, ...]


def station_scene_args(mission: Mission, step: StepResult | None, status: RuntimeStatus,
                       obstacles: tuple[Disc, ...]) -> SceneArgs:
    """What station_frame needs of a cycle, as plain data: the time, telemetry poses and alerts, the target
    estimate (x, y) or None with the mission's radii (r, R), the obstacles, the measured cluster (xc, yc, thc) and
    the desired C of the last step while the cluster is flying (else None), the cluster's size."""
    ta = mission.target_avoidance
    target = (status.target_position[0], status.target_position[1]) if status.target_valid else None
    cluster = desired_c = None
    if step is not None and status.phase in ("forming", "tracking"):
        m = step.measured_c
        if all(math.isfinite(v) for v in m[:3]):
            cluster = (float(m[0]), float(m[1]), float(m[2]))
        desired_c = np.asarray(step.desired_c, dtype=float).ravel().tolist()
    alerts = tuple(not r.alive or bool(r.status_flags & STATUS_FAILSAFE) for r in status.robots)
    return (status.t_s, tuple(r.pose for r in status.robots), alerts, target,
            (ta.collision_radius_m, ta.influence_radius_m), obstacles, cluster, desired_c, mission.robot_count)


def station_frame(t_s: float, robots: tuple[tuple[float, float, float] | None, ...], alerts: tuple[bool, ...],
                  target: tuple[float, float] | None, radii: tuple[float, float], obstacles: tuple[Disc, ...],
                  cluster: tuple[float, float, float] | None, desired_c: list[float] | None,
                  robot_count: int) -> SceneFrame:
    """The station's scene of station_scene_args (the desired formation by the N-robot inverse kinematics). A
    module-level function of plain data: a recorder process runs it (ViewChannels.publish_scene_of)."""
    disc = Disc(target[0], target[1], 0.0, radii[0], radii[1]) if target is not None else None
    desired = desired_positions(desired_c, robot_count) if desired_c is not None else None
    return SceneFrame(t_s=t_s, robots=robots, alerts=alerts, target=disc, obstacles=obstacles, cluster=cluster,
                      desired=desired, body_radius_m=ROBOT.body_radius_m)


def station_scene(mission: Mission, step: StepResult | None, status: RuntimeStatus,
                  obstacles: tuple[Disc, ...] | None = None) -> SceneFrame:
    """The scene as the station knows it: telemetry poses, the target estimate with the mission's radii, the
    mission's obstacles (``obstacles``: obstacle_discs(mission) made already), the measured cluster and the desired
    formation of the last step (while it is flying)."""
    discs = obstacle_discs(mission) if obstacles is None else obstacles
    return station_frame(*station_scene_args(mission, step, status, discs))


StatusRow = tuple[float, int, str, "str | None", float, tuple[float, ...], float, bool, float, float, str]


def status_row(s: RuntimeStatus, source: str) -> StatusRow:
    """What /station/status shows of one cycle's status, as plain data (see status_documents)."""
    return (s.t_s, s.cycles, s.phase, s.fault, s.tracking_error_m, s.errors, s.scale, s.target_valid,
            s.target_position[0], s.target_position[1], source)


def status_documents(rows: list[StatusRow], error_names: tuple[str, ...],
                     offset_s: float) -> Iterator[tuple[bytes, int]]:
    """The /station/status documents of status_row()s, stamped as StationView.t_ns does. A module-level function
    of plain data: a recorder process runs it (station.viz.channels.JsonChannel.log_encoded)."""
    for t_s, cycle, phase, fault, tracking, errors, scale, valid, tx, ty, source in rows:
        yield dumps({"t_s": t_s, "cycle": cycle, "phase": phase, "fault": fault, "tracking_error_m": tracking,
                     "errors": dict(zip(error_names, errors, strict=True)), "scale": scale, "target_valid": valid,
                     "target_x_m": tx, "target_y_m": ty, "source": source}), int(round((t_s + offset_s) * 1e9))


def _run_all(jobs: list[tuple[Any, ...]]) -> None:
    for fn, *args in jobs:
        fn(*args)


def _status_schema(error_names: tuple[str, ...]) -> dict[str, Any]:
    return {"t_s": NUMBER, "cycle": {"type": "integer"}, "phase": {"type": "string"},
            "fault": {"type": ["string", "null"]}, "tracking_error_m": NUMBER,
            "errors": {"type": "object", "properties": {k: NUMBER for k in error_names}}, "scale": NUMBER,
            "target_valid": {"type": "boolean"}, "target_x_m": NUMBER, "target_y_m": NUMBER,
            "source": {"type": "string"}}


class StationView:
    """Publishes a StationRuntime's cycles (see the module docstring). ``time_offset_s`` maps the runtime's clock
    to log times (0 for simulated time; the Unix time of clock zero for the wall clock); ``source`` tells what
    drives the cluster ("mission" or "pilot"), set by its owner."""

    def __init__(self, sink: ViewSink, runtime: StationRuntime, *, time_offset_s: float = 0.0,
                 scene_rate_hz: float = SCENE_RATE_HZ, trail_rate_hz: float = TRAIL_RATE_HZ) -> None:
        self._worker = sink.worker
        self.runtime = runtime
        self.time_offset_s = time_offset_s
        self.source = "mission"
        self._count = len(runtime.robot_ids)
        self.channels = sink.view_channels("/station", self._count)
        self._error_names = regulated_names(runtime.mission.robot_count)
        self.status_channel = self.channels.json_channel("status", _status_schema(self._error_names))
        self.robots_channel = self.channels.json_channel("robots", {"t_s": NUMBER, "robots": {"type": "array"}})
        self.link_channel = self.channels.json_channel("link", {"t_s": NUMBER, "counters": {"type": "object"}})
        self._scene_period_s = 1.0 / scene_rate_hz
        self._trail_period_s = 1.0 / trail_rate_hz
        self._next_scene_s = -math.inf
        self._next_trail_s = -math.inf
        self._slow_period_s = 1.0 / SLOW_RATE_HZ
        self._next_slow_s = -math.inf
        self._health_period_s = 1.0 / HEALTH_RATE_HZ
        self._next_health_s = -math.inf
        self._flags = status_flag_names()
        self._last_event: tuple[float, str] | None = None
        self._phase: str | None = None
        self._prev_health: tuple[float, list[int], int, int] | None = None
        self.published = 0
        self._discs_of: Mission | None = None  # the mission whose obstacle_discs are in _discs
        self._discs: tuple[Disc, ...] = ()
        self._batch: list[tuple[Any, ...]] = []  # jobs not handed over yet (see publish)
        self._series: list[tuple[RuntimeStatus, str]] = []  # the cycles' statuses not handed over yet
        # Called in the worker with each scene and its status once published (the console's state is built there).
        self.on_scene: Callable[[SceneFrame, RuntimeStatus], None] | None = None

    def rebind(self, runtime: StationRuntime) -> None:
        """Follow another runtime of the same cluster (after an e-stop and a restart, or a mission switch)."""
        self.runtime = runtime
        self._last_event = None

    def t_ns(self, t_s: float) -> int:
        return int(round((t_s + self.time_offset_s) * 1e9))

    def publish(self, status: RuntimeStatus) -> None:
        """Publish one cycle's status (call after every cycle): decides what is due and hands the immutable status,
        the last step and the mission to the sink's worker (see the module docstring) as small jobs: the series of
        every cycle, then at their rates the scene, the cluster's transform, the trails, the obstacles, the health
        (a lockstep loop runs one job a tick while the firmware computes: each must be short). They are handed
        over once per scene (SCENE_RATE_HZ, or MAX_BATCH cycles): a publishing thread (or the console's loop) wakes,
        and the Foxglove server's threads send, a few times a second rather than at every cycle, and the live
        series lag by at most a scene period; a lockstep loop gets the cycles' series as one job."""
        self.published += 1
        t = status.t_s
        jobs = self._batch
        self._series.append((status, self.source))
        due = t >= self._next_scene_s
        if due:
            self._next_scene_s = t + self._scene_period_s - 1e-6  # a cycle's float rounding
            t_ns = self.t_ns(t)
            jobs += [(self._publish_scene, status, self.runtime.last_step, self.runtime.mission, t_ns),
                     (self.channels.publish_transform, t_ns)]
            if t >= self._next_trail_s:
                self._next_trail_s = t + self._trail_period_s - 1e-6
                jobs.append((self.channels.publish_trails, t_ns))
            if t >= self._next_slow_s:
                self._next_slow_s = t + self._slow_period_s - 1e-6
                jobs.append((self._publish_obstacles, t_ns))
            if t >= self._next_health_s:
                self._next_health_s = t + self._health_period_s - 1e-6
                jobs.append((self._publish_health, status, t_ns))
        if due or len(self._series) >= MAX_BATCH:
            self.flush()

    def flush(self) -> None:
        """Hand over what publish() and message() collected (their owner calls it before closing the sink): the
        cycles' series as one job (they come before the scene of the last of them), then the rest."""
        series, self._series = self._series, []
        jobs, self._batch = self._batch, []
        if series:
            jobs.insert(0, (self._publish_all_series, series))
        if not jobs:
            return
        if self._worker.threaded:
            self._worker.submit(_run_all, jobs)
            return
        for job in jobs:  # a lockstep loop: one job a tick (while the firmware computes, when it runs apart)
            self._worker.submit(*job)

    def _publish_all_series(self, batch: list[tuple[RuntimeStatus, str]]) -> None:
        """The series of a batch of cycles, handed to the channel at once: their rows, encoded by status_documents
        where the messages are written (a recorder process gets one record)."""
        if self.status_channel.has_sinks():
            self.status_channel.log_encoded(status_documents, [status_row(s, source) for s, source in batch],
                                            self._error_names, self.time_offset_s)
        for status, _ in batch:
            self._events(status)

    def _publish_scene(self, status: RuntimeStatus, step: StepResult | None, mission: Mission, t_ns: int) -> None:
        if mission is not self._discs_of:
            self._discs_of, self._discs = mission, obstacle_discs(mission)
        args = station_scene_args(mission, step, status, self._discs)
        if self.on_scene is None:  # the frame is made where the scene is built (a recorder process, or here)
            self.channels.publish_scene_of(station_frame, t_ns, *args)
            return
        frame = station_frame(*args)
        self.channels.publish_scene(frame, t_ns)
        self.on_scene(frame, status)

    def _publish_obstacles(self, t_ns: int) -> None:
        self.channels.publish_obstacles(self._discs, t_ns)

    def _publish_health(self, status: RuntimeStatus, t_ns: int) -> None:
        if self.robots_channel.has_sinks() or self.link_channel.has_sinks():
            robots, link = self.health(status)
            self.robots_channel.log(dumps({"t_s": status.t_s, "robots": robots}), t_ns)
            self.link_channel.log(dumps({"t_s": status.t_s, **link}), t_ns)

    def message(self, text: str, t_s: float, level: LogLevel = LogLevel.Info) -> None:
        """An operator message of the station's owner (the console) on /station/log, handed over at once (with
        the cycles collected before it)."""
        self._batch.append((self.channels.message, text, self.t_ns(t_s), level))
        self.flush()

    # -- parts ---------------------------------------------------------------------------------------------------
    def _events(self, status: RuntimeStatus) -> None:
        if status.phase != self._phase:
            if self._phase is not None:
                self.channels.message(f"phase {self._phase} -> {status.phase}"
                                      + (f" ({status.fault})" if status.fault else ""), self.t_ns(status.t_s))
            self._phase = status.phase
        events = status.events
        if not events or events[-1] == self._last_event:
            return
        start = 0
        if self._last_event is not None:
            for k in range(len(events) - 1, -1, -1):
                if events[k] == self._last_event:
                    start = k + 1
                    break
        for t_s, text in events[start:]:
            self.channels.message(text, self.t_ns(t_s), LogLevel.Warning if "stop" in text or "silent" in text
                                  else LogLevel.Info)
        self._last_event = events[-1]

    def health(self, status: RuntimeStatus) -> tuple[list[dict[str, Any]], dict[str, Any]]:
        """Per-robot state and the station link's health (counters read generically from what the runtime
        exposes), with rates over the interval since the last call."""
        received = [r.states_received for r in status.robots]
        prev = self._prev_health
        dt = status.t_s - prev[0] if prev is not None else 0.0
        robots = []
        for k, r in enumerate(status.robots):
            rate = (received[k] - prev[1][k]) / dt if prev is not None and dt > 0 else math.nan
            entry: dict[str, Any] = {
                "id": r.robot_id, "alive": r.alive, "age_s": r.age_s,
                "x_m": r.pose[0] if r.pose else None, "y_m": r.pose[1] if r.pose else None,
                "heading_rad": r.pose[2] if r.pose else None, "status_flags": r.status_flags,
                "arm_state": r.arm_state, "states_received": r.states_received, "rate_hz": rate,
                "invalid_states": r.invalid_states, "cmd_seq": r.cmd_seq, "reboots": r.reboots,
                "rx_rejected": dict(r.rx_rejected), "drops": r.drops, "rejected": sum(r.drops.values()),
            }
            for bit, name in self._flags.items():
                entry[name] = bool(r.status_flags & bit)
            robots.append(entry)
        counters = {f.name: getattr(status.link, f.name) for f in fields(status.link)}
        rx, tx = status.link.rx_accepted, status.link.sent_packets
        link = {"counters": counters, "rejected": status.link_rejected, "overruns": status.overruns,
                "fixes_used": status.fixes_used, "fixes_rejected": dict(status.fixes_rejected),
                "rx_rate_hz": (rx - prev[2]) / dt if prev is not None and dt > 0 else None,
                "tx_rate_hz": (tx - prev[3]) / dt if prev is not None and dt > 0 else None}
        self._prev_health = (status.t_s, received, rx, tx)
        return robots, link
