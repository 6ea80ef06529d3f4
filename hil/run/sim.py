"""A lockstep HIL run: the world, the sensors, the radio or CAN model, N robots' firmware and the station.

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

All of it but the station runs in the HIL's native engine (hil.run.engine, hil/native/engine.c): the C twins of the
world, the sensors, the radio and CAN models and the safety monitor, and every robot's step. The robots' firmware is
the firmware library in-process (``firmware="lib"``, the default: the same firmware core and lockstep step as the
binaries, one instance per robot), or the real host binaries or QEMU images as processes on their sockets and FIFOs.
Python runs once per station cycle: the station's cycle itself (the real ``StationRuntime`` on its link code), the
target fixes to it, and the records of the ticks between. A run with a fault schedule, a parameter read-back or a
wall-clock pace (hil serve) is stepped one tick at a time with its Python hooks between the parts of each tick.

Every wait is bounded (``step_timeout_s`` of wall time); a firmware that does not answer, exits or breaks the
protocol ends the run with a FirmwareError naming the robot. Every process is ended by its PID on the way out.
Same scenario, seed and link: the same report (wall times aside) and the same bytes on every link, whichever firmware
kind runs.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import math
import signal
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any, NamedTuple, Protocol, TextIO

import numpy as np

from hil.faults.injector import FaultInjector
from hil.links.canbus.model_native import NativeCanBusModel
from hil.links.radio_native import NativeRadioChannel
from hil.links.station_link import CanStationLink, RadioStationLink
from hil.model.sensors import UwbFix
from hil.model.sensors_native import NativeSensors
from hil.model.targets import TargetState
from hil.model.world import TARGET_ID, Contact, RobotParams, Violation, World
from hil.report.record import EventKind, LinkRecord, RunRecord, StationRow, Timeline
from hil.report.summary import build_report
from hil.run.engine import TIMING, Drained, Engine, EngineError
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
    LibFirmware,
    check_spin_us,
    start_firmware,
)
from hil.run.scenario import Scenario
from station.clock import SimClock
from station.constants import (
    CONTROL_PERIOD_S,
    CONTROL_PERIOD_US,
    CONTROL_RATE_HZ,
    ERRORS,
    POSITIONING_COMPONENT_ID,
    POSITIONING_SYSTEM_ID,
    STATION_COMPONENT_ID,
    STATION_SYSTEM_ID,
)
from station.link.codec import Encoder, Verifier, dialect
from station.link.keys import create_key_file, load_key_file
from station.runtime import RuntimeConfig, RuntimeStatus, StationRuntime, station_unsigned_msgids
from station.validation import check_choice, check_number

TICK_US = CONTROL_PERIOD_US
TICK_S = CONTROL_PERIOD_S
NEW_STREAM_MAX_AGE_10US = 500_000  # the station refuses a signed stream first heard 5 s behind its clock
_REASONS = {ERRORS["TIMEOUT"].code: "timed out", ERRORS["CLOSED"].code: "closed by the firmware",
            ERRORS["IO"].code: "I/O error", ERRORS["PROTOCOL"].code: "answer for another time",
            ERRORS["CAPACITY"].code: "more than the engine holds", ERRORS["ARGUMENT"].code: "bad argument"}


@dataclass(frozen=True)
class RunOptions:
    """How to run a scenario: seed, link ("serial" or "can"), firmware ("lib": the firmware library in-process,
    "host": the host binaries as processes, "qemu": the Cortex-M4 image in QEMU), output directory;
    ``qemu_links``: how QEMU firmware's HIL link and radio are carried, "fifo" (semihosting FIFOs) or "uart";
    ``firmware_spin_us``: how long host firmware polls for its next step before it sleeps (``--spin-us``): on a
    virtual machine, waking a process whose CPU went idle costs tens of microseconds, several times a step's
    firmware work, so a lockstep run that hands out a step every ~150 us is faster when the robots never sleep
    (``make bench``); while the CPUs are found contended they sleep anyway (firmware/core/spin_backoff.h); 0 for a
    run paced to the wall clock. ``key_file`` / ``fix_key_file``: the link's and the positioning system's signing
    keys (None: new ones in the work directory, made from the seed in a lockstep run, random in a paced one);
    ``allow_unsigned_fixes``: the station also takes unsigned target
    fixes (as ``python -m station --allow-unsigned-fixes``)."""

    seed: int
    link: str = "serial"
    firmware: str = "lib"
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
            raise ValueError("--link can needs --firmware lib or host: the mps2 board has no CAN controller")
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
    """Told of a run's progress, in the run's thread: on_tick after each station cycle's tick has begun (the robots
    have their step; the timeline ends with the world at that tick's time), and on every tick when the run steps one
    tick at a time (``Simulation.tick_by_tick``: a fault schedule or a paced run), where on_tick runs while firmware
    processes compute their step, so work there overlaps theirs."""

    def on_start(self, sim: Simulation) -> None:
        """Everything is started; no tick yet."""

    def on_tick(self, sim: Simulation, k: int) -> None:
        """Tick k has begun (a station tick, or every tick of a run stepped one tick at a time); the station has run
        its cycle of t = k * TICK_US / 1e6 if one was due, and sim.robot_outputs() are those applied up to t."""

    def on_station(self, sim: Simulation, status: RuntimeStatus) -> None:
        """The in-process station ran a cycle."""

    def on_end(self, sim: Simulation) -> None:
        """The run ended (also after an error), before the firmware is ended; sim.sim_time_s is the end."""


@dataclass
class _Robot:
    """The HIL's side of one robot: its firmware (the engine's robot ``index`` is its lockstep state)."""

    index: int
    fw: Firmware
    name: str
    down: bool = False        # its firmware was killed (fault schedule) and not restarted yet


class EngineWorld:
    """The run's world, read from the engine (the ``World`` API the run's users read: poses, wheel speeds, the
    target, time, contacts so far); it is stepped by the engine only."""

    def __init__(self, engine: Engine, layout: World) -> None:
        self._engine = engine
        self.n = layout.n
        self.params: RobotParams = layout.params
        self.obstacles = layout.obstacles
        self.target = layout.target
        self.contacts: list[Contact] = []

    @property
    def t_us(self) -> int:
        return self._engine.t_us

    @property
    def t_s(self) -> float:
        return self._engine.t_us / 1e6

    def poses(self) -> np.ndarray:
        return self._engine.poses()

    def wheel_speeds_radps(self) -> np.ndarray:
        return self._engine.wheel_speeds_radps()

    def target_state(self) -> TargetState | None:
        return self._engine.target_state(self.t_s)


class EngineMonitor:
    """The safety monitor's figures, kept by the engine (hil.model.world.SafetyMonitor's attributes)."""

    def __init__(self, engine: Engine) -> None:
        self._engine = engine
        self.violations: list[Violation] = []

    @property
    def min_robot_distance_m(self) -> float:
        return float(self._engine.monitor_min[0])

    @property
    def min_target_distance_m(self) -> float:
        return float(self._engine.monitor_min[1])

    @property
    def min_obstacle_distance_m(self) -> float:
        return float(self._engine.monitor_min[2])


class Simulation:
    """One lockstep run of a scenario (see the module docstring). Use ``run()`` once; it closes everything and leaves
    the run's ``record`` (hil.report.record.RunRecord). Implements the fault injector's RunControl. ``observers``
    (RunObserver) are told of the run as it goes; ``paced``: the loop follows the wall clock (hil serve), one tick
    at a time."""

    paced = False
    tick_by_tick = False  # set by run(): observers are told of every tick, not only of the station's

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
        self.radio: NativeRadioChannel | None = None
        self.canbus: NativeCanBusModel | None = None
        self.engine: Engine | None = None
        sc = self.scenario
        self.faults = FaultInjector(sc.faults, sc.read_params_s, options.link, sc.read_params_every_s) if (
            sc.faults or sc.read_params_s is not None) else None
        self.observers: list[RunObserver] = []  # told of the start, each station tick, each station cycle, the end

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
                # A fault schedule, a wall-clock pace or a subclass's per-tick hook: the run goes one tick at a time.
                self.tick_by_tick = self.faults is not None or self.paced or \
                    type(self)._after_tick is not Simulation._after_tick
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
        return RunRecord(
            scenario=sc.name, mission=sc.mission.name, mission_kind=sc.mission.kind,
            shape=sc.mission.formation.values, from_s=sc.from_s, robot_count=len(sc.robots),
            obstacles=sc.obstacles, target_radii_m=(sc.target.avoid_radius_m, sc.target.detect_radius_m),
            seed=opt.seed, link_kind=opt.link, firmware=opt.firmware, out_dir=opt.out_dir,
            sim_time_s=self.sim_time_s, wall_time_s=self.wall_time_s, wall_breakdown_s=dict(self.wall_breakdown_s),
            timeline=self.timeline, min_target_distance_m=mon.min_target_distance_m,
            min_robot_distance_m=mon.min_robot_distance_m, min_obstacle_distance_m=mon.min_obstacle_distance_m,
            violations=tuple(mon.violations), contacts=tuple(self.world.contacts), link=self.link_record(),
            sensors=self.sensors.counters, final_status=self.final_status,
            faults=self.faults.summary(self.timeline) if self.faults is not None else None,
            signed_beta=sc.mission.signed_beta)

    def _setup(self, workdir: Path) -> None:
        sc, opt = self.scenario, self.options
        n = len(sc.robots)
        seeds = np.random.SeedSequence(opt.seed).spawn(5)
        # The world's layout and state at time 0 (the native core checks itself here, before anything starts).
        layout = World(np.array(sc.robots, dtype=float), target=sc.target.build(), obstacles=sc.obstacles,
                       config=sc.world)
        self.sensors = NativeSensors(sc.sensors, n, np.random.default_rng(seeds[0]), layout.target is not None,
                                     layout.params.encoder_counts_per_wheel_rev)
        names = ["station"] + [f"robot{i + 1}" for i in range(n)]
        names += self.faults.extra_endpoints if self.faults is not None else []
        names += self._extra_endpoints()
        self.workdir = workdir
        # Keys not given: made from the seed in a lockstep run (the same run signs the same bytes, and so gives the
        # same report: what a corrupting radio does depends on them), new random ones in a run paced to the wall
        # clock, where outside tools join the link.
        key_seeds = (None, None) if self.paced else (seeds[3], seeds[4])
        self.key_path = self._key_file(opt.key_file, workdir / "signing.key", key_seeds[0])
        self.fix_key_path = self._key_file(opt.fix_key_file, workdir / "positioning.key", key_seeds[1])
        key, fix_key = load_key_file(self.key_path), load_key_file(self.fix_key_path)
        self.clock = SimClock()
        medium: NativeRadioChannel | NativeCanBusModel
        if opt.link == "serial":
            medium = self.radio = NativeRadioChannel(sc.radio, names, np.random.default_rng(seeds[1]))
        else:
            self._can_log = (self.options.out_dir / "can.log").open("w", encoding="ascii")
            medium = self.canbus = NativeCanBusModel(names, sc.can.bitrate, sc.can.data_bitrate, log=self._can_log)
        self.engine = Engine(layout, self.sensors, medium, [medium.index(name) for name in names[1:n + 1]], TICK_US,
                             opt.step_timeout_s, output_ticks=max(1, self._station_every))
        self.world = EngineWorld(self.engine, layout)
        self.monitor = EngineMonitor(self.engine)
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
        self._boots = [0] * n  # restarts per robot (each boot draws its own nonce)
        firmware = start_firmware(fw_opts, list(range(1, n + 1)))
        self._robots = [_Robot(i, fw, names[i + 1]) for i, fw in enumerate(firmware)]
        for robot in self._robots:
            self._attach(robot)
        if self.faults is not None:
            other_key = np.random.default_rng(seeds[2]).bytes(32)  # the rogue's own key, never the installation's
            self.faults.attach(self, n, key, other_key if other_key != key else bytes(32))

    def _attach(self, robot: _Robot) -> None:
        """Wire robot's firmware into the engine (a new boot: fresh lockstep totals)."""
        assert self.engine is not None
        fw = robot.fw
        if isinstance(fw, LibFirmware):
            self.engine.attach_lib(robot.index, fw.handle)
        elif self.options.link == "serial":
            self.engine.attach_fds(robot.index, fw.hil_read_fd, fw.hil_write_fd, fw.radio_read_fd, fw.radio_write_fd)
        else:
            assert fw.can is not None
            self.engine.attach_fds(robot.index, fw.hil_read_fd, fw.hil_write_fd, can_fd=fw.can.fileno())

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

    def medium(self) -> tuple[Any, Any]:
        return self.radio, self.canbus

    def _nonce_seed(self) -> int | None:
        """Lockstep runs are reproducible: boot nonces from the seed (a real-time subclass leaves them random)."""
        return self.options.seed

    def _extra_endpoints(self) -> list[str]:
        """Radio endpoints (CAN nodes) a subclass adds to the channel."""
        return []

    @staticmethod
    def _key_file(given: Path | None, default: Path, seed: np.random.SeedSequence | None) -> Path:
        """The user's key file, or a new key at default (replacing an old one there): from ``seed``, or random."""
        if given is not None:
            return given
        default.unlink(missing_ok=True)
        create_key_file(default, key=None if seed is None else np.random.default_rng(seed).bytes(32))
        return default

    def signing_time_10us(self, t_s: float) -> int:
        """The signing time base of the run at simulated time t_s (the station's SimClock, 10 us units): the
        robots' until their sessions open, the positioning system's and the rogue's."""
        return SimClock(t_s).signing_timestamp_10us()

    def robot_outputs(self) -> tuple[RobotOutput, ...]:
        """Each robot's last output (RobotOutput), robot 1 first."""
        assert self.engine is not None
        rows = self.engine.robot_outputs.tolist()
        return tuple(RobotOutput(int(status), (left, right), bool(down)) for left, right, status, down in rows)

    def kill_robot(self, index: int) -> int | None:
        """Fault schedule: end robot ``index``'s firmware now (by its PID for a process, returned); its motors get no
        power until restart_robot."""
        assert self.engine is not None
        robot = self._robots[index]
        pid = robot.fw.pid
        self.engine.detach(index)  # before the sockets close: their descriptor numbers may be reused
        robot.fw.close()
        robot.down = True
        return pid

    def restart_robot(self, index: int) -> int | None:
        """Fault schedule: start the firmware of robot ``index`` anew (a new process, or the library's instance
        initialised again) with a new boot nonce and wire it in (fresh lockstep totals); returns its PID."""
        old = self._robots[index]
        self._boots[index] += 1
        fw = start_firmware(self._fw_opts, [index + 1], boot=self._boots[index])[0]
        self._robots[index] = _Robot(index, fw, old.name)
        self._attach(self._robots[index])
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
            self.link: RadioStationLink | CanStationLink = RadioStationLink(
                self.radio, self.clock, encoder, verifier, tlog=tlog)  # type: ignore[arg-type]
        else:
            assert self.canbus is not None
            self.link = CanStationLink(self.canbus, self.clock, encoder, verifier, tlog=tlog)  # type: ignore[arg-type]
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
        """Called after each tick with the simulated time reached (a real-time subclass waits here); a subclass that
        overrides it is run one tick at a time."""

    def _teardown(self) -> None:
        """End every firmware (processes by their PID) and close every connection, even when closing one of them
        fails (the first error is raised after all are closed); safe to call twice."""
        with contextlib.ExitStack() as closing:  # callbacks run last-in first-out, each one whatever the others do
            if self._can_log is not None:
                closing.callback(self._can_log.close)
                self._can_log = None
                if self.canbus is not None:
                    closing.callback(self.canbus.flush)
            link = getattr(self, "link", None)
            if link is not None:
                closing.callback(link.close)
            for robot in reversed(self._robots):
                closing.callback(robot.fw.close)
                if self.engine is not None and not robot.down:
                    # Detached before its sockets close: their descriptor numbers may be reused.
                    closing.callback(self.engine.detach, robot.index)
                    robot.down = True

    # -- the loop ---------------------------------------------------------------------------------------------
    def _loop(self) -> None:
        if self.tick_by_tick:
            self._loop_ticks()
        else:
            self._loop_cycles()
        assert self.engine is not None
        self.engine.finish()
        self._take(self.engine.drain())
        if self.progress is not None:
            self.progress(self.sim_time_s, self.scenario.duration_s)

    def _engine_call(self, call: Callable[[], None], t_us: int) -> None:
        try:
            call()
        except EngineError as exc:
            raise self._firmware_error(exc, t_us) from None

    def _loop_cycles(self) -> None:
        """The fast loop: C runs the ticks between two station cycles in one call; Python runs each cycle."""
        engine = self.engine
        assert engine is not None
        ticks = int(round(self.scenario.duration_s / TICK_S))
        every = max(1, self._station_every)
        progress_every = max(1, ticks // 200)
        clock = time.perf_counter
        spent = {"station": 0.0, "observers": 0.0, "bookkeeping": 0.0, "engine": 0.0}
        k = 0
        if ticks > 0:
            c0 = clock()
            self._engine_call(engine.begin_tick, 0)
            c1 = clock()
            self._take(engine.drain())
            spent["engine"] += c1 - c0
            spent["bookkeeping"] += clock() - c1
        while k < ticks:
            c0 = clock()
            self._station_tick(k, k * TICK_US / 1e6)
            cs = clock()
            for observer in self.observers:
                observer.on_tick(self, k)
            c1 = clock()
            last = self.stop_signal is not None or k == ticks - 1
            n = 1 if last else min(every, ticks - 1 - k)
            if last:  # the tick in progress ends, then the run
                self._engine_call(engine.collect, k * TICK_US)
                self._engine_call(engine.step_world, k * TICK_US)
            else:
                self._engine_call(functools.partial(engine.advance, n), k * TICK_US)
            c2 = clock()
            before = k
            k += n
            self.sim_time_s = k * TICK_S
            self._take(engine.drain())
            if self.progress is not None and before // progress_every != k // progress_every:
                self.progress(self.sim_time_s, self.scenario.duration_s)
            spent["station"] += cs - c0
            spent["observers"] += c1 - cs
            spent["engine"] += c2 - c1
            spent["bookkeeping"] += clock() - c2
            if last:
                break
        self._set_breakdown(spent)

    def _loop_ticks(self) -> None:
        """One tick at a time, with the fault schedule's hooks and the pacing between the parts of each."""
        engine = self.engine
        assert engine is not None
        sc = self.scenario
        ticks = int(round(sc.duration_s / TICK_S))
        progress_every = max(1, ticks // 200)
        clock = time.perf_counter
        spent = {"station": 0.0, "observers": 0.0, "bookkeeping": 0.0, "engine": 0.0}
        for k in range(ticks):
            if self.stop_signal is not None:
                break  # a SIGINT or SIGTERM asked to end the run: it ends after a whole tick, reported as usual
            t_us = k * TICK_US
            t = t_us / 1e6
            c0 = clock()
            if self.faults is not None:
                self.faults.before_tick(t)
                self._block_fixes(t)
            c1 = clock()
            self._engine_call(engine.begin_tick, t_us)
            c2 = clock()
            self._take(engine.drain())
            if self.faults is not None:
                for robot in self._robots:
                    data = engine.delivered(robot.index) if not robot.down else b""
                    if data:
                        self.faults.delivered(robot.index, data, t)
            c3 = clock()
            self._station_tick(k, t)
            cs = clock()
            for observer in self.observers:
                observer.on_tick(self, k)
            c4 = clock()
            self._engine_call(engine.collect, t_us)
            c5 = clock()
            self._take(engine.drain())
            if self.faults is not None:
                outputs = self.robot_outputs()
                for robot in self._robots:
                    if robot.down:
                        continue
                    out = outputs[robot.index]
                    self.faults.actuated(robot.index, out.status_flags, out.duties, t)
                    sent = engine.sent(robot.index)
                    if sent:
                        self.faults.sent(robot.index, sent, t)
            c6 = clock()
            self._engine_call(engine.step_world, t_us)
            c7 = clock()
            spent["bookkeeping"] += (c1 - c0) + (c3 - c2) + (c6 - c5)
            spent["engine"] += (c2 - c1) + (c5 - c4) + (c7 - c6)
            spent["station"] += cs - c3
            spent["observers"] += c4 - cs
            self.sim_time_s = (k + 1) * TICK_S
            if self.progress is not None and k % progress_every == 0:
                self.progress(t, sc.duration_s)
            self._after_tick(self.sim_time_s)
        self._set_breakdown(spent)

    def _set_breakdown(self, spent: dict[str, float]) -> None:
        """Where the wall time went: the station's cycles, the observers' on_tick (the live views and run.mcap),
        Python's book-keeping between the engine's calls, and the engine's parts as it timed them (the rest of its
        calls: planning and ctypes, "engine_other")."""
        assert self.engine is not None
        parts = dict(zip(TIMING, self.engine.timing.tolist(), strict=True))
        self.wall_breakdown_s = {"station": spent["station"], "observers": spent["observers"],
                                 "bookkeeping": spent["bookkeeping"], **parts,
                                 "engine_other": max(0.0, spent["engine"] - sum(parts.values()))}

    def _block_fixes(self, t: float) -> None:
        """The fault schedule's UWB and target-fix outages at t, into the engine."""
        assert self.faults is not None and self.engine is not None
        blocked = self.faults.blocked_fixes(t)
        self.engine.block_fixes({tag for tag in blocked if isinstance(tag, int)}, TARGET_ID in blocked)

    def _take(self, d: Drained) -> None:
        """What the engine recorded, into the run's timeline, the world's contacts and the monitor's entries; the
        target's fixes to the station."""
        tl = self.timeline
        tl.t_s += d.t_s
        tl.robots += d.poses
        tl.target += d.target
        if d.fixes:
            self._inject_target_fixes(d.fixes)
        self.world.contacts += d.contacts
        self.monitor.violations += d.violations
        for t, index in d.failsafes:
            tl.add_event(t, EventKind.ROBOT_FAILSAFE, f"robot {index + 1} entered failsafe", index + 1)

    def _inject_target_fixes(self, fixes: list[UwbFix]) -> None:
        d = dialect()
        for fix in fixes:
            self.timeline.uwb.append(fix)
            if fix.tag == TARGET_ID:
                msg = d.MAVLink_cs_target_fix_message(int(round(fix.t_s * 1e6)), fix.x_m, fix.y_m, 1, 100)
                packet = self._fix_encoder.encode(msg, self.signing_time_10us(fix.t_s))
                self._inject_fix(packet)
                if self.faults is not None:
                    self.faults.fix_sent(packet, fix.t_s)

    def _firmware_error(self, exc: EngineError, t_us: int) -> Exception:
        """The one-line FirmwareError of a failed engine call (a firmware process that exited raises its own)."""
        f = exc.failure
        t = t_us / 1e6
        if not 0 <= f.robot < len(self._robots):
            return RuntimeError(f"the HIL engine failed at t={t:.2f} s: {f.kind} ({_REASONS.get(f.code, f.code)})")
        robot = self._robots[f.robot]
        try:
            robot.fw.check_alive()
        except FirmwareError as dead:
            return dead
        n = f.robot + 1
        reason = _REASONS.get(f.code, f"error {f.code}")
        timeout = self.options.step_timeout_s
        if f.kind in ("radio_write", "can_write"):
            what = "radio" if f.kind == "radio_write" else "CAN"
            return FirmwareError(f"robot {n}: {what} write failed at t={t:.2f} s ({reason})")
        if f.kind == "hil_send":
            return FirmwareError(f"robot {n}: HIL link write failed at t={t:.2f} s ({reason})")
        if f.kind == "collect" and f.code == ERRORS["TIMEOUT"].code:
            for other in self._robots:
                if not other.down:
                    other.fw.check_alive()
            return FirmwareError(f"robot {n}: no CS_HIL_ACTUATORS for t={t:.2f} s within {timeout:g} s")
        if f.kind == "collect" and f.code == ERRORS["PROTOCOL"].code:
            return FirmwareError(f"robot {n}: CS_HIL_ACTUATORS for t={f.detail} us while waiting for t={t_us} us")
        if f.kind == "collect":
            return FirmwareError(f"robot {n}: HIL link closed at t={t:.2f} s ({reason}): "
                                 f"{robot.fw.log_tail() or 'no output'}")
        if f.kind in ("radio_read", "can_read"):
            what = ("radio", "radio bytes") if f.kind == "radio_read" else ("CAN", "CAN frames")
            if f.code == ERRORS["CLOSED"].code:
                return FirmwareError(f"robot {n}: {what[0]} connection closed at t={t:.2f} s")
            ahead = " (radio_tx_bytes_total ahead of the bytes sent)" if f.kind == "radio_read" else ""
            return FirmwareError(f"robot {n}: {f.detail} {what[1]} of step t={t:.2f} s missing{ahead}")
        if f.kind == "lib_step":
            return FirmwareError(f"robot {n}: its firmware step failed at t={t:.2f} s ({reason})")
        return RuntimeError(f"the HIL engine failed at t={t:.2f} s for robot {n}: {f.kind} ({reason})")
