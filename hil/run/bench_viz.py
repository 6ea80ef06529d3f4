"""Benchmark: what the visualization costs, in lockstep HIL runs of the real firmware with the station in the loop.

``python -m hil.run.bench_viz [--scenario fig6_escort] [--seconds 60] [--runs 5]`` repeats, in turn, a run without
any sink ("none"), a run writing DIR/run.mcap as ``hil run`` does ("mcap"), and a run with the station's own
configuration ("station": ``python -m station --log DIR --foxglove ... --console ...``, the StationOperator with a
publishing thread, a subscribed Foxglove client and a connected console client), and prints min / median / max of:

- each kind's real-time factor, and the ratio mcap / none of the runs next to each other (target: at least 90 %);
- the station's cycle (StationRuntime.cycle() in the "none" runs) and what publishing adds to it: in the "mcap"
  runs the time its jobs take in the loop, per station cycle; in the "station" runs the operator's call after each
  cycle (StationOperator.on_cycle: the hand-over) plus the CPU time of the publishing thread and of the console's
  thread, per cycle (target: at most 20 % of the cycle). A lockstep loop never sleeps, so those threads wait for
  the interpreter lock more than a station's on the wall clock, whose loop sleeps between cycles: pessimistic;
- in the "mcap" runs, the loop's time spent publishing (the observer calls and the jobs they run) against the
  loop's wall time.

Not counted: the Foxglove SDK's own threads (the live server's sending; the MCAP file is written in the publishing
thread), the clients' threads, the operating system's work for the file and the sockets. The seed is the scenario's;
nothing here is a pass/fail check.
"""

from __future__ import annotations

import argparse
import asyncio
import resource
import statistics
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
from station.runtime import RuntimeStatus
from station.validation import positive_float, positive_int
from station.viz.console import new_token
from station.viz.foxglove_probe import FoxgloveProbe
from station.viz.operator import StationOperator
from station.viz.sinks import VizSink

KINDS = ("none", "mcap", "station")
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


class _Station:
    """A run observer that is the station CLI with --log, --foxglove and --console (station.viz.StationOperator
    on a publishing thread), with a subscribed Foxglove client and a console client; its per-cycle call timed."""

    def __init__(self, out: Path) -> None:
        self.sink = VizSink(threaded=True)
        self.sink.open_mcap(out / "station.mcap")
        self.sink.serve("127.0.0.1", 0)
        self.probe = FoxgloveProbe(f"ws://127.0.0.1:{self.sink.port}").start()
        self.operator: StationOperator | None = None
        self.client: _ConsoleClient | None = None
        self.on_cycle: _Timed | None = None

    def on_start(self, sim: Simulation) -> None:
        runtime = sim.runtime
        assert runtime is not None
        self.operator = StationOperator(runtime, new_runtime=lambda mission: runtime, missions={
            runtime.mission.name: runtime.mission}, sink=self.sink, log=lambda text: None)
        console = self.operator.start_console("127.0.0.1", 0, new_token())
        self.client = _ConsoleClient(f"ws://127.0.0.1:{console.port}/ws").start()
        self.on_cycle = _Timed(self.operator.on_cycle)

    def on_tick(self, sim: Simulation, k: int) -> None:
        pass

    def on_station(self, sim: Simulation, status: RuntimeStatus) -> None:
        assert self.on_cycle is not None
        self.on_cycle(status)

    def on_end(self, sim: Simulation) -> None:
        pass

    def close(self) -> dict[str, float]:
        """Stop everything; the threads' CPU seconds (the publishing thread, the console's) and what the clients
        received."""
        if self.client is not None:
            self.client.stop()
        self.probe.stop()
        console_cpu = 0.0
        if self.operator is not None:
            console = self.operator.console
            self.operator.close()  # the console's thread ends, then the sink's
            console_cpu = console.cpu_s if console is not None else 0.0
        self.sink.close()
        return {"worker_cpu_s": self.sink.worker.cpu_s, "console_cpu_s": console_cpu,
                "foxglove_messages": float(sum(self.probe.counts.values())),
                "console_states": float(self.client.states if self.client is not None else 0)}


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
    station = _Station(out) if kind == "station" else None
    if station is not None:
        sim.observers.append(station)
    timing = _TimeCycle()
    sim.observers.append(timing)
    threads: dict[str, float] = {}
    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    try:
        report = sim.run()
    finally:
        if viz is not None:
            viz.close()
        if station is not None:
            threads = station.close()
    assert timing.cycle is not None
    cycles = max(timing.cycle.calls, 1)
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    figures = {"rtf": report["real_time_factor"], "cycle_us": timing.cycle.total_s / cycles * 1e6,
               "cpu_s": cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime}
    if viz is not None:
        figures["publish_us"] = viz.sink.worker.busy_s / cycles * 1e6
        figures["observers_share"] = sum(h.total_s for h in hooks) / report["wall_time_s"]
    if station is not None and station.on_cycle is not None:
        figures["handover_us"] = station.on_cycle.total_s / cycles * 1e6
        figures["thread_cpu_us"] = (threads["worker_cpu_s"] + threads["console_cpu_s"]) / cycles * 1e6
        figures["console_cpu_us"] = threads["console_cpu_s"] / cycles * 1e6
        figures["foxglove_messages"] = threads["foxglove_messages"]
        figures["console_states"] = threads["console_states"]
    return figures


def _spread(values: list[float], unit: str = "", scale: float = 1.0, digits: int = 1) -> str:
    lo, mid, hi = min(values) * scale, statistics.median(values) * scale, max(values) * scale
    return f"{mid:.{digits}f}{unit} (min {lo:.{digits}f}, max {hi:.{digits}f})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.run.bench_viz", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="fig6_escort")
    parser.add_argument("--seconds", type=positive_float, default=60.0, help="simulated seconds per run (default 60)")
    parser.add_argument("--runs", type=positive_int, default=5, help="runs of each kind, in turn (default 5)")
    args = parser.parse_args(argv)
    runs: dict[str, list[dict[str, float]]] = {k: [] for k in KINDS}
    with tempfile.TemporaryDirectory(prefix="hil-bench-viz-") as tmp:
        for k in range(args.runs):
            # none and mcap next to each other, in turn first (ABBA), so that a drift of the machine's speed
            # falls on both alike; then the station's configuration.
            for kind in (("none", "mcap") if k % 2 == 0 else ("mcap", "none")) + ("station",):
                runs[kind].append(_run(args.scenario, args.seconds, kind, Path(tmp) / f"{k}-{kind}"))
                r = runs[kind][-1]
                print(f"  run {k + 1} {kind}: {r['rtf']:.1f}x, {r['cpu_s']:.2f} s CPU", flush=True)
    rtf = {kind: [r["rtf"] for r in runs[kind]] for kind in KINDS}
    ratios = [m / n for m, n in zip(rtf["mcap"], rtf["none"], strict=True)]
    cycle = [r["cycle_us"] for r in runs["none"]]
    inline = [r["publish_us"] / c for r, c in zip(runs["mcap"], cycle, strict=True)]
    threaded = [(r["handover_us"] + r["thread_cpu_us"]) / c for r, c in zip(runs["station"], cycle, strict=True)]
    print(f"hil run {args.scenario}, {args.seconds:g} s simulated, {args.runs} runs of each kind in turn, "
          "median (min, max):")
    for kind in KINDS:
        print(f"  {kind:8s} {_spread(rtf[kind], 'x')} real time")
    print(f"  mcap / none, run by run: {_spread(ratios, ' %', 100.0, 0)} (target >= {SPEED_TARGET:.0%}); "
          f"median against median {statistics.median(rtf['mcap']) / statistics.median(rtf['none']):.0%}")
    cpu = {kind: [r["cpu_s"] for r in runs[kind]] for kind in KINDS}
    print(f"  the HIL process's CPU time (its threads, setup and end included): "
          f"none {_spread(cpu['none'], ' s', 1.0, 2)}, mcap {_spread(cpu['mcap'], ' s', 1.0, 2)}, "
          f"station {_spread(cpu['station'], ' s', 1.0, 2)}")
    print(f"  the loop's time publishing (mcap runs): "
          f"{_spread([r['observers_share'] for r in runs['mcap']], ' %', 100.0)} of its wall time")
    print(f"station cycle (3 robots, in the HIL): {_spread(cycle, ' us')}")
    print(f"  run.mcap, built in the loop: {_spread([r['publish_us'] for r in runs['mcap']], ' us')} per cycle = "
          f"{_spread(inline, ' %', 100.0, 0)} (the station's and the ground truth's messages)")
    st = runs["station"]
    print(f"  the station CLI's --log, --foxglove and --console (a publishing thread, the console's thread): "
          f"on_cycle {_spread([r['handover_us'] for r in st], ' us')} + the threads' CPU "
          f"{_spread([r['thread_cpu_us'] for r in st], ' us')} (the console's "
          f"{_spread([r['console_cpu_us'] for r in st], ' us')}) per cycle = {_spread(threaded, ' %', 100.0, 0)} "
          f"(target <= {PUBLISH_TARGET:.0%}); the clients received "
          f"{statistics.median(r['foxglove_messages'] for r in st):.0f} Foxglove messages and "
          f"{statistics.median(r['console_states'] for r in st):.0f} console states per run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
