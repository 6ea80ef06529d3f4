"""The station benchmark runs and writes its numbers (timings are reported by `make bench`, not judged here)."""

from __future__ import annotations

import json
from pathlib import Path

from station.bench_control import main


def test_benchmark_writes_positive_medians_for_every_route(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    assert main(["--cycles", "50", "--json", str(out)]) == 0
    numbers = json.loads(out.read_text())
    for key in ("control_cycle_median_us", "station_step_median_us", "numpy_kinematics_median_us"):
        assert numbers[key] > 0.0
    assert numbers["cycles"] == 50
    sizes = numbers["by_robot_count"]
    assert sorted(int(n) for n in sizes) == [2, 3, 4, 6, 10, 12]
    assert all(row["control_cycle_median_us"] > 0.0 and row["station_step_median_us"] > 0.0 for row in sizes.values())
