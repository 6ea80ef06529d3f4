"""`python -m station`: run a mission on the wall clock over a link, with a live status line.

    python -m station --link tcp:127.0.0.1:5760 --mission station/missions/escort.toml --key-file station.key \
        --fix-key-file positioning.key --log out/logs

Exit status: 0 after the run (or Ctrl-C / SIGTERM: the robots are stopped first), 1 when the link fails during the
run or no robot was heard within --robot-timeout, 2 for a user mistake (bad URL, bad mission file, missing or unsafe
key file, bad option), printed as one line.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import NoReturn, TextIO

from station.clock import WallClock
from station.command_pack import check_robot_ids
from station.constants import MAX_COMMANDED_ROBOTS, POSITIONING_SYSTEM_ID, STATION_RATE_HZ
from station.link import Link, LinkError, open_link
from station.link.keys import KeyFileError, load_key_file
from station.missions import Mission, MissionError, load_mission
from station.runtime import RuntimeConfig, RuntimeStatus, StationRuntime, station_unsigned_msgids
from station.validation import positive_float
from station.viz import station_cli as viz_options

__all__ = ["main"]

EXIT_OK, EXIT_LINK_FAILED, EXIT_USAGE = 0, 1, 2
STATUS_PERIOD_TTY_S = 0.2  # status line refresh on a terminal
STATUS_PERIOD_LOG_S = 1.0  # one status line per second when stderr is not a terminal
STOP_CONFIRM_S = 2.0  # at the end, how long to wait for the robots to report disarmed (repeating the stop)
NEW_STREAM_MAX_AGE_S = 5.0  # a signed stream first heard this far behind the station's clock is a recording
ROBOT_TIMEOUT_S = 10.0  # default: give up when no robot has reported this long after the start


class UsageError(Exception):
    """A user mistake: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see --help)")


_COUNT_WORDS = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven", "twelve")


def _robot_ids(text: str) -> tuple[int, ...]:
    try:
        ids = tuple(int(part) for part in text.split(","))
    except ValueError:
        ids = ()
    if not ids or len(set(ids)) != len(ids) or not all(1 <= i <= MAX_COMMANDED_ROBOTS for i in ids):
        raise argparse.ArgumentTypeError(
            f"must be distinct system ids in 1..{MAX_COMMANDED_ROBOTS}, one per robot, like 1,2,3, got {text!r}")
    return ids


def _mission_robot_ids(ids: tuple[int, ...] | None, robots: int) -> tuple[int, ...]:
    """--robot-ids (or 1..N) checked against the mission's robot count and the command message."""
    if ids is not None and len(ids) != robots:
        count = _COUNT_WORDS[robots] if robots < len(_COUNT_WORDS) else str(robots)
        raise UsageError(f"--robot-ids: need {count} distinct system ids (the mission has {robots} robots), "
                         f"got {','.join(map(str, ids))}")
    try:
        return check_robot_ids(tuple(range(1, robots + 1)) if ids is None else ids, robots)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m station", description=(
        "Cluster space control station: runs a mission (TOML, station/missions/) at a fixed rate over a signed "
        "MAVLink 2 link, commanding the mission's robots (3 unless it says robots = N) around the target fixes it "
        "receives (CS_TARGET_FIX, system id 250)."))
    p.add_argument("--link", required=True, metavar="URL", help=(
        "a pymavlink connection string (tcp:HOST:PORT, tcpin:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT, a serial "
        "device or pty path with optional ,BAUD) or can:INTERFACE:CHANNEL for python-can (e.g. can:clusterspace:PATH)"))
    p.add_argument("--mission", required=True, metavar="FILE", help="mission file (TOML)")
    p.add_argument("--key-file", metavar="F", help="32-byte signing key, mode 0600 (python -m station.link.keygen F)")
    p.add_argument("--fix-key-file", metavar="F", help=(
        "the positioning system's own 32-byte signing key, mode 0600: target fixes must be signed with it"))
    p.add_argument("--allow-unsigned-fixes", action="store_true", help=(
        "also accept unsigned target fixes (a wired positioning feed): anyone who can inject packets on the link "
        "can then steer the cluster within the tracker's speed bound"))
    p.add_argument("--insecure-unsigned", action="store_true", help="no signing at all (testing only)")
    p.add_argument("--log", metavar="DIR", help="write the .tlog of every message sent and received into DIR")
    p.add_argument("--rate-hz", type=positive_float, default=float(STATION_RATE_HZ), metavar="N",
                   help=f"control rate (default {STATION_RATE_HZ})")
    p.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--robot-ids", type=_robot_ids, default=None, metavar="A,B,C",
                   help="MAVLink system ids of the mission's robots 1..N, in order (default 1,2,..,N)")
    p.add_argument("--robot-timeout", type=positive_float, default=ROBOT_TIMEOUT_S, metavar="S",
                   help=f"exit with status 1 when no robot has reported within S seconds (default {ROBOT_TIMEOUT_S:g})")
    p.add_argument("--no-arm", action="store_true", help="do not send arm commands at start")
    p.add_argument("--quiet", action="store_true", help="no status line (operator messages only)")
    viz_options.add_arguments(p)
    return p


def _tlog_path(log_dir: str) -> Path:
    directory = Path(log_dir)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--log {log_dir}: cannot create the directory: {exc.strerror or exc}") from None
    stem = "station-" + time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    for k in range(1000):
        path = directory / (stem + (f"-{k}" if k else "") + ".tlog")
        if not path.exists():
            return path
    raise UsageError(f"--log {log_dir}: too many logs named {stem}*")


class _Display:
    """The status line (refreshed in place on a terminal) and operator messages on their own lines."""

    def __init__(self, out: TextIO, quiet: bool) -> None:
        self.out, self.quiet = out, quiet
        self.tty = out.isatty()
        self._next_s = 0.0
        self._shown = False

    def message(self, text: str) -> None:
        self._clear()
        print(f"station: {text}", file=self.out, flush=True)

    def status(self, status: RuntimeStatus) -> None:
        now = time.monotonic()
        if self.quiet or now < self._next_s:
            return
        self._next_s = now + (STATUS_PERIOD_TTY_S if self.tty else STATUS_PERIOD_LOG_S)
        if self.tty:
            self.out.write("\r" + status.line() + "\x1b[K")
            self.out.flush()
            self._shown = True
        else:
            print(status.line(), file=self.out, flush=True)

    def _clear(self) -> None:
        if self._shown:
            self.out.write("\r\x1b[K")
            self._shown = False


def _open(args: argparse.Namespace, tlog: Path | None) -> Link:
    if args.insecure_unsigned and args.key_file:
        raise UsageError("give --key-file or --insecure-unsigned, not both")
    key = None
    if not args.insecure_unsigned:
        if not args.key_file:
            raise UsageError("no signing key: give --key-file F (create one with python -m station.link.keygen F) "
                             "or --insecure-unsigned for a test link")
        key = load_key_file(args.key_file)
    source_keys = {}
    if key is not None:
        if args.fix_key_file:
            source_keys[POSITIONING_SYSTEM_ID] = load_key_file(args.fix_key_file)
        elif not args.allow_unsigned_fixes:
            raise UsageError("no key for the target fixes: give --fix-key-file F (the positioning system's key; "
                             "create one with python -m station.link.keygen F) or --allow-unsigned-fixes")
    clock = WallClock()
    noise = io.StringIO()  # mavutil prints its connection retries to stdout
    try:
        with contextlib.redirect_stdout(noise):
            return open_link(args.link, key=key, signing=key is not None, tlog=tlog,
                             unsigned_msgids=station_unsigned_msgids(args.allow_unsigned_fixes),
                             source_keys=source_keys, clock_10us=clock.signing_timestamp_10us,
                             new_stream_max_age_10us=int(NEW_STREAM_MAX_AGE_S * 100_000))
    except (ValueError, LinkError) as exc:
        raise UsageError(f"--link {args.link}: {exc}") from None


def _run(args: argparse.Namespace, out: TextIO) -> int:
    try:
        config = RuntimeConfig(rate_hz=args.rate_hz, obstacle_rate_hz=min(2.0, args.rate_hz),
                               heartbeat_rate_hz=min(1.0, args.rate_hz), arm=not args.no_arm,
                               stop_confirm_s=STOP_CONFIRM_S)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    mission = load_mission(args.mission)
    robot_ids = _mission_robot_ids(args.robot_ids, mission.robot_count)
    tlog = _tlog_path(args.log) if args.log else None
    display = _Display(out, args.quiet)
    link = _open(args, tlog)
    stop_requested: list[int] = []
    unheard: list[str] = []  # set when no robot reported within --robot-timeout

    def request_stop(signum: int, frame: FrameType | None) -> None:
        if stop_requested:  # a second Ctrl-C: do not wait for the cycle to end
            raise KeyboardInterrupt
        stop_requested.append(signum)

    display.message(f"mission {mission.name} ({mission.kind}) over {args.link}"
                    + (f", logging to {tlog}" if tlog else ""))
    if args.allow_unsigned_fixes and not args.insecure_unsigned:
        display.message("WARNING: --allow-unsigned-fixes: unsigned target fixes are accepted; anyone who can inject "
                        "packets on this link can steer the cluster (within the tracker's speed bound)")
    clock = WallClock()

    def new_runtime(flown: Mission) -> StationRuntime:
        return StationRuntime(link, flown, clock, robot_ids=robot_ids, config=config, log=display.message)

    try:
        runtime = new_runtime(mission)
        operator = viz_options.open_operator(args, runtime, mission_path=Path(args.mission), new_runtime=new_runtime,
                                             tlog=tlog, log=display.message)
    except ValueError as exc:  # bad robot ids, a port in use, a bad console token file
        link.close()
        raise UsageError(str(exc)) from None
    started = time.monotonic()

    def on_cycle(status: RuntimeStatus) -> None:
        display.status(status)
        if not unheard and time.monotonic() - started > args.robot_timeout and not any(
                r.states_received for r in status.robots):
            unheard.append(_unheard_reason(args, status))

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        loop = operator.run if operator is not None else runtime.run  # the operator: console commands, e-stop
        status = loop(args.duration, should_stop=lambda: bool(stop_requested or unheard), on_cycle=on_cycle)
    except KeyboardInterrupt:  # a second Ctrl-C; run() has stopped the robots
        status = (operator.runtime if operator is not None else runtime).status()  # a new one after a re-arm
    except LinkError as exc:
        display.message(f"error: link failed: {exc}")
        return EXIT_LINK_FAILED
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if operator is not None:
            operator.close()
        link.close()
    if unheard:
        display.message(f"error: {unheard[0]}")
        return EXIT_LINK_FAILED
    display.message(f"{'interrupted' if stop_requested else 'done'} after {status.cycles} cycles; "
                    f"sent {status.link.sent_packets}, received {status.link.rx_accepted}, "
                    f"rejected {status.link_rejected}, fixes {status.fixes_used} used, "
                    f"{status.fixes_rejected_total} rejected {status.fixes_rejected or ''}, "
                    f"overruns {status.overruns}")
    return EXIT_OK


def _unheard_reason(args: argparse.Namespace, status: RuntimeStatus) -> str:
    """One line: no robot reported, with what the link did see (nothing at all, or only rejected packets)."""
    seen = f"received {status.link.rx_accepted} messages, rejected {status.link_rejected}"
    hint = ("check that the key file is the robots' one" if status.link_rejected else
            "check the URL (a listener, tcp:HOST:PORT, serial device), that the robots run, and the --robot-ids")
    return f"no robot heard within {args.robot_timeout:g} s on {args.link} ({seen}): {hint}"


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    """Run the CLI; returns the exit status (see the module docstring)."""
    stream = out or sys.stderr
    try:
        args = build_parser().parse_args(argv)
        return _run(args, stream)
    except (UsageError, MissionError, KeyFileError) as exc:
        print(f"station: error: {exc}", file=stream, flush=True)
        return EXIT_USAGE
