"""Benchmark: the real-time factor of lockstep HIL runs and where their wall time goes, for clusters of any size.

``python -m hil.run.bench [--scenario fig6_escort] [--firmware host|qemu] [--seconds S] [--link serial|can]
[--qemu-links fifo|uart]`` runs the scenario (the real firmware, one process or QEMU per robot, the station in the
loop) and prints simulated seconds per wall second, the wall time of each part of the loop (sensors, sending the
steps, book-keeping, station, waiting for the firmware, world) and the firmware processes' CPU time (also per robot
and step; host firmware polls for its next step instead of sleeping, see RunOptions.firmware_spin_us, and that CPU
time counts too). ``--scenario`` takes a list (``escort_2,fig6_escort,escort_4``): one line each, then a table of
N against the real-time factor, robot-seconds per wall second (N times it) and the wall time per 10 ms step of each
part of the loop. Each run uses its scenario's link unless ``--link`` says otherwise, and the scenario's seed;
nothing here is a pass/fail check.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
from dataclasses import dataclass
from pathlib import Path

from hil.run.firmware import DEFAULT_SPIN_US, QEMU_LINKS
from hil.run.scenario import load_scenario
from hil.run.sim import TICK_S, RunOptions, Simulation
from station.validation import nonnegative_int, positive_float

PARTS = ("sensors", "send", "bookkeeping", "station", "firmware_wait", "world")


@dataclass(frozen=True)
class BenchRun:
    """One measured run: what ran and how fast."""

    scenario: str
    robots: int
    link: str
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    breakdown_s: dict[str, float]
    firmware_cpu_s: float

    @property
    def robot_seconds_per_wall_s(self) -> float:
        return self.robots * self.real_time_factor

    def per_step_us(self, part: str) -> float:
        """Wall time of one part of the loop per 10 ms step, microseconds."""
        return self.breakdown_s.get(part, 0.0) / max(self.sim_time_s / TICK_S, 1.0) * 1e6


def run_one(name: str, args: argparse.Namespace) -> BenchRun:
    """Run one scenario as the options say and measure it (the firmware processes' CPU time included)."""
    scenario = load_scenario(name)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory(prefix="hil-bench-") as out:
        options = RunOptions(seed=scenario.seed, link=args.link or scenario.link, firmware=args.firmware,
                             out_dir=Path(out), duration_s=args.seconds, step_timeout_s=60.0,
                             qemu_links=args.qemu_links, firmware_spin_us=args.spin_us)
        report = Simulation(scenario, options).run()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return BenchRun(scenario.name, len(scenario.robots), options.link, report["sim_time_s"], report["wall_time_s"],
                    report["real_time_factor"], dict(report["wall_breakdown_s"]), cpu)


def describe(run: BenchRun, args: argparse.Namespace) -> list[str]:
    """The two lines of one run."""
    wall = run.wall_time_s
    parts = ", ".join(f"{k} {v:.1f} s ({v / wall:.0%})" for k, v in run.breakdown_s.items())
    robot_steps = run.robots * round(run.sim_time_s / TICK_S)
    spin = f", polling up to {args.spin_us} us for each step" if args.firmware == "host" else ""
    return [f"hil run {run.scenario} ({args.firmware} firmware, {run.link}, {run.robots} robots, "
            f"{run.sim_time_s:.0f} s simulated): {run.real_time_factor:.1f}x real time ({wall:.1f} s wall), "
            f"{run.robot_seconds_per_wall_s:.0f} robot-seconds per wall second",
            f"  wall time: {parts}; firmware processes used {run.firmware_cpu_s:.1f} s CPU "
            f"({run.firmware_cpu_s / max(robot_steps, 1) * 1e3:.2f} ms per robot and step{spin})"]


def table(runs: list[BenchRun]) -> list[str]:
    """N against speed, and the wall time of each part of the loop per 10 ms step (microseconds)."""
    head = f"{'N':>3} {'scenario':<16} {'link':<6} {'x real time':>11} {'robot-s/s':>9} " + " ".join(
        f"{p:>13}" for p in PARTS) + f" {'us/step':>8}"
    lines = ["wall time per 10 ms step, microseconds, by part of the loop:", head]
    for r in sorted(runs, key=lambda r: r.robots):
        per_step = [r.per_step_us(p) for p in PARTS]
        lines.append(f"{r.robots:>3} {r.scenario:<16} {r.link:<6} {r.real_time_factor:>10.1f}x "
                     f"{r.robot_seconds_per_wall_s:>9.0f} " + " ".join(f"{v:>13.0f}" for v in per_step)
                     + f" {sum(per_step):>8.0f}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.run.bench")
    parser.add_argument("--scenario", default="fig6_escort", help="a scenario, or a comma-separated list of them")
    parser.add_argument("--firmware", choices=("host", "qemu"), default="host")
    parser.add_argument("--link", choices=("serial", "can"), default=None, help="default: each scenario's link")
    parser.add_argument("--seconds", type=positive_float, help="simulated seconds (default: the scenario's duration)")
    parser.add_argument("--qemu-links", choices=QEMU_LINKS, default="fifo",
                        help="QEMU firmware's HIL link and radio: semihosting FIFOs or UART1 and UART0")
    parser.add_argument("--spin-us", type=nonnegative_int, default=DEFAULT_SPIN_US,
                        help="host firmware polls this long for each step before it sleeps "
                             f"(default {DEFAULT_SPIN_US})")
    args = parser.parse_args(argv)
    names = [n for n in args.scenario.split(",") if n]
    try:
        RunOptions(seed=1, firmware=args.firmware, qemu_links=args.qemu_links, firmware_spin_us=args.spin_us,
                   link=args.link or "serial")
    except ValueError as exc:
        parser.error(str(exc))
    runs = []
    for name in names:
        run = run_one(name, args)
        runs.append(run)
        print("\n".join(describe(run, args)), flush=True)
    if len(runs) > 1:
        print("\n".join(table(runs)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
