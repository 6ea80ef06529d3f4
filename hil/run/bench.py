"""Benchmark: the real-time factor of lockstep HIL runs, firmware kinds side by side, and where the wall time goes.

``python -m hil.run.bench [--scenario fig6_escort[,NAME...]] [--firmware lib,host | qemu ...] [--seconds S]
[--rounds N] [--link serial|can] [--qemu-links fifo|uart] [--spin-us N]`` runs each scenario with each firmware kind
(the station in the loop), ``--rounds`` times in alternation (lib, host, lib, host, ...: a shared machine's load
changes from minute to minute, and alternating spreads it over both), and prints per run the simulated seconds per
wall second, robot-seconds per wall second and the wall time of each part of the loop (the station's cycles, the
Python book-keeping between the engine's calls, and the engine's own parts: sensors, deliveries, the firmware's
steps, the robots' outputs, the world), then per scenario the median real-time factor of each kind and their ratio
to the first kind. Firmware processes' CPU time is counted from this process's children. The seed is each
scenario's; nothing here is a pass/fail check.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import tempfile
from pathlib import Path

from hil.run.firmware import DEFAULT_SPIN_US, FIRMWARE_KINDS, QEMU_LINKS
from hil.run.scenario import load_scenario
from hil.run.sim import RunOptions, Simulation
from station.validation import nonnegative_int, positive_float, positive_int


def _kinds(text: str) -> list[str]:
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in kinds if k not in FIRMWARE_KINDS]
    if not kinds or bad:
        raise argparse.ArgumentTypeError(f"firmware kinds are {', '.join(FIRMWARE_KINDS)}, got {text!r}")
    return kinds


def run_once(scenario_name: str, firmware: str, args: argparse.Namespace) -> tuple[float, int]:
    """One run; prints its line and returns (real-time factor, robots)."""
    scenario = load_scenario(scenario_name)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory(prefix="hil-bench-") as out:
        options = RunOptions(seed=scenario.seed, link=args.link, firmware=firmware, out_dir=Path(out),
                             duration_s=args.seconds, step_timeout_s=60.0, qemu_links=args.qemu_links,
                             firmware_spin_us=args.spin_us)
        report = Simulation(scenario, options).run()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    robots = len(scenario.robots)
    wall = report["wall_time_s"]
    rtf = report["real_time_factor"]
    parts = ", ".join(f"{k} {v:.2f} s ({v / wall:.0%})" for k, v in report["wall_breakdown_s"].items())
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    steps = robots * round(report["sim_time_s"] * 100)
    processes = f"; firmware processes {cpu:.1f} s CPU ({cpu / max(steps, 1) * 1e3:.3f} ms per robot and step)" \
        if firmware != "lib" else ""
    print(f"hil run {scenario.name} ({firmware} firmware, {args.link}, {robots} robots, {report['sim_time_s']:.0f} s "
          f"simulated): {rtf:.1f}x real time, {rtf * robots:.0f} robot-s/s ({wall:.2f} s wall)", flush=True)
    print(f"  wall time: {parts}{processes}", flush=True)
    return rtf, robots


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.run.bench")
    parser.add_argument("--scenario", default="fig6_escort", help="scenario names, comma-separated")
    parser.add_argument("--firmware", type=_kinds, default=["lib", "host"],
                        help="firmware kinds, comma-separated, run side by side (default lib,host; the ratios are "
                             "to the first)")
    parser.add_argument("--link", choices=("serial", "can"), default="serial")
    parser.add_argument("--seconds", type=positive_float, help="simulated seconds (default: the scenario's duration)")
    parser.add_argument("--rounds", type=positive_int, default=1, help="alternated runs of each kind (default 1)")
    parser.add_argument("--qemu-links", choices=QEMU_LINKS, default="fifo",
                        help="QEMU firmware's HIL link and radio: semihosting FIFOs or UART1 and UART0")
    parser.add_argument("--spin-us", type=nonnegative_int, default=DEFAULT_SPIN_US,
                        help="host firmware polls this long for each step before it sleeps "
                             f"(default {DEFAULT_SPIN_US})")
    args = parser.parse_args(argv)
    for name in [s.strip() for s in args.scenario.split(",") if s.strip()]:
        try:
            load_scenario(name)
        except ValueError as exc:
            parser.error(str(exc))
        rtf: dict[str, list[float]] = {kind: [] for kind in args.firmware}
        robots = 0
        for _ in range(args.rounds):
            for kind in args.firmware:
                factor, robots = run_once(name, kind, args)
                rtf[kind].append(factor)
        first = args.firmware[0]
        medians = {kind: statistics.median(values) for kind, values in rtf.items()}
        line = ", ".join(f"{kind} {m:.1f}x ({m * robots:.0f} robot-s/s)" for kind, m in medians.items())
        ratios = ", ".join(f"{first}/{kind} {medians[first] / medians[kind]:.2f}" for kind in args.firmware[1:])
        print(f"{name}: median real-time factor over {args.rounds} alternated round(s): {line}"
              f"{'; ratio ' + ratios if ratios else ''}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
