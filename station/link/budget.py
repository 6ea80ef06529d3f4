"""Link budget of the shared radio channel: bytes per second per robot and channel utilization.

Counts every message station and robots send each second: each robot's CS_ROBOT_STATE at the control rate and
its HEARTBEAT with its CS_LINK_STATUS (diagnostics, at the heartbeat rate); the station's broadcast
CS_VELOCITY_CMD at the control rate, its CS_OBSTACLE entries and its HEARTBEAT. Packet sizes are the full
MAVLink 2 wire sizes from the generated dialect (header 10, CRC 2, signature 13 when signed; MAVLink 2 may trim
trailing zero bytes, so real traffic is at most this). A serial byte costs 10 bits (start, 8 data, stop). All
traffic shares one half-duplex channel (a radio modem).

    python -m station.link.budget --baud 57600 --robots 3 --rate-hz 20 [--unsigned]
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

from station.validation import nonnegative_int, positive_float, positive_int

MAVLINK2_OVERHEAD_BYTES = 12  # magic, len, incompat, compat, seq, sysid, compid, msgid (3), CRC (2)
SIGNATURE_BYTES = 13
SERIAL_BITS_PER_BYTE = 10
MAX_ROBOTS = 4  # CS_VELOCITY_CMD carries 4 robots


def packet_bytes(msg_name: str, signed: bool) -> int:
    """Full wire size of one packet of msg_name (e.g. "CS_ROBOT_STATE")."""
    from station.link.codec import dialect

    d = dialect()
    msgid = getattr(d, f"MAVLINK_MSG_ID_{msg_name}", None)
    if msgid is None:
        raise ValueError(f"unknown message {msg_name!r}")
    payload = d.mavlink_map[msgid].unpacker.size
    return MAVLINK2_OVERHEAD_BYTES + payload + (SIGNATURE_BYTES if signed else 0)


@dataclass(frozen=True)
class Budget:
    robot_bytes_per_s: float        # sent by each robot (telemetry + heartbeat)
    station_bytes_per_s: float      # sent by the station (broadcast command + obstacles + heartbeat)
    total_bytes_per_s: float
    per_robot_bytes_per_s: float    # total divided by the robot count (each robot's share of the channel)
    utilization: float              # total bits per second / baud (1.0 = channel full)
    max_rate_hz: float              # control rate at which utilization reaches 1.0, other settings unchanged


def link_budget(*, baud: int, robots: int, rate_hz: float, signed: bool = True, heartbeat_hz: float = 1.0,
                obstacles: int = 1, obstacle_rate_hz: float | None = None,
                telemetry_rate_hz: float | None = None) -> Budget:
    """Budget for one channel. obstacles: entries sent at obstacle_rate_hz (default: the control rate; the
    target is one); telemetry_rate_hz: each robot's CS_ROBOT_STATE rate (default: the control rate).
    Raises ValueError for a non-positive baud or rate, robots outside 1..4, obstacles outside 0..8."""
    if not isinstance(baud, int) or baud <= 0:
        raise ValueError(f"baud must be a positive integer, got {baud}")
    if not 1 <= robots <= MAX_ROBOTS:
        raise ValueError(f"robots must be 1..{MAX_ROBOTS} (CS_VELOCITY_CMD carries {MAX_ROBOTS}), got {robots}")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number, got {rate_hz}")
    if not 0 <= obstacles <= 8:
        raise ValueError(f"obstacles must be 0..8 (the list capacity), got {obstacles}")
    if not (math.isfinite(heartbeat_hz) and heartbeat_hz >= 0):
        raise ValueError(f"heartbeat_hz must be >= 0, got {heartbeat_hz}")
    obstacle_follows_rate = obstacle_rate_hz is None
    obstacle_hz = rate_hz if obstacle_rate_hz is None else obstacle_rate_hz
    if not (math.isfinite(obstacle_hz) and obstacle_hz >= 0):
        raise ValueError(f"obstacle_rate_hz must be >= 0, got {obstacle_rate_hz}")

    telemetry_follows_rate = telemetry_rate_hz is None
    telemetry_hz = rate_hz if telemetry_rate_hz is None else telemetry_rate_hz
    if not (math.isfinite(telemetry_hz) and telemetry_hz >= 0):
        raise ValueError(f"telemetry_rate_hz must be >= 0, got {telemetry_rate_hz}")

    state = packet_bytes("CS_ROBOT_STATE", signed)
    command = packet_bytes("CS_VELOCITY_CMD", signed)
    obstacle = packet_bytes("CS_OBSTACLE", signed)
    heartbeat = packet_bytes("HEARTBEAT", signed)
    status = packet_bytes("CS_LINK_STATUS", signed)  # each robot's diagnostics, with its heartbeat

    robot = state * telemetry_hz + (heartbeat + status) * heartbeat_hz
    station = command * rate_hz + obstacle * obstacles * obstacle_hz + heartbeat * heartbeat_hz
    total = robots * robot + station
    bytes_per_s_capacity = baud / SERIAL_BITS_PER_BYTE
    # Bytes per second that scale with the control rate, and those that do not.
    per_hz = ((robots * state if telemetry_follows_rate else 0) + command
              + (obstacle * obstacles if obstacle_follows_rate else 0))
    fixed_obstacles = 0 if obstacle_follows_rate else obstacle * obstacles * obstacle_hz
    fixed_telemetry = 0 if telemetry_follows_rate else robots * state * telemetry_hz
    fixed = ((robots + 1) * heartbeat + robots * status) * heartbeat_hz + fixed_obstacles + fixed_telemetry
    max_rate = max(0.0, (bytes_per_s_capacity - fixed) / per_hz)
    return Budget(robot, station, total, total / robots, total / bytes_per_s_capacity, max_rate)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m station.link.budget", description=__doc__.splitlines()[0])
    parser.add_argument("--baud", type=positive_int, required=True)
    parser.add_argument("--robots", type=positive_int, required=True)
    parser.add_argument("--rate-hz", type=positive_float, required=True, help="control rate: telemetry and commands")
    parser.add_argument("--unsigned", action="store_true", help="budget without the 13-byte signatures")
    parser.add_argument("--heartbeat-hz", type=positive_float, default=1.0)
    parser.add_argument("--obstacles", type=nonnegative_int, default=1,
                        help="obstacle entries sent (the target is one)")
    parser.add_argument("--obstacle-rate-hz", type=positive_float, default=None, help="default: the control rate")
    parser.add_argument("--telemetry-hz", type=positive_float, default=None,
                        help="each robot's CS_ROBOT_STATE rate; default: the control rate")
    args = parser.parse_args(argv)
    try:
        b = link_budget(baud=args.baud, robots=args.robots, rate_hz=args.rate_hz, signed=not args.unsigned,
                        heartbeat_hz=args.heartbeat_hz, obstacles=args.obstacles,
                        obstacle_rate_hz=args.obstacle_rate_hz, telemetry_rate_hz=args.telemetry_hz)
    except ValueError as exc:
        print(f"budget: {exc}", file=sys.stderr)
        return 2
    mode = "unsigned" if args.unsigned else "signed"
    print(f"{args.robots} robots at {args.rate_hz:g} Hz, {args.baud} baud, {mode}, {args.obstacles} obstacle(s)")
    print(f"  each robot sends      {b.robot_bytes_per_s:8.0f} B/s")
    print(f"  station sends         {b.station_bytes_per_s:8.0f} B/s")
    print(f"  channel total         {b.total_bytes_per_s:8.0f} B/s = {b.per_robot_bytes_per_s:.0f} B/s per robot")
    print(f"  channel utilization   {100 * b.utilization:8.1f} %  ({SERIAL_BITS_PER_BYTE} bits per byte)")
    print(f"  highest rate that fits {b.max_rate_hz:7.1f} Hz")
    return 0


if __name__ == "__main__":
    sys.exit(main())
