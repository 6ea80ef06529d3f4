"""Benchmark: real-time factor of the world, sensors, radio and safety monitor alone (no firmware, no station).

``python -m hil.run.bench_world [--seconds S]`` steps three robots, a target on a line and an obstacle at 1 kHz physics
with a 100 Hz tick (the firmware's control rate), polls the sensors and the safety monitor every tick and moves 40 bytes
per robot per tick through the radio channel, then prints the simulated seconds per wall-clock second.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from hil.links.radio import RadioChannel, RadioConfig
from hil.model.sensors import SensorConfig, Sensors
from hil.model.targets import ScriptedTarget, line_trajectory
from hil.model.world import Obstacle, SafetyMonitor, World
from station.constants import CONTROL_PERIOD_S
from station.validation import positive_float

TICK_S = CONTROL_PERIOD_S


def run(seconds: float) -> float:
    """Simulate ``seconds`` and return the real-time factor."""
    target = ScriptedTarget(line_trajectory((0.0, -3.0), math.pi / 2, 0.1, start_s=5.0, stop_s=200.0))
    world = World(np.array([[-1.0, -2.4, 0.0], [-1.0, -3.6, 1.0], [1.0, -3.6, 2.0]]), target=target,
                  obstacles=[Obstacle(3.0, 0.0)])
    sensors = Sensors(SensorConfig(), 3, np.random.default_rng(0))
    radio = RadioChannel(RadioConfig(), ["station", "robot1", "robot2", "robot3"], np.random.default_rng(1))
    monitor = SafetyMonitor()
    world.set_duties(np.array([[0.2, 0.21], [0.2, 0.19], [0.2, 0.2]]))
    ticks = round(seconds / TICK_S)
    payload = bytes(40)
    t0 = time.perf_counter()
    for k in range(ticks):
        world.step(TICK_S)
        sensors.poll(world)
        monitor.update(world)
        if k % 5 == 0:  # station and robots at 20 Hz
            for name in radio.endpoints:
                radio.push(name, payload, world.t_s)
        for name in radio.endpoints:
            radio.receive(name, world.t_s)
    return seconds / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m hil.run.bench_world")
    parser.add_argument("--seconds", type=positive_float, default=300.0, help="simulated seconds (default 300)")
    args = parser.parse_args()
    rtf = run(args.seconds)
    print(f"hil world+sensors+radio+monitor (3 robots, 1 kHz physics, 100 Hz tick, {args.seconds:.0f} s): "
          f"{rtf:.1f}x real time")


if __name__ == "__main__":
    main()
