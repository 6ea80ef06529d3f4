"""The station's fixed-rate loop around the pure ClusterStation.step (station.cycle), on any Clock and any Link.

One cycle(): drain the link (bounded) -> robot states (CS_ROBOT_STATE), robot link diagnostics and boot nonces
(CS_LINK_STATUS) and the target fix (CS_TARGET_FIX from the positioning system, system id 250, signed with its own
key; a fix whose signing time is more than fix_max_age_s behind the station's signing clock or fix_max_ahead_s
ahead of it is stale, one from another sender is refused, the tracker refuses implausible ones: all counted) ->
ClusterStation.step -> one signed CS_VELOCITY_BROADCAST for the whole cluster; the obstacle list (CS_OBSTACLE: the
target with the mission's R, r, then the mission's static obstacles) at obstacle_rate_hz; HEARTBEAT at
heartbeat_rate_hz, and the station's own CS_LINK_STATUS into its .tlog; arming of each robot once its boot nonce is
heard: a CS_SESSION_OPEN quoting it (the robot arms only on that), followed by robot_params as PARAM_SETs. A robot
that reports a new boot nonce rebooted: its session is opened again.

The mission starts once every robot has reported and none reports ESTIMATOR_DEGRADED (its first reports may carry
its boot pose: the trajectory starts from the measured formation). A robot silent for more than silent_after_s
pauses the mission: every robot is commanded zero from that cycle on
and one message says which robot and why. When it reports again, is armed again (a rebooted robot boots disarmed:
the runtime re-arms it) and knows its position (no ESTIMATOR_DEGRADED bit: a rebooted robot's first reports carry
its boot pose), the mission resumes (the trajectory restarts from the measured formation, ClusterStation.restart).
On wall time run() repeats cycle() at rate_hz; on simulated time (HIL lockstep) the owner advances a SimClock and
calls cycle() itself.

    runtime = StationRuntime(link, mission, SimClock(), robot_ids=(1, 2, 3), log=print)  # default: 1..N
    status = runtime.cycle()        # status.phase, status.tracking_error_m, status.link ...
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from station.clock import Clock
from station.command_pack import check_robot_ids, pack_velocity_commands
from station.constants import POSITIONING_SYSTEM_ID, STATION_RATE_HZ, STATUS_ARMED, STATUS_ESTIMATOR_DEGRADED
from station.cycle import ClusterStation, StepResult
from station.fleet import MAV_CMD_COMPONENT_ARM_DISARM, RobotStatus, RobotTrack
from station.link import Link, LinkCounters, LinkError
from station.link.codec import dialect, signature_timestamp
from station.missions import Mission
from station.tracker import TargetEstimate
from station.validation import check_settings, setting

__all__ = ["POSITIONING_SYSTEM_ID", "RUNTIME_PHASES", "RuntimeConfig", "RuntimeStatus", "StationRuntime",
           "station_unsigned_msgids"]

MAX_EVENTS = 200  # operator messages kept for the status/report (oldest dropped)
ARM_WAIT_STATES = ("unknown", "pending")  # arm states in which a returning robot is not yet ready to drive
# Arm states of the robots stop() disarms. Pending or unanswered: the robot may have armed and its answer be lost or on
# the way (a slow link); disarming one that is not armed does nothing, leaving one armed leaves it to its watchdog.
DISARM_AT_STOP_STATES = ("armed", "pending", "no_answer")
MAX_WAIT_STEPS = 1000  # bound on sleep_until() calls while waiting for one cycle's start
MAX_STOP_CONFIRM_READS = 10_000  # bound on link reads while stop() waits for the robots to report disarmed
# waiting_for_robots: not every robot has reported yet, or one does not know its position (all commanded zero).
# paused: some robot went silent (all commanded zero). stopped: stop() was called. Others: ClusterStation's phases
# (station.cycle.PHASES).
RUNTIME_PHASES = ("waiting_for_robots", "paused", "stopped", "waiting_for_target", "forming", "tracking", "singular")
_LOGGER = logging.getLogger("station.runtime")


@dataclass(frozen=True)
class RuntimeConfig:
    """Rates and limits of the loop (all > 0). See StationRuntime."""

    rate_hz: float = setting(float(STATION_RATE_HZ), positive=True, unit="Hz")
    obstacle_rate_hz: float = setting(2.0, positive=True, unit="Hz")
    heartbeat_rate_hz: float = setting(1.0, positive=True, unit="Hz")
    silent_after_s: float = setting(1.0, positive=True, unit="s")
    max_drain: int = setting(500, minimum=1, integer=True, unit="messages")
    arm: bool = True
    arm_retry_s: float = setting(1.0, positive=True, unit="s")
    arm_attempts: int = setting(5, minimum=1, integer=True)
    stop_repeats: int = setting(3, minimum=1, integer=True)
    # > 0: stop() waits up to this long (wall time, on the link) for each robot it disarmed to report a state without
    # the ARMED bit, and repeats the stop to the others every stop_retry_s (a lost frame must not leave one armed).
    stop_confirm_s: float = setting(0.0, minimum=0.0, unit="s")
    stop_retry_s: float = setting(0.2, positive=True, unit="s")
    # A signed target fix is used only when its signing time is within [now - fix_max_age_s, now + fix_max_ahead_s]
    # of the station's signing clock: older ones come too late for the tracker (it takes a fix as of now).
    fix_max_age_s: float = setting(0.5, positive=True, unit="s")
    fix_max_ahead_s: float = setting(0.2, positive=True, unit="s")

    def __post_init__(self) -> None:
        check_settings(self)
        if self.obstacle_rate_hz > self.rate_hz or self.heartbeat_rate_hz > self.rate_hz:
            raise ValueError(f"obstacle_rate_hz and heartbeat_rate_hz must not exceed rate_hz ({self.rate_hz})")


@dataclass(frozen=True)
class RuntimeStatus:
    """Snapshot after a cycle (for the CLI status line and the HIL report).

    phase: one of RUNTIME_PHASES. fault: why the robots are stopped (silent robot, singular formation) or None.
    tracking_error_m: distance from the measured centroid to the target estimate (NaN when either is unknown).
    errors: desired - measured (xc, yc, thc, p, q, beta) of the last step (zeros when not stepping); for N robots
    the 2N regulated variables (xc, yc, thc, p2..pN, beta3..betaN).
    commands: the (xdot, ydot) m/s sent to robots 1..N this cycle. scale: the speed-limit factor.
    link: the link's counters; link_rejected: their rejects summed; sent / received: message counts by type;
    ignored: accepted messages the runtime had no use for (unknown sender or type). events: recent operator
    messages as (t_s, text). overruns: wall-time cycles that started more than one period late.
    fixes_used: target fixes that passed every check (the last of a cycle goes to the tracker); fixes_rejected:
    target fixes refused, by reason (unsigned, bad_signature, replayed, too_old, streams_full: by the link; stale,
    wrong_sender, invalid, implausible: by the runtime and the tracker's speed bound).
    """

    t_s: float
    cycles: int
    phase: str
    fault: str | None
    tracking_error_m: float
    errors: tuple[float, ...]
    commands: tuple[tuple[float, float], ...]
    scale: float
    target_valid: bool
    target_position: tuple[float, float]
    robots: tuple[RobotStatus, ...]
    link: LinkCounters
    link_rejected: int
    sent: dict[str, int]
    received: dict[str, int]
    ignored: int
    command_seq: int
    events: tuple[tuple[float, str], ...]
    overruns: int
    fixes_used: int = 0
    fixes_rejected: dict[str, int] = field(default_factory=dict)

    @property
    def fixes_rejected_total(self) -> int:
        return sum(self.fixes_rejected.values())

    def line(self) -> str:
        """One status line: phase, tracking error, robots (ok, SILENT, - never heard), link health."""
        err = "  -   " if math.isnan(self.tracking_error_m) else f"{self.tracking_error_m:6.3f}"
        robots = " ".join(f"{r.robot_id}:{'ok' if r.alive else '-' if math.isinf(r.age_s) else 'SILENT'}"
                          for r in self.robots)
        health = "ok" if self.link_rejected == 0 else f"{self.link_rejected} rejected"
        fixes = self.fixes_rejected_total
        return (f"t {self.t_s:8.2f} s  {self.phase:<18}  err {err} m  robots {robots}  "
                f"link {health} (rx {self.link.rx_accepted}, tx {self.link.sent_packets})  "
                f"fixes {self.fixes_used}" + (f", {fixes} REJECTED" if fixes else ""))


def station_unsigned_msgids(allow_unsigned_fixes: bool = False) -> frozenset[int]:
    """Message ids the station's link accepts unsigned: HEARTBEAT (discovery), and CS_TARGET_FIX only when the user
    allows an unsigned positioning feed (a wired one: anyone who can inject packets could send fixes). Pass as
    open_link(..., unsigned_msgids=...)."""
    d = dialect()
    ids = {d.MAVLINK_MSG_ID_HEARTBEAT}
    if allow_unsigned_fixes:
        ids.add(d.MAVLINK_MSG_ID_CS_TARGET_FIX)
    return frozenset(ids)


def _rejected(c: LinkCounters) -> int:
    return (c.rx_crc_errors + c.rx_unsigned_rejected + c.rx_bad_signature + c.rx_replayed + c.rx_streams_full
            + c.rx_garbage + c.can_lost_frames + c.can_dropped_frames + c.rx_unknown_msgid + c.rx_bad_flags
            + c.rx_bad_length + c.rx_too_old)


class StationRuntime:
    """The station loop for one mission over one link (see the module docstring).

    robot_ids: the MAVLink system ids of robots 1..N of the cluster, N the mission's robot count (default
    1..N; distinct, and within what the command message carries: station.command_pack, 1..32 with
    CS_VELOCITY_BROADCAST).
    log: called with each operator message (default: the "station.runtime" logger).
    robot_params: firmware parameters (name -> value) sent to every robot after each opening of its session (so a
    rebooted robot gets them again). The link is used, not owned: the caller closes it. Raises ValueError for bad
    arguments.
    """

    def __init__(self, link: Link, mission: Mission, clock: Clock, *, robot_ids: Sequence[int] | None = None,
                 config: RuntimeConfig | None = None, log: Callable[[str], None] | None = None,
                 robot_params: Mapping[str, float] | None = None) -> None:
        n = mission.robot_count
        ids = check_robot_ids(tuple(range(1, n + 1)) if robot_ids is None else robot_ids, n)
        if not isinstance(clock, Clock):
            raise ValueError(f"clock: must provide now_s, sleep_until and signing_timestamp_10us, got {clock!r}")
        self.link = link
        self.mission = mission
        self.clock = clock
        self.config = config or RuntimeConfig()
        self.robot_ids = ids
        self.station = ClusterStation(mission)
        self._log = log or _LOGGER.warning
        self._mav = dialect()
        self._robots = {i: RobotTrack(i) for i in ids}
        self._t: float | None = None
        self._cycles = 0
        self._phase = "waiting_for_robots"
        self._fault: str | None = None
        self._paused_by: tuple[int, ...] = ()
        self._result: StepResult | None = None
        self._target: TargetEstimate = self.station.tracker.estimate()  # the tracker's answer of the last cycle
        self._commands = np.zeros((n, 2))
        self._seq = 0
        self._next_obstacles_s = -math.inf
        self._next_heartbeat_s = -math.inf
        self._target_listed = False
        self._sent: Counter[str] = Counter()
        self._received: Counter[str] = Counter()
        self._ignored = 0
        self._events: deque[tuple[float, str]] = deque(maxlen=MAX_EVENTS)
        self._overruns = 0
        self._stopped = False
        self._held_by: str | None = None  # pause(): the operator's reason, until resume()
        self._restart_next = False
        self._robot_params = dict(robot_params or {})
        for name, value in self._robot_params.items():
            if not (isinstance(name, str) and 0 < len(name) <= 16 and name.isascii()) or isinstance(value, bool) \
                    or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"robot_params: {name!r} = {value!r}: need a name of 1..16 ASCII characters and a "
                                 "finite number")
        self._fixes_used = 0
        self._fix_rejects: Counter[str] = Counter()
        self._announce("waiting for robots " + ", ".join(map(str, ids)), 0.0)

    # -- public API -------------------------------------------------------------------------------------------
    def cycle(self) -> RuntimeStatus:
        """Run one loop iteration at clock.now_s() and return the status.

        Raises ValueError when the clock did not advance since the last cycle, RuntimeError after stop(), and
        LinkError when the link fails.
        """
        if self._stopped:
            raise RuntimeError("StationRuntime.cycle: the runtime was stopped")
        t = self.clock.now_s()
        if self._t is not None and t <= self._t:
            raise ValueError(f"clock: time must increase between cycles, got {t} after {self._t}")
        self._t = t
        self._cycles += 1
        fix = self._drain(t)
        self._arm(t)
        never = [i for i in self.robot_ids if self._robots[i].last_rx_s is None]
        silent = tuple(i for i in self.robot_ids if self._robots[i].age_s(t) > self.config.silent_after_s)
        if never:
            self._hold(t, "waiting_for_robots", None, fix)
        elif self._phase == "waiting_for_robots" and (lost := self._unlocated()):
            # A robot's first reports may carry its boot pose, before its first position fix: the mission (the
            # trajectory starts from the measured formation) waits until every robot knows where it is.
            fault = "robot " + ", ".join(map(str, lost)) + " does not know its position yet (ESTIMATOR_DEGRADED)"
            if fault != self._fault:
                self._announce(f"waiting: {fault}", t)
            self._hold(t, "waiting_for_robots", fault, fix)
        elif silent:
            self._pause(t, silent, fix)
        elif self._held_by is not None:
            self._hold(t, "paused", self._held_by, fix)
        elif self._paused_by and (unready := self._unready()):
            self._wait_ready(t, unready, fix)
        else:
            self._step(t, fix)
        self._send_velocities(t)
        if t >= self._next_obstacles_s or self._target_listed != self._target.valid:
            self._send_obstacles(t)
            self._next_obstacles_s = t + 1.0 / self.config.obstacle_rate_hz
        if t >= self._next_heartbeat_s:
            self._send(self._mav.MAVLink_heartbeat_message(
                self._mav.MAV_TYPE_GCS, self._mav.MAV_AUTOPILOT_INVALID, 0, 0, self._mav.MAV_STATE_ACTIVE, 3))
            self._log_link_status(t)
            self._next_heartbeat_s = t + 1.0 / self.config.heartbeat_rate_hz
        return self.status()

    def run(self, duration_s: float | None = None, *, should_stop: Callable[[], bool] | None = None,
            on_cycle: Callable[[RuntimeStatus], None] | None = None, stop_at_end: bool = True) -> RuntimeStatus:
        """Repeat cycle() at rate_hz for duration_s seconds (None: until should_stop() is true or Ctrl-C).

        Cycles follow a fixed schedule; a cycle that starts more than one period late is counted as an overrun
        and the schedule restarts from now. With stop_at_end the robots are stopped (stop()) however the loop
        ends, also on KeyboardInterrupt (which is then re-raised).
        """
        if duration_s is not None and not (isinstance(duration_s, int | float) and math.isfinite(duration_s)
                                           and duration_s > 0):
            raise ValueError(f"duration_s: must be a finite number > 0 or None, got {duration_s!r}")
        period = 1.0 / self.config.rate_hz
        cycles = None if duration_s is None else max(1, round(duration_s * self.config.rate_hz))
        start_t = next_t = self.clock.now_s()
        done = scheduled = 0
        try:
            while cycles is None or done < cycles:
                if should_stop is not None and should_stop():
                    break
                for _ in range(MAX_WAIT_STEPS):
                    if self.clock.now_s() >= next_t and (self._t is None or self.clock.now_s() > self._t):
                        break
                    self.clock.sleep_until(max(next_t, (self._t or 0.0) + 1e-6))
                status = self.cycle()
                done += 1
                if on_cycle is not None:
                    on_cycle(status)
                scheduled += 1
                next_t = start_t + scheduled * period  # from the count: a long run does not drift
                if self.clock.now_s() > next_t + period:
                    self._overruns += 1
                    start_t = next_t = self.clock.now_s()
                    scheduled = 0
        finally:
            if stop_at_end and not self._stopped:
                try:
                    self.stop("end of run")
                except LinkError as exc:
                    self._announce(f"could not stop the robots: {exc}", self.clock.now_s())
        return self.status()

    @property
    def last_step(self) -> StepResult | None:
        """The ClusterStation.step result of the last cycle that stepped the mission (None before the first)."""
        return self._result

    def pause(self, reason: str = "paused by the operator") -> None:
        """Hold every robot at zero from the next cycle on (phase paused, fault ``reason``) until resume()."""
        if self._held_by is None:
            self._announce(f"{reason}: all robots commanded to stop", self.clock.now_s())
        self._held_by = reason

    def resume(self) -> None:
        """End a pause(): the trajectory restarts from the measured formation, as after a silent robot."""
        if self._held_by is not None:
            self._held_by = None
            self._restart_next = True
            self._announce("resumed by the operator", self.clock.now_s())

    def switch_mission(self, mission: Mission) -> None:
        """Fly ``mission`` from the next cycle: a new ClusterStation keeping the target tracker, its trajectory
        starting from the measured formation; the robots get the new obstacle list at once. Raises ValueError (and
        changes nothing) for a mission of another robot count."""
        if mission.robot_count != self.mission.robot_count:
            raise ValueError(f"mission {mission.name}: flies {mission.robot_count} robots, this cluster has "
                             f"{self.mission.robot_count}")
        tracker = self.station.tracker
        self.mission = mission
        self.station = ClusterStation(mission)
        self.station.tracker = tracker
        self._result = None
        self._next_obstacles_s = -math.inf
        self._announce(f"mission switched to {mission.name} ({mission.kind})", self.clock.now_s())

    def watch(self) -> RuntimeStatus:
        """After stop(): read what the link holds (robot states, target fixes) and send nothing, so a display stays
        live while the robots stand. Raises RuntimeError before stop()."""
        if not self._stopped:
            raise RuntimeError("StationRuntime.watch: only after stop()")
        t = self.clock.now_s()
        if self._t is None or t > self._t:
            self._t = t
            self._target = self.station.tracker.update(t, self._drain(t))
        return self.status()

    def stop(self, reason: str = "stop requested") -> None:
        """Command zero to every robot (stop_repeats times), send each MAV_CMD_DO_PAUSE_CONTINUE 0 ("stop") and
        disarm the ones that are armed or were sent an arm command; with stop_confirm_s, wait for those to report
        disarmed (see RuntimeConfig). No cycle() after this. Raises LinkError when the link fails."""
        if self._stopped:
            return
        t = self.clock.now_s()
        self._commands = np.zeros((len(self.robot_ids), 2))
        disarm = [i for i in self.robot_ids if self._robots[i].arm_state in DISARM_AT_STOP_STATES]
        self._send_stop(t, self.robot_ids, disarm, self.config.stop_repeats)
        self._stopped = True
        self._phase, self._fault = "stopped", reason
        unconfirmed = self._confirm_stop(set(disarm))
        if unconfirmed:
            ids = ", ".join(str(i) for i in sorted(unconfirmed))
            self._announce(f"robots stopped ({reason}); robot {ids} did not report disarmed within "
                           f"{self.config.stop_confirm_s:g} s", self.clock.now_s())
        else:
            self._announce(f"robots stopped ({reason})", t)

    def _send_stop(self, t: float, robot_ids: Sequence[int], disarm: Sequence[int], repeats: int) -> None:
        for _ in range(repeats):
            self._send_velocities(t)
        for robot_id in robot_ids:
            self._send(self._mav.MAVLink_command_long_message(
                robot_id, 0, self._mav.MAV_CMD_DO_PAUSE_CONTINUE, 0, 0.0, 0, 0, 0, 0, 0, 0))
            if robot_id in disarm:
                self._send(self._mav.MAVLink_command_long_message(
                    robot_id, 0, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, 0, 0, 0, 0, 0, 0))

    def _confirm_stop(self, pending: set[int]) -> set[int]:
        """Wait (stop_confirm_s of wall time, bounded in reads) until each robot in ``pending`` reports a state
        without the ARMED bit, repeating the stop to the others every stop_retry_s; return those that did not.
        A COMMAND_ACK does not count: one for the earlier arm command may still arrive and reads the same."""
        cfg = self.config
        if cfg.stop_confirm_s <= 0.0 or not pending:
            return pending
        start = time.monotonic()
        deadline, next_retry = start + cfg.stop_confirm_s, start + cfg.stop_retry_s
        for _ in range(MAX_STOP_CONFIRM_READS):
            now = time.monotonic()
            if not pending or now >= deadline:
                break
            if now >= next_retry:
                ids = sorted(pending)
                self._send_stop(self.clock.now_s(), ids, ids, 1)
                next_retry = now + cfg.stop_retry_s
            msg = self.link.recv(max(0.0, min(deadline, next_retry) - now))
            if msg is None:
                continue
            kind, src = msg.get_type(), msg.get_srcSystem()
            self._received[kind] += 1
            if kind == "CS_ROBOT_STATE" and src in pending and not int(msg.status) & STATUS_ARMED:
                pending.discard(src)
        return pending

    def status(self) -> RuntimeStatus:
        """The status after the last cycle (see RuntimeStatus)."""
        t = self._t if self._t is not None else self.clock.now_s()
        res = self._result
        target = self._target
        err = math.nan
        errors: tuple[float, ...] = (0.0,) * (2 * len(self.robot_ids))
        scale = 1.0
        if res is not None and self._phase in ("forming", "tracking") and target.valid:
            err = math.hypot(res.measured_c[0] - target.position[0], res.measured_c[1] - target.position[1])
            errors, scale = tuple(float(e) for e in res.errors), float(res.scale)
        counters = self.link.counters
        fix_link = self.link.source_counters(POSITIONING_SYSTEM_ID)
        rejects = Counter({"unsigned": fix_link.unsigned_rejected, "bad_signature": fix_link.bad_signature,
                           "replayed": fix_link.replayed, "too_old": fix_link.too_old,
                           "streams_full": fix_link.streams_full, "implausible": self.station.tracker.implausible})
        rejects.update(self._fix_rejects)
        return RuntimeStatus(
            t_s=t, cycles=self._cycles, phase=self._phase, fault=self._fault, tracking_error_m=err, errors=errors,
            commands=tuple((float(v[0]), float(v[1])) for v in self._commands), scale=scale,
            target_valid=target.valid, target_position=(float(target.position[0]), float(target.position[1])),
            robots=tuple(self._robots[i].snapshot(t, self.config.silent_after_s) for i in self.robot_ids),
            link=counters, link_rejected=_rejected(counters), sent=dict(self._sent), received=dict(self._received),
            ignored=self._ignored, command_seq=self._seq, events=tuple(self._events), overruns=self._overruns,
            fixes_used=self._fixes_used,
            fixes_rejected={k: v for k, v in sorted(rejects.items()) if v},
        )

    # -- cycle parts --------------------------------------------------------------------------------------------
    def _drain(self, t: float) -> tuple[float, float] | None:
        """Read what the link holds (at most max_drain messages); return the last usable target fix."""
        fix: tuple[float, float] | None = None
        for _ in range(self.config.max_drain):
            msg = self.link.recv(0.0)
            if msg is None:
                break
            kind = msg.get_type()
            self._received[kind] += 1
            src = msg.get_srcSystem()
            if kind == "CS_ROBOT_STATE" and src in self._robots:
                self._robots[src].update_state(t, msg)
            elif kind == "CS_LINK_STATUS" and src in self._robots:
                if self._robots[src].update_link_status(msg):
                    self._announce(f"robot {src} rebooted (new boot nonce): opening its session again", t)
            elif kind == "CS_TARGET_FIX":
                fix = self._take_fix(msg, src) or fix
            elif kind == "COMMAND_ACK" and src in self._robots and msg.command == MAV_CMD_COMPONENT_ARM_DISARM:
                note = self._robots[src].arm_ack(int(msg.result))
                if note:
                    self._announce(note, t)
            elif kind != "HEARTBEAT" or src not in self._robots:
                self._ignored += 1
        return fix

    def _take_fix(self, msg: Any, src: int) -> tuple[float, float] | None:
        """The fix of an accepted CS_TARGET_FIX when it is usable (see the module docstring), else None (counted).
        Fixes are taken in the order they arrive: the sender's own time_us field is not trusted."""
        if src != POSITIONING_SYSTEM_ID:
            self._fix_rejects["wrong_sender"] += 1
            return None
        stamp = signature_timestamp(msg)
        if stamp is not None:
            now = self.clock.signing_timestamp_10us()
            if not now - self.config.fix_max_age_s * 1e5 <= stamp <= now + self.config.fix_max_ahead_s * 1e5:
                self._fix_rejects["stale"] += 1
                return None
        xy = (float(msg.x_m), float(msg.y_m))
        if msg.valid != 1 or not all(math.isfinite(v) for v in xy):
            self._fix_rejects["invalid"] += int(msg.valid == 1)  # valid = 0 is the positioning system's "lost"
            return None
        # Judged here, fix by fix, so that an implausible one cannot displace a good one of the same cycle.
        if not self.station.tracker.plausible(self.clock.now_s(), *xy):
            self._fix_rejects["implausible"] += 1
            return None
        self._fixes_used += 1
        return xy

    def _arm(self, t: float) -> None:
        """Opens the session of every robot whose boot nonce is known and that is not armed yet (arming it unless
        config.arm is off), then sends it robot_params."""
        cfg = self.config
        for track in self._robots.values():
            if not cfg.arm:
                if track.boot_nonce and track.session_nonce != track.boot_nonce:
                    self._open_session(t, track, arm=False)
                continue
            if track.arm_due(t, cfg.arm_retry_s, cfg.arm_attempts):
                self._open_session(t, track, arm=True)
                track.arm_sent(t)
            elif track.arm_gave_up(t, cfg.arm_retry_s, cfg.arm_attempts):
                self._announce(f"robot {track.robot_id} did not answer {cfg.arm_attempts} arm commands "
                               "(driving it anyway: its firmware may need no arming)", t)

    def _open_session(self, t: float, track: RobotTrack, *, arm: bool) -> None:
        self._send(self._mav.MAVLink_cs_session_open_message(_time_us(t), track.boot_nonce, track.robot_id, int(arm)))
        track.session_nonce = track.boot_nonce
        for name, value in self._robot_params.items():
            self._send(self._mav.MAVLink_param_set_message(track.robot_id, 1, name.encode("ascii"), float(value),
                                                           self._mav.MAV_PARAM_TYPE_REAL32))

    def _log_link_status(self, t: float) -> None:
        """The station's own CS_LINK_STATUS (drops by reason, rejected fixes) into its .tlog, not sent."""
        c = self.link.counters
        st = self.status()
        self.link.log_only(self._mav.MAVLink_cs_link_status_message(
            _time_us(t), 0, 0, c.rx_crc_errors, c.rx_unsigned_rejected, c.rx_bad_signature, c.rx_replayed,
            st.fixes_rejected.get("stale", 0), c.rx_too_old, c.rx_unknown_msgid, c.rx_bad_flags, c.rx_bad_length,
            c.can_lost_frames, c.rx_streams_full, st.fixes_rejected_total, 0))

    def _hold(self, t: float, phase: str, fault: str | None, fix: tuple[float, float] | None) -> None:
        """Robots commanded zero; the tracker still takes the fix."""
        self._target = self.station.tracker.update(t, fix)
        self._commands = np.zeros((len(self.robot_ids), 2))
        self._phase, self._fault = phase, fault

    def _pause(self, t: float, silent: tuple[int, ...], fix: tuple[float, float] | None) -> None:
        if silent != self._paused_by:
            ages = ", ".join(f"robot {i} silent for {self._robots[i].age_s(t):.2f} s" for i in silent)
            self._announce(f"{ages} (no CS_ROBOT_STATE): mission paused, all robots commanded to stop", t)
            self._paused_by = silent
        self._hold(t, "paused", "silent robot " + ", ".join(map(str, silent)), fix)

    def _unlocated(self) -> tuple[int, ...]:
        """Robots whose last state says their position estimate is degraded (no position fix yet)."""
        return tuple(i for i in self.robot_ids if self._robots[i].status_flags & STATUS_ESTIMATOR_DEGRADED)

    def _unready(self) -> tuple[int, ...]:
        """Robots heard but not ready to drive: arming not settled (when the runtime arms) or position unknown."""
        return tuple(i for i in self.robot_ids if (self.config.arm and self._robots[i].arm_state in ARM_WAIT_STATES)
                     or self._robots[i].status_flags & STATUS_ESTIMATOR_DEGRADED)

    def _wait_ready(self, t: float, unready: tuple[int, ...], fix: tuple[float, float] | None) -> None:
        fault = "robot " + ", ".join(map(str, unready)) + " back: waiting for it to be armed and locate itself"
        if fault != self._fault:
            self._announce(f"{fault} (mission still paused)", t)
        self._hold(t, "paused", fault, fix)

    def _step(self, t: float, fix: tuple[float, float] | None) -> None:
        restart, self._restart_next = self._restart_next, False
        if self._paused_by:
            self._announce(f"robot {', '.join(map(str, self._paused_by))} reporting again: mission resumed", t)
            self._paused_by = ()
            # Restart the desired trajectory from where the stopped robots are (no time integrated over the pause).
            self.station.restart()
        elif restart:
            self.station.restart()  # after the operator's pause: no time of the pause integrated
        elif self._phase == "waiting_for_robots":
            self._announce("all robots reporting: mission started", t)
        poses = np.array([self._robots[i].pose for i in self.robot_ids], dtype=float)
        res = self.station.step(t, poses, fix)
        if res.fault and res.fault != self._fault:
            self._announce(f"{res.fault}: robots commanded to stop", t)
        self._result = res
        self._target = res.target
        self._commands = np.array(res.robot_velocities, dtype=float)
        self._phase, self._fault = res.phase, res.fault

    def _send_velocities(self, t: float) -> None:
        for msg in pack_velocity_commands(self._mav, _time_us(t), self._seq, self.robot_ids, self._commands.tolist()):
            self._send(msg)
        self._seq = (self._seq + 1) % 65536

    def _send_obstacles(self, t: float) -> None:
        """The obstacle list: the target (while the tracker has it) with the mission's R and r, then the statics."""
        entries: list[tuple[int, float, float, Any, float]] = []
        target = self._target
        ta = self.mission.target_avoidance
        if target.valid:
            entries.append((0, target.position[0], target.position[1], ta, target.age_s))
        entries += [(k + 1, ob.x_m, ob.y_m, ob, 0.0) for k, ob in enumerate(self.mission.obstacles)]
        self._target_listed = target.valid
        stamp = _time_us(t)
        if not entries:
            self._send(self._mav.MAVLink_cs_obstacle_message(stamp, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0, 0, 0, 0))
            return
        for index, (oid, x, y, spec, age_s) in enumerate(entries):
            age_ms = min(65535, max(0, int(age_s * 1000.0))) if math.isfinite(age_s) else 65535
            self._send(self._mav.MAVLink_cs_obstacle_message(
                stamp, float(x), float(y), spec.influence_radius_m, spec.collision_radius_m, spec.nu, spec.xi,
                age_ms, oid, index, len(entries)))

    def _send(self, msg: Any) -> None:
        self.link.send(msg)
        self._sent[msg.get_type()] += 1

    def _announce(self, text: str, t: float) -> None:
        self._events.append((t, text))
        self._log(text)


def _time_us(t_s: float) -> int:
    return max(0, int(round(t_s * 1e6)))
