"""The mps2 port's startup, fault handling, exit status and time base, shown with build/arm/probe.elf and
build/arm/bench_cycles.elf in QEMU (the probe is chosen with QEMU's -append text)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.firmware import qemu_support as q

pytestmark = pytest.mark.slow  # real firmware runs, QEMU or real time: left out of make test-fast


@pytest.fixture(scope="module")
def probe_image() -> Path:
    q.build_images()
    return q.PROBE_ELF


@pytest.mark.parametrize("status", [0, 7, 255])
def test_exit_status_of_main_comes_back_through_semihosting(probe_image: Path, status: int) -> None:
    result = q.run_image(probe_image, f"exit {status}")
    assert result.returncode == status, result.stderr


def test_failing_unity_test_makes_qemu_exit_one(probe_image: Path) -> None:
    result = q.run_image(probe_image, "unity-failure")
    assert result.returncode == 1
    assert "1 Tests 1 Failures 0 Ignored" in result.stderr


@pytest.mark.parametrize("probe", ["divide-by-zero", "undefined", "unexpected-irq", "stack-overflow"])
def test_fault_is_reported_and_exits_with_fault_status(probe_image: Path, probe: str) -> None:
    result = q.run_image(probe_image, probe)
    assert result.returncode == q.FAULT_EXIT_STATUS, result.stdout + result.stderr
    assert "mps2: FAULT" in result.stderr


def test_stack_overflow_is_named_as_such(probe_image: Path) -> None:
    result = q.run_image(probe_image, "stack-overflow")
    assert "stack overflow" in result.stderr


def test_unknown_probe_is_refused(probe_image: Path) -> None:
    result = q.run_image(probe_image, "no-such-probe")
    assert result.returncode == 2
    assert "unknown probe" in result.stderr


def test_stack_use_is_measured_within_the_stack(probe_image: Path) -> None:
    result = q.run_image(probe_image, "stack")
    assert result.returncode == 0
    match = re.search(r"probe stack: used (\d+) of (\d+)", result.stderr)
    assert match is not None, result.stderr
    used, size = int(match.group(1)), int(match.group(2))
    # Two nested 512-byte frames and a third at depth 0 are on the stack at the deepest point.
    assert 3 * 512 <= used < size


def test_time_is_monotonic_across_systick_wraps(probe_image: Path) -> None:
    result = q.run_image(probe_image, "time", timeout_s=60.0)
    assert result.returncode == 0, result.stderr
    assert re.search(r"backwards 0 mismatched 0 wraps [2-9]", result.stderr), result.stderr


def test_cycle_meter_counts_a_known_loop_exactly_and_repeatably() -> None:
    q.build_images()
    first = q.run_image(q.BENCH_ELF)
    second = q.run_image(q.BENCH_ELF)
    assert first.returncode == 0, first.stderr
    assert "2-instruction loop measures 2.00 cycles/iteration" in first.stderr
    assert first.stderr == second.stderr
