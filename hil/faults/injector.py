"""Runs a scenario's fault schedule (hil.faults.schedule) inside a lockstep run and measures what each fault did.

The injector acts on the run only through the narrow ``RunControl`` interface: radio loss, killing and restarting a
robot's firmware, a message from the station, bytes on the wire at the station's end, the run's signing time base,
ground truth, events, and the medium a rogue or a spoofer joins. The run calls the hooks (all on simulated time):
``before_tick`` (radio loss on/off, firmware kill and restart, the rogue node, the spoofers of hil.faults.spoofer,
the parameter read-back), ``blocked_fixes`` / ``filter_uwb`` (UWB and target-fix outages), ``station_running``
(station kill), ``fix_sent`` (each genuine target fix, which the spoofers tap), ``delivered`` / ``sent`` (taps on
every robot's radio bytes or CAN frames, in and out) and ``actuated`` (each robot's CS_HIL_ACTUATORS). The taps
decode what a robot receives with the robot's own signing policy (so they see the commands it accepts) and what it
sends (its CS_ROBOT_STATE: status bits, cmd_seq, reject counters, pose estimate; its PARAM_VALUEs). Attackers
starting and stopping are typed events (fault_attack_started, fault_attack_ended).

``summary(timeline)`` is the report's "faults" block: the schedule, one measurement per fault (times in s, errors in
m, speeds in m/s and rad/s, see ``_measure_*``), the rogue's and the spoofers' counters, each robot's last reported
reject counters and the parameters read back.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hil.faults.rogue import ROGUE_ENDPOINT, RogueNode
from hil.faults.schedule import RADIO_FAULTS, Fault
from hil.faults.spoofer import SPOOFER_ENDPOINT, FixSpoofer, HeaderFlooder
from hil.links.canbus.model import CanBusModel
from hil.links.radio import RadioChannel
from hil.links.station_link import CanReceiver
from hil.model.sensors import UwbFix
from hil.model.world import TARGET_ID
from hil.report.record import EventKind, Timeline
from station.constants import (
    POSITIONING_SYSTEM_ID,
    STATION_SYSTEM_ID,
    STATUS_ARMED,
    STATUS_ESTIMATOR_DEGRADED,
    STATUS_FAILSAFE,
)
from station.link import canfd
from station.link.can_stream import priority_for
from station.link.codec import Parser, Verifier, dialect
from station.params import ParamDownload
from station.runtime import RuntimeStatus

__all__ = ["FaultInjector", "RunControl"]



class RunControl(Protocol):
    """What the injector may do to a run and read from it (the run implements it; robots are 0-based indices)."""

    def set_radio_loss(self, prob: float | None) -> None:
        """Packet loss of the radio from now on (None: the scenario's own)."""

    def radio_packets(self) -> tuple[int, int, int] | None:
        """The radio's (packets sent, packets lost, receivers per packet) so far; None without a radio."""

    def kill_robot(self, index: int) -> int | None:
        """End the robot's firmware now; its PID."""

    def restart_robot(self, index: int) -> int | None:
        """Start the robot's firmware anew; its PID."""

    def send_from_station(self, msg: Any, t_s: float) -> None:
        """Send one message from the station's end of the link at t_s (signed as the station)."""

    def inject_at_station(self, packet: bytes, msgid: int, t_s: float) -> None:
        """Whole MAVLink bytes on the wire at the station's end at t_s (where the positioning feed comes in)."""

    def observe_station(self, observer: Callable[[Any], None]) -> None:
        """Call observer with every message the station accepts."""

    def true_position(self, index: int) -> tuple[float, float]:
        """The robot's position now (ground truth, m)."""

    def target_position(self) -> tuple[float, float] | None:
        """The target's position now (ground truth, m); None without a target."""

    def wheel_speed_radps(self, index: int) -> float:
        """The robot's faster wheel's speed now (ground truth, rad/s)."""

    def signing_time_10us(self, t_s: float) -> int:
        """The run's signing time base at simulated time t_s (10 us units): what the positioning system and the
        network sign with."""

    def add_event(self, t_s: float, kind: EventKind, text: str, robot: int | None = None) -> None:
        """Record an event of the run."""

    def medium(self) -> tuple[RadioChannel | None, CanBusModel | None]:
        """The radio channel or the CAN bus model the run carries its traffic on (the rogue and spoofers join it)."""


@dataclass
class _Telemetry:
    """One CS_ROBOT_STATE as the robot sent it, with the ground truth at its tick."""

    t_s: float
    status: int
    cmd_seq: int
    est_xy: tuple[float, float]
    true_xy: tuple[float, float]


@dataclass
class _Tap:
    """Decodes one robot's traffic: what it receives (with its own signing policy) and what it sends."""

    verifier: Verifier
    link: str
    rx_parser: Parser = field(default_factory=Parser)
    tx_parser: Parser = field(default_factory=Parser)
    rx_can: CanReceiver = field(default_factory=CanReceiver)
    tx_can: CanReceiver = field(default_factory=CanReceiver)

    def inbound(self, data: bytes | list[bytes]) -> list[Any]:
        msgs = self._decode(data, self.rx_parser, self.rx_can)
        return [m for m in msgs if self.verifier.accept(m)]

    def outbound(self, data: bytes | list[bytes]) -> list[Any]:
        return [m for m in self._decode(data, self.tx_parser, self.tx_can) if m.get_type() != "BAD_DATA"]

    @staticmethod
    def _decode(data: bytes | list[bytes], parser: Parser, can: CanReceiver) -> list[Any]:
        if isinstance(data, bytes):
            return parser.feed(data) if data else []
        out: list[Any] = []
        for raw in data:
            out += can.feed(raw)
        return out


@dataclass
class _RobotLog:
    last_cmd: tuple[float, int] | None = None        # (t, seq) of the last CS_VELOCITY_BROADCAST it accepted
    telemetry: list[_Telemetry] = field(default_factory=list)
    rejects: dict[str, int] | None = None            # its reject counters in its last CS_LINK_STATUS
    params: dict[str, float] = field(default_factory=dict)
    stop: dict[str, float] | None = None             # station kill: the first failsafe tick with zero duties


class FaultInjector:
    """The fault schedule of one run (see the module docstring). Raises ValueError for a fault the link lacks."""

    def __init__(self, faults: tuple[Fault, ...], read_params_s: float | None, link: str,
                 read_params_every_s: float = 1.0) -> None:
        for i, f in enumerate(faults):
            if (f.kind in RADIO_FAULTS or f.kind == "fake_headers") and link != "serial":
                raise ValueError(f"faults[{i}]: {f.kind} needs --link serial (the radio); this run uses {link}")
        self.faults = faults
        self.read_params_s = read_params_s
        self.read_params_every_s = read_params_every_s
        self.link = link
        self._loss: float | None = None
        self._rogue: RogueNode | None = None
        self._spoofers: list[FixSpoofer | HeaderFlooder] = []
        self._spoofer_segmenter = canfd.Segmenter(POSITIONING_SYSTEM_ID)  # on CAN it claims the positioning node
        self._done: set[tuple[int, str]] = set()
        self._attack_marks: set[tuple[int, str]] = set()  # (spoofer index, started|ended) events recorded
        self._downloads: list[ParamDownload] = []  # the parameter read-back, one per robot
        self._control: RunControl | None = None
        self._logs: list[_RobotLog] = []
        self._taps: list[_Tap] = []
        # Station cycles: t, phase, target valid, target estimate (x, y), largest command (m/s), desired centroid.
        self._station: list[tuple[float, str, bool, tuple[float, float], float, tuple[float, float] | None]] = []
        self._now_s = 0.0
        self._radio_marks: dict[tuple[int, str], tuple[int, int]] = {}  # (fault, start|end): (sent, lost)
        self._pids: dict[int, list[int | None]] = {}  # firmware_restart fault index: [killed PID, new PID]
        self.kill_s = min((f.start_s for f in faults if f.kind == "station_kill"), default=math.inf)

    @property
    def extra_endpoints(self) -> list[str]:
        """Endpoints the radio channel / CAN bus needs besides the station and the robots."""
        names = [ROGUE_ENDPOINT] if any(f.kind == "rogue" for f in self.faults) else []
        if any(f.kind == "fake_headers" or (f.kind == "fake_fixes" and f.route == "link") for f in self.faults):
            names.append(SPOOFER_ENDPOINT)
        return names

    def attach(self, control: RunControl, robot_count: int, key: bytes, rogue_key: bytes) -> None:
        """Bind to a set-up run of ``robot_count`` robots before the first tick."""
        self._control = control
        self._logs = [_RobotLog() for _ in range(robot_count)]
        self._taps = [self._new_tap(key) for _ in range(robot_count)]
        self._key = key
        control.observe_station(self._station_message)
        radio, canbus = control.medium()
        for f in self.faults:
            if f.kind == "rogue":
                # The rogue signs on the network's time base, with the tick's time (plausible, fresh timestamps).
                self._rogue = RogueNode(f, radio=radio, canbus=canbus, own_key=rogue_key,
                                        clock_10us=self._signing_time_10us)
            elif f.kind == "fake_fixes":
                send = control.inject_at_station if f.route == "wired" else self._spoofer_send
                self._spoofers.append(FixSpoofer(f, send=send, target_xy=self._target_xy, own_key=rogue_key,
                                                 clock_10us=control.signing_time_10us))
            elif f.kind == "fake_headers":
                self._spoofers.append(HeaderFlooder(f, send=self._spoofer_send))

    def _run(self) -> RunControl:
        if self._control is None:
            raise RuntimeError("FaultInjector: attach() it to a run first")
        return self._control

    def _signing_time_10us(self) -> int:
        return self._run().signing_time_10us(self._now_s)

    def _target_xy(self, t_s: float) -> tuple[float, float]:
        return self._run().target_position() or (0.0, 0.0)

    def _spoofer_send(self, packet: bytes, msgid: int, t_s: float) -> None:
        """A spoofer's packet on the run's radio or CAN bus, from its own endpoint."""
        radio, canbus = self._run().medium()
        if radio is not None:
            radio.push(SPOOFER_ENDPOINT, packet, t_s)
            return
        assert canbus is not None
        for frame in self._spoofer_segmenter.segment(packet, priority_for(msgid)):
            canbus.push(SPOOFER_ENDPOINT, frame.to_canfd_bytes(), t_s)

    def fix_sent(self, packet: bytes, t_s: float) -> None:
        """A genuine target fix went to the station at t_s (the spoofers tap the wire)."""
        for spoofer in self._spoofers:
            if isinstance(spoofer, FixSpoofer):
                spoofer.tapped(packet, t_s)

    def _new_tap(self, key: bytes) -> _Tap:
        d = dialect()
        return _Tap(Verifier(key, {d.MAVLINK_MSG_ID_HEARTBEAT}), self.link)

    # -- hooks -----------------------------------------------------------------------------------------------
    def before_tick(self, t: float) -> None:
        run = self._run()
        self._now_s = t
        packets = run.radio_packets()
        if packets is not None:
            active = [f.loss_prob for f in self.faults if f.kind in RADIO_FAULTS and f.active(t)]
            loss = max(active) if active else None
            if loss != self._loss:
                run.set_radio_loss(loss)
                self._loss = loss
                run.add_event(t, EventKind.FAULT_RADIO_LOSS, f"fault: radio packet loss {loss or 0.0:.0%}")
            for i, f in enumerate(self.faults):
                for edge, at in (("start", f.start_s), ("end", f.end_s)):
                    if f.kind in RADIO_FAULTS and t >= at - 1e-9 and (i, edge) not in self._radio_marks:
                        self._radio_marks[(i, edge)] = packets[:2]
        for i, f in enumerate(self.faults):
            if f.kind != "firmware_restart":
                continue
            if t >= f.start_s - 1e-9 and (i, "kill") not in self._done:
                self._done.add((i, "kill"))
                self._pids[i] = [run.kill_robot(f.robot - 1)]
                run.add_event(t, EventKind.FAULT_FIRMWARE_KILLED, f"fault: robot {f.robot} firmware killed", f.robot)
            if t >= f.end_s - 1e-9 and (i, "restart") not in self._done:
                self._done.add((i, "restart"))
                self._pids.setdefault(i, []).append(run.restart_robot(f.robot - 1))
                self._taps[f.robot - 1] = self._new_tap(self._key)
                run.add_event(t, EventKind.FAULT_FIRMWARE_RESTARTED, f"fault: robot {f.robot} firmware restarted",
                              f.robot)
        if t >= self.kill_s - 1e-9 and (-1, "kill") not in self._done:
            self._done.add((-1, "kill"))
            run.add_event(t, EventKind.FAULT_STATION_KILLED, "fault: station killed (no more cycles, nothing sent)")
        self._read_params(run, t)
        if self._rogue is not None:
            self._rogue.tick(t)
        self._spoofer_events(run, t)
        for spoofer in self._spoofers:
            spoofer.tick(t)
        radio, _ = run.medium()
        if self._spoofers and radio is not None and SPOOFER_ENDPOINT in radio.endpoints:
            radio.receive(SPOOFER_ENDPOINT, t)  # it only sends: what reaches it is dropped

    def _spoofer_events(self, run: RunControl, t: float) -> None:
        """Typed events when an attacker on the positioning feed or on the framing starts and stops."""
        for i, spoofer in enumerate(self._spoofers):
            f = spoofer.fault
            if f.kind == "fake_fixes":
                route = "at the station" if f.route == "wired" else "on the link"
                what = f"fake target fixes ({', '.join(f.ways)}) {route}"
            else:
                what = "fake 255-byte headers on the radio"
            for edge, at, kind in (("started", f.start_s, EventKind.FAULT_ATTACK_STARTED),
                                   ("ended", f.end_s, EventKind.FAULT_ATTACK_ENDED)):
                if t >= at - 1e-9 and (i, edge) not in self._attack_marks:
                    self._attack_marks.add((i, edge))
                    run.add_event(t, kind, f"fault: {what} {edge}")

    def _read_params(self, run: RunControl, t: float) -> None:
        """Robot k's table from read_params_s + k * read_params_every_s on (all at once with 0: their answers then
        interleave on the radio), and again what each one missed (station.params)."""
        if self.read_params_s is None or not self.station_running(t):
            return
        requests = [msg for download in self._downloads for msg in download.due(t)]
        k = len(self._downloads)
        while k < len(self._logs) and t >= self.read_params_s + k * self.read_params_every_s - 1e-9:
            download = ParamDownload(k + 1)
            self._downloads.append(download)
            requests += download.start(t)
            k += 1
        for msg in requests:
            run.send_from_station(msg, t)

    def station_running(self, t: float) -> bool:
        return t < self.kill_s - 1e-9

    def blocked_fixes(self, t: float) -> set[int | str]:
        """The UWB tags whose fixes are cut off at t: robot indices (uwb_outage) and TARGET_ID (target_lost)."""
        blocked: set[int | str] = set()
        for f in self.faults:
            if f.active(t) and f.kind == "uwb_outage":
                blocked.add(f.robot - 1)
            elif f.active(t) and f.kind == "target_lost":
                blocked.add(TARGET_ID)
        return blocked

    def filter_uwb(self, fixes: list[UwbFix], t: float) -> list[UwbFix]:
        """The fixes that get through at t (see blocked_fixes)."""
        blocked = self.blocked_fixes(t)
        return [fix for fix in fixes if fix.tag not in blocked] if blocked else fixes

    def delivered(self, index: int, data: bytes | list[bytes], t: float) -> None:
        """Bytes (or CAN frames) handed to robot ``index``'s firmware at t."""
        for msg in self._taps[index].inbound(data):
            if msg.get_type() == "CS_VELOCITY_BROADCAST" and msg.get_srcSystem() == STATION_SYSTEM_ID:
                self._logs[index].last_cmd = (t, int(msg.seq))

    def sent(self, index: int, data: bytes | list[bytes], t: float) -> None:
        """What robot ``index``'s firmware sent in its step at t."""
        log = self._logs[index]
        for msg in self._taps[index].outbound(data):
            kind = msg.get_type()
            if kind == "CS_ROBOT_STATE":
                log.telemetry.append(_Telemetry(
                    t, int(msg.status), int(msg.cmd_seq), (float(msg.x_m), float(msg.y_m)),
                    self._run().true_position(index)))
            elif kind == "CS_LINK_STATUS":
                log.rejects = {"crc": int(msg.rx_crc_errors), "unsigned": int(msg.rx_unsigned),
                               "bad_signature": int(msg.rx_bad_signature), "replayed": int(msg.rx_replayed)}
            elif kind == "PARAM_VALUE":
                log.params[str(msg.param_id)] = float(msg.param_value)

    def actuated(self, index: int, status: int, duties: tuple[float, float], t: float) -> None:
        """Robot ``index``'s CS_HIL_ACTUATORS of step t (after the world state of t was sampled)."""
        log = self._logs[index]
        if t < self.kill_s or (log.stop is not None and "wheel_radps_after_0_5s" in log.stop):
            return
        wheels = self._run().wheel_speed_radps(index)
        if log.stop is None and status & STATUS_FAILSAFE and duties == (0.0, 0.0):
            log.stop = {"t_s": t, "wheel_radps_at_stop": wheels}
        elif log.stop is not None and t >= log.stop["t_s"] + 0.5 - 1e-9:
            log.stop["wheel_radps_after_0_5s"] = wheels

    def after_station(self, t: float, status: RuntimeStatus) -> None:
        speed = max((math.hypot(*c) for c in status.commands), default=0.0)
        desired = None
        poses = [r.pose for r in status.robots]
        if status.phase in ("forming", "tracking") and all(p is not None for p in poses):
            # errors = desired - measured; the measured centroid is the mean of the reported positions.
            desired = (float(np.mean([p[0] for p in poses])) + status.errors[0],  # type: ignore[index]
                       float(np.mean([p[1] for p in poses])) + status.errors[1])  # type: ignore[index]
        self._station.append((t, status.phase, status.target_valid, status.target_position, speed, desired))

    def _station_message(self, msg: Any) -> None:
        for download in self._downloads:
            if download.take(msg, self._now_s):
                break

    # -- the report ------------------------------------------------------------------------------------------
    def summary(self, timeline: Timeline) -> dict[str, Any]:
        """The report's "faults" block, measured on the run's timeline."""
        out: dict[str, Any] = {
            "schedule": [{k: v for k, v in vars(f).items() if not (isinstance(v, float) and math.isinf(v))}
                         for f in self.faults],
            "measurements": [self._measure(i, f, timeline) for i, f in enumerate(self.faults)],
            "robot_rejects": [log.rejects for log in self._logs],
            "robot_cmd_seq_max": [max((x.cmd_seq for x in log.telemetry), default=None) for log in self._logs],
            "robot_armed_last": [bool(log.telemetry[-1].status & STATUS_ARMED) if log.telemetry else None
                                 for log in self._logs],
        }
        if self._rogue is not None:
            out["rogue"] = self._rogue.counters.as_dict()
        if self._spoofers:
            out["spoofers"] = [{"kind": sp.fault.kind, **sp.counters.as_dict()} for sp in self._spoofers]
        if self.read_params_s is not None:
            out["params_read"] = {str(d.robot_id): dict(sorted(d.values.items())) for d in self._downloads}
            out["params_retries"] = {str(d.robot_id): d.retries for d in self._downloads}
            out["params_missing"] = {str(d.robot_id): d.missing for d in self._downloads}
        return out

    def _measure(self, i: int, f: Fault, timeline: Timeline) -> dict[str, Any]:
        if f.kind == "station_kill":
            return self._measure_station_kill(f)
        if f.kind == "firmware_restart":
            return {**self._measure_restart(f, timeline), "pids": self._pids.get(i, [])}
        if f.kind == "uwb_outage":
            return self._measure_uwb(f)
        if f.kind == "target_lost":
            return self._measure_target_lost(f, timeline)
        out = {"kind": f.kind, **_window_motion(timeline, f.start_s, f.end_s + 5.0)}
        packets = self._run().radio_packets()
        if f.kind in RADIO_FAULTS and packets is not None and (i, "start") in self._radio_marks:
            sent0, lost0 = self._radio_marks[(i, "start")]
            sent1, lost1 = self._radio_marks.get((i, "end"), packets[:2])
            receivers = packets[2]  # broadcast: every packet has one delivery per other endpoint
            out["packets_sent"], out["packets_lost"] = sent1 - sent0, lost1 - lost0
            out["loss_fraction"] = (lost1 - lost0) / max(1, (sent1 - sent0) * receivers)
        return out

    def _measure_station_kill(self, f: Fault) -> dict[str, Any]:
        robots = []
        for log in self._logs:
            last = log.last_cmd
            stop = log.stop or {}
            seq_reported = [x.cmd_seq for x in log.telemetry if x.t_s >= (last[0] if last else 0.0)]
            robots.append({
                "last_command_s": last[0] if last else None, "last_command_seq": last[1] if last else None,
                "last_command_seq_reported": seq_reported[-1] if seq_reported else None,
                "stopped_s": stop.get("t_s"),
                "stop_latency_s": stop["t_s"] - last[0] if last and "t_s" in stop else None,
                "wheel_radps_at_stop": stop.get("wheel_radps_at_stop"),
                "wheel_radps_after_0_5s": stop.get("wheel_radps_after_0_5s")})
        return {"kind": f.kind, "killed_s": f.start_s, "robots": robots}

    def _measure_restart(self, f: Fault, timeline: Timeline) -> dict[str, Any]:
        paused = [te for te in timeline.times(EventKind.MISSION_PAUSED) if te >= f.start_s]
        resumed = [te for te in timeline.times(EventKind.MISSION_RESUMED) if te >= f.end_s]
        tel = self._logs[f.robot - 1].telemetry
        armed = [x.t_s for x in tel if x.t_s >= f.end_s and x.status & STATUS_ARMED]
        out: dict[str, Any] = {"kind": f.kind, "robot": f.robot, "killed_s": f.start_s, "restarted_s": f.end_s,
                               "station_paused_s": paused[0] if paused else None,
                               "rearmed_s": armed[0] if armed else None,
                               "station_resumed_s": resumed[0] if resumed else None}
        if paused:
            # From 0.5 s after the pause (every robot's command is zero from then) until the restart.
            out["paused_motion"] = _window_motion(timeline, paused[0] + 0.5, max(f.end_s, paused[0] + 0.6))
        out.update(_window_motion(timeline, f.start_s, f.end_s + 10.0))
        return out

    def _measure_uwb(self, f: Fault) -> dict[str, Any]:
        tel = self._logs[f.robot - 1].telemetry

        def err(x: _Telemetry) -> float:
            return math.dist(x.est_xy, x.true_xy)

        before = [err(x) for x in tel if f.start_s - 5.0 <= x.t_s < f.start_s]
        during = [err(x) for x in tel if f.start_s <= x.t_s < f.end_s]
        after = [err(x) for x in tel if f.end_s + 2.0 <= x.t_s < f.end_s + 5.0]
        set_s = [x.t_s for x in tel if f.start_s <= x.t_s and x.status & STATUS_ESTIMATOR_DEGRADED]
        cleared = [x.t_s for x in tel if x.t_s >= f.end_s and not x.status & STATUS_ESTIMATOR_DEGRADED]
        return {"kind": f.kind, "robot": f.robot, "start_s": f.start_s, "end_s": f.end_s,
                "degraded_from_s": set_s[0] if set_s else None, "degraded_cleared_s": cleared[0] if cleared else None,
                "estimate_error_before_m": _mean(before), "estimate_error_max_during_m": max(during, default=None),
                "estimate_error_after_m": _mean(after)}

    def _measure_target_lost(self, f: Fault, timeline: Timeline) -> dict[str, Any]:
        rows = [r for r in self._station if f.start_s - 5.0 <= r[0] < f.end_s + 10.0]
        pairs = list(zip(rows, rows[1:], strict=False))
        # Per station cycle (0.05 s): how far the tracker's target estimate and the desired centroid moved.
        estimate = [(a[0] >= f.start_s, math.dist(a[3], b[3])) for a, b in pairs if a[2] and b[2]]
        desired = [(a[0] >= f.start_s, math.dist(a[5], b[5])) for a, b in pairs if a[5] and b[5]]
        before = [r[4] for r in rows if r[0] < f.start_s]
        after = [r[4] for r in rows if r[0] >= f.start_s]
        return {"kind": f.kind, "start_s": f.start_s, "end_s": f.end_s,
                "station_phases": sorted({r[1] for r in rows if r[0] >= f.start_s}),
                "station_phases_during": sorted({r[1] for r in rows if f.start_s <= r[0] < f.end_s}),
                "max_estimate_step_before_m": max((d for late, d in estimate if not late), default=None),
                "max_estimate_step_m": max((d for late, d in estimate if late), default=None),
                "max_reference_step_before_m": max((d for late, d in desired if not late), default=None),
                "max_reference_step_m": max((d for late, d in desired if late), default=None),
                "max_command_mps_before": max(before, default=None),
                "max_command_mps_during_and_after": max(after, default=None),
                **_window_motion(timeline, f.start_s, f.end_s + 10.0)}


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _window_motion(rec: Timeline, t0: float, t1: float) -> dict[str, Any]:
    """Ground truth in [t0, t1): the robots' largest speed (m/s), the centroid's largest distance from the target
    (m) and that distance at the window's end."""
    t = np.array(rec.t_s)
    mask = (t >= t0) & (t < t1)
    if mask.sum() < 2:
        return {"window_s": [t0, t1]}
    xy = np.array(rec.robots)[mask][:, :, :2]
    speed = np.hypot(*np.diff(xy, axis=0).transpose(2, 0, 1)) / np.diff(t[mask])[:, None]
    err = np.hypot(*(xy.mean(axis=1) - np.array(rec.target)[mask]).T)
    return {"window_s": [t0, t1], "max_robot_speed_mps": float(speed.max()),
            "max_centroid_error_m": float(np.nanmax(err)), "end_centroid_error_m": float(err[-1])}
