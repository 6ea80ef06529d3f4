"""Benchmark: what the visualization costs, in lockstep HIL runs of the real firmware with the station in the loop.

``python -m hil.bench_viz [--scenario fig6_escort] [--seconds 60] [--runs 3]`` alternates runs without any sink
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

from hil.scenario import load_scenario
from hil.sim import RunOptions, Simulation
from hil.viz import attach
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
        self.cycle = _Timer(sim.runtime.cycle)
        sim.runtime.cycle = self.cycle  # type: ignore[method-assign]
        for observer in sim.observers:
            view = getattr(observer, "station_view", None)
            if view is not None:
                self.publish = _Timer(view.publish)
                view.publish = self.publish  # type: ignore[method-assign]

    def on_tick(self, sim: Simulation) -> None:
        pass

    def on_station(self, sim: Simulation, status: Any) -> None:
        pass

    def on_end(self, sim: Simulation) -> None:
        pass


def _run(scenario: str, seconds: float, with_viz: bool,
         out: Path) -> tuple[float, _TimeStation, dict[str, int], float]:
    sc = load_scenario(scenario)
    sim = Simulation(sc, RunOptions(seed=sc.seed, out_dir=out, duration_s=seconds, step_timeout_s=60.0))
    viz = attach(sim, mcap_path=out / "run.mcap", foxglove="127.0.0.1:0", log=lambda text: None) if with_viz \
        else None
    probe = None
    if viz is not None:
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
    parser = argparse.ArgumentParser(prog="python -m hil.bench_viz", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="fig6_escort")
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run (default 60)")
    parser.add_argument("--runs", type=int, default=3, help="runs of each kind, alternated (default 3)")
    args = parser.parse_args(argv)
    if not args.seconds > 0 or args.runs < 1:
        parser.error("--seconds must be > 0 and --runs >= 1")
    rtf: dict[bool, list[float]] = {False: [], True: []}
    cycle_us: list[float] = []
    publish_us: list[float] = []
    received: dict[str, int] = {}
    worker_us_per_cycle: list[float] = []
    with tempfile.TemporaryDirectory(prefix="hil-bench-viz-") as tmp:
        for k in range(args.runs):
            for with_viz in (False, True):
                factor, timing, counts, busy_s = _run(args.scenario, args.seconds, with_viz,
                                                      Path(tmp) / f"{k}-{with_viz}")
                rtf[with_viz].append(factor)
                if with_viz and timing.publish is not None:
                    publish_us += timing.publish.samples_us
                    worker_us_per_cycle.append(busy_s * 1e6 / max(1, len(timing.publish.samples_us)))
                    received = counts
                elif timing.cycle is not None:
                    cycle_us += timing.cycle.samples_us
    cycle, publish = statistics.median(cycle_us), statistics.median(publish_us)
    mean_cycle, mean_publish = statistics.fmean(cycle_us), statistics.fmean(publish_us)
    print(f"station cycle ({args.scenario}, 3 robots): cycle() median {cycle:.1f} us (mean {mean_cycle:.1f}); "
          f"publishing to MCAP and a live Foxglove client median {publish:.1f} us (mean {mean_publish:.1f}): "
          f"{publish / cycle:.0%} of a cycle by medians, {mean_publish / mean_cycle:.0%} by means "
          f"(target <= {PUBLISH_TARGET:.0%})")
    work = statistics.median(worker_us_per_cycle)
    print(f"  the publishing thread's own work (building, encoding, writing; station and ground-truth views): "
          f"{work:.1f} us per station cycle, {work / mean_cycle:.0%} of a cycle's mean time")
    plain, viz = statistics.median(rtf[False]), statistics.median(rtf[True])
    print(f"hil run {args.scenario}, {args.seconds:g} s, {args.runs} alternated runs each: "
          f"{plain:.1f}x real time without sinks ({', '.join(f'{v:.1f}' for v in rtf[False])}), {viz:.1f}x with "
          f"run.mcap and the live server ({', '.join(f'{v:.1f}' for v in rtf[True])}): {viz / plain:.0%} of the "
          f"speed (target >= {SPEED_TARGET:.0%})")
    print(f"  the live client received {sum(received.values())} messages on {len(received)} topics in the last run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
