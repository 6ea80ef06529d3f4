"""A view-only client of the operator console's WebSocket (no Origin header: not a browser), on aiohttp in a thread:
keeps every state the console pushes with its arrival time (time.monotonic) and every raw frame. For benchmarks and
tests that need a real console client: a console with none connected builds no state.

    probe = ConsoleProbe("ws://127.0.0.1:8080/ws").start()
    ...; probe.states[-1]; probe.stop()
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from typing import Any

import aiohttp

__all__ = ["ConsoleProbe"]

RECEIVE_SLICE_S = 0.5  # the client checks stop() at least this often
STOP_JOIN_S = 10.0


class ConsoleProbe:
    """states: (arrival time, the state message) for every state received; raw: every text frame as sent."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.states: list[tuple[float, dict[str, Any]]] = []
        self.raw: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), name="console-probe", daemon=True)

    async def _main(self) -> None:
        async with aiohttp.ClientSession() as session, session.ws_connect(self.url) as ws:
            while not self._stop.is_set():
                try:
                    msg = await ws.receive(timeout=RECEIVE_SLICE_S)
                except TimeoutError:
                    continue
                if msg.type != aiohttp.WSMsgType.TEXT:
                    return
                self.raw.append(msg.data)
                data = json.loads(msg.data)
                if data.get("type") == "state":
                    self.states.append((time.monotonic(), data))

    def start(self) -> ConsoleProbe:
        self._thread.start()
        return self

    def stop(self) -> None:
        """End the client and wait for its thread (bounded); safe to call twice."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(STOP_JOIN_S)
