"""Benchmark: what the visualization costs a HIL run of the real firmware and the station's cycle.

``python -m hil.run.bench_viz [--scenario fig6_escort] [--seconds 60] [--runs 6] [--station-seconds 15]
[--station-runs 2]`` measures, printing min / median / max of each figure:

1. Lockstep runs (``hil run``) in turn, without any sink ("none") and writing DIR/run.mcap ("mcap"), ABBA so that a
   drift of the machine's speed falls on both: each kind's real-time factor, the ratio mcap / none pair by pair
   (target: at least 90 %), the HIL process's CPU time, the loop's wall time spent in the observer's calls (the
   jobs they run included), the station cycle's time in the loop and the run.mcap jobs per cycle.
2. The station as users run it: ``python -m station --log DIR`` against ``hil serve`` on the wall clock, in turn
   with ``--no-mcap`` (the .tlog alone: the cycle), with the .mcap beside the .tlog, and with the .mcap,
   ``--foxglove 127.0.0.1:0`` and ``--console 127.0.0.1:0`` (a Foxglove client subscribed to every channel and a
   console client connected, both in this process): the station process's CPU time per cycle over a window of its
   steady state, every thread of the process counted (the publishing thread, the console's, the Foxglove SDK's);
   publishing's cost is the difference against the .tlog alone (target: at most 20 %).

Not counted: the clients' own work (in this process), the operating system's for files and sockets outside the
station's threads. The seed is the scenario's; nothing here is a pass/fail check.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import queue
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import aiohttp

from hil.run.scenario import load_scenario
from hil.run.sim import RunOptions, Simulation
from hil.run.viz import attach
from station.constants import STATION_RATE_HZ
from station.runtime import RuntimeStatus
from station.validation import positive_float, positive_int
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


class _ConsoleClient:
    """A browser's part, without the browser: one WebSocket to the console, reading every state it pushes."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.states = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), name="console-client", daemon=True)

    async def _main(self) -> None:
        async with aiohttp.ClientSession() as session, session.ws_connect(self.url) as ws:
            while not self._stop.is_set():
                try:
                    msg = await ws.receive(timeout=0.5)
                except TimeoutError:
                    continue
                if msg.type != aiohttp.WSMsgType.TEXT:
                    return
                self.states += msg.data.startswith('{"type":"state"')

    def start(self) -> _ConsoleClient:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(10.0)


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
            client = _ConsoleClient(console.replace("http://", "ws://") + "ws").start()
        lines.wait_for("mission started", 60.0)
        time.sleep(3.0)  # past the start: the steady state
        c0, t0 = _cpu_ns(proc.pid), time.monotonic()
        time.sleep(seconds)
        c1, t1 = _cpu_ns(proc.pid), time.monotonic()
    finally:
        for c in (client, probe):
            if c is not None:
                c.stop()
        _end(proc)
    cycles = (t1 - t0) * STATION_RATE_HZ
    threads = {name: (c1[name] - c0.get(name, 0)) / 1e3 / cycles for name in c1}
    if os.environ.get("BENCH_VIZ_THREADS"):
        print("    " + ", ".join(f"{k}: {v:.0f}" for k, v in sorted(threads.items(), key=lambda kv: -kv[1])))
    return {"cpu_us": sum(threads.values()), "foxglove": float(sum(probe.counts.values())) if probe else 0.0,
            "console": float(client.states) if client else 0.0}


def _station_runs(scenario: str, seconds: float, runs: int, tmp: Path) -> dict[str, list[dict[str, float]]]:
    """hil serve in real time and, in turn (the order reversed every other round), the station's configurations."""
    serve = subprocess.Popen([sys.executable, "-m", "hil", "serve", scenario, "--duration", "100000",
                              "--workdir", str(tmp / "serve")], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, bufsize=1)
    out: dict[str, list[dict[str, float]]] = {config: [] for config in STATION_CONFIGS}
    try:
        line = _Lines(serve).wait_for("start the station with: python -m station", 60.0)
        command = line.split("python -m station", 1)[1].split()
        for k in range(runs):
            for config in list(STATION_CONFIGS)[::1 if k % 2 == 0 else -1]:
                r = _station_cpu(command, config, seconds, tmp / f"station-{k}-{config}")
                out[config].append(r)
                print(f"  station --log, {config}: {r['cpu_us']:.0f} us CPU per cycle", flush=True)
    finally:
        _end(serve)
    return out


class _TimeCycle:
    """A run observer that times the in-process station's cycle()."""

    def __init__(self) -> None:
        self.cycle: _Timed | None = None

    def on_start(self, sim: Simulation) -> None:
        assert sim.runtime is not None
        self.cycle = _Timed(sim.runtime.cycle)
        sim.runtime.cycle = self.cycle  # type: ignore[method-assign]

    def on_tick(self, sim: Simulation, k: int) -> None:
        pass

    def on_station(self, sim: Simulation, status: RuntimeStatus) -> None:
        pass

    def on_end(self, sim: Simulation) -> None:
        pass


def _run(scenario: str, seconds: float, kind: str, out: Path) -> dict[str, float]:
    """One run of ``kind`` (see the module docstring); its figures."""
    sc = load_scenario(scenario)
    sim = Simulation(sc, RunOptions(seed=sc.seed, out_dir=out, duration_s=seconds, step_timeout_s=60.0))
    viz = attach(sim, mcap_path=out / "run.mcap", log=lambda text: None) if kind == "mcap" else None
    hooks: list[_Timed] = []
    if viz is not None:  # the observer's two calls in the loop (the jobs run inside on_tick)
        viz.on_tick, viz.on_station = (_Timed(viz.on_tick), _Timed(viz.on_station))  # type: ignore[method-assign]
        hooks = [viz.on_tick, viz.on_station]  # type: ignore[list-item]
    timing = _TimeCycle()
    sim.observers.append(timing)
    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    try:
        report = sim.run()
    finally:
        if viz is not None:
            viz.close()
    assert timing.cycle is not None
    cycles = max(timing.cycle.calls, 1)
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    figures = {"rtf": report["real_time_factor"], "cycle_us": timing.cycle.total_s / cycles * 1e6,
               "cpu_s": cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime}
    if viz is not None:
        figures["publish_us"] = viz.sink.worker.busy_s / cycles * 1e6
        figures["observers_share"] = sum(h.total_s for h in hooks) / report["wall_time_s"]
    return figures


def _spread(values: list[float], unit: str = "", scale: float = 1.0, digits: int = 1) -> str:
    lo, mid, hi = min(values) * scale, statistics.median(values) * scale, max(values) * scale
    return f"{mid:.{digits}f}{unit} (min {lo:.{digits}f}, max {hi:.{digits}f})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.run.bench_viz", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="fig6_escort")
    parser.add_argument("--seconds", type=positive_float, default=60.0, help="simulated seconds per run (default 60)")
    parser.add_argument("--runs", type=positive_int, default=6, help="runs of each kind, in turn (default 6)")
    parser.add_argument("--station-seconds", type=positive_float, default=15.0,
                        help="seconds of the station's steady state measured per run (default 15)")
    parser.add_argument("--station-runs", type=positive_int, default=2,
                        help="station runs without and with the options, in turn (default 2)")
    args = parser.parse_args(argv)
    runs: dict[str, list[dict[str, float]]] = {k: [] for k in KINDS}
    with tempfile.TemporaryDirectory(prefix="hil-bench-viz-") as tmp:
        for k in range(args.runs):
            # none and mcap next to each other, in turn first (ABBA): a drift of the machine's speed falls on both.
            for kind in ("none", "mcap") if k % 2 == 0 else ("mcap", "none"):
                runs[kind].append(_run(args.scenario, args.seconds, kind, Path(tmp) / f"{k}-{kind}"))
                r = runs[kind][-1]
                print(f"  run {k + 1} {kind}: {r['rtf']:.1f}x, {r['cpu_s']:.2f} s CPU", flush=True)
        station = _station_runs(args.scenario, args.station_seconds, args.station_runs, Path(tmp))
    rtf = {kind: [r["rtf"] for r in runs[kind]] for kind in KINDS}
    ratios = [m / n for m, n in zip(rtf["mcap"], rtf["none"], strict=True)]
    cycle = [r["cycle_us"] for r in runs["none"]]
    inline = [r["publish_us"] / c for r, c in zip(runs["mcap"], cycle, strict=True)]
    cpu = {kind: [r["cpu_s"] for r in runs[kind]] for kind in KINDS}
    print(f"hil run {args.scenario}, {args.seconds:g} s simulated, {args.runs} runs of each kind in turn (ABBA), "
          "median (min, max):")
    for kind in KINDS:
        print(f"  {kind:5s} {_spread(rtf[kind], 'x')} real time, the HIL process's CPU "
              f"{_spread(cpu[kind], ' s', 1, 2)}")
    print(f"  mcap / none, pair by pair: {_spread(ratios, ' %', 100.0, 0)} (target >= {SPEED_TARGET:.0%}); "
          f"median against median {statistics.median(rtf['mcap']) / statistics.median(rtf['none']):.0%}")
    print(f"  the loop's time publishing (mcap runs): "
          f"{_spread([r['observers_share'] for r in runs['mcap']], ' %', 100.0)} of its wall time")
    print(f"  station cycle in the loop: {_spread(cycle, ' us')}; run.mcap's jobs "
          f"{_spread([r['publish_us'] for r in runs['mcap']], ' us')} per cycle = {_spread(inline, ' %', 100.0, 0)} "
          "(both views' messages, built in the loop)")
    base = [r["cpu_us"] for r in station["tlog"]]
    print(f"python -m station --log against hil serve {args.scenario} on the wall clock, {args.station_seconds:g} s of "
          f"each of {args.station_runs} runs in turn, the station process's CPU per cycle (every thread):")
    print(f"  --no-mcap (the .tlog alone) {_spread(base, ' us')}")
    for config, what in (("mcap", "the .mcap beside it"), ("live", "the .mcap, --foxglove and --console with a "
                                                                   "Foxglove client and a console client")):
        cpu = [r["cpu_us"] for r in station[config]]
        cost = [(c - b) / b for c, b in zip(cpu, base, strict=True)]
        print(f"  {what}: {_spread(cpu, ' us')}, publishing {_spread(cost, ' %', 100.0, 0)} of the cycle "
              f"(target <= {PUBLISH_TARGET:.0%})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
