"""Link budget of the shared channel (a serial radio or a CAN FD bus): bytes per second and utilization for N robots.

Counts every message station and robots send each second: each robot's CS_ROBOT_STATE at the telemetry rate, its
HEARTBEAT and its CS_LINK_STATUS (diagnostics, every LSTAT_PERIOD-th heartbeat); the station's one
CS_VELOCITY_BROADCAST for the whole cluster at the control rate, its CS_OBSTACLE entries and its HEARTBEAT. Packet
sizes are the MAVLink 2 wire sizes from the generated dialect (header 10, CRC 2, signature 13 when signed), the
broadcast's with the payload of N robots (14 + 4 N bytes; MAVLink 2 trims the zero elements of the robots above N,
and may trim more, so real traffic is at most this). A serial byte costs 10 bits (start, 8 data, stop) on one
shared half-duplex channel (a radio modem). On CAN FD each packet is cut into frames of up to 64 bytes, padded to a
valid length, each costing its arbitration bits at the nominal and its data bits at the data bitrate
(station.link.canfd.fd_frame_time_s); the utilization is the fraction of the time the bus carries frames.

    python -m station.link.budget --baud 57600 --robots 8 --rate-hz 20 --telemetry-hz 10 [--unsigned]
    python -m station.link.budget --can --robots 12 --rate-hz 20
    python -m station.link.budget --baud 57600 --robots 2,4,6,8,10 --rate-hz 20 --telemetry-hz 10
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

from station.command_pack import MAX_COMMANDED_ROBOT_ID
from station.constants import OBSTACLE_LIST_CAPACITY
from station.link import canfd
from station.validation import nonnegative_int, positive_float, positive_int

MAVLINK2_OVERHEAD_BYTES = 12  # magic, len, incompat, compat, seq, sysid, compid, msgid (3), CRC (2)
SIGNATURE_BYTES = 13
SERIAL_BITS_PER_BYTE = 10
BROADCAST_FIXED_BYTES = 14  # CS_VELOCITY_BROADCAST: station_time_us, robot_mask, seq
BROADCAST_BYTES_PER_ROBOT = 4  # two int16 velocities
MAX_ROBOTS = MAX_COMMANDED_ROBOT_ID
DEFAULT_CAN_BITRATE = 1_000_000
DEFAULT_CAN_DATA_BITRATE = 5_000_000
TARGET_UTILIZATION = 0.9  # the share of a channel a deployment should plan to use at most (the rest: retries, bursts)


def packet_bytes(msg_name: str, signed: bool, payload_bytes: int | None = None) -> int:
    """Full wire size of one packet of msg_name (e.g. "CS_ROBOT_STATE"), or with payload_bytes of payload."""
    from station.link.codec import dialect

    d = dialect()
    msgid = getattr(d, f"MAVLINK_MSG_ID_{msg_name}", None)
    if msgid is None:
        raise ValueError(f"unknown message {msg_name!r}")
    payload = d.mavlink_map[msgid].unpacker.size if payload_bytes is None else payload_bytes
    return MAVLINK2_OVERHEAD_BYTES + payload + (SIGNATURE_BYTES if signed else 0)


def broadcast_bytes(robots: int, signed: bool) -> int:
    """Wire size of the CS_VELOCITY_BROADCAST that commands robots 1..robots (at most: zero elements trim more)."""
    return packet_bytes("CS_VELOCITY_BROADCAST", signed, BROADCAST_FIXED_BYTES + BROADCAST_BYTES_PER_ROBOT * robots)


@dataclass(frozen=True)
class CanBitrates:
    """A CAN FD bus: nominal (arbitration) and data-phase bitrates, bit/s."""

    bitrate: int = DEFAULT_CAN_BITRATE
    data_bitrate: int = DEFAULT_CAN_DATA_BITRATE

    def __post_init__(self) -> None:
        for name in ("bitrate", "data_bitrate"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise ValueError(f"{name} must be a positive integer (bit/s), got {value!r}")

    def packet_time_s(self, packet: int) -> float:
        """Bus time of one packet of this many bytes, cut into frames as the firmware and the station cut it."""
        return sum(canfd.fd_frame_time_s(n, self.bitrate, self.data_bitrate)
                   for n in canfd.packet_frame_lengths(packet))


@dataclass(frozen=True)
class Budget:
    robot_bytes_per_s: float        # sent by each robot (telemetry + heartbeat + link status)
    station_bytes_per_s: float      # sent by the station (broadcast command + obstacles + heartbeat)
    total_bytes_per_s: float
    per_robot_bytes_per_s: float    # total divided by the robot count (each robot's share of the channel)
    utilization: float              # serial: bits per second / baud; CAN: bus time per second (1.0 = full)
    max_rate_hz: float              # control rate at which utilization reaches 1.0, other settings unchanged
    command_bytes: int = 0          # one broadcast command (for this many robots)
    telemetry_bytes: int = 0        # one CS_ROBOT_STATE


def _checked_rate(name: str, value: float | None, default: float) -> tuple[float, bool]:
    """(rate, follows the control rate) of an optional rate argument."""
    if value is None:
        return default, True
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be >= 0, got {value}")
    return float(value), False


def link_budget(*, robots: int, rate_hz: float, baud: int | None = None, can: CanBitrates | None = None,
                signed: bool = True, heartbeat_hz: float = 1.0, link_status_period_s: float = 1.0,
                obstacles: int = 1, obstacle_rate_hz: float | None = None,
                telemetry_rate_hz: float | None = None) -> Budget:
    """Budget for one channel: a serial radio of ``baud`` bit/s, or a CAN FD bus ``can`` (exactly one of them).

    obstacles: entries sent at obstacle_rate_hz (default: the control rate; the target is one); telemetry_rate_hz:
    each robot's CS_ROBOT_STATE rate (default: the control rate); link_status_period_s: each robot's CS_LINK_STATUS
    goes with every this-many-th heartbeat (the firmware's LSTAT_PERIOD; whole heartbeats, at least 1).
    Raises ValueError for a bad baud or rate, robots outside 1..MAX_ROBOTS, obstacles outside the list capacity.
    """
    if (baud is None) == (can is None):
        raise ValueError("give exactly one channel: baud (a serial radio) or can (a CAN FD bus)")
    if baud is not None and (not isinstance(baud, int) or isinstance(baud, bool) or baud <= 0):
        raise ValueError(f"baud must be a positive integer, got {baud}")
    if not isinstance(robots, int) or not 1 <= robots <= MAX_ROBOTS:
        raise ValueError(f"robots must be 1..{MAX_ROBOTS} (CS_VELOCITY_BROADCAST carries {MAX_ROBOTS}), got {robots}")
    if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number, got {rate_hz}")
    if not 0 <= obstacles <= OBSTACLE_LIST_CAPACITY:
        raise ValueError(f"obstacles must be 0..{OBSTACLE_LIST_CAPACITY} (the list capacity), got {obstacles}")
    if not (math.isfinite(heartbeat_hz) and heartbeat_hz >= 0):
        raise ValueError(f"heartbeat_hz must be >= 0, got {heartbeat_hz}")
    if not (math.isfinite(link_status_period_s) and link_status_period_s >= 1):
        raise ValueError(f"link_status_period_s must be >= 1 (heartbeats), got {link_status_period_s}")
    obstacle_hz, obstacle_follows = _checked_rate("obstacle_rate_hz", obstacle_rate_hz, rate_hz)
    telemetry_hz, telemetry_follows = _checked_rate("telemetry_rate_hz", telemetry_rate_hz, rate_hz)
    status_hz = heartbeat_hz / round(link_status_period_s)

    state = packet_bytes("CS_ROBOT_STATE", signed)
    command = broadcast_bytes(robots, signed)
    obstacle = packet_bytes("CS_OBSTACLE", signed)
    heartbeat = packet_bytes("HEARTBEAT", signed)
    status = packet_bytes("CS_LINK_STATUS", signed)
    # (packet bytes, packets per second, follows the control rate)
    traffic = [(state, robots * telemetry_hz, telemetry_follows), (heartbeat, robots * heartbeat_hz, False),
               (status, robots * status_hz, False), (command, rate_hz, True),
               (obstacle, obstacles * obstacle_hz, obstacle_follows), (heartbeat, heartbeat_hz, False)]
    robot = state * telemetry_hz + heartbeat * heartbeat_hz + status * status_hz
    station = command * rate_hz + obstacle * obstacles * obstacle_hz + heartbeat * heartbeat_hz
    total = robots * robot + station

    def cost_s(packet: int) -> float:
        """Channel time of one packet."""
        return packet * SERIAL_BITS_PER_BYTE / baud if baud is not None else can.packet_time_s(packet)  # type: ignore[union-attr]

    busy = sum(cost_s(size) * per_s for size, per_s, _ in traffic)
    per_hz = sum(cost_s(size) * per_s / rate_hz for size, per_s, follows in traffic if follows)
    fixed = busy - per_hz * rate_hz
    max_rate = max(0.0, (1.0 - fixed) / per_hz)
    return Budget(robot, station, total, total / robots, busy, max_rate, command, state)


def max_robots(utilization_limit: float = TARGET_UTILIZATION, **kwargs: object) -> int:
    """The most robots (0..MAX_ROBOTS) whose budget stays at or under utilization_limit; kwargs as link_budget's
    (without robots)."""
    fits = 0
    for n in range(1, MAX_ROBOTS + 1):
        if link_budget(robots=n, **kwargs).utilization > utilization_limit:  # type: ignore[arg-type]
            break
        fits = n
    return fits


def _robot_list(text: str) -> list[int]:
    """argparse type: one robot count or a comma-separated list of them."""
    try:
        values = [int(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number or a list like 2,4,8, got {text!r}") from None
    if not values or any(not 1 <= v <= MAX_ROBOTS for v in values):
        raise argparse.ArgumentTypeError(f"robot counts must be 1..{MAX_ROBOTS}, got {text!r}")
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m station.link.budget", description=__doc__.splitlines()[0])
    channel = parser.add_mutually_exclusive_group(required=True)
    channel.add_argument("--baud", type=positive_int, help="a serial radio of this many bit/s")
    channel.add_argument("--can", action="store_true", help="a CAN FD bus (--bitrate, --data-bitrate)")
    parser.add_argument("--bitrate", type=positive_int, default=DEFAULT_CAN_BITRATE, help="CAN nominal bit/s")
    parser.add_argument("--data-bitrate", type=positive_int, default=DEFAULT_CAN_DATA_BITRATE,
                        help="CAN FD data-phase bit/s")
    parser.add_argument("--robots", type=_robot_list, required=True, help="robot count, or a list like 2,4,8")
    parser.add_argument("--rate-hz", type=positive_float, required=True, help="control rate: the station's command")
    parser.add_argument("--unsigned", action="store_true", help="budget without the 13-byte signatures")
    parser.add_argument("--heartbeat-hz", type=positive_float, default=1.0)
    parser.add_argument("--link-status-period-s", type=positive_float, default=1.0,
                        help="each robot's CS_LINK_STATUS every this many heartbeats (firmware LSTAT_PERIOD)")
    parser.add_argument("--obstacles", type=nonnegative_int, default=1,
                        help="obstacle entries sent (the target is one)")
    parser.add_argument("--obstacle-rate-hz", type=positive_float, default=None, help="default: the control rate")
    parser.add_argument("--telemetry-hz", type=positive_float, default=None,
                        help="each robot's CS_ROBOT_STATE rate; default: the control rate")
    args = parser.parse_args(argv)
    kwargs = {"rate_hz": args.rate_hz, "signed": not args.unsigned, "heartbeat_hz": args.heartbeat_hz,
              "link_status_period_s": args.link_status_period_s, "obstacles": args.obstacles,
              "obstacle_rate_hz": args.obstacle_rate_hz, "telemetry_rate_hz": args.telemetry_hz}
    if args.can:
        kwargs["can"] = CanBitrates(args.bitrate, args.data_bitrate)
        where = f"CAN FD {args.bitrate} / {args.data_bitrate} bit/s"
    else:
        kwargs["baud"] = args.baud
        where = f"{args.baud} baud"
    try:
        budgets = [(n, link_budget(robots=n, **kwargs)) for n in args.robots]  # type: ignore[arg-type]
        most = max_robots(**kwargs)
    except ValueError as exc:
        print(f"budget: {exc}", file=sys.stderr)
        return 2
    mode = "unsigned" if args.unsigned else "signed"
    telemetry = args.rate_hz if args.telemetry_hz is None else args.telemetry_hz
    print(f"{where}, {mode}: commands {args.rate_hz:g} Hz, telemetry {telemetry:g} Hz, {args.obstacles} "
          f"obstacle(s), CS_LINK_STATUS every {args.link_status_period_s:g} s")
    if len(budgets) == 1:
        n, b = budgets[0]
        print(f"{n} robots")
        print(f"  each robot sends      {b.robot_bytes_per_s:8.0f} B/s (CS_ROBOT_STATE {b.telemetry_bytes} B)")
        print(f"  station sends         {b.station_bytes_per_s:8.0f} B/s (CS_VELOCITY_BROADCAST {b.command_bytes} B)")
        print(f"  channel total         {b.total_bytes_per_s:8.0f} B/s = {b.per_robot_bytes_per_s:.0f} B/s per robot")
        unit = f"{SERIAL_BITS_PER_BYTE} bits per byte" if not args.can else "bus time"
        print(f"  channel utilization   {100 * b.utilization:8.1f} %  ({unit})")
        print(f"  highest rate that fits {b.max_rate_hz:7.1f} Hz")
    else:
        print("robots  command B  total B/s  utilization  highest rate")
        for n, b in budgets:
            print(f"{n:6d}  {b.command_bytes:9d}  {b.total_bytes_per_s:9.0f}  {100 * b.utilization:9.1f} %  "
                  f"{b.max_rate_hz:9.1f} Hz")
    print(f"at most {most} robots fit at or under {100 * TARGET_UTILIZATION:.0f} % utilization")
    return 0


if __name__ == "__main__":
    sys.exit(main())
