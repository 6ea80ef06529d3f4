"""The HIL benchmark runs clusters of several sizes and prints one line each and the table of N against speed (the
timings are reported by `make bench`, not judged here)."""

from __future__ import annotations

import pytest

from hil.run.bench import main
from hil.run.firmware import HOST_BINARY

pytestmark = pytest.mark.slow  # real firmware runs


def test_bench_prints_each_run_and_a_table_of_n_against_speed(capsys: pytest.CaptureFixture[str]) -> None:
    if not HOST_BINARY.is_file():
        pytest.fail(f"{HOST_BINARY} is missing: build it with `make firmware` (make test does)")
    assert main(["--seconds", "1", "--scenario", "escort_4,escort_2"]) == 0
    out = capsys.readouterr().out.splitlines()
    runs = [line for line in out if line.startswith("hil run ")]
    assert len(runs) == 2 and "4 robots" in runs[0] and "2 robots" in runs[1]
    assert all("x real time" in line and "robot-seconds per wall second" in line for line in runs)
    header = next(i for i, line in enumerate(out) if line.split()[:2] == ["N", "scenario"])
    rows = [line.split() for line in out[header + 1:]]
    assert [r[0] for r in rows] == ["2", "4"] and [r[1] for r in rows] == ["escort_2", "escort_4"]
    assert all(float(r[3].rstrip("x")) > 0 and float(r[-1]) > 0 for r in rows)
