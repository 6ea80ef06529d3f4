"""The station CLI's visualization options: --foxglove HOST:PORT, --console HOST:PORT, --console-token-file F, and
the MCAP file that --log DIR writes beside the .tlog (same name, .mcap; wall-clock time stamps; --no-mcap: none).
The Foxglove SDK and aiohttp are imported only when an option asks for them."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from station.missions import Mission
from station.runtime import StationRuntime
from station.validation import host_port

if TYPE_CHECKING:
    from station.viz.operator import StationOperator

__all__ = ["add_arguments", "open_operator"]

VIEW_ENCODERS = ("station.viz.station_view",)  # the module of the encoders the station's view hands over


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options, for ``python -m station``."""
    parser.add_argument("--foxglove", metavar="HOST:PORT", type=host_port, help=(
        "serve the live view to Foxglove (WebSocket, e.g. 127.0.0.1:8765; the layout is docs/foxglove/"
        "clusterspace.json); a non-loopback address is warned about"))
    parser.add_argument("--console", metavar="HOST:PORT", type=host_port, help=(
        "serve the operator console (browser) on HOST:PORT, e.g. 127.0.0.1:8080; prints its URL with the token"))
    parser.add_argument("--console-token-file", metavar="F", help=(
        "the console token (a file readable by its owner only; default: a new random token, printed)"))
    parser.add_argument("--no-mcap", action="store_true", help="with --log, write no .mcap beside the .tlog")


def open_operator(args: argparse.Namespace, runtime: StationRuntime, *, mission_path: Path,
                  new_runtime: Callable[[Mission], StationRuntime], tlog: Path | None,
                  log: Callable[[str], None]) -> StationOperator | None:
    """The StationOperator the options ask for (None when they ask for nothing). Raises BindError or ConsoleError
    (ValueErrors, one line) for a port in use or a bad token file; nothing is left open then."""
    if args.console_token_file and not args.console:
        raise ValueError("--console-token-file needs --console HOST:PORT")
    if args.no_mcap:
        tlog = None
    if not (args.foxglove or args.console or tlog):
        return None
    from station.viz.console import token_for
    from station.viz.operator import StationOperator, mission_choices
    from station.viz.recorder import RecorderSink
    from station.viz.sinks import ViewSink, VizSink, warn_if_exposed

    token = token_for(args.console_token_file) if args.console else None
    # The file and the Foxglove server are a recorder process's (station.viz.recorder): the station's threads only
    # hand its cycles over; the console, which steers, stays here.
    sink: ViewSink = RecorderSink(threaded=True, preload=VIEW_ENCODERS) if tlog is not None or args.foxglove \
        else VizSink()
    operator = None
    try:
        if args.foxglove is not None:
            warn_if_exposed("the Foxglove server", *args.foxglove, log)
        if isinstance(sink, RecorderSink):
            port = sink.start(mcap_path=None if tlog is None else tlog.with_suffix(".mcap"), serve=args.foxglove)
            if sink.mcap_path is not None:
                log(f"writing the visualization to {sink.mcap_path}")
            if args.foxglove is not None:
                log(f"Foxglove: open a connection to ws://{args.foxglove[0]}:{port} "
                    "(layout docs/foxglove/clusterspace.json)")
        offset = time.time() - runtime.clock.now_s()
        operator = StationOperator(runtime, new_runtime=new_runtime, missions=mission_choices(runtime.mission,
                                   mission_path), sink=sink, log=log, time_offset_s=offset)
        if args.console is not None and token is not None:
            operator.start_console(*args.console, token)
    except BaseException:
        if operator is not None:
            operator.close()
        sink.close()
        raise
    return operator
