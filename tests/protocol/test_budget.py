"""Link budget: packet sizes from the dialect, the hand-counted figure, scaling, limits and bad input."""

from __future__ import annotations

import subprocess
import sys

import pytest

from station.link.budget import link_budget, packet_bytes
from station.link.codec import Encoder, dialect


def test_packet_sizes_match_real_encoded_packets_without_trailing_zeros():
    d = dialect()
    state = d.MAVLink_cs_robot_state_message(1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 257)  # no trailing zero
    assert packet_bytes("CS_ROBOT_STATE", True) == len(Encoder(1, 1, key=bytes(32)).encode(state, 5)) == 75
    assert packet_bytes("CS_ROBOT_STATE", False) == len(Encoder(1, 1).encode(state)) == 62
    assert packet_bytes("HEARTBEAT", True) == 34
    assert packet_bytes("CS_LINK_STATUS", True) == 68 + 12 + 13


def test_three_robots_at_20_hz_signed_on_57600_baud_matches_the_hand_count():
    b = link_budget(baud=57600, robots=3, rate_hz=20.0)
    # robots: 3 x (20 x 75 telemetry + 34 heartbeat + 93 link status); station: 20 x 68 command + 20 x 62 obstacle
    # + 34 heartbeat
    assert b.robot_bytes_per_s == 20 * 75 + 34 + 93
    assert b.station_bytes_per_s == 20 * 68 + 20 * 62 + 34
    assert b.total_bytes_per_s == 7515
    assert b.utilization == pytest.approx(7515 * 10 / 57600)
    assert b.per_robot_bytes_per_s == pytest.approx(7515 / 3)


def test_signatures_cost_13_bytes_per_packet():
    signed = link_budget(baud=57600, robots=3, rate_hz=20.0)
    plain = link_budget(baud=57600, robots=3, rate_hz=20.0, signed=False)
    packets_per_s = 3 * (20 + 1 + 1) + 20 + 20 + 1
    assert signed.total_bytes_per_s - plain.total_bytes_per_s == 13 * packets_per_s


def test_utilization_halves_with_double_baud_and_max_rate_fills_the_channel():
    slow = link_budget(baud=57600, robots=2, rate_hz=10.0, obstacles=3, obstacle_rate_hz=2.0)
    fast = link_budget(baud=115200, robots=2, rate_hz=10.0, obstacles=3, obstacle_rate_hz=2.0)
    assert fast.utilization == pytest.approx(slow.utilization / 2)
    full = link_budget(baud=57600, robots=2, rate_hz=slow.max_rate_hz, obstacles=3, obstacle_rate_hz=2.0)
    assert full.utilization == pytest.approx(1.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"baud": 0, "robots": 3, "rate_hz": 20.0}, "baud"),
    ({"baud": 57600, "robots": 5, "rate_hz": 20.0}, "robots"),
    ({"baud": 57600, "robots": 3, "rate_hz": -1.0}, "rate_hz"),
    ({"baud": 57600, "robots": 3, "rate_hz": float("nan")}, "rate_hz"),
    ({"baud": 57600, "robots": 3, "rate_hz": 20.0, "obstacles": 9}, "obstacles"),
])
def test_bad_budget_arguments_raise_value_error_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        link_budget(**kwargs)


def test_budget_cli_prints_the_figures_and_rejects_bad_input_without_traceback():
    cmd = [sys.executable, "-m", "station.link.budget", "--baud", "57600", "--robots", "3", "--rate-hz", "20"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "7515 B/s" in run.stdout and "130.5 %" in run.stdout
    bad = subprocess.run(cmd[:-1] + ["0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--rate-hz" in bad.stderr and "Traceback" not in bad.stderr


def test_a_separate_telemetry_rate_counts_only_the_robot_state_at_that_rate():
    full = link_budget(baud=57600, robots=3, rate_hz=20, obstacle_rate_hz=2)
    half = link_budget(baud=57600, robots=3, rate_hz=20, obstacle_rate_hz=2, telemetry_rate_hz=10)
    state = packet_bytes("CS_ROBOT_STATE", True)
    assert full.total_bytes_per_s - half.total_bytes_per_s == pytest.approx(3 * state * 10)
    assert half.utilization < 0.75 < 1.0 < full.utilization
    # The highest control rate that fits now only scales the command (telemetry and obstacles are fixed).
    at_max = link_budget(baud=57600, robots=3, rate_hz=half.max_rate_hz, obstacle_rate_hz=2, telemetry_rate_hz=10)
    assert at_max.utilization == pytest.approx(1.0)
