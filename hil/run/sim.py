"""A lockstep HIL run: the world, the sensors, the radio or CAN model, N real firmware processes and the station.

The run owns simulated time. Every firmware tick (10 ms) at time t:

1. the sensors are sampled at t; the target's UWB fixes that became available go to the station as CS_TARGET_FIX,
   signed with the positioning system's own key (injected at its end of the link: a wired positioning system);
2. on the station's schedule (20 Hz) the SimClock is set to t and ``StationRuntime.cycle()`` runs: it drains its link
   and sends its messages into the radio channel (or CAN bus) model at t;
3. each robot gets the radio bytes (CAN frames) the model delivered to it by t, then its CS_HIL_SENSORS carrying
   the running totals of those; all robots are sent their step before any answer is awaited (they run in
   parallel); then each robot's CS_HIL_ACTUATORS is read, and its radio bytes (CAN frames) up to the totals in it,
   which enter the model at t;
4. the duties are applied and the world is stepped 10 ms (sub-steps at the scenario's physics rate); the safety
   monitor checks every sub-step; the poses are recorded.

Every wait is bounded (``step_timeout_s`` of wall time); a firmware that does not answer, exits or breaks the
protocol ends the run with a FirmwareError naming the robot. Every process is ended by its PID on the way out.
Same scenario, seed, link and firmware kind: the same report (wall times aside).
"""

from __future__ import annotations

import contextlib
import gc
import math
import select
import signal
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any, NamedTuple, Protocol, TextIO

import numpy as np

from hil.faults.injector import FaultInjector
from hil.links.canbus.model import CanBusModel
from hil.links.lockstep import HIL_ERR_PROTOCOL, HIL_ERR_TIMEOUT, LockstepError, LockstepLinks
from hil.links.radio import RadioChannel
from hil.links.station_link import CanStationLink, RadioStationLink
from hil.model.sensors import Sensors, UwbFix
from hil.model.world import TARGET_ID, SafetyMonitor, World
from hil.report.record import EventKind, LinkRecord, RunRecord, StationRow, Timeline
from hil.report.summary import build_report
from hil.run.firmware import (
    ARM_IMAGE,
    DEFAULT_SPIN_US,
    FIRMWARE_KINDS,
    HOST_BINARY,
    LINK_KINDS,
    QEMU_LINKS,
    Firmware,
    FirmwareError,
    FirmwareOptions,
    check_spin_us,
    read_available,
    start_firmware,
    write_all,
)
from hil.run.scenario import Scenario
from station.clock import SimClock
from station.constants import (
    CONTROL_PERIOD_S,
    CONTROL_PERIOD_US,
    CONTROL_RATE_HZ,
    POSITIONING_COMPONENT_ID,
    POSITIONING_SYSTEM_ID,
    STATION_COMPONENT_ID,
    STATION_SYSTEM_ID,
    STATUS_FAILSAFE,
    STATUS_INSIDE_COLLISION_RADIUS,
)
from station.link.codec import Encoder, Verifier, dialect
from station.link.keys import create_key_file, load_key_file
from station.runtime import RuntimeConfig, RuntimeStatus, StationRuntime, station_unsigned_msgids
from station.validation import check_choice, check_number

TICK_US = CONTROL_PERIOD_US
TICK_S = CONTROL_PERIOD_S
MAX_READS_PER_WAIT = 10_000
NEW_STREAM_MAX_AGE_10US = 500_000  # the station refuses a signed stream first heard 5 s behind its clock


@dataclass(frozen=True)
class RunOptions:
    """How to run a scenario: seed, link ("serial" or "can"), firmware ("host" or "qemu"), output directory;
    ``qemu_links``: how QEMU firmware's HIL link and radio are carried, "fifo" (semihosting FIFOs) or "uart";
    ``firmware_spin_us``: how long host firmware polls for its next step before it sleeps (``--spin-us``): on a
    virtual machine, waking a process whose CPU went idle costs tens of microseconds, several times a step's
    firmware work, so a lockstep run that hands out a step every ~150 us is faster when the robots never sleep
    (``make bench``); while the CPUs are found contended they sleep anyway (firmware/core/spin_backoff.h); 0 for a
    run paced to the wall clock. ``key_file`` / ``fix_key_file``: the link's and the positioning system's signing
    keys (None: new ones in the work directory); ``allow_unsigned_fixes``: the station also takes unsigned target
    fixes (as ``python -m station --allow-unsigned-fixes``)."""

    seed: int
    link: str = "serial"
    firmware: str = "host"
    out_dir: Path = Path("out")
    step_timeout_s: float = 10.0
    duration_s: float | None = None
    host_binary: Path = HOST_BINARY
    arm_image: Path = ARM_IMAGE
    workdir: Path | None = None  # key file and sockets; None: a temporary directory removed at the end
    qemu_links: str = "fifo"
    firmware_spin_us: int = DEFAULT_SPIN_US
    key_file: Path | None = None
    fix_key_file: Path | None = None
    allow_unsigned_fixes: bool = False

    def __post_init__(self) -> None:
        check_number("seed", self.seed, minimum=0, integer=True)
        check_choice("link", self.link, LINK_KINDS)
        check_choice("firmware", self.firmware, FIRMWARE_KINDS)
        if self.firmware == "qemu" and self.link == "can":
            raise ValueError("--link can needs --firmware host: the mps2 board has no CAN controller")
        check_choice("qemu_links", self.qemu_links, QEMU_LINKS)
        check_number("step_timeout_s", self.step_timeout_s, positive=True)
        if self.duration_s is not None:
            check_number("duration_s", self.duration_s, positive=True)
        check_spin_us(self.firmware_spin_us, "firmware_spin_us")


class RobotOutput(NamedTuple):
    """What a robot's firmware put out in its last CS_HIL_ACTUATORS: CS_ROBOT_STATUS flags and wheel duties in
    [-1, 1]; down: its firmware is not running (fault schedule)."""

    status_flags: int
    duties: tuple[float, float]
    down: bool


class RunObserver(Protocol):
    """Told of a run's progress, in the run's thread. on_tick and on_station run while the firmware computes its
    step (between sending the steps and collecting the answers), so work there overlaps the firmware's."""

    def on_start(self, sim: Simulation) -> None:
        """Everything is started; no tick yet."""

    def on_tick(self, sim: Simulation, k: int) -> None:
        """Tick k at t = k * TICK_S: for k >= 1 the run's timeline ends with the world at t (sim.timeline), the
        station has run its cycle of t if one was due, and sim.robot_outputs() are those applied up to t."""

    def on_station(self, sim: Simulation, status: RuntimeStatus) -> None:
        """The in-process station ran a cycle (not called when the station runs outside, as in hil serve)."""

    def on_end(self, sim: Simulation) -> None:
        """The run ended (also after an error), before the firmware processes are ended; sim.sim_time_s is the
        end, and the world's last state is not in the timeline yet (sim.world has it)."""


@dataclass
class _Robot:
    """The HIL's side of one robot: its firmware and running totals (its lockstep link is row ``index`` of the
    Simulation's LockstepLinks)."""

    index: int
    fw: Firmware
    name: str
    radio_rx_total: int = 0   # bytes written to the robot's radio connection
    radio_tx_total: int = 0   # bytes read from it
    can_rx_total: int = 0
    can_tx_total: int = 0
    compass_rad: float = 0.0
    gyro_radps: float = 0.0
    duties: tuple[float, float] = (0.0, 0.0)
    status: int = 0
    failsafe_seen_clear: bool = False
    emergency_ticks: int = 0
    radio_pending: bytearray = field(default_factory=bytearray)
    down: bool = False        # its firmware was killed (fault schedule) and not restarted yet


class Simulation:
    """One lockstep run of a scenario (see the module docstring). Use ``run()`` once; it closes everything and leaves
    the run's ``record`` (hil.report.record.RunRecord). Implements the fault injector's RunControl. ``observers``
    (RunObserver) are told of the run as it goes; ``paced``: the loop follows the wall clock (hil serve)."""

    paced = False

    def __init__(self, scenario: Scenario, options: RunOptions,
                 progress: Callable[[float, float], None] | None = None) -> None:
        self.scenario = scenario if options.duration_s is None else scenario.with_duration(
            options.duration_s, min(scenario.from_s, options.duration_s / 2))
        self.options = options
        self.progress = progress
        self.timeline = Timeline()
        self.record: RunRecord | None = None
        self._station_phase: str | None = None
        self.stop_signal: str | None = None  # the signal that ended the run early (stop_on_signals)
        self.wall_time_s = math.nan
        self.sim_time_s = 0.0
        self._robots: list[_Robot] = []
        self._can_log: TextIO | None = None
        self._station_every = int(round(CONTROL_RATE_HZ / self.scenario.station.rate_hz))
        self.final_status: RuntimeStatus | None = None
        self.runtime: StationRuntime | None = None  # the in-process station (None when it runs outside: hil serve)
        self.wall_breakdown_s: dict[str, float] = {}
        sc = self.scenario
        self.faults = FaultInjector(sc.faults, sc.read_params_s, options.link, sc.read_params_every_s) if (
            sc.faults or sc.read_params_s is not None) else None
        self.observers: list[RunObserver] = []  # e.g. hil.run.viz.HilViz: told of the start, each tick, the end

    # -- life cycle -------------------------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Run the scenario to its end and return the report (also written as out_dir/report.json by the CLI)."""
        out = self.options.out_dir
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix="hil-") as tmp:
            workdir = self.options.workdir or Path(tmp)
            workdir.mkdir(parents=True, exist_ok=True)
            try:
                self._setup(workdir)
                self._on_ready()
                for observer in self.observers:
                    observer.on_start(self)
                # The loop allocates many short-lived, acyclic objects: move what exists out of the collector's
                # view and collect less often (restored afterwards).
                gc.collect()
                gc.freeze()
                thresholds = gc.get_threshold()
                gc.set_threshold(50_000, 50, 100)
                t0 = time.perf_counter()
                try:
                    self._loop()
                finally:
                    self.wall_time_s = time.perf_counter() - t0
                    gc.set_threshold(*thresholds)
                    gc.unfreeze()
            finally:
                try:
                    for observer in self.observers:
                        observer.on_end(self)
                finally:
                    self._teardown()
        self.record = self._run_record()
        return build_report(self.record)

    @contextlib.contextmanager
    def stop_on_signals(self) -> Iterator[None]:
        """While inside: SIGINT and SIGTERM end the run after the tick in progress (``stop_signal`` names the
        signal), and ``run()`` reports it as usual; a second one raises KeyboardInterrupt at once."""

        def handler(signum: int, frame: FrameType | None) -> None:
            if self.stop_signal is not None:
                raise KeyboardInterrupt
            self.stop_signal = signal.Signals(signum).name

        previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for s, old in previous.items():
                signal.signal(s, old)

    def link_record(self) -> LinkRecord:
        """The radio channel's or the CAN bus model's counters now (at the end: the report's)."""
        if self.radio is not None:
            rc = self.radio.counters
            return LinkRecord("serial", self.radio.utilization(), rc.packets_sent, rc.packets_lost, rc.bytes_sent,
                              rc.bytes_overflow, rc.bytes_corrupted, baud=self.radio.config.baud)
        assert self.canbus is not None
        cc = self.canbus.counters
        return LinkRecord("can", self.canbus.utilization(), cc.frames_sent, 0, malformed=cc.malformed,
                          bitrate=self.canbus.bitrate, data_bitrate=self.canbus.data_bitrate)

    def _run_record(self) -> RunRecord:
        sc, opt, mon = self.scenario, self.options, self.monitor
        link = self.link_record()
        return RunRecord(
            scenario=sc.name, mission=sc.mission.name, mission_kind=sc.mission.kind,
            shape=sc.mission.formation.values, from_s=sc.from_s, robot_count=len(sc.robots),
            obstacles=sc.obstacles, target_radii_m=(sc.target.avoid_radius_m, sc.target.detect_radius_m),
            seed=opt.seed, link_kind=opt.link, firmware=opt.firmware, out_dir=opt.out_dir,
            sim_time_s=self.sim_time_s, wall_time_s=self.wall_time_s, wall_breakdown_s=dict(self.wall_breakdown_s),
            timeline=self.timeline, min_target_distance_m=mon.min_target_distance_m,
            min_robot_distance_m=mon.min_robot_distance_m, min_obstacle_distance_m=mon.min_obstacle_distance_m,
            violations=tuple(mon.violations), contacts=tuple(self.world.contacts), link=link,
            sensors=self.sensors.counters, final_status=self.final_status,
            faults=self.faults.summary(self.timeline) if self.faults is not None else None,
            signed_beta=sc.mission.signed_beta)

    def _setup(self, workdir: Path) -> None:
        sc, opt = self.scenario, self.options
        self._lockstep = LockstepLinks()  # first: a missing native library stops the run before anything starts
        seeds = np.random.SeedSequence(opt.seed).spawn(3)
        self.world = World(np.array(sc.robots, dtype=float), target=sc.target.build(), obstacles=sc.obstacles,
                           config=sc.world)
        self.sensors = Sensors(sc.sensors, len(sc.robots), np.random.default_rng(seeds[0]))
        self.monitor = SafetyMonitor()
        self.monitor.update(self.world)
        names = ["station"] + [f"robot{i + 1}" for i in range(len(sc.robots))]
        names += self.faults.extra_endpoints if self.faults is not None else []
        names += self._extra_endpoints()
        self.workdir = workdir
        self.key_path = self._key_file(opt.key_file, workdir / "signing.key")
        self.fix_key_path = self._key_file(opt.fix_key_file, workdir / "positioning.key")
        key, fix_key = load_key_file(self.key_path), load_key_file(self.fix_key_path)
        self.clock = SimClock()
        self.radio: RadioChannel | None = None
        self.canbus: CanBusModel | None = None
        if opt.link == "serial":
            self.radio = RadioChannel(sc.radio, names, np.random.default_rng(seeds[1]))
        else:
            self._can_log = (self.options.out_dir / "can.log").open("w", encoding="ascii")
            self.canbus = CanBusModel(names, sc.can.bitrate, sc.can.data_bitrate, log=self._can_log)
        self._fix_encoder = Encoder(POSITIONING_SYSTEM_ID, POSITIONING_COMPONENT_ID, key=fix_key)
        self._setup_station(key, fix_key)
        # Until the station opens their sessions the robots sign on the station's time base (docs/lockstep.md: one
        # time base), so the timestamps of a robot restarted mid-run continue above those of its earlier life and the
        # station accepts it at once; after the opening they sign on the station's clock anyway.
        fw_opts = self._fw_opts = FirmwareOptions(kind=opt.firmware, link=opt.link, key_file=self.key_path,
                                                  workdir=workdir, binary=opt.host_binary, image=opt.arm_image,
                                                  sign_base_10us=self.signing_time_10us(0.0),
                                                  qemu_links=opt.qemu_links, spin_us=opt.firmware_spin_us,
                                                  nonce_seed=self._nonce_seed())
        self._boots = [0] * len(sc.robots)  # restarts per robot (each boot draws its own nonce)
        firmware = start_firmware(fw_opts, list(range(1, len(sc.robots) + 1)))
        self._robots = [_Robot(i, fw, names[i + 1]) for i, fw in enumerate(firmware)]
        for robot in self._robots:
            self._lockstep.attach(robot.index, robot.fw.hil_read_fd, robot.fw.hil_write_fd)
        if self.faults is not None:
            other_key = np.random.default_rng(seeds[2]).bytes(32)  # the rogue's own key, never the installation's
            self.faults.attach(self, len(sc.robots), key, other_key if other_key != key else bytes(32))

    # -- the fault injector's RunControl ----------------------------------------------------------------------
    def set_radio_loss(self, prob: float | None) -> None:
        if self.radio is not None:
            self.radio.set_packet_loss(prob)

    def radio_packets(self) -> tuple[int, int, int] | None:
        if self.radio is None:
            return None
        c = self.radio.counters
        return c.packets_sent, c.packets_lost, len(self.radio.endpoints) - 1

    def send_from_station(self, msg: Any, t_s: float) -> None:
        self.clock.set(t_s)  # the station's link sends at its clock's time: now, between two station cycles
        self.link.send(msg)

    def observe_station(self, observer: Callable[[Any], None]) -> None:
        self.link.observers.append(observer)

    def true_position(self, index: int) -> tuple[float, float]:
        pose = self.world.poses()[index]
        return float(pose[0]), float(pose[1])

    def target_position(self) -> tuple[float, float] | None:
        state = self.world.target_state()
        return (float(state.x_m), float(state.y_m)) if state is not None else None

    def wheel_speed_radps(self, index: int) -> float:
        return float(np.max(np.abs(self.world.wheel_speeds_radps()[index])))

    def add_event(self, t_s: float, kind: EventKind, text: str, robot: int | None = None) -> None:
        self.timeline.add_event(t_s, kind, text, robot)

    def medium(self) -> tuple[RadioChannel | None, CanBusModel | None]:
        return self.radio, self.canbus

    def _nonce_seed(self) -> int | None:
        """Lockstep runs are reproducible: boot nonces from the seed (a real-time subclass leaves them random)."""
        return self.options.seed

    def _extra_endpoints(self) -> list[str]:
        """Radio endpoints (CAN nodes) a subclass adds to the channel."""
        return []

    @staticmethod
    def _key_file(given: Path | None, default: Path) -> Path:
        """The user's key file, or a new key at default (replacing an old one there)."""
        if given is not None:
            return given
        default.unlink(missing_ok=True)
        create_key_file(default)
        return default

    def signing_time_10us(self, t_s: float) -> int:
        """The signing time base of the run at simulated time t_s (the station's SimClock, 10 us units): the
        robots' until their sessions open, the positioning system's and the rogue's."""
        return SimClock(t_s).signing_timestamp_10us()

    def robot_outputs(self) -> tuple[RobotOutput, ...]:
        """Each robot's last output (RobotOutput), robot 1 first."""
        return tuple(RobotOutput(r.status, r.duties, r.down) for r in self._robots)

    def kill_robot(self, index: int) -> int | None:
        """Fault schedule: end robot ``index``'s firmware by its PID now (returned); its motors get no power until
        restart_robot."""
        robot = self._robots[index]
        pid = robot.fw.pid
        self._lockstep.detach(index)  # before the socket closes: its descriptor number may be reused
        robot.fw.close()
        robot.down = True
        robot.duties = (0.0, 0.0)
        return pid

    def restart_robot(self, index: int) -> int | None:
        """Fault schedule: start a new firmware process for robot ``index`` and wire it in (fresh lockstep totals);
        returns its PID."""
        old = self._robots[index]
        self._boots[index] += 1
        fw = start_firmware(self._fw_opts, [index + 1], boot=self._boots[index])[0]
        self._robots[index] = _Robot(index, fw, old.name, emergency_ticks=old.emergency_ticks)
        self._lockstep.attach(index, fw.hil_read_fd, fw.hil_write_fd)
        return fw.pid

    def _on_ready(self) -> None:
        """Called once everything is started, before the first tick."""

    def _setup_station(self, key: bytes, fix_key: bytes) -> None:
        """The station in the loop: StationRuntime on the SimClock over an in-process link into the model."""
        sc = self.scenario
        encoder = Encoder(STATION_SYSTEM_ID, STATION_COMPONENT_ID, key=key,
                          clock_10us=self.clock.signing_timestamp_10us)
        verifier = Verifier(key, station_unsigned_msgids(self.options.allow_unsigned_fixes),
                            own_system_id=STATION_SYSTEM_ID, source_keys={POSITIONING_SYSTEM_ID: fix_key},
                            clock_10us=self.clock.signing_timestamp_10us, max_age_10us=NEW_STREAM_MAX_AGE_10US)
        tlog = self.options.out_dir / "station.tlog"
        tlog.unlink(missing_ok=True)
        if self.radio is not None:
            self.link: RadioStationLink | CanStationLink = RadioStationLink(self.radio, self.clock, encoder,
                                                                            verifier, tlog=tlog)
        else:
            assert self.canbus is not None
            self.link = CanStationLink(self.canbus, self.clock, encoder, verifier, tlog=tlog)
        self.runtime = StationRuntime(
            self.link, sc.mission, self.clock, robot_ids=tuple(range(1, len(sc.robots) + 1)),
            config=RuntimeConfig(rate_hz=sc.station.rate_hz, obstacle_rate_hz=sc.station.obstacle_rate_hz),
            log=lambda text: self.timeline.add_event(self.clock.now_s(), EventKind.STATION, text),
            robot_params=sc.firmware_params)

    def _station_tick(self, k: int, t: float) -> None:
        """Run the station's cycle when it is due at tick k (time t)."""
        if k % self._station_every == 0:
            if self.faults is not None and not self.faults.station_running(t):
                return
            self.clock.set(t)
            assert self.runtime is not None
            status = self.runtime.cycle()
            self.final_status = status
            self.timeline.station.append(StationRow(t, status.phase, status.tracking_error_m))
            self._note_phase(t, status)
            for observer in self.observers:
                observer.on_station(self, status)
            if self.faults is not None:
                self.faults.after_station(t, status)

    def _note_phase(self, t: float, status: RuntimeStatus) -> None:
        """Typed events of the station's phase changes: the mission started, paused, resumed."""
        before, now = self._station_phase, status.phase
        self._station_phase = now
        if before == now or now in ("waiting_for_robots", "stopped"):
            return
        if now == "paused":
            self.timeline.add_event(t, EventKind.MISSION_PAUSED, f"station paused the mission ({status.fault})")
        elif before in (None, "waiting_for_robots"):
            self.timeline.add_event(t, EventKind.MISSION_STARTED, f"station started the mission ({now})")
        elif before == "paused":
            self.timeline.add_event(t, EventKind.MISSION_RESUMED, f"station ended the pause ({now})")

    def _inject_fix(self, packet: bytes) -> None:
        """A CS_TARGET_FIX packet to the station's end of its link (no airtime)."""
        self.link.inject(packet)

    def inject_at_station(self, packet: bytes, msgid: int, t_s: float) -> None:
        """Whole MAVLink bytes on the wire at the station's end (as the positioning feed), at tick time t_s."""
        self._inject_fix(packet)

    def _after_tick(self, t_next: float) -> None:
        """Called after each tick with the simulated time reached (a real-time subclass waits here)."""

    def _teardown(self) -> None:
        """End every firmware process and close every connection, even when closing one of them fails (the first
        error is raised after all are closed); safe to call twice."""
        with contextlib.ExitStack() as closing:  # callbacks run last-in first-out, each one whatever the others do
            if self._can_log is not None:
                closing.callback(self._can_log.close)
                self._can_log = None
            link = getattr(self, "link", None)
            if link is not None:
                closing.callback(link.close)
            for robot in reversed(self._robots):
                closing.callback(robot.fw.close)
                # Detached before its sockets close: their descriptor numbers may be reused.
                closing.callback(self._lockstep.detach, robot.index)

    # -- the loop ---------------------------------------------------------------------------------------------
    def _loop(self) -> None:
        sc = self.scenario
        ticks = int(round(sc.duration_s / TICK_S))
        progress_every = max(1, ticks // 200)
        timeout = self.options.step_timeout_s
        clock = time.perf_counter
        spent = dict.fromkeys(("sensors", "send", "bookkeeping", "station", "observers", "firmware_wait", "world"), 0.0)
        for k in range(ticks):
            if self.stop_signal is not None:
                break  # a SIGINT or SIGTERM asked to end the run: it ends after a whole tick, reported as usual
            t_us = k * TICK_US
            t = t_us / 1e6
            c0 = clock()
            if self.faults is not None:
                self.faults.before_tick(t)
            frame = self.sensors.poll(self.world)
            if self.faults is not None:
                frame.uwb = self.faults.filter_uwb(frame.uwb, t)
            c1 = clock()
            self._send_steps(t_us, t, frame)
            c2 = clock()
            # While the firmware computes its tick: book-keeping of the last world step, then the station.
            if k > 0:
                self.monitor.update(self.world)
                self._record()
            self._inject_target_fixes(frame.uwb)
            c3 = clock()
            self._station_tick(k, t)
            c4 = clock()
            for observer in self.observers:
                observer.on_tick(self, k)
            c5 = clock()
            self._collect_actuators(t_us, t, timeout)
            c6 = clock()
            self.world.set_duties([r.duties for r in self._robots])
            self.world.step(TICK_S)
            c7 = clock()
            spent["sensors"] += c1 - c0
            spent["send"] += c2 - c1
            spent["bookkeeping"] += c3 - c2
            spent["station"] += c4 - c3
            spent["observers"] += c5 - c4
            spent["firmware_wait"] += c6 - c5
            spent["world"] += c7 - c6
            self.sim_time_s = (k + 1) * TICK_S
            if self.progress is not None and k % progress_every == 0:
                self.progress(t, sc.duration_s)
            self._after_tick(self.sim_time_s)
        self.wall_breakdown_s = spent
        self.monitor.update(self.world)
        self._record()
        if self.progress is not None:
            self.progress(self.sim_time_s, sc.duration_s)

    def _inject_target_fixes(self, fixes: list[UwbFix]) -> None:
        if not fixes:
            return  # most ticks: UWB fixes come at 10 Hz
        d = dialect()
        for fix in fixes:
            self.timeline.uwb.append(fix)
            if fix.tag == TARGET_ID:
                msg = d.MAVLink_cs_target_fix_message(int(round(fix.t_s * 1e6)), fix.x_m, fix.y_m, 1, 100)
                packet = self._fix_encoder.encode(msg, self.signing_time_10us(fix.t_s))
                self._inject_fix(packet)
                if self.faults is not None:
                    self.faults.fix_sent(packet, fix.t_s)

    def _send_steps(self, t_us: int, t: float, frame: Any) -> None:
        """Every robot's radio bytes or CAN frames due by t, then every robot's CS_HIL_SENSORS (no waiting for
        answers). The deliveries all go first: a firmware blocks on its HIL link, so only the sensor messages wake
        the firmware processes, one after the other at the end."""
        robots = self._robots
        enc: list[tuple[int, int] | None] = [None] * len(robots)
        for r in frame.encoders:
            enc[r.robot] = (r.left_counts, r.right_counts)
        for g in frame.gyros:
            robots[g.robot].gyro_radps = g.rate_radps
        for c in frame.compasses:
            robots[c.robot].compass_rad = c.heading_rad
        uwb = {f.tag: f for f in frame.uwb if f.tag != TARGET_ID}
        timeout = self.options.step_timeout_s
        for robot in robots:
            self._deliver_to_robot(robot, t, timeout)
        samples = self._lockstep.samples
        for robot in robots:
            if robot.down:
                continue
            left, right = enc[robot.index]
            fix = uwb.get(robot.index)
            x, y, valid = (fix.x_m, fix.y_m, 1) if fix is not None else (0.0, 0.0, 0)
            samples[robot.index] = (t_us, left, right, robot.gyro_radps, robot.compass_rad, x, y, valid,
                                    robot.radio_rx_total, robot.can_rx_total)
        try:
            self._lockstep.send(timeout)
        except LockstepError as exc:
            robot = robots[exc.robot]
            robot.fw.check_alive()
            raise FirmwareError(f"robot {robot.index + 1}: HIL link write failed at t={t:.2f} s "
                                f"({exc.reason})") from None

    def _deliver_to_robot(self, robot: _Robot, t: float, timeout: float) -> None:
        """What the model delivered to the robot by t, written to its firmware (dropped while it is down)."""
        if self.radio is not None:
            data = self.radio.receive(robot.name, t)
            if data and not robot.down:
                try:
                    write_all(robot.fw.radio_write_fd, data, timeout)
                except OSError as exc:
                    robot.fw.check_alive()
                    raise FirmwareError(f"robot {robot.index + 1}: radio write failed at t={t:.2f} s: {exc}") from None
                robot.radio_rx_total += len(data)
                if self.faults is not None:
                    self.faults.delivered(robot.index, data, t)
        elif self.canbus is not None:
            frames = self.canbus.receive(robot.name, t)
            if robot.down:
                return
            assert robot.fw.can is not None
            for raw in frames:
                write_all(robot.fw.can.fileno(), raw, timeout)
                robot.can_rx_total += 1
            if self.faults is not None and frames:
                self.faults.delivered(robot.index, frames, t)

    def _collect_actuators(self, t_us: int, t: float, timeout: float) -> None:
        try:
            self._lockstep.collect(t_us, timeout)
        except LockstepError as exc:
            raise self._lockstep_failure(exc, t_us, t, timeout) from None
        deadline = time.monotonic() + timeout
        answers = self._lockstep.answers
        for robot in self._robots:
            if not robot.down:
                self._take_outputs(robot, answers[robot.index].tolist(), t, deadline)

    def _lockstep_failure(self, exc: LockstepError, t_us: int, t: float, timeout: float) -> FirmwareError:
        """The FirmwareError for a failed wait for the answers (an exited firmware raises its own at once)."""
        robot = self._robots[exc.robot]
        robot.fw.check_alive()
        n = robot.index + 1
        if exc.code == HIL_ERR_TIMEOUT:
            for other in self._robots:
                if not other.down:
                    other.fw.check_alive()
            return FirmwareError(f"robot {n}: no CS_HIL_ACTUATORS for t={t:.2f} s within {timeout:g} s")
        if exc.code == HIL_ERR_PROTOCOL:
            answered = int(self._lockstep.answers[robot.index, 0])
            return FirmwareError(f"robot {n}: CS_HIL_ACTUATORS for t={answered} us while waiting for t={t_us} us")
        return FirmwareError(f"robot {n}: HIL link closed at t={t:.2f} s "
                             f"({exc.reason}): {robot.fw.log_tail() or 'no output'}")

    def _take_outputs(self, robot: _Robot, answer: list[float], t: float, deadline: float) -> None:
        _, left_duty, right_duty, status_f, radio_total, can_total = answer
        left = min(max(left_duty, -1.0), 1.0) if math.isfinite(left_duty) else 0.0
        right = min(max(right_duty, -1.0), 1.0) if math.isfinite(right_duty) else 0.0
        robot.duties = (left, right)
        status = int(status_f)
        self._note_status(robot, status, t)
        sent: bytes | list[bytes] = b""
        if self.radio is not None:
            want = (int(radio_total) - robot.radio_tx_total) & 0xFFFFFFFF
            sent = data = self._read_stream(robot, robot.fw.radio_read_fd, want, deadline, t)
            robot.radio_tx_total = (robot.radio_tx_total + len(data)) & 0xFFFFFFFF
            if data:
                self.radio.push(robot.name, data, t)
        elif self.canbus is not None:
            want = (int(can_total) - robot.can_tx_total) & 0xFFFFFFFF
            sent = self._read_frames(robot, want, deadline, t)
            for raw in sent:
                self.canbus.push(robot.name, raw, t)
                robot.can_tx_total = (robot.can_tx_total + 1) & 0xFFFFFFFF
        if self.faults is not None:
            self.faults.actuated(robot.index, status, robot.duties, t)
            if sent:
                self.faults.sent(robot.index, sent, t)

    def _read_stream(self, robot: _Robot, fd: int, want: int, deadline: float, t: float) -> bytes:
        """The robot's next ``want`` radio bytes from fd (bytes read beyond them wait in radio_pending)."""
        buf = robot.radio_pending
        for _ in range(MAX_READS_PER_WAIT):
            if len(buf) >= want:
                break
            try:
                buf += read_available(fd)
            except OSError:
                robot.fw.check_alive()
                raise FirmwareError(f"robot {robot.index + 1}: radio connection closed at t={t:.2f} s") from None
            if len(buf) >= want:
                break
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not select.select([fd], [], [], remaining)[0]:
                robot.fw.check_alive()
                raise FirmwareError(f"robot {robot.index + 1}: {want - len(buf)} radio bytes of step t={t:.2f} s "
                                    "missing (radio_tx_bytes_total ahead of the bytes sent)")
        data = bytes(buf[:want])
        del buf[:want]
        return data

    def _read_frames(self, robot: _Robot, want: int, deadline: float, t: float) -> list[bytes]:
        sock = robot.fw.can
        out: list[bytes] = []
        for _ in range(MAX_READS_PER_WAIT):
            if len(out) >= want:
                break
            try:
                raw = sock.recv(128)  # type: ignore[union-attr]
            except (BlockingIOError, InterruptedError):
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not select.select([sock], [], [], remaining)[0]:
                    robot.fw.check_alive()
                    raise FirmwareError(f"robot {robot.index + 1}: {want - len(out)} CAN frames of step "
                                        f"t={t:.2f} s missing") from None
                continue
            if not raw:
                robot.fw.check_alive()
                raise FirmwareError(f"robot {robot.index + 1}: CAN connection closed at t={t:.2f} s")
            out.append(raw)
        return out

    def _note_status(self, robot: _Robot, status: int, t: float) -> None:
        failsafe = bool(status & STATUS_FAILSAFE)
        if not failsafe:
            robot.failsafe_seen_clear = True
        elif robot.failsafe_seen_clear and not robot.status & STATUS_FAILSAFE:
            self.timeline.add_event(t, EventKind.ROBOT_FAILSAFE, f"robot {robot.index + 1} entered failsafe",
                                    robot.index + 1)
        if status & STATUS_INSIDE_COLLISION_RADIUS:
            robot.emergency_ticks += 1
        robot.status = status

    def _record(self) -> None:
        rec = self.timeline
        rec.t_s.append(self.world.t_s)
        rec.robots.append(self.world.poses())
        ts = self.world.target_state()
        rec.target.append((ts.x_m, ts.y_m) if ts is not None else (math.nan, math.nan))
