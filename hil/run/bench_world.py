"""Benchmark: real-time factor of the world, sensors, radio and safety monitor alone (no firmware, no station), the
native engine (hil.run.engine, C) beside the Python reference models, for clusters of any size.

``python -m hil.run.bench_world [--seconds S] [--robots 3[,N...]]`` drives N robots on held duties on a circle around
a target on a line, past an obstacle, at 1 kHz physics with a 100 Hz tick (the firmware's control rate): every tick
the sensors are polled, the safety monitor updates and each robot receives what the radio delivered to it; the
station puts 40 bytes on the radio at 20 Hz. Once through the engine in calls of five ticks (as a run between two
station cycles), once through hil.model and hil.links' Python classes tick by tick; it prints simulated seconds and
robot-seconds per wall-clock second of both and their ratio.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from hil.links.radio import RadioChannel, RadioConfig
from hil.links.radio_native import NativeRadioChannel
from hil.model.sensors import SensorConfig, Sensors
from hil.model.sensors_native import NativeSensors
from hil.model.targets import ScriptedTarget, line_trajectory
from hil.model.world import ENCODER_COUNTS_PER_WHEEL_REV, Obstacle, SafetyMonitor, World
from hil.run.engine import Engine, native_max_robots
from station.constants import CONTROL_PERIOD_S, CONTROL_PERIOD_US
from station.validation import positive_float

TICK_S = CONTROL_PERIOD_S
STATION_EVERY = 5  # ticks: 20 Hz
PAYLOAD = bytes(40)


def _world(n: int) -> World:
    radius = max(1.5, 0.35 * n)
    poses = [(radius * math.sin(2 * math.pi * i / n), -3.0 + radius * math.cos(2 * math.pi * i / n), 0.5 * i)
             for i in range(n)]
    target = ScriptedTarget(line_trajectory((0.0, -3.0), math.pi / 2, 0.1, start_s=5.0, stop_s=200.0))
    return World(np.array(poses), target=target, obstacles=[Obstacle(3.0 + radius, 0.0)])


def _duties(n: int) -> np.ndarray:
    return np.array([(0.2, 0.2 + 0.01 * (i % 3 - 1)) for i in range(n)])


def run_python(seconds: float, n: int) -> float:
    """The Python reference models; returns the real-time factor."""
    world = _world(n)
    sensors = Sensors(SensorConfig(), n, np.random.default_rng(0))
    names = ["station"] + [f"robot{i + 1}" for i in range(n)]
    radio = RadioChannel(RadioConfig(), names, np.random.default_rng(1))
    monitor = SafetyMonitor()
    world.set_duties(_duties(n))
    ticks = round(seconds / TICK_S)
    t0 = time.perf_counter()
    for k in range(ticks):
        sensors.poll(world)
        for name in names[1:]:
            radio.receive(name, world.t_s)
        if k > 0:
            monitor.update(world)
        if k % STATION_EVERY == 0:
            radio.push("station", PAYLOAD, world.t_s)
            radio.receive("station", world.t_s)
        world.step(TICK_S)
    return seconds / (time.perf_counter() - t0)


def run_engine(seconds: float, n: int) -> float:
    """The native engine; returns the real-time factor."""
    world = _world(n)
    names = ["station"] + [f"robot{i + 1}" for i in range(n)]
    radio = NativeRadioChannel(RadioConfig(), names, np.random.default_rng(1))
    sensors = NativeSensors(SensorConfig(), n, np.random.default_rng(0), True, ENCODER_COUNTS_PER_WHEEL_REV)
    engine = Engine(world, sensors, radio, list(range(1, n + 1)), CONTROL_PERIOD_US, 5.0, STATION_EVERY)
    for i, (left, right) in enumerate(_duties(n).tolist()):
        engine.attach_duties(i, left, right)
    ticks = round(seconds / TICK_S)
    t0 = time.perf_counter()
    engine.begin_tick()
    k = 0
    while k < ticks - 1:
        t = k * CONTROL_PERIOD_US / 1e6
        radio.push("station", PAYLOAD, t)
        radio.receive("station", t)
        step = min(STATION_EVERY, ticks - 1 - k)
        engine.advance(step)
        engine.drain()
        k += step
    engine.collect()
    engine.step_world()
    return seconds / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m hil.run.bench_world")
    parser.add_argument("--seconds", type=positive_float, default=300.0, help="simulated seconds (default 300)")
    parser.add_argument("--robots", default="3", help="robot counts, comma-separated (default 3; at most "
                                                      f"{native_max_robots()})")
    args = parser.parse_args()
    for n in [int(v) for v in args.robots.split(",")]:
        if not 1 <= n <= native_max_robots():
            parser.error(f"--robots: 1..{native_max_robots()}, got {n}")
        engine, python = run_engine(args.seconds, n), run_python(args.seconds, n)
        print(f"hil world+sensors+radio+monitor ({n} robots, 1 kHz physics, 100 Hz tick, {args.seconds:.0f} s): "
              f"engine {engine:.1f}x real time ({engine * n:.0f} robot-s/s), Python models {python:.1f}x "
              f"({python * n:.0f} robot-s/s); ratio {engine / python:.1f}", flush=True)


if __name__ == "__main__":
    main()
