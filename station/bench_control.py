"""Benchmark: median time of one full control cycle for 3 robots, and for clusters of 2, 3, 4, 6, 10 and 12.

Usage: python -m station.bench_control [--cycles N] [--json FILE]

Cycle = forward kinematics, singularity guard, PID on the six regulated variables, J^-1 mapping and the speed limit
(ClusterController.update, the hot path). Also timed, for comparison: the whole ClusterStation.step (tracker,
mission reference, trajectory generator and controller) and the numpy route (forward, jacobian, inverse_jacobian,
9x9 product). Target: the control cycle at most 50 microseconds.
For N robots: the same cycle on the 2N regulated variables, with the station's robot-robot avoidance scanning every
pair (as a mission runs it), and the whole station step; N robots evenly on a circle, neighbours 2.4 m apart.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from station.avoidance import RobotAvoidance
from station.cluster import forward, inverse, inverse_jacobian, jacobian
from station.cluster_n import regulated_indices
from station.control import create_cluster_controller
from station.cycle import ClusterStation
from station.missions import EXAMPLES_DIR, Mission, load_mission, parse_mission
from station.validation import positive_int

TARGET_US = 50.0
SIZES = (2, 3, 4, 6, 10, 12)
NEIGHBOUR_SPACING_M = 2.4


def median_us(fn: Callable[[int], object], cycles: int) -> float:
    """Median wall time of fn(k) over `cycles` calls, in microseconds (after 200 warm-up calls; k increases)."""
    for k in range(200):
        fn(k)
    samples = []
    for k in range(200, 200 + cycles):
        t0 = time.perf_counter_ns()
        fn(k)
        samples.append(time.perf_counter_ns() - t0)
    return statistics.median(samples) / 1000.0


def sized_mission(n: int) -> Mission:
    """The escort mission for n robots evenly on a circle, neighbours NEIGHBOUR_SPACING_M apart (3: escort.toml)."""
    if n == 3:
        return load_mission(EXAMPLES_DIR / "escort.toml")
    data = tomllib.loads((EXAMPLES_DIR / "escort_10.toml").read_text())
    radius_m = NEIGHBOUR_SPACING_M / 2.0 / math.sin(math.pi / n)
    data.update(name=f"escort_{n}", robots=n, shape={"form": "regular", "radius_m": radius_m})
    if n == 2:
        del data["gains"]["beta"]
    return parse_mission(data, f"escort_{n}")


def sized_routes(n: int) -> tuple[Callable[[int], object], Callable[[int], object]]:
    """(control cycle, station step) for n robots slightly off their formation around a target at the origin."""
    mission = sized_mission(n)
    avoidance = None if mission.robot_avoidance is None else RobotAvoidance(mission.robot_avoidance)
    ctl = create_cluster_controller(mission.gains, mission.robot_speed_mps, signed_beta=mission.signed_beta,
                                    robot_count=n, avoidance=avoidance)
    c0 = np.array([0.0, 0.0, 0.2, *([0.0] * n), *mission.formation.values])
    poses = inverse(c0, signed_beta=mission.signed_beta).reshape(n, 3)
    desired = c0[list(regulated_indices(n))] + 0.02
    rate = np.zeros(2 * n)
    rate[0:2] = (0.1, 0.05)
    station = ClusterStation(mission)
    fix = np.array([0.0, 0.0])

    def control_cycle(k: int) -> object:
        return ctl.update(0.05, poses, desired, rate)

    def station_step(k: int) -> object:
        return station.step(k * 0.05, poses, fix if k % 2 == 0 else None)

    return control_cycle, station_step


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=positive_int, default=20000)
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers to this file")
    args = parser.parse_args(argv)

    mission = load_mission(EXAMPLES_DIR / "escort.toml")
    ctl = create_cluster_controller(mission.gains, mission.robot_speed_mps)
    c0 = np.array([0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 2.0, 2.0, 1.0])
    poses = inverse(c0).reshape(3, 3)
    desired = [0.05, -0.02, 0.25, 2.1, 1.95, 1.02]
    rate = [0.1, 0.05, 0.0, 0.0, 0.0, 0.0]

    def control_cycle(k: int) -> object:
        return ctl.update(0.05, poses, desired, rate)

    station = ClusterStation(mission)
    fix = np.array([0.0, 0.0])

    def station_step(k: int) -> object:
        return station.step(k * 0.05, poses, fix if k % 2 == 0 else None)

    r = poses.reshape(-1)
    cdot = np.zeros(9)
    cdot[[0, 1, 2, 6, 7, 8]] = rate

    def numpy_route(k: int) -> object:
        c = forward(r)
        jacobian(r)
        return inverse_jacobian(c) @ cdot

    results: dict[str, object] = {
        "control_cycle_median_us": median_us(control_cycle, args.cycles),
        "station_step_median_us": median_us(station_step, args.cycles),
        "numpy_kinematics_median_us": median_us(numpy_route, args.cycles),
        "cycles": args.cycles,
        "target_us": TARGET_US,
    }
    by_size: dict[str, dict[str, float]] = {}
    for n in SIZES:
        cycle_n, step_n = sized_routes(n)
        by_size[str(n)] = {"control_cycle_median_us": median_us(cycle_n, args.cycles),
                           "station_step_median_us": median_us(step_n, args.cycles)}
    results["by_robot_count"] = by_size
    print(f"station control cycle (3 robots): median {results['control_cycle_median_us']:.1f} us "
          f"(target <= {TARGET_US:g} us) over {args.cycles} cycles")
    print(f"station full step (tracker + trajectory + control): median {results['station_step_median_us']:.1f} us")
    print(f"numpy route (forward + J + J^-1 + product): median {results['numpy_kinematics_median_us']:.1f} us")
    print("station control cycle by cluster size (with robot-robot avoidance), and the full station step:")
    for n, row in by_size.items():
        print(f"  N = {n:>2}: control cycle median {row['control_cycle_median_us']:6.1f} us, "
              f"full step median {row['station_step_median_us']:6.1f} us")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
