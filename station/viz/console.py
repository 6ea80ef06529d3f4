"""The operator console's server: a small page (plain JS and a canvas, every asset served from here) and one
WebSocket per browser, on aiohttp in a thread of its own.

Security: it binds where it is told (the CLIs default to loopback and warn about anything else). Every control
message carries the console token and is checked (constant-time) before anything happens; without the token the
page is view-only. A WebSocket whose Origin header is not this console's own origin is refused (a page of another
site cannot drive it through the operator's browser); clients that send no Origin (tools, not browsers) can watch
and, with the token, control. The pages are served with a strict Content-Security-Policy and may not be framed.

    server = ConsoleServer("127.0.0.1", 8080, token=token, state=lambda: {...}, control=handle)
    port = server.start()          # binds now (a port in use raises ConsoleError), serves from a thread
    ...
    server.stop()

``state()`` is called in the server's thread at STATE_RATE_HZ and must return a JSON-able dict (the same object
when nothing changed: it is not encoded again), unless the owner pushes each new state (``server.push(state)``,
from its own thread: no polling, and the state is encoded where it was built); ``control(message)``
(None: no controls at all) is called in the server's thread with a validated control message and returns None or
an error text; it must only hand the command over to the station's own thread.

A pushed state goes out whole to a browser that connects and otherwise without the parts that did not change
since the last push (STICKY_KEYS: the mission list, the obstacles, the events; the page keeps what it has).
``post(fn, *args)`` runs a function in the server's thread (its event loop): the publishing worker's jobs run
there (PublishWorker.run_in), so one thread wakes for a batch of cycles and the state it builds is sent at once.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import json
import math
import os
import secrets
import socket
import stat
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import orjson
from aiohttp import WSMsgType, web

__all__ = ["COMMANDS", "STATE_RATE_HZ", "ConsoleError", "ConsoleServer", "load_token_file", "new_token"]

STATE_RATE_HZ = 5.0  # the page draws every frame the browser paints; the positions it shows come at this rate
POLL_FALLBACK_S = 1.0  # state() is polled when no push came for this long
STATIC_DIR = Path(__file__).with_name("static")
ASSETS = {"/": ("index.html", "text/html"), "/console.js": ("console.js", "text/javascript"),
          "/console.css": ("console.css", "text/css")}
STICKY_KEYS = ("missions", "mission", "obstacles", "events", "body_radius_m")  # sent when they change
MAX_MESSAGE_BYTES = 4096
MIN_TOKEN_CHARS = 16
MAX_TOKEN_CHARS = 256
# Control commands and their arguments: pilot axes are five numbers in [-1, 1]; mission a name the state offers.
COMMANDS = ("estop", "pause", "resume", "mission", "pilot", "pilot_end")
SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; "
                               "img-src 'self' data:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'",
    "X-Frame-Options": "DENY",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}


class ConsoleError(ValueError):
    """The console cannot start (address in use, bad token file); str() is one line."""


def new_token() -> str:
    """A fresh random console token (128 bits, URL-safe)."""
    return secrets.token_urlsafe(16)


def load_token_file(path: Path) -> str:
    """The token in ``path`` (surrounding whitespace stripped); the file must be readable by its owner only and
    hold MIN_TOKEN_CHARS..MAX_TOKEN_CHARS printable characters. Raises ConsoleError."""
    try:
        mode = path.stat().st_mode
        text = path.read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConsoleError(f"--console-token-file {path}: cannot read: {getattr(exc, 'strerror', None) or exc}") \
            from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConsoleError(f"--console-token-file {path}: readable by others (mode {stat.S_IMODE(mode):o}); "
                           f"chmod 600 {path}")
    if not MIN_TOKEN_CHARS <= len(text) <= MAX_TOKEN_CHARS or not text.isprintable() or any(c.isspace() for c in text):
        raise ConsoleError(f"--console-token-file {path}: the token must be {MIN_TOKEN_CHARS}..{MAX_TOKEN_CHARS} "
                           "printable characters without spaces")
    return text


def check_control(message: Any, token: str | None) -> tuple[dict[str, Any] | None, str | None]:
    """Validate a control message: (the message, None) or (None, why it is refused). The token is compared in
    constant time; a console without a token refuses every control."""
    if not isinstance(message, dict) or message.get("type") != "control":
        return None, "not a control message"
    given = message.get("token")
    if token is None or not isinstance(given, str) or not hmac.compare_digest(given.encode(), token.encode()):
        return None, "not authorized: the console token is missing or wrong"
    command = message.get("command")
    if command not in COMMANDS:
        return None, f"unknown command {command!r}"
    if command == "pilot":
        axes = message.get("axes")
        if not (isinstance(axes, list) and len(axes) == 5 and all(
                isinstance(a, int | float) and not isinstance(a, bool) and math.isfinite(a) and -1.0 <= a <= 1.0
                for a in axes)):
            return None, "pilot: axes must be five numbers in [-1, 1]"
    if command == "mission" and not isinstance(message.get("name"), str):
        return None, "mission: name must be a string"
    return message, None


class ConsoleServer:
    """See the module docstring."""

    def __init__(self, host: str, port: int, *, token: str | None, state: Callable[[], dict[str, Any]],
                 control: Callable[[dict[str, Any]], str | None] | None, title: str = "clusterspace console",
                 log: Callable[[str], None] | None = None) -> None:
        self.host, self.port = host, port
        self.token = token if control is not None else None
        self._state = state
        self._control = control
        self.title = title
        self._log = log or (lambda text: None)
        self._assets = {route: (STATIC_DIR.joinpath(name).read_bytes(), ctype) for route, (name, ctype) in
                        ASSETS.items()}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._runner: web.AppRunner | None = None
        self._clients: set[web.WebSocketResponse] = set()
        self._ready = threading.Event()
        self._stopping: asyncio.Event | None = None
        self.cpu_s = 0.0  # the CPU time of the server's thread, known once it ended (stop())
        self._pushed_at = -math.inf  # monotonic time of the last push()
        self._full: dict[str, Any] | None = None  # the last state pushed, whole (a browser that connects gets it)
        self._sticky: dict[str, Any] = {}  # the STICKY_KEYS' values last pushed
        self._push_lock = threading.Lock()
        self._loop_thread: int | None = None  # the server thread's ident while its loop accepts post()
        self._post_lock = threading.Lock()
        self._sends: set[asyncio.Future[None]] = set()
        self.controls_accepted = 0
        self.controls_refused = 0
        self.origins_refused = 0

    # -- life cycle ----------------------------------------------------------------------------------------------
    def start(self) -> int:
        """Bind (raises ConsoleError) and serve from a thread; returns the port."""
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.host, self.port))
            sock.listen(16)
        except OSError as exc:
            sock.close()
            raise ConsoleError(f"console: cannot listen on {self.host}:{self.port}: {exc.strerror or exc}") from None
        sock.setblocking(False)
        self.port = sock.getsockname()[1]
        self._thread = threading.Thread(target=self._main, args=(sock,), name="console", daemon=True)
        self._thread.start()
        if not self._ready.wait(10.0):
            raise ConsoleError("console: the server thread did not start within 10 s")
        return self.port

    def stop(self) -> None:
        """Close every client and the server; safe to call twice."""
        loop, thread = self._loop, self._thread
        if loop is None or thread is None:
            return
        if self._stopping is not None:
            loop.call_soon_threadsafe(self._stopping.set)
        thread.join(10.0)
        self._loop = self._thread = None

    @property
    def clients(self) -> int:
        """Browsers (WebSockets) connected now."""
        return len(self._clients)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    # -- the server's thread ---------------------------------------------------------------------------------------
    def _main(self, sock: socket.socket) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        self._loop_thread = threading.get_ident()
        try:
            loop.run_until_complete(self._serve(sock))
        finally:
            with self._post_lock:  # from now on post() refuses; what it accepted runs before the loop closes
                self._loop_thread = None
            loop.run_until_complete(asyncio.sleep(0))
            loop.close()
            self.cpu_s = time.thread_time()

    async def _serve(self, sock: socket.socket) -> None:
        self._stopping = asyncio.Event()
        app = web.Application(client_max_size=MAX_MESSAGE_BYTES)
        app.router.add_get("/ws", self._websocket)
        for route in self._assets:
            app.router.add_get(route, self._asset)
        app.router.add_get("/favicon.ico", self._no_icon)
        runner = self._runner = web.AppRunner(app, access_log=None, handle_signals=False, shutdown_timeout=1.0)
        await runner.setup()
        await web.SockSite(runner, sock).start()
        self._ready.set()
        pusher = asyncio.ensure_future(self._push_state())
        try:
            await self._stopping.wait()
        finally:
            pusher.cancel()
            for ws in list(self._clients):
                await ws.close()
            await runner.cleanup()

    async def _no_icon(self, request: web.Request) -> web.Response:
        return web.Response(status=204, headers=SECURITY_HEADERS)

    async def _asset(self, request: web.Request) -> web.Response:
        body, ctype = self._assets[request.path]
        return web.Response(body=body, content_type=ctype, headers=SECURITY_HEADERS)

    def _origin_ok(self, request: web.Request) -> bool:
        """No Origin (not a browser), or the page's own origin: http://HOST:PORT as the browser reached this server,
        HOST an IP address or localhost (a DNS name could be rebound to this machine by another site)."""
        origin = request.headers.get("Origin")
        if origin is None:
            return True
        host, _, port = request.host.rpartition(":")
        if origin != f"http://{request.host}" or port != str(self.port):
            return False
        name = host[1:-1] if host.startswith("[") and host.endswith("]") else host
        if name == "localhost":
            return True
        try:
            ipaddress.ip_address(name)
        except ValueError:
            return False
        return True

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        if not self._origin_ok(request):
            self.origins_refused += 1
            self._log(f"console: refused a WebSocket from origin {request.headers.get('Origin')!r}")
            return web.Response(status=403, text="forbidden origin\n")
        # No permessage-deflate (aiohttp's default when the browser offers it): on loopback it only costs the
        # station's CPU, a state message's compression taking longer than its sending.
        ws = web.WebSocketResponse(max_msg_size=MAX_MESSAGE_BYTES, heartbeat=10.0, compress=False)
        await ws.prepare(request)
        self._clients.add(ws)
        try:
            await ws.send_str(json.dumps({"type": "hello", "title": self.title,
                                          "controls": self._control is not None}))
            if self._full is not None:
                await ws.send_frame(self._encode(self._full), WSMsgType.TEXT)
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                await self._on_message(ws, msg.data)
        finally:
            self._clients.discard(ws)
        return ws

    async def _on_message(self, ws: web.WebSocketResponse, data: str) -> None:
        try:
            message = json.loads(data)
        except ValueError:
            message = None
        if isinstance(message, dict) and message.get("type") == "auth":
            given = message.get("token")
            ok = self.token is not None and isinstance(given, str) and hmac.compare_digest(given.encode(),
                                                                                          self.token.encode())
            await ws.send_str(json.dumps({"type": "auth", "ok": ok}))
            return
        checked, error = check_control(message, self.token)
        if checked is None or self._control is None:
            self.controls_refused += 1
            await ws.send_str(json.dumps({"type": "result", "ok": False, "error": error or "no controls here"}))
            return
        error = self._control(checked)
        if error is None:
            self.controls_accepted += 1
        else:
            self.controls_refused += 1
        if error is not None or checked["command"] != "pilot":  # pilot commands come 10 times a second: no echo
            await ws.send_str(json.dumps({"type": "result", "ok": error is None, "command": checked["command"],
                                          "error": error}))

    def post(self, fn: Callable[..., None], *args: object) -> bool:
        """Run ``fn(*args)`` in the server's thread, soon (any thread); False when the server is not running (then
        nothing is run)."""
        with self._post_lock:
            loop = self._loop
            if loop is None or self._loop_thread is None:
                return False
            loop.call_soon_threadsafe(fn, *args)
            return True

    @staticmethod
    def _encode(state: dict[str, Any]) -> bytes:
        return orjson.dumps({"type": "state", **state}, option=orjson.OPT_SERIALIZE_NUMPY)

    def push(self, state: dict[str, Any]) -> None:
        """Send ``state`` to every browser now (any thread; encoded in the caller's, without the STICKY_KEYS that
        did not change): an owner that has a new state at STATE_RATE_HZ pushes it, and the server polls
        ``state()`` only when no push came for a while (POLL_FALLBACK_S). Nothing happens while no browser is
        connected."""
        loop = self._loop
        if loop is None or not self._clients:
            return
        with self._push_lock:
            sticky = self._sticky
            delta = {k: v for k, v in state.items() if k not in STICKY_KEYS or k not in sticky or sticky[k] != v}
            sticky.update((k, state[k]) for k in STICKY_KEYS if k in delta)
            self._full = state
        data = self._encode(delta)
        self._pushed_at = time.monotonic()
        if threading.get_ident() == self._loop_thread:  # a job of the publishing worker (post)
            self._send_all(data)
            return
        try:
            loop.call_soon_threadsafe(self._send_all, data)
        except RuntimeError:  # the loop closed meanwhile (stop())
            pass

    def _send_all(self, data: bytes) -> None:
        """In the server's thread: one text frame (data is UTF-8 already) to every browser."""
        for ws in list(self._clients):
            if not ws.closed:
                self._sends.add(task := asyncio.ensure_future(self._send(ws, data)))
                task.add_done_callback(self._sends.discard)

    async def _send(self, ws: web.WebSocketResponse, data: bytes) -> None:
        try:
            await ws.send_frame(data, WSMsgType.TEXT)
        except ConnectionError:
            self._clients.discard(ws)

    async def _push_state(self) -> None:
        """Poll state() at STATE_RATE_HZ while nobody pushes (see push); while pushes come, wake only to check
        that they still do (every POLL_FALLBACK_S)."""
        period = 1.0 / STATE_RATE_HZ
        last: tuple[Any, bytes] | None = None  # the last state and its text: an unchanged state is not encoded again
        while True:
            since_push = time.monotonic() - self._pushed_at
            await asyncio.sleep(max(period, POLL_FALLBACK_S - since_push))
            if not self._clients or time.monotonic() - self._pushed_at < POLL_FALLBACK_S:
                continue
            try:
                state = self._state()
                if last is None or state is not last[0]:
                    last = (state, self._encode(state))
            except Exception as exc:  # a state provider's bug must not end the console
                self._log(f"console: state unavailable: {exc}")
                continue
            with self._push_lock:
                self._full, self._sticky = state, {k: state[k] for k in STICKY_KEYS if k in state}
            self._send_all(last[1])


def describe(server: ConsoleServer) -> str:
    """The line to print at start: where to open the console, with the token in the URL's fragment (a fragment is
    never sent to the server, so it appears in no request log)."""
    if server.token is None:
        return f"console (view only): {server.url}"
    return f"console: {server.url}#token={server.token}  (controls need this token; without it the page is view-only)"


def token_for(path: str | os.PathLike[str] | None) -> str:
    """The console token: from the file when given (load_token_file), else a new random one."""
    return load_token_file(Path(path)) if path else new_token()
