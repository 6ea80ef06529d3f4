"""Link budget: packet sizes from the dialect and from real encoded packets, the hand-counted figures for 3 and 8 robots
on the radio and 12 on CAN FD, scaling with N, limits and bad input."""

from __future__ import annotations

import subprocess
import sys

import pytest

from station.command_pack import pack_velocity_commands
from station.link import canfd
from station.link.budget import CanBitrates, broadcast_bytes, link_budget, max_robots, packet_bytes
from station.link.codec import Encoder, dialect

RADIO_8 = {"baud": 57600, "rate_hz": 20.0, "telemetry_rate_hz": 10.0, "obstacle_rate_hz": 2.0}


def test_packet_sizes_match_real_encoded_packets_without_trailing_zeros():
    d = dialect()
    state = d.MAVLink_cs_robot_state_message(1.0, 1.0, 1, 1, 257)  # no trailing zero
    assert packet_bytes("CS_ROBOT_STATE", True) == len(Encoder(1, 1, key=bytes(32)).encode(state, 5)) == 39
    assert packet_bytes("CS_ROBOT_STATE", False) == len(Encoder(1, 1).encode(state)) == 26
    assert packet_bytes("HEARTBEAT", True) == 34
    assert packet_bytes("CS_LINK_STATUS", True) == 70 + 12 + 13


@pytest.mark.parametrize("robots", [1, 2, 3, 8, 12, 16, 32])
def test_the_broadcast_of_n_robots_is_as_long_as_its_budget_says_when_the_last_robot_moves(robots):
    d = dialect()
    commands = [(0.0, 0.0)] * (robots - 1) + [(0.25, -0.125)]
    [msg] = pack_velocity_commands(d, 123_456_789, 7, list(range(1, robots + 1)), commands)
    assert len(Encoder(255, 190, key=bytes(32)).encode(msg, 5)) == broadcast_bytes(robots, True) == 39 + 4 * robots
    # Robots standing still at the end of the list trim further: the budget is an upper bound.
    [still] = pack_velocity_commands(d, 123_456_789, 7, list(range(1, robots + 1)), [(0.0, 0.0)] * robots)
    assert len(Encoder(255, 190, key=bytes(32)).encode(still, 5)) <= broadcast_bytes(robots, True)


def test_three_robots_at_20_hz_signed_on_57600_baud_matches_the_hand_count():
    b = link_budget(baud=57600, robots=3, rate_hz=20.0)
    # robots: 3 x (20 x 39 telemetry + 34 heartbeat + 95 link status); station: 20 x 51 broadcast + 20 x 62 obstacle
    # + 34 heartbeat
    assert b.robot_bytes_per_s == 20 * 39 + 34 + 95
    assert b.station_bytes_per_s == 20 * 51 + 20 * 62 + 34
    assert b.total_bytes_per_s == 5021
    assert b.utilization == pytest.approx(5021 * 10 / 57600)
    assert b.per_robot_bytes_per_s == pytest.approx(5021 / 3)


def test_eight_robots_on_one_57600_baud_radio_fit_under_90_percent_with_link_status_every_5_s():
    at_1_s = link_budget(robots=8, **RADIO_8)
    at_5_s = link_budget(robots=8, link_status_period_s=5.0, **RADIO_8)
    # 8 x (10 x 39 + 34 + 95 / 5) + 20 x 71 + 2 x 62 + 34
    assert at_5_s.total_bytes_per_s == 8 * (390 + 34 + 19) + 1420 + 124 + 34 == 5122
    assert at_5_s.utilization == pytest.approx(0.889, abs=5e-4) and at_5_s.utilization <= 0.9
    assert at_1_s.utilization > 0.9  # diagnostics every second cost the eighth robot
    assert max_robots(link_status_period_s=5.0, **RADIO_8) == 8
    assert max_robots(**RADIO_8) == 7


def test_twelve_robots_at_20_20_hz_on_can_fd_use_a_few_percent_of_the_bus():
    bus = CanBitrates(1_000_000, 5_000_000)
    b = link_budget(can=bus, robots=12, rate_hz=20.0, obstacle_rate_hz=2.0)
    frame_64 = canfd.fd_frame_time_s(64, 1_000_000, 5_000_000)
    assert b.command_bytes == 87 and bus.packet_time_s(87) == pytest.approx(
        frame_64 + canfd.fd_frame_time_s(24, 1_000_000, 5_000_000))
    assert 0.0 < b.utilization < 0.1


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
    bus = CanBitrates()
    can_full = link_budget(can=bus, robots=12, rate_hz=link_budget(can=bus, robots=12, rate_hz=20.0).max_rate_hz)
    assert can_full.utilization == pytest.approx(1.0)


def test_each_robot_adds_its_telemetry_and_four_bytes_of_broadcast():
    costs = [link_budget(robots=n, **RADIO_8).total_bytes_per_s for n in range(1, 17)]
    steps = {round(b - a, 6) for a, b in zip(costs, costs[1:], strict=False)}
    assert steps == {10 * 39 + 34 + 95 + 20 * 4}


@pytest.mark.parametrize("kwargs, match", [
    ({"baud": 0, "robots": 3, "rate_hz": 20.0}, "baud"),
    ({"baud": 57600, "robots": 33, "rate_hz": 20.0}, "robots"),
    ({"baud": 57600, "robots": 0, "rate_hz": 20.0}, "robots"),
    ({"baud": 57600, "robots": 3, "rate_hz": -1.0}, "rate_hz"),
    ({"baud": 57600, "robots": 3, "rate_hz": float("nan")}, "rate_hz"),
    ({"baud": 57600, "robots": 3, "rate_hz": 20.0, "obstacles": 9}, "obstacles"),
    ({"baud": 57600, "robots": 3, "rate_hz": 20.0, "link_status_period_s": 0.5}, "link_status_period_s"),
    ({"robots": 3, "rate_hz": 20.0}, "exactly one channel"),
    ({"baud": 57600, "can": CanBitrates(), "robots": 3, "rate_hz": 20.0}, "exactly one channel"),
])
def test_bad_budget_arguments_raise_value_error_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        link_budget(**kwargs)


def test_budget_cli_prints_the_figures_and_rejects_bad_input_without_traceback():
    cmd = [sys.executable, "-m", "station.link.budget", "--baud", "57600", "--robots", "3", "--rate-hz", "20"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "5021 B/s" in run.stdout and "87.2 %" in run.stdout
    bad = subprocess.run(cmd[:-1] + ["0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--rate-hz" in bad.stderr and "Traceback" not in bad.stderr
    many = subprocess.run([sys.executable, "-m", "station.link.budget", "--baud", "57600", "--robots", "2,8,40",
                           "--rate-hz", "20"], capture_output=True, text=True, timeout=60)
    assert many.returncode == 2 and "--robots" in many.stderr and "Traceback" not in many.stderr


def test_budget_cli_prints_one_row_per_robot_count_and_how_many_fit():
    cmd = [sys.executable, "-m", "station.link.budget", "--baud", "57600", "--robots", "2,4,8,10", "--rate-hz", "20",
           "--telemetry-hz", "10", "--obstacle-rate-hz", "2", "--link-status-period-s", "5"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    rows = [line.split() for line in run.stdout.splitlines()[2:] if line.split() and line.split()[0].isdigit()]
    assert [int(r[0]) for r in rows] == [2, 4, 8, 10]
    assert "88.9" in rows[2] and "at most 8 robots fit" in run.stdout


def test_a_separate_telemetry_rate_counts_only_the_robot_state_at_that_rate():
    full = link_budget(baud=57600, robots=3, rate_hz=20, obstacle_rate_hz=2)
    half = link_budget(baud=57600, robots=3, rate_hz=20, obstacle_rate_hz=2, telemetry_rate_hz=10)
    state = packet_bytes("CS_ROBOT_STATE", True)
    assert full.total_bytes_per_s - half.total_bytes_per_s == pytest.approx(3 * state * 10)
    # The highest control rate that fits now only scales the command (telemetry and obstacles are fixed).
    at_max = link_budget(baud=57600, robots=3, rate_hz=half.max_rate_hz, obstacle_rate_hz=2, telemetry_rate_hz=10)
    assert at_max.utilization == pytest.approx(1.0)
