"""The console server without a browser: its assets and headers, the token on every control message, the Origin
check, the token file's checks, and the one-line errors and warnings of the command lines."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import aiohttp
import pytest

from station.viz.console import ConsoleError, ConsoleServer, check_control, load_token_file
from station.viz.sinks import is_loopback, url_host, warn_if_exposed

REPO = Path(__file__).resolve().parents[2]
TOKEN = "a-console-token-for-tests-42"


@pytest.fixture
def server() -> Any:
    received: list[dict[str, Any]] = []

    def control(message: dict[str, Any]) -> str | None:
        received.append(message)
        return None

    srv = ConsoleServer("127.0.0.1", 0, token=TOKEN, state=lambda: {"t_s": 1.5, "robots": []}, control=control)
    srv.start()
    srv.received = received  # type: ignore[attr-defined]
    yield srv
    srv.stop()
    srv.stop()  # twice is fine


async def _exchange(url: str, messages: list[dict[str, Any]], origin: str | None = None) -> list[dict[str, Any]]:
    headers = {"Origin": origin} if origin else {}
    out: list[dict[str, Any]] = []
    async with aiohttp.ClientSession() as session, session.ws_connect(url, headers=headers) as ws:
        for message in messages:
            await ws.send_str(json.dumps(message))
        while len([m for m in out if m["type"] in ("result", "auth")]) < len(messages):
            out.append(json.loads((await ws.receive(timeout=5.0)).data))
    return out


def _ws(server: ConsoleServer) -> str:
    return f"ws://127.0.0.1:{server.port}/ws"


def test_assets_are_served_with_a_strict_policy_and_nothing_else(server) -> None:
    async def get(path: str) -> tuple[int, dict[str, str], bytes]:
        async with aiohttp.ClientSession() as s, s.get(f"http://127.0.0.1:{server.port}{path}") as r:
            return r.status, dict(r.headers), await r.read()

    status, headers, body = asyncio.run(get("/"))
    assert status == 200 and b"<canvas" in body
    assert "script-src 'self'" in headers["Content-Security-Policy"] and headers["X-Frame-Options"] == "DENY"
    for path in ("/console.js", "/console.css"):
        assert asyncio.run(get(path))[0] == 200
    for path in ("/../signing.key", "/station.tlog", "/static/console.js"):
        assert asyncio.run(get(path))[0] == 404
    assert b"http://" not in asyncio.run(get("/"))[2].replace(b"http://www.w3.org", b"")  # no CDN, no remote asset


def test_every_control_needs_the_token_and_only_valid_ones_reach_the_station(server) -> None:
    replies = asyncio.run(_exchange(_ws(server), [
        {"type": "control", "command": "estop"},
        {"type": "control", "command": "estop", "token": TOKEN + "x"},
        {"type": "control", "command": "pause", "token": TOKEN},
        {"type": "control", "command": "pilot", "token": TOKEN, "axes": [2, 0, 0, 0, 0]},
        {"type": "control", "command": "self-destruct", "token": TOKEN},
        {"type": "auth", "token": "wrong"},
    ]))
    results = [m for m in replies if m["type"] in ("result", "auth")]
    assert [m["ok"] for m in results] == [False, False, True, False, False, False]
    assert "not authorized" in results[0]["error"] and "not authorized" in results[1]["error"]
    assert [m["command"] for m in server.received] == ["pause"]
    assert server.controls_refused == 4 and server.controls_accepted == 1
    assert replies[0]["type"] == "hello" and replies[0]["controls"] is True


def test_a_websocket_from_another_origin_is_refused(server) -> None:
    with pytest.raises(aiohttp.WSServerHandshakeError) as err:
        asyncio.run(_exchange(_ws(server), [{"type": "auth", "token": TOKEN}], origin="http://evil.example"))
    assert err.value.status == 403
    with pytest.raises(aiohttp.WSServerHandshakeError):  # same port, a DNS name: could be rebound here
        asyncio.run(_exchange(_ws(server), [], origin=f"http://evil.example:{server.port}"))
    ok = asyncio.run(_exchange(_ws(server), [{"type": "auth", "token": TOKEN}],
                               origin=f"http://127.0.0.1:{server.port}"))
    assert ok[-1] == {"type": "auth", "ok": True}
    assert server.origins_refused == 2 and not server.received


def test_the_state_is_pushed_to_watchers_without_a_token(server) -> None:
    async def first_state() -> dict[str, Any]:
        async with aiohttp.ClientSession() as s, s.ws_connect(_ws(server)) as ws:
            for _ in range(30):
                msg = json.loads((await ws.receive(timeout=5.0)).data)
                if msg["type"] == "state":
                    return msg
        raise AssertionError("no state")

    assert asyncio.run(first_state()) == {"type": "state", "t_s": 1.5, "robots": []}


def test_check_control_validates_arguments() -> None:
    ok, err = check_control({"type": "control", "command": "pilot", "token": TOKEN, "axes": [0.5, -1, 0, 0, 1]},
                            TOKEN)
    assert ok is not None and err is None
    for bad in ({"type": "control", "command": "pilot", "token": TOKEN, "axes": [0, 0, 0, float("nan"), 0]},
                {"type": "control", "command": "pilot", "token": TOKEN, "axes": [True, 0, 0, 0, 0]},
                {"type": "control", "command": "mission", "token": TOKEN, "name": 3}, ["control"], None):
        assert check_control(bad, TOKEN)[0] is None, bad
    assert check_control({"type": "control", "command": "pause", "token": TOKEN}, None)[0] is None


def test_token_files_must_be_private_and_long_enough(tmp_path: Path) -> None:
    good = tmp_path / "good"
    good.write_text(TOKEN + "\n")
    good.chmod(0o600)
    assert load_token_file(good) == TOKEN
    for name, text, mode, why in (("open", TOKEN, 0o644, "readable by others"), ("short", "abc", 0o600, "16.."),
                                  ("spaces", "a token with spaces in it", 0o600, "without spaces")):
        path = tmp_path / name
        path.write_text(text)
        path.chmod(mode)
        with pytest.raises(ConsoleError, match=why):
            load_token_file(path)
    with pytest.raises(ConsoleError, match="cannot read"):
        load_token_file(tmp_path / "missing")


def test_addresses_and_the_non_loopback_warning() -> None:
    assert url_host("127.0.0.1") == "127.0.0.1" and url_host("::1") == "[::1]"
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("192.0.2.10") and not is_loopback("0.0.0.0")
    said: list[str] = []
    warn_if_exposed("the console", "127.0.0.1", 8080, said.append)
    assert not said
    warn_if_exposed("the console", "0.0.0.0", 8080, said.append)
    assert len(said) == 1 and "not on loopback" in said[0]


@pytest.mark.parametrize(("args", "expected"), [
    (["--console", "127.0.0.1"], "argument --console: must be HOST:PORT"),
    (["--foxglove", "localhost:99999"], "argument --foxglove: the port must be a whole number 0..65535, got '99999'"),
    (["--console-token-file", "/nonexistent"], "--console-token-file needs --console"),
    (["--console", "127.0.0.1:0", "--console-token-file", "/nonexistent"], "--console-token-file /nonexistent: cannot"),
])
def test_station_refuses_bad_viz_options_in_one_line(tmp_path: Path, args: list[str], expected: str) -> None:
    key = tmp_path / "k"
    subprocess.run([sys.executable, "-m", "station.link.keygen", str(key)], check=True, capture_output=True)
    proc = subprocess.run([sys.executable, "-m", "station", "--link", "udpin:127.0.0.1:0", "--mission",
                           "station/missions/escort.toml", "--key-file", str(key), "--allow-unsigned-fixes",
                           "--duration", "1", *args],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.startswith("station: error")]
    assert len(lines) == 1 and expected in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
