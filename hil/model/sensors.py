"""Simulated sensors of the HIL harness: encoders, gyro, compass and UWB fixes for every robot and the target.

Every rate and noise is a field of a frozen dataclass (``SensorConfig`` and its parts), settable per scenario with
``SensorConfig.from_dict``. Randomness comes only from the ``numpy.random.Generator`` passed in (through
``SensorNoise``, which also plans the draws of the C model, hil.model.sensors_native), and time only from the
``World`` being sampled, so the same seed and the same call sequence give the same readings.

Sampling: ``Sensors.poll(world)`` returns every reading that fell due since the last call. A sensor with rate f is due
at k / f seconds (k = 0, 1, ...), computed from k in whole microseconds against the world's integer clock (never by
adding up periods, so the count is exact however long the run); a due sample is taken from the world's state at the
call and stamped with the call's time, so call ``poll`` at least as often as the fastest rate (the harness calls it
every control tick).
A UWB fix describes the position at its stamp ``t_s`` and becomes available ``latency_s`` later (``t_avail_s``);
``poll`` returns only fixes whose ``t_avail_s`` has been reached.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from hil.model.targets import wrap_pi
from hil.model.world import ENCODER_COUNTS_PER_WHEEL_REV, TARGET_ID, World
from station.validation import check_settings, setting


class _Checked:
    """Mixin: checks every ``setting`` field (station.validation) after init."""

    def __post_init__(self) -> None:
        check_settings(self)


@dataclass(frozen=True)
class EncoderConfig(_Checked):
    """Wheel encoders: read at ``rate_hz``; counts per wheel revolution as in ``hil.model.world``.

    Readings are the world's quantized counts wrapped to signed 32 bits, as a hardware counter register reads.
    """

    rate_hz: float = setting(100.0, positive=True, unit="Hz")
    counts_per_rev: int = setting(ENCODER_COUNTS_PER_WHEEL_REV, positive=True, integer=True)


@dataclass(frozen=True)
class GyroConfig(_Checked):
    """Yaw-rate gyro: reading = true rate + bias + white noise.

    The bias is ``bias_radps`` plus a per-robot constant drawn from N(0, ``bias_std_radps``) at start, plus a random
    walk of ``bias_walk_radps_per_sqrt_s`` per square-root second.
    """

    rate_hz: float = setting(100.0, positive=True, unit="Hz")
    bias_radps: float = setting(0.0, unit="rad/s")
    bias_std_radps: float = setting(0.005, minimum=0.0, unit="rad/s")
    bias_walk_radps_per_sqrt_s: float = setting(0.0002, minimum=0.0, unit="rad/s/sqrt(s)")
    noise_std_radps: float = setting(0.003, minimum=0.0, unit="rad/s")


@dataclass(frozen=True)
class CompassConfig(_Checked):
    """Compass: reading = true heading + ``offset_rad`` + white noise, wrapped to (-pi, pi]."""

    rate_hz: float = setting(10.0, positive=True, unit="Hz")
    offset_rad: float = setting(0.0, unit="rad")
    noise_std_rad: float = setting(0.03, minimum=0.0, unit="rad")


@dataclass(frozen=True)
class UwbConfig(_Checked):
    """UWB position fixes for every robot and the target.

    Each fix is dropped with ``dropout_prob``; otherwise it is the true position plus N(0, ``sigma_m``) per axis, or
    with ``outlier_prob`` plus N(0, ``outlier_sigma_m``) per axis instead. It becomes available ``latency_s`` after
    the instant it describes.
    """

    rate_hz: float = setting(10.0, positive=True, unit="Hz")
    sigma_m: float = setting(0.05, minimum=0.0, unit="m")
    latency_s: float = setting(0.05, minimum=0.0, unit="s")
    dropout_prob: float = setting(0.02, minimum=0.0, maximum=1.0)
    outlier_prob: float = setting(0.005, minimum=0.0, maximum=1.0)
    outlier_sigma_m: float = setting(1.0, minimum=0.0, unit="m")


_PARTS: dict[str, type] = {"encoder": EncoderConfig, "gyro": GyroConfig, "compass": CompassConfig, "uwb": UwbConfig}


@dataclass(frozen=True)
class SensorConfig:
    """All sensor settings of a scenario."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    gyro: GyroConfig = field(default_factory=GyroConfig)
    compass: CompassConfig = field(default_factory=CompassConfig)
    uwb: UwbConfig = field(default_factory=UwbConfig)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SensorConfig:
        """Build from a mapping such as a scenario's ``[sensors]`` table: ``{"uwb": {"sigma_m": 0.1}, ...}``.

        Missing parts and fields keep their defaults. Raises ValueError naming the field for an unknown part or
        field, or a value of the wrong type or range.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"sensors must be a table, got {type(data).__name__}")
        parts: dict[str, Any] = {}
        for part, values in data.items():
            if part not in _PARTS:
                raise ValueError(f"sensors.{part}: unknown sensor (known: {', '.join(_PARTS)})")
            if not isinstance(values, Mapping):
                raise ValueError(f"sensors.{part} must be a table, got {type(values).__name__}")
            known = {f.name for f in fields(_PARTS[part])}
            for key in values:
                if key not in known:
                    raise ValueError(f"sensors.{part}.{key}: unknown field (known: {', '.join(sorted(known))})")
            try:
                parts[part] = _PARTS[part](**values)
            except ValueError as exc:
                raise ValueError(f"sensors.{part}: {exc}") from None
        return cls(**parts)


@dataclass(frozen=True)
class EncoderReading:
    t_s: float
    robot: int
    left_counts: int
    right_counts: int


@dataclass(frozen=True)
class GyroReading:
    t_s: float
    robot: int
    rate_radps: float


@dataclass(frozen=True)
class CompassReading:
    t_s: float
    robot: int
    heading_rad: float


@dataclass(frozen=True)
class UwbFix:
    """A UWB fix of ``tag`` (robot index, or "target") describing time ``t_s``, available at ``t_avail_s``.

    ``is_outlier`` is ground truth for analysis; a consumer of fixes must not look at it.
    """

    t_s: float
    t_avail_s: float
    tag: int | str
    x_m: float
    y_m: float
    is_outlier: bool


@dataclass
class SensorFrame:
    """Readings returned by one ``Sensors.poll`` call."""

    encoders: list[EncoderReading] = field(default_factory=list)
    gyros: list[GyroReading] = field(default_factory=list)
    compasses: list[CompassReading] = field(default_factory=list)
    uwb: list[UwbFix] = field(default_factory=list)


@dataclass
class SensorCounters:
    uwb_fixes: int = 0
    uwb_dropouts: int = 0
    uwb_outliers: int = 0


GYRO_NORMALS_BLOCK = 250  # gyro readings whose random numbers are drawn at once


def _wrap_int32(value: int) -> int:
    return (value + 2**31) % 2**32 - 2**31


class _Schedule:
    """Sample k falls due at round(k * 1e6 / rate_hz) microseconds: computed from the count k and compared with the
    world's integer clock, so a run of any length takes exactly one sample per period."""

    def __init__(self, rate_hz: float) -> None:
        self.rate_hz = rate_hz
        self.k = 0
        self._next_us = 0  # _due_us(k), kept: most polls find nothing due

    def _due_us(self, k: int) -> int:
        return round(k * 1_000_000 / self.rate_hz)

    def due(self, t_us: int) -> bool:
        """True (and advance past every sample due by ``t_us``) if one or more samples fell due by ``t_us``."""
        if self._next_us > t_us:
            return False
        after = self._due_us(self.k + 1)
        if after > t_us:  # the common case: one sample fell due, the next is later
            self.k += 1
            self._next_us = after
            return True
        k = math.floor(t_us * self.rate_hz / 1_000_000) + 1  # the first sample after t_us, up to rounding:
        for _ in range(3):
            if self._due_us(k - 1) > t_us:
                k -= 1
            elif self._due_us(k) <= t_us:
                k += 1
            else:
                break  # found: the passes left would change nothing
        self.k = max(k, self.k + 1)
        self._next_us = self._due_us(self.k)
        return True


@dataclass
class SensorDraws:
    """What one poll samples and the random numbers it uses (SensorNoise.draw): the encoders when ``encoder``, the
    gyros' (2, n) standard normals (bias walk, white noise) when due, the compasses' (n,) noise (zeros when its
    noise_std_rad is 0: nothing drawn), the UWB measurement's (tags, 2) uniforms (dropout, outlier) and (tags, 2)
    standard normals (x, y); None for a sensor that is not due."""

    encoder: bool
    gyro: np.ndarray | None
    compass: np.ndarray | None
    uwb: tuple[np.ndarray, np.ndarray] | None


DUE_ENCODER, DUE_GYRO, DUE_COMPASS, DUE_UWB = 0x01, 0x02, 0x04, 0x08  # SensorDrawBlock.flags bits


@dataclass
class SensorDrawBlock:
    """The draws of several polls (SensorNoise.draw_block): each poll's due sensors (``flags``, DUE_* bits), and in
    poll order the gyros' rows (readings, 2, n), the noisy compasses' rows (readings, n: none when the compass has
    no noise) and the UWB measurements' rows (measurements, 4 * tags: the (tags, 2) uniforms, then the (tags, 2)
    normals, flattened)."""

    flags: np.ndarray
    gyro: np.ndarray
    compass: np.ndarray
    uwb: np.ndarray


class SensorNoise:
    """The schedules of the sensor suite and its draws from the generator, in the order the readings take them:
    the gyro biases at start, then per poll the gyros (GYRO_NORMALS_BLOCK readings drawn at once), the compasses,
    the UWB measurement. ``Sensors`` samples through it, and so does the C model (hil.model.sensors_native), which
    gets its draws planned ahead: the same numbers in the same order, so both read the same values."""

    def __init__(self, config: SensorConfig, n_robots: int, rng: np.random.Generator) -> None:
        if n_robots < 1:
            raise ValueError(f"n_robots must be >= 1, got {n_robots}")
        self.config = config
        self.n = n_robots
        self._rng = rng
        self.initial_gyro_bias = config.gyro.bias_radps + rng.normal(0.0, config.gyro.bias_std_radps, n_robots) \
            if config.gyro.bias_std_radps > 0 else np.full(n_robots, config.gyro.bias_radps)
        self._enc = _Schedule(config.encoder.rate_hz)
        self._gyro = _Schedule(config.gyro.rate_hz)
        self._gyro_block = np.empty((0, 2, n_robots))
        self._gyro_next = 0
        self._compass = _Schedule(config.compass.rate_hz)
        self._uwb = _Schedule(config.uwb.rate_hz)

    def draw(self, t_us: int, tags: int) -> SensorDraws:
        """The draws of the poll at t_us (world time) with ``tags`` UWB tags (the robots, and the target's)."""
        block = self.draw_block([t_us], tags)
        due = int(block.flags[0])
        return SensorDraws(bool(due & DUE_ENCODER), block.gyro[0] if due & DUE_GYRO else None,
                           (block.compass[0] if self.config.compass.noise_std_rad > 0 else np.zeros(self.n))
                           if due & DUE_COMPASS else None,
                           (block.uwb[0, :2 * tags].reshape(tags, 2), block.uwb[0, 2 * tags:].reshape(tags, 2))
                           if due & DUE_UWB else None)

    def draw_block(self, polls_us: Sequence[int], tags: int) -> SensorDrawBlock:
        """The draws of the polls at the times polls_us, in order: what ``draw`` would give poll by poll, as arrays
        (for the C model, which takes many polls at once)."""
        flags = np.zeros(len(polls_us), dtype=np.uint8)
        gyro_parts: list[np.ndarray] = []
        compass_rows: list[np.ndarray] = []
        uwb_rows: list[np.ndarray] = []
        c = self.config.compass
        rng = self._rng
        enc, gyro, compass, uwb = self._enc, self._gyro, self._compass, self._uwb
        run_start = self._gyro_next  # gyro rows are taken from the block in runs, one slice each
        for i, t_us in enumerate(polls_us):
            f = DUE_ENCODER if enc.due(t_us) else 0
            if gyro.due(t_us):
                if self._gyro_next >= len(self._gyro_block):
                    gyro_parts.append(self._gyro_block[run_start:self._gyro_next])
                    self._gyro_normals()  # a new block; this poll takes its first row
                    run_start = 0
                else:
                    self._gyro_next += 1
                f |= DUE_GYRO
            if compass.due(t_us):
                f |= DUE_COMPASS
                if c.noise_std_rad > 0:
                    compass_rows.append(rng.normal(0.0, c.noise_std_rad, self.n))
            if uwb.due(t_us):
                f |= DUE_UWB
                # The same number of variates per tag every time, so the stream does not depend on the outcomes.
                uwb_rows.append(np.concatenate((rng.random(2 * tags), rng.normal(0.0, 1.0, 2 * tags))))
            flags[i] = f
        gyro_parts.append(self._gyro_block[run_start:self._gyro_next])
        return SensorDrawBlock(flags, np.concatenate(gyro_parts) if gyro_parts else np.zeros((0, 2, self.n)),
                               np.array(compass_rows).reshape(-1, self.n), np.array(uwb_rows).reshape(-1, 4 * tags))

    def _gyro_normals(self) -> np.ndarray:
        """The next gyro reading's standard normals (bias walk, white noise) per robot, shape (2, n): drawn
        GYRO_NORMALS_BLOCK readings at a time (one generator call instead of two per reading), the same count
        whatever the settings, so the stream depends only on the seed and the number of readings."""
        if self._gyro_next >= len(self._gyro_block):
            self._gyro_block = self._rng.standard_normal((GYRO_NORMALS_BLOCK, 2, self.n))
            self._gyro_next = 0
        row = self._gyro_block[self._gyro_next]
        self._gyro_next += 1
        return row


class Sensors:
    """The sensor suite of all robots (and the target's UWB tag), sampled from a ``World``."""

    def __init__(self, config: SensorConfig, n_robots: int, rng: np.random.Generator) -> None:
        self._noise = SensorNoise(config, n_robots, rng)
        self.config = config
        self.n = n_robots
        self._gyro_bias = self._noise.initial_gyro_bias
        self._gyro_last_t = 0.0
        self._pending: deque[UwbFix] = deque()
        self.counters = SensorCounters()

    @property
    def gyro_bias_radps(self) -> np.ndarray:
        """The current true gyro bias of each robot (ground truth, for analysis)."""
        return self._gyro_bias.copy()

    def poll(self, world: World) -> SensorFrame:
        """Return the readings that fell due since the last call (see the module docstring)."""
        if world.n != self.n:
            raise ValueError(f"world has {world.n} robots, sensors were made for {self.n}")
        t_us = world.t_us
        t = t_us / 1e6
        frame = SensorFrame()
        d = self._noise.draw(t_us, self.n + (1 if world.target is not None else 0))
        if d.encoder:
            counts = world.encoder_counts()
            if self.config.encoder.counts_per_rev != world.params.encoder_counts_per_wheel_rev:
                scale = self.config.encoder.counts_per_rev / world.params.encoder_counts_per_wheel_rev
                counts = np.floor(counts * scale).astype(np.int64)
            frame.encoders = [EncoderReading(t, i, _wrap_int32(left), _wrap_int32(right))
                              for i, (left, right) in enumerate(counts.tolist())]
        if d.gyro is not None:
            frame.gyros = self._read_gyros(world, t, d.gyro)
        if d.compass is not None:
            c = self.config.compass
            heading = world.poses()[:, 2]
            frame.compasses = [CompassReading(t, i, wrap_pi(float(heading[i] + c.offset_rad + d.compass[i])))
                               for i in range(self.n)]
        if d.uwb is not None:
            self._measure_uwb(world, t_us, *d.uwb)
        while self._pending and self._pending[0].t_avail_s <= t + 1e-9:
            frame.uwb.append(self._pending.popleft())
        return frame

    def _read_gyros(self, world: World, t: float, normals: np.ndarray) -> list[GyroReading]:
        g = self.config.gyro
        dt = max(t - self._gyro_last_t, 0.0)
        self._gyro_last_t = t
        walk, noise = normals
        if dt > 0:
            self._gyro_bias = self._gyro_bias + (g.bias_walk_radps_per_sqrt_s * math.sqrt(dt)) * walk
        rate = (world.yaw_rates_radps() + self._gyro_bias + g.noise_std_radps * noise).tolist()
        return [GyroReading(t, i, r) for i, r in enumerate(rate)]

    def _measure_uwb(self, world: World, t_us: int, draws: np.ndarray, normals: np.ndarray) -> None:
        u = self.config.uwb
        t = t_us / 1e6
        t_avail = (t_us + round(u.latency_s * 1e6)) / 1e6
        tags: list[tuple[int | str, float, float]] = [(i, float(p[0]), float(p[1]))
                                                      for i, p in enumerate(world.poses())]
        ts = world.target_state()
        if ts is not None:
            tags.append((TARGET_ID, ts.x_m, ts.y_m))
        for (tag, x, y), (u_drop, u_out), (nx, ny) in zip(tags, draws, normals, strict=True):
            if u_drop < u.dropout_prob:
                self.counters.uwb_dropouts += 1
                continue
            outlier = bool(u_out < u.outlier_prob)
            sigma = u.outlier_sigma_m if outlier else u.sigma_m
            self.counters.uwb_fixes += 1
            self.counters.uwb_outliers += int(outlier)
            self._pending.append(UwbFix(t, t_avail, tag, x + sigma * nx, y + sigma * ny, outlier))
