"""Benchmark: what the visualization costs, in lockstep HIL runs of the real firmware with the station in the loop.

``python -m hil.run.bench_viz [--scenario fig6_escort] [--seconds 60] [--runs 3]`` alternates runs without any sink
and runs with DIR/run.mcap and the live Foxglove server with a subscribed client (station.viz.foxglove_probe, so
every channel is really encoded and sent), and prints:

- the station's cycle: median time of StationRuntime.cycle() (the runs without sinks) and of StationView.publish()
  (the runs with them: the hand-over to the publishing thread), and their ratio (target: publishing at most 20 % of
  a cycle); and the publishing thread's own work per station cycle (the station's and the ground truth's messages);
- the runs' real-time factors, median of each kind, and their ratio (target: with the sinks at least 90 % of the
  speed without).

The seed is the scenario's; nothing here is a pass/fail check.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hil.run.scenario import load_scenario
from hil.run.sim import RunOptions, Simulation
from hil.run.viz import attach
from station.viz.foxglove_probe import FoxgloveProbe

PUBLISH_TARGET = 0.20
SPEED_TARGET = 0.90


class _Timer:
    """Wraps a callable and keeps the wall time of each call in microseconds."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn = fn
        self.samples_us: list[float] = []

    def __call__(self, *args: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self.fn(*args)
        finally:
            self.samples_us.append((time.perf_counter() - t0) * 1e6)


class _TimeStation:
    """A run observer (after HilViz) that times the runtime's cycle() and the station view's publish()."""

    def __init__(self) -> None:
        self.cycle: _Timer | None = None
        self.publish: _Timer | None = None

    def on_start(self, sim: Simulation) -> None:
        assert sim.runtime is not None
        self.cycle = _Timer(sim.runtime.cycle)
        sim.runtime.cycle = self.cycle  # type: ignore[method-assign]
        for observer in sim.observers:
            view = getattr(observer, "station_view", None)
            if view is not None:
                self.publish = _Timer(view.publish)
                view.publish = self.publish  # type: ignore[method-assign]

    def on_tick(self, sim: Simulation, k: int) -> None:
        pass

    def on_station(self, sim: Simulation, status: Any) -> None:
        pass

    def on_end(self, sim: Simulation) -> None:
        pass


def _run(scenario: str, seconds: float, kind: str, out: Path) -> tuple[float, _TimeStation, dict[str, int], float]:
    """kind: none; mcap (as hil run: run.mcap, built in the loop's thread); live (as the station: run.mcap and the
    Foxglove server with a subscribed client, built in the publishing thread)."""
    sc = load_scenario(scenario)
    sim = Simulation(sc, RunOptions(seed=sc.seed, out_dir=out, duration_s=seconds, step_timeout_s=60.0))
    viz = None
    if kind != "none":
        viz = attach(sim, mcap_path=out / "run.mcap", foxglove=("127.0.0.1", 0) if kind == "live" else None,
                     log=lambda text: None)
    probe = None
    if viz is not None and kind == "live":
        probe = FoxgloveProbe(f"ws://127.0.0.1:{viz.sink.port}").start()
    timing = _TimeStation()
    sim.observers.append(timing)
    busy_s = 0.0
    try:
        report = sim.run()
    finally:
        if probe is not None:
            time.sleep(0.2)
            probe.stop()
        if viz is not None:
            viz.close()
            busy_s = viz.sink.worker.busy_s
    return report["real_time_factor"], timing, dict(probe.counts) if probe is not None else {}, busy_s


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.run.bench_viz", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="fig6_escort")
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run (default 60)")
    parser.add_argument("--runs", type=int, default=3, help="runs of each kind, alternated (default 3)")
    args = parser.parse_args(argv)
    if not args.seconds > 0 or args.runs < 1:
        parser.error("--seconds must be > 0 and --runs >= 1")
    kinds = ("none", "mcap", "live")
    rtf: dict[str, list[float]] = {k: [] for k in kinds}
    cycle_us: list[float] = []
    publish_us: dict[str, list[float]] = {"mcap": [], "live": []}
    received: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="hil-bench-viz-") as tmp:
        for k in range(args.runs):
            for kind in kinds:
                factor, timing, counts, _ = _run(args.scenario, args.seconds, kind, Path(tmp) / f"{k}-{kind}")
                rtf[kind].append(factor)
                if kind == "none" and timing.cycle is not None:
                    cycle_us += timing.cycle.samples_us
                elif timing.publish is not None:
                    publish_us[kind] += timing.publish.samples_us
                if kind == "live":
                    received = counts
    cycle = statistics.fmean(cycle_us)
    handover, inline = statistics.fmean(publish_us["live"]), statistics.fmean(publish_us["mcap"])
    print(f"station cycle ({args.scenario}, 3 robots, in the HIL): cycle() mean {cycle:.1f} us "
          f"(median {statistics.median(cycle_us):.1f}); publishing to MCAP and a live Foxglove client (the station's "
          f"configuration, a publishing thread) costs the cycle {handover:.1f} us = {handover / cycle:.0%} "
          f"(target <= {PUBLISH_TARGET:.0%}); built in the cycle's own thread (hil run's MCAP) {inline:.1f} us = "
          f"{inline / cycle:.0%}")
    med = {k: statistics.median(v) for k, v in rtf.items()}
    runs = {k: ", ".join(f"{v:.1f}" for v in rtf[k]) for k in kinds}
    print(f"hil run {args.scenario}, {args.seconds:g} s, {args.runs} alternated runs of each: {med['none']:.1f}x real "
          f"time without sinks ({runs['none']}), {med['mcap']:.1f}x writing run.mcap ({runs['mcap']}): "
          f"{med['mcap'] / med['none']:.0%} of the speed (target >= {SPEED_TARGET:.0%}); {med['live']:.1f}x with "
          f"run.mcap and a live Foxglove client ({runs['live']})")
    print(f"  the live client received {sum(received.values())} messages on {len(received)} topics in the last run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
