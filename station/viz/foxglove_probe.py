"""A minimal client of the Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1 or foxglove.websocket.v1), on
aiohttp in a thread: subscribes to every channel the server advertises and counts (and keeps the last of) the
messages of each topic. For benchmarks and tests that need a real subscriber: a server with no subscriber logs nothing.

    probe = FoxgloveProbe("ws://127.0.0.1:8765"); probe.start()
    ...; probe.counts["/station/scene"]; probe.stop()
"""

from __future__ import annotations

import asyncio
import json
import struct
import threading
from collections import Counter

import aiohttp

__all__ = ["FoxgloveProbe"]

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
OP_MESSAGE_DATA = 0x01
HEADER = struct.Struct("<BIQ")  # opcode, subscription id, log time (ns)


class FoxgloveProbe:
    """See the module docstring. ``counts`` and ``last`` are filled from the probe's thread."""

    def __init__(self, url: str, timeout_s: float = 10.0) -> None:
        self.url = url
        self.timeout_s = timeout_s
        self.counts: Counter[str] = Counter()
        self.last: dict[str, tuple[int, bytes]] = {}
        self.schemas: dict[str, str] = {}
        self.error: str | None = None
        self._topics: dict[int, str] = {}
        self._stop = threading.Event()
        self._subscribed = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), name="foxglove-probe", daemon=True)

    def start(self) -> FoxgloveProbe:
        """Connect and subscribe (waits up to timeout_s for the first advertisement)."""
        self._thread.start()
        self._subscribed.wait(self.timeout_s)
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(self.timeout_s)

    async def _main(self) -> None:
        try:
            async with aiohttp.ClientSession() as session, session.ws_connect(
                    self.url, protocols=SUBPROTOCOLS, max_msg_size=0) as ws:
                next_id = 1
                while not self._stop.is_set():
                    try:
                        msg = await ws.receive(timeout=0.2)
                    except TimeoutError:
                        continue
                    if msg.type == aiohttp.WSMsgType.TEXT:
                        data = json.loads(msg.data)
                        if data.get("op") == "advertise":
                            subs = []
                            for channel in data["channels"]:
                                self._topics[next_id] = channel["topic"]
                                self.schemas[channel["topic"]] = channel.get("schemaName", "")
                                subs.append({"id": next_id, "channelId": channel["id"]})
                                next_id += 1
                            await ws.send_str(json.dumps({"op": "subscribe", "subscriptions": subs}))
                            self._subscribed.set()
                    elif msg.type == aiohttp.WSMsgType.BINARY and msg.data[0] == OP_MESSAGE_DATA:
                        _, sub, t_ns = HEADER.unpack_from(msg.data)
                        topic = self._topics.get(sub, "?")
                        self.counts[topic] += 1
                        self.last[topic] = (t_ns, bytes(msg.data[HEADER.size:]))
                    elif msg.type in (aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR):
                        break
        except (aiohttp.ClientError, OSError) as exc:
            self.error = str(exc)
            self._subscribed.set()
