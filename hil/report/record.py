"""What a run records: its timeline (one row per control tick), typed events and, at the end, the RunRecord that the
report, the summary and the picture are built from (hil.report.summary). The run fills these in; nothing here runs or
reads a clock. Code that counts events looks at ``Event.kind``, never at the text, which is for display."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from hil.model.sensors import SensorCounters, UwbFix
from hil.model.world import Contact, Obstacle, Violation
from station.runtime import RuntimeStatus

__all__ = ["Event", "EventKind", "LinkRecord", "RunRecord", "StationRow", "Timeline"]


class EventKind(Enum):
    """What happened. The values are the ``kind`` strings of report.json's events."""

    STATION = "station"                              # an operator message of the station (its text)
    MISSION_STARTED = "mission_started"              # the station left waiting_for_robots
    MISSION_PAUSED = "mission_paused"                # the station paused the mission (a robot went silent)
    MISSION_RESUMED = "mission_resumed"              # the station left the pause
    ROBOT_FAILSAFE = "robot_failsafe"                # a robot entered failsafe after having left it
    FAULT_RADIO_LOSS = "fault_radio_loss"            # the radio's packet loss changed (fault schedule)
    FAULT_FIRMWARE_KILLED = "fault_firmware_killed"
    FAULT_FIRMWARE_RESTARTED = "fault_firmware_restarted"
    FAULT_STATION_KILLED = "fault_station_killed"
    FAULT_ATTACK_STARTED = "fault_attack_started"    # a spoofer (fake fixes, fake headers) began sending
    FAULT_ATTACK_ENDED = "fault_attack_ended"        # ... and stopped


@dataclass(frozen=True)
class Event:
    """One event at simulated time ``t_s``; ``robot`` is 1-based when the event is about one robot."""

    t_s: float
    kind: EventKind
    text: str
    robot: int | None = None

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"t_s": self.t_s, "kind": self.kind.value, "text": self.text}
        if self.robot is not None:
            out["robot"] = self.robot
        return out


@dataclass(frozen=True)
class StationRow:
    """The station's state after one of its cycles."""

    t_s: float
    phase: str
    tracking_error_m: float


@dataclass
class Timeline:
    """What the run recorded as it went: one row per control tick (after the world step), the UWB fixes delivered,
    the station's cycles and the events."""

    t_s: list[float] = field(default_factory=list)
    robots: list[np.ndarray] = field(default_factory=list)         # (n, 3) poses: x_m, y_m, theta_rad
    target: list[tuple[float, float]] = field(default_factory=list)
    uwb: list[UwbFix] = field(default_factory=list)
    station: list[StationRow] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)

    def add_event(self, t_s: float, kind: EventKind, text: str, robot: int | None = None) -> None:
        self.events.append(Event(t_s, kind, text, robot))

    def count(self, kind: EventKind) -> int:
        return sum(1 for e in self.events if e.kind is kind)

    def times(self, kind: EventKind) -> list[float]:
        return [e.t_s for e in self.events if e.kind is kind]


@dataclass(frozen=True)
class LinkRecord:
    """The radio channel's or the CAN bus model's counters at the end of the run (``kind`` "serial" or "can")."""

    kind: str
    utilization: float
    packets_sent: int
    packets_lost: int
    bytes_sent: int = 0
    bytes_overflow: int = 0
    bytes_corrupted: int = 0
    baud: int | None = None
    malformed: int = 0
    bitrate: int | None = None
    data_bitrate: int | None = None


@dataclass(frozen=True)
class RunRecord:
    """Everything a finished run hands to the report (docs/report.md): what ran, how long, the timeline, the safety
    figures, the link's and sensors' counters, the station's last status and the fault measurements."""

    scenario: str
    mission: str
    mission_kind: str
    shape: tuple[float, ...]                 # the mission's shape values in hil.report.metrics.shape_names order
                                             # (p_m, q_m, beta_rad for 3 robots; p2..pN, beta3..betaN otherwise)
    from_s: float
    robot_count: int
    obstacles: tuple[Obstacle, ...]
    target_radii_m: tuple[float, float]      # the target's avoidance r and detection R
    seed: int
    link_kind: str
    firmware: str
    out_dir: Path
    sim_time_s: float
    wall_time_s: float
    wall_breakdown_s: dict[str, float]
    timeline: Timeline
    min_target_distance_m: float
    min_robot_distance_m: float
    min_obstacle_distance_m: float
    violations: tuple[Violation, ...]
    contacts: tuple[Contact, ...]
    link: LinkRecord
    sensors: SensorCounters
    final_status: RuntimeStatus | None
    faults: dict[str, Any] | None = None
    signed_beta: bool = False                # the mission's skew angles are signed (always for N other than 3)
