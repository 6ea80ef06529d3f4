"""Benchmark: the real-time factor of a lockstep HIL run and where its wall time goes.

``python -m hil.run.bench [--scenario fig6_escort] [--firmware host|qemu] [--seconds S] [--link serial|can]
[--qemu-links fifo|uart]`` runs the scenario (3 robots, the real firmware, the station in the loop) and prints
simulated seconds per wall second, the wall time of each part of the loop (sensors, sending the steps, book-keeping,
station, waiting for the firmware, world) and the firmware processes' CPU time (also per robot and step; host
firmware polls for its next step instead of sleeping, see RunOptions.firmware_spin_us, and that CPU time counts
too). The seed is the scenario's; nothing here is a pass/fail check.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
from pathlib import Path

from hil.run.firmware import DEFAULT_SPIN_US, QEMU_LINKS
from hil.run.scenario import load_scenario
from hil.run.sim import RunOptions, Simulation
from station.validation import nonnegative_int, positive_float


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.run.bench")
    parser.add_argument("--scenario", default="fig6_escort")
    parser.add_argument("--firmware", choices=("host", "qemu"), default="host")
    parser.add_argument("--link", choices=("serial", "can"), default="serial")
    parser.add_argument("--seconds", type=positive_float, help="simulated seconds (default: the scenario's duration)")
    parser.add_argument("--qemu-links", choices=QEMU_LINKS, default="fifo",
                        help="QEMU firmware's HIL link and radio: semihosting FIFOs or UART1 and UART0")
    parser.add_argument("--spin-us", type=nonnegative_int, default=DEFAULT_SPIN_US,
                        help="host firmware polls this long for each step before it sleeps "
                             f"(default {DEFAULT_SPIN_US})")
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    with tempfile.TemporaryDirectory(prefix="hil-bench-") as out:
        try:
            options = RunOptions(seed=scenario.seed, link=args.link, firmware=args.firmware, out_dir=Path(out),
                                 duration_s=args.seconds, step_timeout_s=60.0, qemu_links=args.qemu_links,
                                 firmware_spin_us=args.spin_us)
        except ValueError as exc:
            parser.error(str(exc))
        sim = Simulation(scenario, options)
        report = sim.run()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall = report["wall_time_s"]
    parts = ", ".join(f"{k} {v:.1f} s ({v / wall:.0%})" for k, v in report["wall_breakdown_s"].items())
    print(f"hil run {scenario.name} ({args.firmware} firmware, {args.link}, 3 robots, {report['sim_time_s']:.0f} s "
          f"simulated): {report['real_time_factor']:.1f}x real time ({wall:.1f} s wall)")
    cpu = children.ru_utime + children.ru_stime
    robot_steps = len(scenario.robots) * round(report["sim_time_s"] * 100)
    spin = f", polling up to {sim.options.firmware_spin_us} us for each step" if args.firmware == "host" else ""
    print(f"  wall time: {parts}; firmware processes used {cpu:.1f} s CPU "
          f"({cpu / max(robot_steps, 1) * 1e3:.2f} ms per robot and step{spin})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
