"""The sensors of hil.model.sensors in C (hil/native/sensors_model.c), for a lockstep run's native engine
(hil.run.engine), which polls them every tick from its world's state without Python.

What is due and every random number come from ``SensorNoise``, the object ``Sensors`` draws through: ``plan(ticks)``
runs its schedules and draws for the next polls, in the reference's order, and hands them to the C side, which polls
one planned entry per tick. So the readings are ``Sensors``' for the same seed, bit for bit. ``poll(world)`` (one
poll planned and taken on a Python ``World``) is the reference tests' door.
"""

from __future__ import annotations

import ctypes

import numpy as np

from hil import native
from hil.model.sensors import (
    DUE_COMPASS,
    DUE_ENCODER,
    DUE_GYRO,
    CompassReading,
    EncoderReading,
    GyroReading,
    SensorConfig,
    SensorCounters,
    SensorDrawBlock,
    SensorFrame,
    SensorNoise,
    UwbFix,
)
from hil.model.world import TARGET_ID, World

FIX_FIELDS = 6
MAX_PENDING = 4096  # HIL_SENSORS_MAX_PENDING
PLAN_POLLS = 512
PLAN_AHEAD = 256  # polls planned in one go (fewer calls into C)


class NativeSensors:
    """The C sensors of ``robots`` robots (and the target's tag when ``has_target``); see the module docstring.
    ``handle`` is the C object's address, ``planned_until`` the polls planned so far (ticks from the first)."""

    def __init__(self, config: SensorConfig, robots: int, rng: np.random.Generator, has_target: bool,
                 world_counts_per_rev: int, plan_polls: int = PLAN_POLLS) -> None:
        self.config = config
        self.n = robots
        self.tags = robots + (1 if has_target else 0)
        self.noise = SensorNoise(config, robots, rng)
        self.plan_polls = plan_polls
        self._lib = native.load()
        g, c, u = config.gyro, config.compass, config.uwb
        cfg = native.SensorsConfig(
            robots=robots, has_target=1 if has_target else 0, plan_polls=plan_polls,
            encoder_counts_per_rev=config.encoder.counts_per_rev, world_counts_per_rev=int(world_counts_per_rev),
            gyro_walk_radps_per_sqrt_s=g.bias_walk_radps_per_sqrt_s, gyro_noise_std_radps=g.noise_std_radps,
            compass_offset_rad=c.offset_rad, compass_noise_std_rad=c.noise_std_rad,
            uwb_latency_us=round(u.latency_s * 1e6), uwb_sigma_m=u.sigma_m, uwb_dropout_prob=u.dropout_prob,
            uwb_outlier_prob=u.outlier_prob, uwb_outlier_sigma_m=u.outlier_sigma_m)
        size = self._lib.hil_sensors_sizeof(ctypes.byref(cfg))
        if size == 0:
            raise ValueError(f"the native sensors cannot hold {robots} robots (at most 256)")
        self._mem = native.memory(size)
        self.handle = native.address(self._mem)
        bias = np.ascontiguousarray(self.noise.initial_gyro_bias, dtype=float)
        native.check(self._lib.hil_sensors_init(self.handle, size, ctypes.byref(cfg), native.double_pointer(bias)),
                     "hil_sensors_init")
        self.planned_until = 0
        self._counters = np.zeros(3)
        self._bias = np.zeros(robots)

    def plan(self, ticks: int, tick_us: int) -> None:
        """Plan the polls up to (not including) tick ``ticks`` and some beyond (PLAN_AHEAD at a time), the poll of
        tick k at k * tick_us (world time); RuntimeError when the C side has no room for them."""
        if ticks <= self.planned_until:
            return
        room = self.plan_polls - int(self._lib.hil_sensors_planned(self.handle))
        last = min(max(ticks, self.planned_until + PLAN_AHEAD), self.planned_until + room)
        if last < ticks:
            raise RuntimeError(f"the native sensors hold {self.plan_polls} polls planned ahead, {ticks} asked")
        self._plan_block(self.noise.draw_block(range(self.planned_until * tick_us, last * tick_us, tick_us),
                                               self.tags))
        self.planned_until = last

    @property
    def counters(self) -> SensorCounters:
        """The UWB counters now (SensorCounters)."""
        self._lib.hil_sensors_counters(self.handle, native.double_pointer(self._counters), None)
        fixes, dropouts, outliers = (int(v) for v in self._counters.tolist())
        return SensorCounters(fixes, dropouts, outliers)

    @property
    def gyro_bias_radps(self) -> np.ndarray:
        """Each robot's true gyro bias now (ground truth)."""
        self._lib.hil_sensors_counters(self.handle, native.double_pointer(self._counters),
                                       native.double_pointer(self._bias))
        return self._bias.copy()

    def poll(self, world: World) -> SensorFrame:
        """As Sensors.poll, for the reference tests: plans the poll at the world's time, takes it from the world's
        state."""
        if world.n != self.n:
            raise ValueError(f"world has {world.n} robots, sensors were made for {self.n}")
        t_us = world.t_us
        self._plan_block(self.noise.draw_block([t_us], self.tags))
        self.planned_until += 1
        poses = np.ascontiguousarray(world.poses())
        angles = np.ascontiguousarray(world.wheel_angles_rad())
        wheels = np.ascontiguousarray(world.wheel_speeds_radps())
        ts = world.target_state()
        enc = np.zeros((self.n, 2), dtype=np.int64)
        gyro = np.zeros(self.n)
        compass = np.zeros(self.n)
        fixes = np.zeros((MAX_PENDING, FIX_FIELDS))
        due = ctypes.c_uint32(0)
        p = world.params
        count = self._lib.hil_sensors_poll_arrays(
            self.handle, t_us, native.double_pointer(poses), native.double_pointer(angles),
            native.double_pointer(wheels), p.wheel_radius_m, p.track_width_m, ts.x_m if ts else 0.0,
            ts.y_m if ts else 0.0, enc.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), native.double_pointer(gyro),
            native.double_pointer(compass), native.double_pointer(fixes), ctypes.byref(due))
        native.check(count, "hil_sensors_poll")
        t = t_us / 1e6
        frame = SensorFrame()
        if due.value & DUE_ENCODER:
            frame.encoders = [EncoderReading(t, i, int(a), int(b)) for i, (a, b) in enumerate(enc.tolist())]
        if due.value & DUE_GYRO:
            frame.gyros = [GyroReading(t, i, r) for i, r in enumerate(gyro.tolist())]
        if due.value & DUE_COMPASS:
            frame.compasses = [CompassReading(t, i, h) for i, h in enumerate(compass.tolist())]
        frame.uwb = [fix_of(row) for row in fixes[:count].tolist()]
        return frame

    def _plan_block(self, block: SensorDrawBlock) -> None:
        """Hands the polls' draws to the C side."""
        arrays = [np.ascontiguousarray(a if a.size else np.zeros(1), dtype=float)
                  for a in (block.gyro, block.compass, block.uwb)]
        rc = self._lib.hil_sensors_plan(self.handle, len(block.flags), native.address(block.flags),
                                        *(native.double_pointer(a) for a in arrays))
        native.check(rc, "hil_sensors_plan")


def fix_of(row: list[float]) -> UwbFix:
    """A UwbFix from one C fix row (t_s, t_avail_s, tag, x_m, y_m, outlier; tag -1 is the target)."""
    t, t_avail, tag, x, y, outlier = row
    return UwbFix(t, t_avail, TARGET_ID if tag < 0 else int(tag), x, y, outlier != 0.0)


__all__ = ["NativeSensors", "fix_of"]
