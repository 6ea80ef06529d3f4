"""The channels of one view (the station's ``/station/...`` or the HIL's ground truth ``/hil/...``), and the few
encoders they share. Topics (PREFIX is /station or /hil), schemas and rates:

- PREFIX/scene, foxglove.SceneUpdate, 5 Hz (a lockstep run's file: 2 Hz): robots (body, heading, number), the
  target with its avoidance (r, red) and detection (R, yellow) zones, the desired formation (green), the cluster's
  arrow at the centroid
- PREFIX/obstacles, foxglove.SceneUpdate, 1 Hz (SLOW_RATE_HZ): the obstacles with their avoidance (r, red) and
  detection (R, yellow) circles
- PREFIX/trails, foxglove.SceneUpdate, 1 Hz (a lockstep run's file: 0.5 Hz): the robots' and the target's trails (a
  point a second, the last 120 s)
- PREFIX/tf, foxglove.FrameTransform, at the scene's rate: world -> cluster (the centroid, yaw -thc)
- PREFIX/log, foxglove.Log, when they happen: operator messages, phase changes, the run's events
- /station/status, JSON, every station cycle: phase, tracking and shape errors (desired - measured, named by
  station.cluster_n.regulated_names: xc, yc, thc, p, q, beta for 3 robots), speed-limit scale, target estimate, what
  drives the cluster (mission or pilot)
- /station/robots, JSON, 1 Hz: per robot pose, age, telemetry rate, status flags, arm state, reboots, rejects by
  reason (drops: every counter of its CS_LINK_STATUS)
- /station/link, JSON, 1 Hz: every counter the station's link exposes, rates, target fixes used and rejected
- /hil/truth, JSON, every station cycle: true poses (arrays, one per robot), target, centroid error, shape
  (sides_m p2..pN, betas_rad beta3..betaN)
- /hil/robots, JSON, at the scene's rate: per robot the firmware's wheel duties, status flags (and by name), down
- /hil/link, JSON, 1 Hz: the radio's or CAN bus's counters and utilization
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import foxglove
import orjson
from foxglove.channels import FrameTransformChannel, LogChannel, SceneUpdateChannel
from foxglove.messages import Log, LogLevel

from station.viz.scene import Disc, SceneBuilder, SceneFrame, TrailRecorder, timestamp

__all__ = ["HEALTH_RATE_HZ", "SCENE_RATE_HZ", "SLOW_RATE_HZ", "TRAIL_RATE_HZ", "Encoder", "JsonChannel", "ViewChannels",
           "dumps", "json_number", "json_schema", "status_flag_names"]

SCENE_RATE_HZ = 5.0
HEALTH_RATE_HZ = 1.0
TRAIL_RATE_HZ = 1.0
SLOW_RATE_HZ = 1.0  # what seldom changes (the obstacles, the link's counters), again for a viewer that seeks
STATUS_PREFIX = "CS_ROBOT_STATUS_"


def json_number(value: float) -> str:
    """A float as JSON text (null for NaN and infinities, which JSON cannot hold)."""
    return repr(float(value)) if math.isfinite(value) else "null"


def json_schema(title: str, properties: dict[str, Any]) -> dict[str, Any]:
    """A JSON Schema object with these properties (Foxglove shows their names in its message path editor)."""
    return {"title": title, "type": "object", "properties": properties}


def status_flag_names() -> dict[int, str]:
    """CS_ROBOT_STATUS bit -> short name (failsafe, armed, ...), read from the generated dialect."""
    from station.link.codec import dialect

    enum = dialect().enums["CS_ROBOT_STATUS"]
    return {bit: e.name[len(STATUS_PREFIX):].lower() for bit, e in enum.items()
            if e.name.startswith(STATUS_PREFIX) and not e.name.endswith("ENUM_END")}


NUMBER = {"type": ["number", "null"]}


Encoder = Callable[..., Iterable[tuple[bytes, int]]]


class JsonChannel:
    """A JSON channel of a view. log(): one encoded document; log_many(): several; log_encoded(encode, *args): the
    documents that ``encode(*args)`` yields as (JSON bytes, log time in ns), encoded where the messages are written
    (here, or in a recorder process: station.viz.recorder; encode is then a module-level function, its arguments
    plain data)."""

    def __init__(self, channel: foxglove.Channel) -> None:
        self._base = channel.base

    def has_sinks(self) -> bool:
        return bool(self._base.has_sinks())

    def log(self, data: bytes, t_ns: int) -> None:
        self._base.log(data, t_ns)

    def log_many(self, documents: Iterable[tuple[bytes, int]]) -> None:
        log = self._base.log
        for data, t_ns in documents:
            log(data, t_ns)

    def log_encoded(self, encode: Encoder, *args: Any) -> None:
        if self._base.has_sinks():
            self.log_many(encode(*args))


class ViewChannels:
    """The Foxglove-schema channels of one view, on one context: scene, obstacles, trails, tf and log under
    ``prefix``, and the scene's parts for a cluster of ``robot_count`` robots (entity ids under ``namespace``):
    publish_scene() takes a SceneFrame and samples the trails; publish_transform() and publish_trails() follow the
    last one (call them in that order, as one publishing job after another)."""

    def __init__(self, context: foxglove.Context, prefix: str, robot_count: int, namespace: str = "") -> None:
        self.prefix = prefix
        self.builder = SceneBuilder(robot_count, namespace=namespace)
        self.robot_trails = TrailRecorder(robot_count)
        self.target_trail = TrailRecorder(1)
        self.frame: SceneFrame | None = None  # the last scene's
        self.scene = SceneUpdateChannel(f"{prefix}/scene", context=context)
        self.obstacles = SceneUpdateChannel(f"{prefix}/obstacles", context=context)
        self.trails = SceneUpdateChannel(f"{prefix}/trails", context=context)
        self.tf = FrameTransformChannel(f"{prefix}/tf", context=context)
        self.log = LogChannel(f"{prefix}/log", context=context)
        self._context = context

    def json_channel(self, name: str, properties: dict[str, Any]) -> JsonChannel:
        """A JSON channel PREFIX/name with a JSON schema of these properties."""
        return JsonChannel(foxglove.Channel(f"{self.prefix}/{name}", message_encoding="json", context=self._context,
                                            schema=json_schema(f"clusterspace.{name}", properties)))

    def message(self, text: str, t_ns: int, level: LogLevel = LogLevel.Info) -> None:
        """One operator message on PREFIX/log."""
        self.log.log(Log(timestamp=timestamp(t_ns), level=level, message=text, name=self.prefix.strip("/")),
                     log_time=t_ns)

    def publish_scene(self, frame: SceneFrame, t_ns: int) -> None:
        """The moving scene of ``frame`` on PREFIX/scene; its robots and target join their trails."""
        self.frame = frame
        self.robot_trails.sample(frame.t_s, [None if p is None else (p[0], p[1]) for p in frame.robots])
        self.target_trail.sample(frame.t_s, [None if frame.target is None else (frame.target.x_m, frame.target.y_m)])
        if self.scene.has_sinks():
            self.scene.log(self.builder.scene(frame, t_ns), log_time=t_ns)

    def publish_scene_of(self, make_frame: Callable[..., SceneFrame], t_ns: int, *args: Any) -> None:
        """publish_scene of the frame ``make_frame(*args)`` makes (made where the messages are built: here, or in
        a recorder process; make_frame is then a module-level function, its arguments plain data)."""
        self.publish_scene(make_frame(*args), t_ns)

    def publish_transform(self, t_ns: int) -> None:
        """world -> cluster of the last scene on PREFIX/tf (none before one, or without a cluster frame)."""
        frame = self.frame
        if frame is not None and frame.cluster is not None and self.tf.has_sinks():
            self.tf.log(self.builder.cluster_transform(frame.cluster, t_ns), log_time=t_ns)

    def publish_trails(self, t_ns: int) -> None:
        if self.trails.has_sinks():
            self.trails.log(self.builder.trails(self.robot_trails, self.target_trail, t_ns), log_time=t_ns)

    def publish_obstacles(self, obstacles: tuple[Disc, ...], t_ns: int) -> None:
        if self.obstacles.has_sinks():
            self.obstacles.log(self.builder.obstacles(obstacles, t_ns), log_time=t_ns)


def dumps(value: Any) -> bytes:
    """JSON bytes of a small document (orjson: the series go out at the station's rate, and the standard library's
    encoder takes a microsecond per float); NaN and infinities become null (JSON has none), numpy values numbers."""
    return orjson.dumps(value, option=orjson.OPT_SERIALIZE_NUMPY)
