"""The HIL benchmark runs clusters of several sizes with the firmware library and the host binaries side by side and
prints one line each, the ratio of their real-time factors and the table of N against speed (the timings are
reported by `make bench`, not judged here)."""

from __future__ import annotations

import pytest

from hil.run.bench import main
from hil.run.firmware import HOST_BINARY

pytestmark = pytest.mark.slow  # real firmware runs


def test_bench_prints_each_run_the_ratio_and_a_table_of_n_against_speed(capsys: pytest.CaptureFixture[str]) -> None:
    if not HOST_BINARY.is_file():
        pytest.fail(f"{HOST_BINARY} is missing: build it with `make firmware` (make test does)")
    assert main(["--seconds", "1", "--scenario", "escort_4,escort_2", "--firmware", "lib,host"]) == 0
    out = capsys.readouterr().out.splitlines()
    runs = [line for line in out if line.startswith("hil run ")]
    assert [("4 robots" in r, "lib firmware" in r) for r in runs] == [(True, True), (True, False), (False, True),
                                                                        (False, False)]
    assert all("x real time" in line and "robot-seconds per wall second" in line for line in runs)
    ratios = [line for line in out if "median real-time factor" in line]
    assert [r.split(":")[0] for r in ratios] == ["escort_4", "escort_2"] and all("ratio lib/host" in r for r in ratios)
    header = next(i for i, line in enumerate(out) if line.split()[:2] == ["N", "scenario"])
    rows = [line.split() for line in out[header + 1:]]
    assert sorted((r[0], r[1], r[5]) for r in rows) == [("2", "escort_2", "host"), ("2", "escort_2", "lib"),
                                                        ("4", "escort_4", "host"), ("4", "escort_4", "lib")]
    assert all(float(r[3].rstrip("x")) > 0 and float(r[-1]) > 0 for r in rows)
