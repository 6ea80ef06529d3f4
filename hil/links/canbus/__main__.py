"""Command line: ``python -m hil.links.canbus serve PATH [--bitrate N] [--data-bitrate N] [--log FILE]
[--duration S]``."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

from hil.links.canbus.server import POLL_SLICE_S, BusServer
from station.validation import positive_float, positive_int


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.links.canbus", description="user-space CAN FD bus")
    sub = parser.add_subparsers(dest="command", required=True)
    serve = sub.add_parser("serve", help="run a bus server on a Unix SOCK_SEQPACKET path until SIGINT/SIGTERM")
    serve.add_argument("path", help="socket path (at most 107 bytes)")
    serve.add_argument("--bitrate", type=positive_int, help="nominal bitrate in bit/s (default: no delay)")
    serve.add_argument("--data-bitrate", type=positive_int, help="data-phase bitrate of BRS frames in bit/s")
    serve.add_argument("--log", help="append a candump -L log to this file")
    serve.add_argument("--channel-name", default="vcan0", help="channel name in the log (default vcan0)")
    serve.add_argument("--duration", type=positive_float, help="stop after this many seconds")
    args = parser.parse_args(argv)

    try:
        server = BusServer(args.path, bitrate=args.bitrate, data_bitrate=args.data_bitrate, log_path=args.log,
                           channel_name=args.channel_name)
        server.open()
    except (ValueError, OSError) as exc:
        print(f"hil.links.canbus: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    rate = f"{args.bitrate} bit/s" if args.bitrate else "no bit-time delay"
    print(f"hil.links.canbus: serving {args.path} ({rate})", flush=True)
    deadline = time.monotonic() + args.duration if args.duration else None
    try:
        while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
            server.poll(POLL_SLICE_S)
    finally:
        server.close()
    c = server.counters
    print(f"hil.links.canbus: stopped: {c.frames_on_bus} frames on the bus, {c.deliveries} deliveries, "
          f"{c.malformed} malformed dropped, {c.overruns} overruns, {c.clients_total} clients", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
