"""The scene of a run as plain data (SceneFrame) and as Foxglove messages (SceneBuilder), for the station and the HIL.

A SceneFrame is what one view knows at one instant: robots (pose, alert), the target and the obstacles with their
avoidance (r) and detection (R) circles, the measured cluster frame (centroid and thc) and the desired formation.
The station fills it from its telemetry and its trajectory, the HIL from the ground truth. SceneBuilder turns it
into ``foxglove.SceneUpdate`` and ``foxglove.FrameTransform`` messages (Foxglove's own schemas), reusing every
object that does not change between frames (colours, circle outlines, the obstacles' entity), so a frame of N
robots costs a few microseconds per robot.

Frames: ``world`` (x east, y north, metres) and ``cluster`` at the centroid, its +y axis pointing at robot 1 (the
direction (sin thc, cos thc) of docs/design.md), so its yaw about +z is -thc.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CylinderPrimitive,
    FrameTransform,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    Vector3,
)

__all__ = ["CLUSTER_FRAME", "WORLD_FRAME", "Disc", "SceneBuilder", "SceneFrame", "TrailRecorder", "frame_state",
           "timestamp"]

WORLD_FRAME = "world"
CLUSTER_FRAME = "cluster"
BODY_HEIGHT_M = 0.15
CIRCLE_SEGMENTS = 32
# Robot colours (RGB 0..1), one per robot index, repeated past the twelfth.
PALETTE = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.58, 0.4, 0.74), (0.55, 0.34, 0.29),
           (0.89, 0.47, 0.76), (0.5, 0.5, 0.5), (0.74, 0.74, 0.13), (0.09, 0.75, 0.81), (0.68, 0.78, 0.91),
           (1.0, 0.73, 0.47), (0.6, 0.87, 0.54))


@dataclass(frozen=True)
class Disc:
    """A round thing on the ground: the target or an obstacle. Radii in metres; body 0 when it has none drawn;
    avoid: the avoidance (collision, r) radius, detect: the detection (influence, R) radius."""

    x_m: float
    y_m: float
    body_radius_m: float
    avoid_radius_m: float
    detect_radius_m: float

    def __reduce__(self) -> tuple[type[Disc], tuple[float, ...]]:
        # Pickled as its fields (a recorder process gets scenes by the second: station.viz.recorder).
        return Disc, (self.x_m, self.y_m, self.body_radius_m, self.avoid_radius_m, self.detect_radius_m)


@dataclass(frozen=True)
class SceneFrame:
    """One view of the scene at t_s (seconds of the run's clock).

    robots: (x_m, y_m, heading_rad) per robot in cluster order, None for one not located yet. alerts: per robot,
    True when it needs the operator's eye (failsafe, silent). cluster: measured (xc, yc, thc) or None. desired:
    the desired robot positions (x_m, y_m) or None.
    """

    t_s: float
    robots: tuple[tuple[float, float, float] | None, ...]
    alerts: tuple[bool, ...]
    target: Disc | None
    obstacles: tuple[Disc, ...]
    cluster: tuple[float, float, float] | None
    desired: tuple[tuple[float, float], ...] | None
    body_radius_m: float = 0.25

    def __reduce__(self) -> tuple[type[SceneFrame], tuple[object, ...]]:
        return SceneFrame, (self.t_s, self.robots, self.alerts, self.target, self.obstacles, self.cluster,
                            self.desired, self.body_radius_m)


def _color(rgb: Sequence[float], a: float = 1.0) -> Color:
    return Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)


def _yaw(yaw_rad: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw_rad), w=math.cos(0.5 * yaw_rad))


def timestamp(t_ns: int) -> Timestamp:
    """A Foxglove Timestamp of t_ns nanoseconds."""
    sec, nsec = divmod(max(0, int(t_ns)), 1_000_000_000)
    return Timestamp(sec, nsec)


class TrailRecorder:
    """The last ``max_points`` positions of each of ``count`` tracks, sampled every ``period_s``."""

    def __init__(self, count: int, period_s: float = 1.0, max_points: int = 120) -> None:
        self.period_s = period_s
        self._next_s = -math.inf
        self.tracks: list[deque[Point3]] = [deque(maxlen=max_points) for _ in range(count)]

    def sample(self, t_s: float, points: Sequence[tuple[float, float] | None]) -> None:
        """Record the points (None: no point for that track now) when a period has passed since the last sample."""
        if t_s < self._next_s:
            return
        self._next_s = t_s + self.period_s
        for track, p in zip(self.tracks, points, strict=False):
            if p is not None and math.isfinite(p[0]) and math.isfinite(p[1]):
                track.append(Point3(x=p[0], y=p[1], z=0.01))


class SceneBuilder:
    """Builds the Foxglove messages of SceneFrames for a cluster of ``robot_count`` robots (any number)."""

    def __init__(self, robot_count: int, *, namespace: str = "") -> None:
        self.robot_count = robot_count
        self.namespace = namespace
        self._robot_colors = [_color(PALETTE[i % len(PALETTE)], 0.85) for i in range(robot_count)]
        self._trail_colors = [_color(PALETTE[i % len(PALETTE)], 0.7) for i in range(robot_count)]
        self._white = _color((1.0, 1.0, 1.0))
        self._alert = _color((0.9, 0.1, 0.1), 0.95)
        self._target = _color((0.95, 0.3, 0.1), 0.9)
        self._target_trail = _color((0.95, 0.3, 0.1), 0.6)
        self._detect = _color((0.95, 0.75, 0.1), 0.8)
        self._avoid = _color((0.9, 0.15, 0.1), 0.9)
        self._obstacle = _color((0.35, 0.35, 0.4), 0.9)
        self._desired = _color((0.1, 0.8, 0.3), 0.9)
        self._frame = _color((0.2, 0.9, 0.9), 1.0)
        self._labels = [str(i + 1) for i in range(robot_count)]
        self._circles: dict[float, list[Point3]] = {}
        self._obstacles_key: tuple[Disc, ...] | None = None
        self._obstacles_entity: SceneEntity | None = None
        self._body_size: dict[float, Vector3] = {}
        self._flat_size: dict[float, Vector3] = {}
        self._detect_fill = _color((0.95, 0.75, 0.1), 0.12)
        self._avoid_fill = _color((0.9, 0.15, 0.1), 0.25)
        self._level = _yaw(0.0)
        self._origin = Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=self._level)

    # -- pieces --------------------------------------------------------------------------------------------------
    def _circle(self, radius_m: float) -> list[Point3]:
        pts = self._circles.get(radius_m)
        if pts is None:
            pts = [Point3(x=radius_m * math.cos(a), y=radius_m * math.sin(a), z=0.02)
                   for a in (2.0 * math.pi * k / CIRCLE_SEGMENTS for k in range(CIRCLE_SEGMENTS + 1))]
            self._circles[radius_m] = pts
        return pts

    def _size(self, radius_m: float) -> Vector3:
        size = self._body_size.get(radius_m)
        if size is None:
            size = self._body_size[radius_m] = Vector3(x=2 * radius_m, y=2 * radius_m, z=BODY_HEIGHT_M)
        return size

    def _zones(self, disc: Disc, cylinders: list[CylinderPrimitive]) -> None:
        """A moving disc's zones as flat translucent discs (cheaper than outlines to rebuild at every frame)."""
        at = Pose(position=Vector3(x=disc.x_m, y=disc.y_m, z=0.005), orientation=self._level)
        cylinders.append(CylinderPrimitive(pose=at, size=self._flat(disc.detect_radius_m), bottom_scale=1.0,
                                           top_scale=1.0, color=self._detect_fill))
        cylinders.append(CylinderPrimitive(pose=at, size=self._flat(disc.avoid_radius_m), bottom_scale=1.0,
                                           top_scale=1.0, color=self._avoid_fill))
        if disc.body_radius_m > 0:
            body_pose = Pose(position=Vector3(x=disc.x_m, y=disc.y_m, z=0.5 * BODY_HEIGHT_M), orientation=self._level)
            cylinders.append(CylinderPrimitive(pose=body_pose, size=self._size(disc.body_radius_m), bottom_scale=1.0,
                                               top_scale=1.0, color=self._target))

    def _flat(self, radius_m: float) -> Vector3:
        size = self._flat_size.get(radius_m)
        if size is None:
            size = self._flat_size[radius_m] = Vector3(x=2 * radius_m, y=2 * radius_m, z=0.01)
        return size

    def _disc(self, disc: Disc, body: Color, lines: list[LinePrimitive], cylinders: list[CylinderPrimitive]) -> None:
        centre = Pose(position=Vector3(x=disc.x_m, y=disc.y_m, z=0.0), orientation=self._level)
        if disc.body_radius_m > 0:
            body_pose = Pose(position=Vector3(x=disc.x_m, y=disc.y_m, z=0.5 * BODY_HEIGHT_M), orientation=self._level)
            cylinders.append(CylinderPrimitive(pose=body_pose, size=self._size(disc.body_radius_m), bottom_scale=1.0,
                                               top_scale=1.0, color=body))
        lines.append(LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=centre, thickness=0.03,
                                   points=self._circle(disc.avoid_radius_m), color=self._avoid))
        lines.append(LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=centre, thickness=0.015,
                                   points=self._circle(disc.detect_radius_m), color=self._detect))

    def _obstacles(self, obstacles: tuple[Disc, ...], stamp: Timestamp) -> SceneEntity:
        if obstacles != self._obstacles_key or self._obstacles_entity is None:
            lines: list[LinePrimitive] = []
            cylinders: list[CylinderPrimitive] = []
            for ob in obstacles:
                self._disc(ob, self._obstacle, lines, cylinders)
            self._obstacles_key = obstacles
            self._obstacles_entity = SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id=self._id("obstacles"),
                                                 lines=lines, cylinders=cylinders)
        return self._obstacles_entity

    def _id(self, name: str) -> str:
        return f"{self.namespace}{name}"

    # -- messages ------------------------------------------------------------------------------------------------
    def scene(self, frame: SceneFrame, t_ns: int) -> SceneUpdate:
        """The moving scene as one SceneUpdate: entities robots, target, formation (replaced frame by frame). The
        obstacles go in a message of their own (obstacles()): they do not move, and an entity's outlines cost as
        much to hand to the SDK again as to build."""
        stamp = timestamp(t_ns)
        cylinders: list[CylinderPrimitive] = []
        arrows: list[ArrowPrimitive] = []
        texts: list[TextPrimitive] = []
        body = self._size(frame.body_radius_m)
        for i, pose in enumerate(frame.robots):
            if pose is None:
                continue
            x, y, th = pose
            at = Pose(position=Vector3(x=x, y=y, z=0.5 * BODY_HEIGHT_M), orientation=_yaw(th))
            color = self._alert if i < len(frame.alerts) and frame.alerts[i] else self._robot_colors[i]
            cylinders.append(CylinderPrimitive(pose=at, size=body, bottom_scale=1.0, top_scale=1.0, color=color))
            arrows.append(ArrowPrimitive(pose=at, shaft_length=frame.body_radius_m * 1.2, shaft_diameter=0.05,
                                         head_length=0.12, head_diameter=0.12, color=self._white))
            texts.append(TextPrimitive(pose=at, billboard=True, font_size=16.0, scale_invariant=True,
                                       color=self._white, text=self._labels[i]))
        entities = [SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id=self._id("robots"), cylinders=cylinders,
                                arrows=arrows, texts=texts)]
        target_parts: list[CylinderPrimitive] = []
        if frame.target is not None:
            self._zones(frame.target, target_parts)
        entities.append(SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id=self._id("target"),
                                    cylinders=target_parts))
        entities.append(self._formation(frame, stamp))
        return SceneUpdate(entities=entities)

    def obstacles(self, obstacles: tuple[Disc, ...], t_ns: int) -> SceneUpdate:
        """The obstacles, each with its avoidance (red) and detection (yellow) circle, as one entity."""
        return SceneUpdate(entities=[self._obstacles(obstacles, timestamp(t_ns))])

    def _formation(self, frame: SceneFrame, stamp: Timestamp) -> SceneEntity:
        """The desired formation (a green polygon through the desired robot positions) and the cluster frame's
        arrow at the measured centroid, pointing at robot 1."""
        lines: list[LinePrimitive] = []
        arrows: list[ArrowPrimitive] = []
        if frame.desired:
            lines.append(LinePrimitive(type=LinePrimitiveLineType.LineLoop, pose=self._origin, thickness=0.03,
                                       points=[Point3(x=x, y=y, z=0.03) for x, y in frame.desired],
                                       color=self._desired))
        if frame.cluster is not None:
            xc, yc, thc = frame.cluster
            # The cluster frame's +y axis points at robot 1: draw it (an arrow along +x of a pose turned by pi/2-thc).
            arrows.append(ArrowPrimitive(pose=Pose(position=Vector3(x=xc, y=yc, z=0.05),
                                                   orientation=_yaw(0.5 * math.pi - thc)),
                                         shaft_length=0.5, shaft_diameter=0.04, head_length=0.15, head_diameter=0.12,
                                         color=self._frame))
        return SceneEntity(timestamp=stamp, frame_id=WORLD_FRAME, id=self._id("formation"), lines=lines,
                           arrows=arrows)

    def cluster_transform(self, cluster: tuple[float, float, float], t_ns: int) -> FrameTransform:
        """world -> cluster: the centroid, yaw -thc (the cluster frame's +y points at robot 1)."""
        xc, yc, thc = cluster
        return FrameTransform(timestamp=timestamp(t_ns), parent_frame_id=WORLD_FRAME,
                              child_frame_id=self._id(CLUSTER_FRAME), translation=Vector3(x=xc, y=yc, z=0.0),
                              rotation=_yaw(-thc))

    def trails(self, robots: TrailRecorder, target: TrailRecorder | None, t_ns: int) -> SceneUpdate:
        """The recorded trails as line strips (robots in their colours, the target in orange)."""
        origin = self._origin
        lines = [LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=origin, thickness=0.02, points=list(track),
                               color=self._trail_colors[i]) for i, track in enumerate(robots.tracks) if len(track) > 1]
        if target is not None and len(target.tracks[0]) > 1:
            lines.append(LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=origin, thickness=0.02,
                                       points=list(target.tracks[0]), color=self._target_trail))
        return SceneUpdate(entities=[SceneEntity(timestamp=timestamp(t_ns), frame_id=WORLD_FRAME,
                                                 id=self._id("trails"), lines=lines)])


def frame_state(frame: SceneFrame) -> dict[str, object]:
    """The scene part of the console's state message (plain JSON types; positions in metres, angles in rad)."""

    def disc(d: Disc) -> dict[str, float]:
        return {"x": d.x_m, "y": d.y_m, "body": d.body_radius_m, "r": d.avoid_radius_m, "R": d.detect_radius_m}

    return {
        "t_s": frame.t_s,
        "target": None if frame.target is None else disc(frame.target),
        "obstacles": [disc(o) for o in frame.obstacles],
        "desired": None if frame.desired is None else [list(p) for p in frame.desired],
        "cluster": None if frame.cluster is None else list(frame.cluster),
        "body_radius_m": frame.body_radius_m,
    }
