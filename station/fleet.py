"""What the station knows about each robot: its last telemetry (CS_ROBOT_STATE), its link diagnostics and boot nonce
(CS_LINK_STATUS), when it was last heard, and its arming handshake (CS_SESSION_OPEN quoting the boot nonce, answered
by a COMMAND_ACK of MAV_CMD_COMPONENT_ARM_DISARM or the ARMED status bit). A new boot nonce means the robot
rebooted: its session must be opened again.

Pure bookkeeping: no I/O. The runtime feeds messages in and asks which arm commands are due.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from station.constants import HEADING_UNIT_RAD, STATUS_ARMED

__all__ = ["ARM_STATES", "LINK_STATUS_COUNTERS", "RobotStatus", "RobotTrack"]

MAV_CMD_COMPONENT_ARM_DISARM = 400
MAX_HEADING_CDEG = 18000  # CS_ROBOT_STATE.heading_cdeg: a heading in [-180, 180] degrees
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_IN_PROGRESS = 5

# unknown: not asked yet. pending: arm command sent, no answer yet. armed: acknowledged or ARMED bit seen.
# not_required: the robot answered MAV_RESULT_UNSUPPORTED (its firmware has no arming). refused: denied or failed.
# no_answer: every attempt went unanswered (the robot is driven anyway if its firmware needs no arming).
ARM_STATES = ("unknown", "pending", "armed", "not_required", "refused", "no_answer")


@dataclass(frozen=True)
class RobotStatus:
    """Snapshot of one robot for the status line and the HIL report.

    pose: (x_m, y_m, heading_rad) of its last CS_ROBOT_STATE or None. age_s: station time since it was last
    heard (inf if never). status_flags: CS_ROBOT_STATUS bits. robot_time_us: the robot's clock in its last
    CS_LINK_STATUS. rx_rejected: the robot's own reject counters (crc, unsigned, bad signature, replayed) as its
    last CS_LINK_STATUS reported them (link_status: every counter of it; cpu_load_dpct its load).
    """

    robot_id: int
    alive: bool
    age_s: float
    pose: tuple[float, float, float] | None
    robot_time_us: int
    status_flags: int
    cmd_seq: int
    arm_state: str
    states_received: int
    invalid_states: int
    rx_rejected: dict[str, int]
    link_status: dict[str, int] = field(default_factory=dict)
    reboots: int = 0
    cpu_load_dpct: int = 0

    @property
    def drops(self) -> dict[str, int]:
        """Every drop counter the robot reported in its last CS_LINK_STATUS, by name (LINK_STATUS_COUNTERS)."""
        return dict(self.link_status)


# CS_LINK_STATUS counters reported per robot (RobotStatus.link_status keys are these names).
LINK_STATUS_COUNTERS = ("rx_crc_errors", "rx_unsigned", "rx_bad_signature", "rx_replayed", "rx_stale",
                        "rx_old_session", "rx_unknown_msgid", "rx_bad_flags", "rx_bad_length", "rx_can_gaps",
                        "rx_streams_full", "fixes_rejected")


@dataclass
class RobotTrack:
    """Per-robot state the runtime keeps (mutable, one per robot id)."""

    robot_id: int
    pose: tuple[float, float, float] | None = None
    last_rx_s: float | None = None
    robot_time_us: int = 0
    status_flags: int = 0
    cmd_seq: int = 0
    states_received: int = 0
    invalid_states: int = 0
    rx_rejected: dict[str, int] = field(default_factory=dict)
    arm_state: str = "unknown"
    arm_attempts: int = 0
    arm_sent_s: float = -math.inf
    seen_armed_bit: bool = False
    boot_nonce: int = 0  # from CS_LINK_STATUS; 0 until heard (no session can be opened before)
    session_nonce: int = 0  # the boot nonce the last CS_SESSION_OPEN quoted
    link_status: dict[str, int] = field(default_factory=dict)
    reboots: int = 0
    cpu_load_dpct: int = 0

    def update_link_status(self, msg: Any) -> bool:
        """Take a CS_LINK_STATUS; True when its boot nonce differs from the one known (the robot rebooted: it is
        disarmed and its session must be opened again, so the arming handshake starts over)."""
        nonce = int(msg.boot_nonce)
        rebooted = self.boot_nonce != 0 and nonce != self.boot_nonce
        self.boot_nonce = nonce
        self.link_status = {name: int(getattr(msg, name)) for name in LINK_STATUS_COUNTERS}
        self.rx_rejected = {"crc": self.link_status["rx_crc_errors"], "unsigned": self.link_status["rx_unsigned"],
                            "bad_signature": self.link_status["rx_bad_signature"],
                            "replayed": self.link_status["rx_replayed"]}
        self.robot_time_us = int(msg.time_us)
        self.cpu_load_dpct = int(msg.cpu_load)
        if rebooted:
            self.reboots += 1
            self.arm_state, self.arm_attempts, self.arm_sent_s = "unknown", 0, -math.inf
            self.seen_armed_bit = False
        return rebooted

    def update_state(self, t_s: float, msg: Any) -> bool:
        """Take a CS_ROBOT_STATE received at station time t_s; False (and counted) when its pose is not finite (a
        heading outside [-18000, 18000] cdeg: the robot's INT16_MIN for a heading it does not know)."""
        heading_cdeg = int(msg.heading_cdeg)
        pose = (float(msg.x_m), float(msg.y_m), heading_cdeg * HEADING_UNIT_RAD)
        if not all(math.isfinite(v) for v in pose) or abs(heading_cdeg) > MAX_HEADING_CDEG:
            self.invalid_states += 1
            return False
        self.pose = pose
        self.last_rx_s = t_s
        self.status_flags = int(msg.status)
        self.cmd_seq = int(msg.cmd_seq)
        self.states_received += 1
        armed_bit = bool(self.status_flags & STATUS_ARMED)
        if armed_bit:
            self.seen_armed_bit = True
            self.arm_state = "armed"
        elif self.seen_armed_bit and self.arm_state == "armed":
            self.arm_state, self.arm_attempts = "pending", 0  # it reported ARMED before: it rebooted or disarmed
            self.arm_sent_s = -math.inf
        return True

    def age_s(self, t_s: float) -> float:
        return math.inf if self.last_rx_s is None else t_s - self.last_rx_s

    def arm_due(self, t_s: float, retry_s: float, attempts: int) -> bool:
        """True when an arm command (CS_SESSION_OPEN) should go out now (boot nonce heard, not armed, retry interval
        passed)."""
        if self.last_rx_s is None or self.boot_nonce == 0 or self.arm_state not in ("unknown", "pending"):
            return False
        return self.arm_attempts < attempts and t_s - self.arm_sent_s >= retry_s

    def arm_sent(self, t_s: float) -> None:
        self.session_nonce = self.boot_nonce
        self.arm_state = "pending"
        self.arm_attempts += 1
        self.arm_sent_s = t_s

    def arm_gave_up(self, t_s: float, retry_s: float, attempts: int) -> bool:
        """True once (then the state is no_answer) when every attempt went unanswered for retry_s."""
        if self.arm_state == "pending" and self.arm_attempts >= attempts and t_s - self.arm_sent_s >= retry_s:
            self.arm_state = "no_answer"
            return True
        return False

    def arm_ack(self, result: int) -> str | None:
        """Take a COMMAND_ACK of the arm command; return a message for the operator when it is not a success."""
        if self.arm_state not in ("unknown", "pending"):
            return None
        if result == MAV_RESULT_ACCEPTED:
            self.arm_state = "armed"
        elif result == MAV_RESULT_UNSUPPORTED:
            self.arm_state = "not_required"
        elif result in (MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_IN_PROGRESS):
            return None  # retried on the next interval
        else:
            self.arm_state = "refused"
            return f"robot {self.robot_id} refused to arm (MAV_RESULT {result})"
        return None

    def snapshot(self, t_s: float, silent_after_s: float) -> RobotStatus:
        age = self.age_s(t_s)
        return RobotStatus(
            robot_id=self.robot_id, alive=age <= silent_after_s, age_s=age, pose=self.pose,
            robot_time_us=self.robot_time_us, status_flags=self.status_flags, cmd_seq=self.cmd_seq,
            arm_state=self.arm_state, states_received=self.states_received, invalid_states=self.invalid_states,
            rx_rejected=dict(self.rx_rejected), link_status=dict(self.link_status), reboots=self.reboots,
            cpu_load_dpct=self.cpu_load_dpct,
        )
