"""Benchmark: the real-time factor of lockstep HIL runs, firmware kinds side by side, for clusters of any size, and
where the wall time goes.

``python -m hil.run.bench [--scenario fig6_escort[,NAME...]] [--firmware lib,host | qemu ...] [--seconds S]
[--rounds N] [--link serial|can] [--qemu-links fifo|uart] [--spin-us N]`` runs each scenario with each firmware kind
(the station in the loop), ``--rounds`` times in alternation (lib, host, lib, host, ...: a shared machine's load
changes from minute to minute, and alternating spreads it over both), and prints per run the simulated seconds per
wall second, robot-seconds per wall second and the wall time of each part of the loop (the station's cycles, the
Python book-keeping between the engine's calls, and the engine's own parts: sensors, deliveries, the firmware's
steps, the robots' outputs, the world), then per scenario the median real-time factor of each kind and their ratio
to the first kind. Firmware processes' CPU time is counted from this process's children (host firmware polls for
its next step instead of sleeping, see RunOptions.firmware_spin_us, and that CPU time counts too). With more than
one scenario (``escort_2,fig6_escort,escort_4``) a table follows: N against the median real-time factor,
robot-seconds per wall second (N times it) and the wall time per 10 ms step of each part of the loop. Each run uses
its scenario's link unless ``--link`` says otherwise, and the scenario's seed; nothing here is a pass/fail check.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import tempfile
from dataclasses import dataclass
from pathlib import Path

from hil.run.firmware import DEFAULT_SPIN_US, FIRMWARE_KINDS, QEMU_LINKS
from hil.run.scenario import load_scenario
from hil.run.sim import TICK_S, RunOptions, Simulation
from station.validation import nonnegative_int, positive_float, positive_int


@dataclass(frozen=True)
class BenchRun:
    """One measured run: what ran and how fast."""

    scenario: str
    firmware: str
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


def _kinds(text: str) -> list[str]:
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in kinds if k not in FIRMWARE_KINDS]
    if not kinds or bad:
        raise argparse.ArgumentTypeError(f"firmware kinds are {', '.join(FIRMWARE_KINDS)}, got {text!r}")
    return kinds


def run_one(name: str, firmware: str, args: argparse.Namespace) -> BenchRun:
    """Run one scenario with one firmware kind as the options say and measure it (the firmware processes' CPU time
    included)."""
    scenario = load_scenario(name)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory(prefix="hil-bench-") as out:
        options = RunOptions(seed=scenario.seed, link=args.link or scenario.link, firmware=firmware,
                             out_dir=Path(out), duration_s=args.seconds, step_timeout_s=60.0,
                             qemu_links=args.qemu_links, firmware_spin_us=args.spin_us)
        report = Simulation(scenario, options).run()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return BenchRun(scenario.name, firmware, len(scenario.robots), options.link, report["sim_time_s"],
                    report["wall_time_s"], report["real_time_factor"], dict(report["wall_breakdown_s"]), cpu)


def describe(run: BenchRun, args: argparse.Namespace) -> list[str]:
    """The two lines of one run."""
    wall = run.wall_time_s
    parts = ", ".join(f"{k} {v:.2f} s ({v / wall:.0%})" for k, v in run.breakdown_s.items())
    robot_steps = run.robots * round(run.sim_time_s / TICK_S)
    processes = ""
    if run.firmware != "lib":
        spin = f", polling up to {args.spin_us} us for each step" if run.firmware == "host" else ""
        processes = (f"; firmware processes used {run.firmware_cpu_s:.1f} s CPU "
                     f"({run.firmware_cpu_s / max(robot_steps, 1) * 1e3:.3f} ms per robot and step{spin})")
    return [f"hil run {run.scenario} ({run.firmware} firmware, {run.link}, {run.robots} robots, "
            f"{run.sim_time_s:.0f} s simulated): {run.real_time_factor:.1f}x real time ({wall:.2f} s wall), "
            f"{run.robot_seconds_per_wall_s:.0f} robot-seconds per wall second",
            f"  wall time: {parts}{processes}"]


def summary(runs: list[BenchRun], kinds: list[str]) -> str:
    """One scenario's median real-time factor per kind and the ratio of the first kind's to each other's."""
    rounds = max(sum(1 for r in runs if r.firmware == kind) for kind in kinds)
    medians = {kind: statistics.median(r.real_time_factor for r in runs if r.firmware == kind) for kind in kinds}
    robots = runs[0].robots
    line = ", ".join(f"{kind} {m:.1f}x ({m * robots:.0f} robot-s/s)" for kind, m in medians.items())
    first = kinds[0]
    ratios = ", ".join(f"{first}/{kind} {medians[first] / medians[kind]:.2f}" for kind in kinds[1:])
    return (f"{runs[0].scenario}: median real-time factor over {rounds} alternated round(s): {line}"
            f"{'; ratio ' + ratios if ratios else ''}")


def table(runs: list[BenchRun]) -> list[str]:
    """N against speed (the median of each scenario's runs of each kind), and the wall time of each part of the loop
    per 10 ms step (microseconds, of the median run)."""
    parts = list(dict.fromkeys(k for r in runs for k in r.breakdown_s))
    head = (f"{'N':>3} {'scenario':<16} {'link':<6} {'x real time':>11} {'robot-s/s':>9} {'firmware':<8} "
            + " ".join(f"{p[:12]:>12}" for p in parts) + f" {'us/step':>8}")
    lines = ["wall time per 10 ms step, microseconds, by part of the loop:", head]
    groups: dict[tuple[str, str], list[BenchRun]] = {}
    for r in runs:
        groups.setdefault((r.scenario, r.firmware), []).append(r)
    median_runs = [sorted(g, key=lambda r: r.real_time_factor)[(len(g) - 1) // 2] for g in groups.values()]
    for r in sorted(median_runs, key=lambda r: r.robots):
        per_step = [r.per_step_us(p) for p in parts]
        lines.append(f"{r.robots:>3} {r.scenario:<16} {r.link:<6} {r.real_time_factor:>10.1f}x "
                     f"{r.robot_seconds_per_wall_s:>9.0f} {r.firmware:<8} " + " ".join(f"{v:>12.0f}" for v in per_step)
                     + f" {sum(per_step):>8.0f}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.run.bench")
    parser.add_argument("--scenario", default="fig6_escort", help="a scenario, or a comma-separated list of them")
    parser.add_argument("--firmware", type=_kinds, default=["lib", "host"],
                        help="firmware kinds, comma-separated, run side by side (default lib,host; the ratios are "
                             "to the first)")
    parser.add_argument("--link", choices=("serial", "can"), default=None, help="default: each scenario's link")
    parser.add_argument("--seconds", type=positive_float, help="simulated seconds (default: the scenario's duration)")
    parser.add_argument("--rounds", type=positive_int, default=1, help="alternated runs of each kind (default 1)")
    parser.add_argument("--qemu-links", choices=QEMU_LINKS, default="fifo",
                        help="QEMU firmware's HIL link and radio: semihosting FIFOs or UART1 and UART0")
    parser.add_argument("--spin-us", type=nonnegative_int, default=DEFAULT_SPIN_US,
                        help="host firmware polls this long for each step before it sleeps "
                             f"(default {DEFAULT_SPIN_US})")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.scenario.split(",") if n.strip()]
    try:
        for kind in args.firmware:
            RunOptions(seed=1, firmware=kind, qemu_links=args.qemu_links, firmware_spin_us=args.spin_us,
                       link=args.link or "serial")
        for name in names:
            load_scenario(name)
    except ValueError as exc:
        parser.error(str(exc))
    runs: list[BenchRun] = []
    for name in names:
        these = []
        for _ in range(args.rounds):
            for kind in args.firmware:
                run = run_one(name, kind, args)
                these.append(run)
                print("\n".join(describe(run, args)), flush=True)
        print(summary(these, args.firmware), flush=True)
        runs += these
    if len(names) > 1:
        print("\n".join(table(runs)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
