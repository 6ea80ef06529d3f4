"""The lockstep engine of a HIL run: the native core's hil_engine (hil/native/engine.h) behind a Python object.

It runs the ticks of docs/lockstep.md in C: the sensors (hil.model.sensors_native), every robot's radio bytes or CAN
frames through the radio or CAN model (hil.links.radio_native, hil.links.canbus.model_native), every robot's step
(firmware processes on their descriptors, or cs_lib_robot_t instances in-process), the world's physics sub-steps,
the target, contacts and the safety monitor. The run (hil.run.sim) calls it at the station's rate: between
``begin_tick`` and the rest of the tick the station runs its cycle, in Python, on the same radio or CAN model. The
scripted target's motion and the sensors' random numbers are planned here, ahead, from the Python references (the
target's trajectory, SensorNoise); an evasive target runs in C. ``drain`` turns what the ticks recorded into the
run's objects (timeline rows, UWB fixes, contacts, avoidance-radius entries, failsafe entries).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hil import native
from hil.links.canbus.model_native import NativeCanBusModel
from hil.links.radio_native import NativeRadioChannel
from hil.model.sensors import UwbFix
from hil.model.sensors_native import NativeSensors, fix_of
from hil.model.targets import EvasiveTarget, ScriptedTarget, Target, TargetState
from hil.model.world import Contact, PairTable, Violation, World

ABI = 1  # HIL_ENGINE_ABI
TARGET_NONE, TARGET_PLANNED, TARGET_EVASIVE = 0, 1, 2
LINK_SERIAL, LINK_CAN = 0, 1
GROUPS = {"robot-robot": 0, "robot-target": 1, "robot-obstacle": 2}
TARGET_PLAN_STEPS = 512
TARGET_PLAN_AHEAD = 256  # world steps planned in one go
FAIL_KINDS = ("none", "radio_write", "can_write", "hil_send", "collect", "radio_read", "can_read", "lib_step",
              "medium", "sensors", "target", "world")
TIMING = ("sensors", "deliver", "firmware", "outputs", "world")


@dataclass(frozen=True)
class EngineFailure:
    """What made an engine call fail: the C error code, the robot index (-1: none), what failed (FAIL_KINDS) and a
    count (bytes or frames missing) or the sim_time_us of an answer for another time."""

    code: int
    robot: int
    kind: str
    detail: int


class EngineError(RuntimeError):
    """An engine call failed; ``failure`` says how (the run turns it into a FirmwareError naming the robot)."""

    def __init__(self, failure: EngineFailure) -> None:
        super().__init__(f"engine: {failure.kind} failed for robot index {failure.robot} ({failure.code})")
        self.failure = failure


@dataclass
class Drained:
    """What the ticks since the last drain recorded, in order."""

    t_s: list[float] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)
    target: list[tuple[float, float]] = field(default_factory=list)
    fixes: list[UwbFix] = field(default_factory=list)
    contacts: list[Contact] = field(default_factory=list)
    violations: list[Violation] = field(default_factory=list)
    failsafes: list[tuple[float, int]] = field(default_factory=list)


def _view(pointer: object, shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
    """A numpy view of C memory (kept alive by the engine's own memory)."""
    count = int(np.prod(shape))
    if count == 0:
        return np.zeros(shape, dtype=dtype)
    ctype = ctypes.c_double if dtype is np.float64 else ctypes.c_int64
    raw = ctypes.cast(pointer, ctypes.POINTER(ctype * count)).contents
    return np.frombuffer(raw, dtype=dtype).reshape(shape)


class Engine:
    """One run's native engine over ``world`` (its initial state, bodies and sub-steps: the Python World is not
    stepped), ``sensors`` and the medium; robot i is endpoint/node ``endpoints[i]`` of the medium. Ticks are
    ``tick_us`` long; a call runs at most ``output_ticks`` ticks; every wait on a firmware process is bounded by
    ``timeout_s``. Robots start down: attach each with ``attach_fds`` or ``attach_lib``."""

    def __init__(self, world: World, sensors: NativeSensors, medium: NativeRadioChannel | NativeCanBusModel,
                 endpoints: Sequence[int], tick_us: int, timeout_s: float, output_ticks: int) -> None:
        self._lib = native.load()
        self.world = world
        self.sensors = sensors
        self.medium = medium
        self.n = world.n
        self.tick_us = int(tick_us)
        self.output_ticks = int(output_ticks)
        self.pairs: PairTable = world.pair_table()
        plan = world.substep_plan(self.tick_us / 1e6)
        self.n_sub = plan.n_sub
        self._offsets_us = plan.offsets_us
        self.target: Target | None = world.target
        self._keep: list[object] = []  # arrays the C config points into, alive with the engine
        cfg = native.EngineConfig(abi=ABI, robots=self.n, tick_us=self.tick_us, n_sub=plan.n_sub, h_s=plan.h_s,
                                  decay_n=plan.decay_n, timeout_ms=max(0, min(int(timeout_s * 1000), 2**31 - 1)),
                                  output_ticks=self.output_ticks)
        p = world.params
        cfg.max_wheel_speed_radps, cfg.wheel_radius_m, cfg.track_width_m = (
            p.max_wheel_speed_radps, p.wheel_radius_m, p.track_width_m)
        cfg.weights = self._doubles(plan.weights)
        cfg.sub_offsets_us = self._doubles(plan.offsets_us)
        cfg.initial_poses = self._doubles(world.poses())
        self._set_target(cfg)
        obstacles = np.array([(o.x_m, o.y_m) for o in world.obstacles], dtype=float).reshape(-1, 2)
        cfg.obstacles = len(obstacles)
        cfg.obstacle_xy = self._doubles(obstacles)
        cfg.pairs = len(self.pairs.pairs)
        cfg.pair_a, cfg.pair_b = self._doubles(self.pairs.body_a), self._doubles(self.pairs.body_b)
        cfg.pair_limit_m, cfg.pair_avoid_m = self._doubles(self.pairs.limit_m), self._doubles(self.pairs.avoid_m)
        cfg.pair_group = self._ints([GROUPS[kind] for kind, _, _ in self.pairs.pairs])
        if isinstance(medium, NativeRadioChannel):
            cfg.link, cfg.radio, cfg.radio_inbox_bytes = LINK_SERIAL, medium.handle, medium.inbox_bytes
        else:
            cfg.link, cfg.canbus, cfg.can_inbox_frames = LINK_CAN, medium.handle, medium.inbox_frames
        cfg.endpoint = self._ints(list(endpoints))
        cfg.sensors = sensors.handle
        # Each poll measures at most one sample, and a constant latency releases them in order: two per tag a tick.
        cfg.max_fixes_per_tick = 4 * sensors.tags + 4
        size = self._lib.hil_engine_sizeof(ctypes.byref(cfg))
        if size == 0:
            raise ValueError(f"the native engine cannot run this world: {self.n} robots (at most "
                             f"{native_max_robots()}), {self.n_sub} sub-steps, {cfg.pairs} pairs")
        self._mem = native.memory(size)
        self.handle = native.address(self._mem)
        native.check(self._lib.hil_engine_init(self.handle, size, ctypes.byref(cfg)), "hil_engine_init")
        out = native.EngineOutputs()
        self._lib.hil_engine_outputs(self.handle, ctypes.byref(out))
        caps = list(out.capacity)
        width = 1 + 3 * self.n + 2
        self._counts = _view(out.counts, (5,), np.int64)
        self._records = _view(out.records, (caps[0], width))
        self._fixes = _view(out.fixes, (caps[1], 6))
        self._contacts = _view(out.contacts, (caps[2], 3))
        self._violations = _view(out.violations, (caps[3], 3))
        self._failsafes = _view(out.failsafes, (caps[4], 2))
        self.monitor_min = _view(out.monitor, (3,))
        self.robot_outputs = _view(out.robot_outputs, (self.n, 4))
        self.timing = _view(out.timing, (len(TIMING),))
        self.state = _view(out.state, (2,))
        self._target_planned = 0
        self._poses = np.zeros((self.n, 3))
        self._wheels = np.zeros((self.n, 2))
        self._target_now = np.zeros(4)
        self._err = (ctypes.c_int(), ctypes.c_int(), ctypes.c_int64())
        self._u8p = (ctypes.POINTER(ctypes.c_uint8)(), ctypes.POINTER(ctypes.c_uint8)(), ctypes.c_size_t())

    # -- configuration helpers ------------------------------------------------------------------------------------
    def _doubles(self, values: object) -> object:
        array = np.ascontiguousarray(np.asarray(values, dtype=float).reshape(-1)) if np.size(values) else np.zeros(1)
        self._keep.append(array)
        return native.double_pointer(array)

    def _ints(self, values: Sequence[int]) -> object:
        array = np.ascontiguousarray(np.asarray(values if len(values) else [0], dtype=np.intc))
        self._keep.append(array)
        return native.int_pointer(array)

    def _set_target(self, cfg: native.EngineConfig) -> None:
        t = self.target
        if t is None:
            cfg.target_kind = TARGET_NONE
            return
        st = t.state()
        cfg.target_xy[:] = (st.x_m, st.y_m)
        if isinstance(t, ScriptedTarget):
            cfg.target_kind, cfg.target_plan_steps = TARGET_PLANNED, TARGET_PLAN_STEPS
        elif isinstance(t, EvasiveTarget):
            cfg.target_kind = TARGET_EVASIVE
            cfg.target_state[:] = (st.x_m, st.y_m, st.heading_rad, math.hypot(st.vx_mps, st.vy_mps))
            cfg.target_params[:] = (t.speed_mps, t.turn_rate_radps, t.sense_radius_m, t.start_s)
        else:
            raise ValueError(f"the native engine runs scripted and evasive targets, not {type(t).__name__}")

    # -- robots ---------------------------------------------------------------------------------------------------
    def attach_fds(self, index: int, hil_read_fd: int, hil_write_fd: int, radio_read_fd: int = -1,
                   radio_write_fd: int = -1, can_fd: int = -1) -> None:
        """Robot ``index`` is a firmware process on these descriptors (a new boot: fresh lockstep state)."""
        rc = self._lib.hil_engine_attach_fds(self.handle, index, hil_read_fd, hil_write_fd, radio_read_fd,
                                             radio_write_fd, can_fd)
        native.check(rc, f"attaching robot index {index}")

    def attach_lib(self, index: int, robot_handle: int) -> None:
        """Robot ``index`` is the in-process cs_lib_robot_t at robot_handle (a new boot)."""
        native.check(self._lib.hil_engine_attach_lib(self.handle, index, robot_handle), f"attaching robot {index}")

    def attach_duties(self, index: int, left: float, right: float) -> None:
        """Robot ``index`` has no firmware: its duties are held (a world-only run)."""
        native.check(self._lib.hil_engine_attach_duties(self.handle, index, left, right), f"robot index {index}")

    def detach(self, index: int) -> None:
        """Robot ``index``'s firmware stopped: nothing reaches it, its motors get no power."""
        native.check(self._lib.hil_engine_detach(self.handle, index), f"detaching robot index {index}")

    def block_fixes(self, robots: set[int], target: bool) -> None:
        """UWB fixes of these robot indices (and of the target) are not measured from the next tick on."""
        mask = sum(1 << i for i in robots if 0 <= i < 64)
        self._lib.hil_engine_block_fixes(self.handle, mask, 1 if target else 0)

    # -- planning ahead -------------------------------------------------------------------------------------------
    def plan(self, ticks: int) -> None:
        """Make sure the sensors are planned for the polls of ticks 0..ticks-1 and a scripted target for the world
        steps up to tick ``ticks`` (both as far as their tables hold: call before each run of ticks)."""
        self.sensors.plan(ticks, self.tick_us)
        if not isinstance(self.target, ScriptedTarget) or ticks <= self._target_planned:
            return
        room = TARGET_PLAN_STEPS - int(self._lib.hil_engine_target_planned(self.handle))
        last = min(max(ticks, self._target_planned + TARGET_PLAN_AHEAD), self._target_planned + room)
        steps = np.arange(self._target_planned, last)
        times = (steps[:, None] * self.tick_us + self._offsets_us[None, :]) / 1e6  # World.step's sub-step ends
        traj = self.target.trajectory
        positions = np.ascontiguousarray(traj.positions(times.reshape(-1)), dtype=float)
        ends = [traj.state(float(t)) for t in times[:, -1]]
        end_xy = np.ascontiguousarray([(s.x_m, s.y_m) for s in ends], dtype=float)
        rc = self._lib.hil_engine_plan_target(self.handle, len(steps), native.double_pointer(positions),
                                              native.double_pointer(end_xy))
        native.check(rc, "planning the target")
        self._target_planned = last

    # -- ticks ----------------------------------------------------------------------------------------------------
    def _call(self, rc: int) -> int:
        if rc < 0:
            raise EngineError(self.failure())
        return rc

    def begin_tick(self) -> None:
        """The next tick's sensors, deliveries and steps (see the module docstring)."""
        self.plan(self.ticks_begun + 1)
        self._call(self._lib.hil_engine_begin_tick(self.handle))

    def collect(self) -> None:
        """The begun tick's answers, and the robots' bytes into the medium."""
        self._call(self._lib.hil_engine_collect(self.handle))

    def step_world(self) -> None:
        """The begun tick's world step; the tick ends."""
        self._call(self._lib.hil_engine_step_world(self.handle))

    def advance(self, ticks: int) -> None:
        """Ends the begun tick and runs ticks - 1 more, then begins the next (ticks <= output_ticks)."""
        self.plan(self.ticks_begun + ticks)
        self._call(self._lib.hil_engine_advance(self.handle, ticks))

    def finish(self) -> None:
        """The safety monitor's last update and the last record row."""
        self._call(self._lib.hil_engine_finish(self.handle))

    def failure(self) -> EngineFailure:
        """The last failure (kind "none" when there was none)."""
        robot, kind, detail = self._err
        code = self._lib.hil_engine_error(self.handle, ctypes.byref(robot), ctypes.byref(kind), ctypes.byref(detail))
        name = FAIL_KINDS[kind.value] if 0 <= kind.value < len(FAIL_KINDS) else str(kind.value)
        return EngineFailure(code, robot.value, name, detail.value)

    # -- outputs --------------------------------------------------------------------------------------------------
    def drain(self) -> Drained:
        """What the ticks since the last drain recorded (the engine's tables are emptied)."""
        out = Drained()
        counts = self._counts
        n_rec, n_fix, n_con, n_vio, n_fs = (int(c) for c in counts.tolist())
        if n_rec:
            rows = self._records[:n_rec].copy()
            out.t_s = rows[:, 0].tolist()
            out.poses = list(rows[:, 1:1 + 3 * self.n].reshape(n_rec, self.n, 3))
            out.target = [(x, y) for x, y in rows[:, -2:].tolist()]
        if n_fix:
            out.fixes = [fix_of(row) for row in self._fixes[:n_fix].tolist()]
        if n_con:
            out.contacts = [self.pairs.contact(t, int(c), d) for t, c, d in self._contacts[:n_con].tolist()]
        if n_vio:
            out.violations = [self.pairs.violation(t, int(c), d) for t, c, d in self._violations[:n_vio].tolist()]
        if n_fs:
            out.failsafes = [(t, int(i)) for t, i in self._failsafes[:n_fs].tolist()]
        counts[:] = 0
        return out

    def _tick_bytes(self, index: int, sent: bool) -> bytes | list[bytes]:
        data, lengths, count = self._u8p
        fn = self._lib.hil_engine_sent if sent else self._lib.hil_engine_delivered
        native.check(fn(self.handle, index, ctypes.byref(data), ctypes.byref(lengths), ctypes.byref(count)),
                     "reading a tick's bytes")
        n = count.value
        if isinstance(self.medium, NativeRadioChannel):
            return ctypes.string_at(data, n) if n else b""
        raw = ctypes.string_at(data, n * 72) if n else b""
        sizes = ctypes.string_at(lengths, n) if n else b""
        return [raw[72 * k:72 * k + (sizes[k] or 72)] for k in range(n)]  # 0: a longer datagram, cut to 72

    def delivered(self, index: int) -> bytes | list[bytes]:
        """This tick's deliveries to robot ``index`` (radio bytes, or CAN datagrams)."""
        return self._tick_bytes(index, sent=False)

    def sent(self, index: int) -> bytes | list[bytes]:
        """What robot ``index`` sent in this tick's step (radio bytes, or CAN datagrams)."""
        return self._tick_bytes(index, sent=True)

    # -- the world now --------------------------------------------------------------------------------------------
    def _refresh(self) -> None:
        self._lib.hil_engine_world(self.handle, native.double_pointer(self._poses),
                                   native.double_pointer(self._wheels), native.double_pointer(self._target_now))

    def poses(self) -> np.ndarray:
        """The robots' poses now, (n, 3): x_m, y_m, theta_rad."""
        self._refresh()
        return self._poses.copy()

    def wheel_speeds_radps(self) -> np.ndarray:
        """The wheel speeds now, (n, 2): left, right."""
        self._refresh()
        return self._wheels.copy()

    def target_state(self, t_s: float) -> TargetState | None:
        """The target's state now (t_s: the world's time), None without a target."""
        t = self.target
        if t is None:
            return None
        if isinstance(t, ScriptedTarget):
            return t.trajectory.state(t_s) if self.ticks_begun > 0 or t_s > 0 else t.state()
        self._refresh()
        x, y, h, v = self._target_now.tolist()
        return TargetState(x, y, h, v * math.cos(h), v * math.sin(h))

    @property
    def ticks_begun(self) -> int:
        """Ticks begun so far (the one in progress included)."""
        return int(self.state[1])

    @property
    def t_us(self) -> int:
        """The world's time, whole microseconds."""
        return int(self.state[0])


def native_max_robots() -> int:
    """The most robots one engine steps (the lockstep table's size, protocol/constants.toml [hil_native])."""
    from station.constants import HIL_NATIVE

    return int(HIL_NATIVE.lockstep_max_robots)


__all__ = ["Drained", "Engine", "EngineError", "EngineFailure", "native_max_robots"]
