"""Benchmark: what the visualization costs a HIL run of the real firmware and the station's cycle, against its two
targets: a lockstep run writing run.mcap stays within 10 % of its speed without it, and publishing live and to MCAP
costs the station's cycle at most 20 %.

``python -m hil.run.bench_viz [--scenario fig6_escort] [--seconds 60] [--runs 6] [--station-seconds 15]
[--station-runs 4]`` measures, printing median (min, max) of each figure and whether each target is met:

1. Lockstep runs (``hil run``) in pairs, without any sink ("none") and writing DIR/run.mcap ("mcap"), the order
   swapped every other pair (ABBA: a drift of the machine's speed falls on both). run.mcap is written by a recorder
   process (station.viz.recorder): the run's loop hands records over and goes on, the recorder builds the messages
   on another core. The target is on the run's speed: cost of a pair, 1 - (mcap's real-time factor / none's),
   the median of the pairs at most 10 %. Shown beside it: the run process's CPU time per simulated second over the
   loop (the station's cycles, the world, the firmware library, and with run.mcap what the loop hands over; it
   varies less than wall speed on a shared machine) and its increase, the loop's own jobs, the recorder's CPU
   per simulated second (its start included) and the bytes it was handed.
2. The station as users run it: ``python -m station --log DIR`` against ``hil serve`` on the wall clock, in
   rounds of three configurations (their order rotated from round to round): ``--no-mcap`` (the .tlog alone),
   the .mcap beside the .tlog, and the .mcap with ``--foxglove 127.0.0.1:0`` and ``--console 127.0.0.1:0`` (a
   Foxglove client subscribed to every channel and a console client connected, both in this process). Figure: the
   station process's CPU time per cycle over a window of its steady state, every thread of the process counted
   (the hand-over to its recorder process, the console's thread); cost: against the .tlog alone of the same round
   (target: at most 20 %). The recorder's own CPU per cycle (it writes the .mcap and runs the Foxglove server) is
   shown beside it.

Not counted: the clients' own work (in this process), the operating system's for files and sockets outside the
station's threads, the firmware processes' CPU (host firmware polls for its next step: its CPU time is not its
work). The seed is the scenario's; nothing here is a pass/fail test (the exit status is 0 either way).
"""

from __future__ import annotations

import argparse
import math
import os
import queue
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hil.run.scenario import load_scenario
from hil.run.sim import RunOptions, Simulation
from hil.run.viz import attach
from station.constants import STATION_RATE_HZ
from station.runtime import RuntimeStatus
from station.validation import positive_float, positive_int
from station.viz.console_probe import ConsoleProbe
from station.viz.foxglove_probe import FoxgloveProbe

KINDS = ("none", "mcap")
PUBLISH_TARGET = 0.20
SPEED_TARGET = 0.90


class _Timed:
    """Wraps a callable and adds up the wall time of its calls."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn = fn
        self.calls = 0
        self.total_s = 0.0

    def __call__(self, *args: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self.fn(*args)
        finally:
            self.total_s += time.perf_counter() - t0
            self.calls += 1


def _children_cpu_ns(pid: int) -> int:
    """CPU time of the child processes of ``pid`` so far (the station's recorder), every thread, in ns."""
    total = 0
    try:
        children = (Path(f"/proc/{pid}/task/{pid}/children")).read_text().split()
    except OSError:
        return 0
    for child in children:
        total += sum(_cpu_ns(int(child)).values())
    return total


def _cpu_ns(pid: int) -> dict[str, int]:
    """CPU time of the threads of process pid so far, in ns, by thread id and name (Linux: /proc/PID/task)."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out[f"{task.name} {(task / 'comm').read_text().strip()}"] = int((task / "schedstat").read_text().split()[0])
        except (OSError, ValueError, IndexError):
            continue  # a thread that ended meanwhile
    return out


class _Lines:
    """The output lines of a process started here, read by a thread of their own (so a wait is bounded in time)."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.seen: list[str] = []
        self._queue: queue.SimpleQueue[str | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._read, args=(proc,), name="lines", daemon=True)
        self._thread.start()

    def _read(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            self._queue.put(line)
        self._queue.put(None)

    def wait_for(self, marker: str, timeout_s: float) -> str:
        """The next line containing marker; RuntimeError (with the last lines) after timeout_s or at the end."""
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                line = self._queue.get(timeout=remaining)
            except queue.Empty:
                break
            if line is None:
                break
            self.seen.append(line)
            if marker in line:
                return line
        raise RuntimeError(f"no line with {marker!r} within {timeout_s:g} s: {''.join(self.seen[-20:])}")


def _end(proc: subprocess.Popen[str]) -> None:
    """End a process started here, by its PID (SIGTERM, then SIGKILL after 20 s)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10.0)


STATION_CONFIGS = {  # python -m station's options in each configuration of part 2, and whether clients connect
    "tlog": (["--no-mcap"], False),
    "mcap": ([], False),
    "live": (["--foxglove", "127.0.0.1:0", "--console", "127.0.0.1:0"], True),
}


def _station_cpu(command: list[str], config: str, seconds: float, out: Path) -> dict[str, float]:
    """Start ``python -m station`` (command: its arguments from hil serve) with --log and a configuration of
    STATION_CONFIGS (live: with a Foxglove client subscribed and a console client connected), and measure its CPU
    time per cycle over ``seconds`` of the running mission, every thread of the process counted."""
    options, clients = STATION_CONFIGS[config]
    proc = subprocess.Popen([sys.executable, "-m", "station", *command, "--quiet", "--duration", str(seconds + 60),
                             "--log", str(out), *options], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, bufsize=1)
    lines = _Lines(proc)
    probe = client = None
    try:
        if clients:
            fox = lines.wait_for("Foxglove: open a connection to ", 60.0).split("connection to ")[1].split()[0]
            console = lines.wait_for("console: http://", 60.0).split("console: ")[1].split("#")[0]
            probe = FoxgloveProbe(fox).start()
            client = ConsoleProbe(console.replace("http://", "ws://") + "ws").start()
        lines.wait_for("mission started", 60.0)
        time.sleep(3.0)  # past the start: the steady state
        c0, k0, t0 = _cpu_ns(proc.pid), _children_cpu_ns(proc.pid), time.monotonic()
        time.sleep(seconds)
        c1, k1, t1 = _cpu_ns(proc.pid), _children_cpu_ns(proc.pid), time.monotonic()
    finally:
        for c in (client, probe):
            if c is not None:
                c.stop()
        _end(proc)
    cycles = (t1 - t0) * STATION_RATE_HZ
    threads = {name: (c1[name] - c0.get(name, 0)) / 1e3 / cycles for name in c1}
    if os.environ.get("BENCH_VIZ_THREADS"):
        print("    " + ", ".join(f"{k}: {v:.0f}" for k, v in sorted(threads.items(), key=lambda kv: -kv[1])))
    return {"cpu_us": sum(threads.values()), "recorder_us": (k1 - k0) / 1e3 / cycles,
            "foxglove": float(sum(probe.counts.values())) if probe else 0.0,
            "console": float(len(client.states)) if client else 0.0}


def _station_runs(scenario: str, seconds: float, runs: int, tmp: Path) -> dict[str, list[dict[str, float]]]:
    """hil serve in real time and, in rounds (the configurations' order rotated from round to round, so each is
    first, second and last alike), the station's configurations."""
    serve = subprocess.Popen([sys.executable, "-m", "hil", "serve", scenario, "--duration", "100000",
                              "--workdir", str(tmp / "serve")], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, bufsize=1)
    out: dict[str, list[dict[str, float]]] = {config: [] for config in STATION_CONFIGS}
    names = list(STATION_CONFIGS)
    try:
        line = _Lines(serve).wait_for("start the station with: python -m station", 60.0)
        command = line.split("python -m station", 1)[1].split()
        for k in range(runs):
            for config in names[k % len(names):] + names[:k % len(names)]:
                r = _station_cpu(command, config, seconds, tmp / f"station-{k}-{config}")
                out[config].append(r)
                print(f"  station round {k + 1}, {config}: {r['cpu_us']:.0f} us CPU per cycle", flush=True)
    finally:
        _end(serve)
    return out


class _LoopCpu:
    """A run observer (the last one) timing the loop: the process's CPU time from on_start to the end of on_end
    (the observers before it included: the last jobs of run.mcap run in its on_end), and the station's cycle()."""

    def __init__(self) -> None:
        self.cycle: _Timed | None = None
        self.cpu_s = math.nan
        self._cpu0 = 0.0

    def on_start(self, sim: Simulation) -> None:
        assert sim.runtime is not None
        self.cycle = _Timed(sim.runtime.cycle)
        sim.runtime.cycle = self.cycle  # type: ignore[method-assign]
        self._cpu0 = time.process_time()

    def on_tick(self, sim: Simulation, k: int) -> None:
        pass

    def on_station(self, sim: Simulation, status: RuntimeStatus) -> None:
        pass

    def on_end(self, sim: Simulation) -> None:
        self.cpu_s = time.process_time() - self._cpu0


def _run(scenario: str, seconds: float, kind: str, out: Path) -> dict[str, float]:
    """One run of ``kind`` (see the module docstring); its figures (CPU in ms per simulated second)."""
    sc = load_scenario(scenario)
    sim = Simulation(sc, RunOptions(seed=sc.seed, out_dir=out, duration_s=seconds, step_timeout_s=60.0))
    viz = attach(sim, mcap_path=out / "run.mcap", log=lambda text: None) if kind == "mcap" else None
    timing = _LoopCpu()
    sim.observers.append(timing)
    try:
        report = sim.run()
    finally:
        if viz is not None:
            viz.close()
    assert timing.cycle is not None
    cycles = max(timing.cycle.calls, 1)
    simulated_s = report["sim_time_s"]
    figures = {"rtf": report["real_time_factor"], "cycle_us": timing.cycle.total_s / cycles * 1e6,
               "cpu_ms": timing.cpu_s / simulated_s * 1e3}
    if viz is not None:
        figures["jobs_ms"] = viz.sink.worker.job_cpu_s / simulated_s * 1e3
        figures["observers_share"] = sim.wall_breakdown_s["observers"] / report["wall_time_s"]
        summary = getattr(viz.sink, "summary", {})
        figures["recorder_ms"] = summary.get("cpu_s", math.nan) / simulated_s * 1e3
        figures["handed_kb"] = getattr(viz.sink, "sent_bytes", 0) / simulated_s / 1e3
        if (problem := viz.sink.problem()) is not None:
            raise RuntimeError(f"publishing failed: {problem}")
    return figures


def _verdict(costs: list[float], target: float) -> str:
    """met / NOT MET by the median of the pairs' costs, with how many pairs were within the target."""
    within = sum(c <= target for c in costs)
    word = "met" if statistics.median(costs) <= target else "NOT MET"
    return f"{word} (median against <= {target:.0%}; {within} of {len(costs)} pairs within it)"


def _spread(values: list[float], unit: str = "", scale: float = 1.0, digits: int = 1) -> str:
    lo, mid, hi = min(values) * scale, statistics.median(values) * scale, max(values) * scale
    return f"{mid:.{digits}f}{unit} (min {lo:.{digits}f}, max {hi:.{digits}f})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.run.bench_viz", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="fig6_escort")
    parser.add_argument("--seconds", type=positive_float, default=300.0, help="simulated seconds per run (default 300)")
    parser.add_argument("--runs", type=positive_int, default=8, help="pairs of lockstep runs (default 8)")
    parser.add_argument("--station-seconds", type=positive_float, default=15.0,
                        help="seconds of the station's steady state measured per run (default 15)")
    parser.add_argument("--station-runs", type=positive_int, default=4,
                        help="rounds of the station's three configurations (default 4)")
    args = parser.parse_args(argv)
    runs: dict[str, list[dict[str, float]]] = {k: [] for k in KINDS}
    with tempfile.TemporaryDirectory(prefix="hil-bench-viz-") as tmp:
        for k in range(args.runs):
            # none and mcap next to each other, in turn first (ABBA): a drift of the machine's speed falls on both.
            for kind in ("none", "mcap") if k % 2 == 0 else ("mcap", "none"):
                runs[kind].append(_run(args.scenario, args.seconds, kind, Path(tmp) / f"{k}-{kind}"))
                r = runs[kind][-1]
                print(f"  pair {k + 1} {kind}: {r['rtf']:.1f}x, {r['cpu_ms']:.1f} ms CPU per simulated s", flush=True)
        station = _station_runs(args.scenario, args.station_seconds, args.station_runs, Path(tmp))
    _report_hil(args, runs)
    _report_station(args, station)
    return 0


def _report_hil(args: argparse.Namespace, runs: dict[str, list[dict[str, float]]]) -> None:
    cpu = {kind: [r["cpu_ms"] for r in runs[kind]] for kind in KINDS}
    cpu_costs = [m / n - 1.0 for m, n in zip(cpu["mcap"], cpu["none"], strict=True)]
    jobs = [r["jobs_ms"] for r in runs["mcap"]]
    rtf = {kind: [r["rtf"] for r in runs[kind]] for kind in KINDS}
    costs = [1.0 - m / n for m, n in zip(rtf["mcap"], rtf["none"], strict=True)]
    print(f"hil run {args.scenario}, {args.seconds:g} s simulated, {args.runs} pairs (ABBA), median (min, max):")
    for kind in KINDS:
        print(f"  {kind:5s} {_spread(rtf[kind], 'x')} real time, the run process's CPU "
              f"{_spread(cpu[kind], ' ms', digits=2)} per simulated second")
    print(f"  the run process's CPU, mcap / none - 1 pair by pair: {_spread(cpu_costs, ' %', 100.0)}; the loop's "
          f"jobs {_spread(jobs, ' ms', digits=2)} per simulated second; station cycle in the loop "
          f"{_spread([r['cycle_us'] for r in runs['none']], ' us')}")
    print(f"  the recorder: {_spread([r['recorder_ms'] for r in runs['mcap']], ' ms', digits=2)} of CPU per simulated "
          f"second (its start included), handed {_spread([r['handed_kb'] for r in runs['mcap']], ' kB')} a "
          f"simulated second")
    print(f"  COST of run.mcap, the run's speed, 1 - mcap / none pair by pair: {_spread(costs, ' %', 100.0)}: "
          f"target {_verdict(costs, 1.0 - SPEED_TARGET)}")


def _report_station(args: argparse.Namespace, station: dict[str, list[dict[str, float]]]) -> None:
    base = [r["cpu_us"] for r in station["tlog"]]
    print(f"python -m station --log against hil serve {args.scenario} on the wall clock, {args.station_seconds:g} s "
          f"of each run, {args.station_runs} rounds, the station process's CPU per cycle (every thread):")
    print(f"  --no-mcap (the .tlog alone) {_spread(base, ' us')}")
    for config, what in (("mcap", "the .mcap beside it"), ("live", "the .mcap, --foxglove and --console with a "
                                                                   "Foxglove client and a console client")):
        cpu = [r["cpu_us"] for r in station[config]]
        costs = [(c - b) / b for c, b in zip(cpu, base, strict=True)]
        print(f"  {what}: {_spread(cpu, ' us')}; its recorder process (the file, the Foxglove server) "
              f"{_spread([r['recorder_us'] for r in station[config]], ' us')} per cycle beside it")
        print(f"  COST of {config}, against the .tlog alone round by round: {_spread(costs, ' %', 100.0)}: target "
              f"{_verdict(costs, PUBLISH_TARGET)}")
    live = station["live"]
    print(f"  (the clients received {_spread([r['foxglove'] for r in live], '', 1.0, 0)} Foxglove messages and "
          f"{_spread([r['console'] for r in live], '', 1.0, 0)} console states a run)")


if __name__ == "__main__":
    raise SystemExit(main())
