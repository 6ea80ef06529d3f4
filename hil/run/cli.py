"""Command line of the HIL harness.

    python -m hil run SCENARIO.toml --out DIR [--seed N] [--link serial|can] [--firmware lib|host|qemu]
                      [--duration S] [--qemu-links fifo|uart] [--no-mcap] [--foxglove HOST:PORT]
    python -m hil serve SCENARIO.toml --link serial|can [--firmware host|lib|qemu] [--radio pty|tcp] [--duration S]
                        [--key-file F] [--fix-key-file F] [--monitor] [--foxglove HOST:PORT] [--console HOST:PORT]
    python -m hil sweep SWEEP.toml --out DIR [--workers N] [--ray ADDRESS|auto] [--only TRIAL_ID]   (hil.sweep.cli)

``run`` is a lockstep run on simulated time (as fast as it goes): DIR/report.json, DIR/trajectory.png,
DIR/station.tlog, DIR/run.mcap (and DIR/can.log with --link can). ``serve`` runs the world and the robots'
firmware in real time and prints the endpoint a separately started ``python -m station`` connects to; with
--foxglove and --console it serves the ground truth live. Errors: one line, exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import TextIO

from hil.run.firmware import DEFAULT_SPIN_US, FIRMWARE_KINDS, FirmwareError
from hil.run.scenario import ScenarioError, load_scenario
from station.validation import host_port, nonnegative_int, positive_float

# Commands of the rooms above this one, imported by name: each module's add_parser(subparsers) adds its command
# with a ``handler`` default that runs it.
COMMAND_MODULES = ("hil.sweep.cli",)


class Progress:
    """A progress bar on stderr: redrawn in place on a terminal, a line per 10 % otherwise."""

    def __init__(self, stream: TextIO | None = None, width: int = 30) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.width = width
        self._last_decile = -1

    def __call__(self, t_s: float, total_s: float) -> None:
        frac = min(max(t_s / total_s, 0.0), 1.0) if total_s > 0 else 1.0
        if self.tty:
            filled = int(round(frac * self.width))
            self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {t_s:7.1f} / {total_s:.0f} s")
            if frac >= 1.0:
                self.stream.write("\n")
            self.stream.flush()
        elif int(frac * 10) > self._last_decile:
            self._last_decile = int(frac * 10)
            self.stream.write(f"hil: {frac:4.0%} ({t_s:.0f} / {total_s:.0f} s simulated)\n")
            self.stream.flush()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m hil", description="clusterspace hardware-in-the-loop harness")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="lockstep run of a scenario on simulated time; writes DIR/report.json")
    run.add_argument("scenario", help="scenario file (or a name in hil/scenarios/)")
    run.add_argument("--out", required=True, type=Path, help="output directory")
    run.add_argument("--seed", type=nonnegative_int, help="random seed (default: the scenario's)")
    run.add_argument("--link", choices=("serial", "can"), default=None,
                     help="radio modem (serial) or CAN FD (default: the scenario's link, serial unless it says)")
    run.add_argument("--firmware", choices=FIRMWARE_KINDS, default="lib",
                     help="lib: the firmware library in-process (default); host: build/host/robot processes; "
                          "qemu: QEMU running build/arm/robot.elf")
    run.add_argument("--duration", type=positive_float, help="simulated seconds (default: the scenario's)")
    run.add_argument("--qemu-links", choices=("fifo", "uart"), default="fifo",
                     help="with --firmware qemu: the HIL link and radio on semihosting FIFOs, or on UART1 and UART0")
    run.add_argument("--spin-us", type=nonnegative_int, default=DEFAULT_SPIN_US,
                     help="host firmware polls this long for each lockstep step before it sleeps (0: always sleeps; "
                          f"default {DEFAULT_SPIN_US}, faster on virtual machines, see README)")
    run.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    run.add_argument("--no-mcap", action="store_true", help="do not write DIR/run.mcap (Foxglove's log format)")
    run.add_argument("--foxglove", metavar="HOST:PORT", type=host_port,
                     help="also serve the run live to Foxglove (WebSocket), e.g. 127.0.0.1:8765")
    serve = sub.add_parser("serve", help="run the world and the firmware in real time for a separately started "
                                         "station (python -m station)")
    serve.add_argument("scenario", help="scenario file (or a name in hil/scenarios/)")
    serve.add_argument("--link", choices=("serial", "can"), default=None, help="default: the scenario's link")
    serve.add_argument("--firmware", choices=FIRMWARE_KINDS, default="host",
                       help="host: build/host/robot processes (default); lib: the firmware library in-process; qemu")
    serve.add_argument("--radio", choices=("tcp", "pty"), default="tcp",
                       help="the station's radio endpoint: a loopback TCP server or a pseudo-terminal")
    serve.add_argument("--seed", type=nonnegative_int, help="random seed (default: the scenario's)")
    serve.add_argument("--duration", type=positive_float, help="stop after this many seconds (default: the "
                                                                "scenario's)")
    serve.add_argument("--workdir", type=Path, help="directory for the key file, mission file and sockets "
                                                    "(default: a new temporary one)")
    serve.add_argument("--out", type=Path, help="write report.json, trajectory.png and run.mcap here at the end")
    serve.add_argument("--key-file", type=Path, help="the link's signing key (mode 0600; default: a new one in the "
                                                     "work directory)")
    serve.add_argument("--fix-key-file", type=Path, help="the positioning system's signing key (mode 0600; "
                                                         "default: a new one in the work directory)")
    serve.add_argument("--monitor", action="store_true", help="a second, listening radio on the channel as a "
                                                              "loopback TCP server (for MAVProxy)")
    serve.add_argument("--foxglove", metavar="HOST:PORT", type=host_port,
                       help="serve the ground truth live to Foxglove (WebSocket), e.g. 127.0.0.1:8766")
    serve.add_argument("--console", metavar="HOST:PORT", type=host_port,
                       help="serve the ground truth to a browser (view only), e.g. 127.0.0.1:8081")
    for module in COMMAND_MODULES:
        importlib.import_module(module).add_parser(sub)
    return parser


def _run(args: argparse.Namespace) -> int:
    from hil.report.summary import summary_lines, write_outputs
    from hil.run.sim import RunOptions, Simulation

    scenario = load_scenario(args.scenario)
    options = RunOptions(seed=scenario.seed if args.seed is None else args.seed, link=args.link or scenario.link,
                         firmware=args.firmware, out_dir=args.out, duration_s=args.duration,
                         qemu_links=args.qemu_links, firmware_spin_us=args.spin_us)
    sim = Simulation(scenario, options, progress=None if args.quiet else Progress())
    viz = None
    if not args.no_mcap or args.foxglove:
        from hil.run.viz import attach  # foxglove loads only for a run that publishes

        viz = attach(sim, mcap_path=None if args.no_mcap else args.out / "run.mcap", foxglove=args.foxglove)
    try:
        with sim.stop_on_signals():
            report = sim.run()
    finally:
        if viz is not None:
            viz.close()
    write_outputs(sim.record, report)
    if viz is not None and (problem := viz.sink.problem()) is not None:
        print(f"hil run: the views (run.mcap, Foxglove) may be incomplete: {problem}", file=sys.stderr)
    if sim.stop_signal is not None:
        print(f"hil run: stopped by {sim.stop_signal} after {sim.sim_time_s:.2f} s of {sim.scenario.duration_s:g} s",
              file=sys.stderr)
    if not args.quiet:
        print("\n".join(summary_lines(report, args.out)))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return _run(args)
        if hasattr(args, "handler"):
            return int(args.handler(args))
        from hil.run.serve import serve

        return serve(args)
    except (ScenarioError, FirmwareError, ValueError, OSError) as exc:
        print(f"hil: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hil: interrupted (every process ended)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
