"""The operator console in a real browser: Debian's chromium, headless, driven by Selenium through Debian's
chromium-driver, against `python -m hil serve` (the real firmware, paced to the wall clock) and a separately
started `python -m station --console ...`. The HIL's ground truth comes from hil serve's own console stream (view
only), read here with aiohttp: the page shows every robot moving; a control without the token changes nothing;
piloting keys move the true centroid the commanded way; e-stop stops every robot within 0.5 s of the click.
The console traffic, the station's MCAP and hil serve's run.mcap never carry the signing key.

Made for a loaded machine: the only time bound checked is the e-stop's 0.5 s, on the ground truth's simulated time
(the click is placed on it through the wall-clock time the HIL reports with each state); every other wait is for
a condition, bounded by a generous WAIT_S, and says what it waited for when it gives up."""

from __future__ import annotations

import asyncio
import base64
import json
import math
import os
import select
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import aiohttp
import pytest
from mcap.reader import make_reader

from hil.run.firmware import HOST_BINARY
from hil.run.scenario import load_scenario
from station.constants import STATION_RATE_HZ as STATION_HZ
from station.viz.channels import SCENE_RATE_HZ
from station.viz.console_probe import ConsoleProbe

pytestmark = pytest.mark.slow  # real firmware runs: left out of make test-fast

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "hil/scenarios/faults/nominal.toml"  # the escort, starting in formation: short transient
CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--window-size=1320,820")
STARTUP_TIMEOUT_S = 120.0
WAIT_S = 90.0  # any wait for a condition: generous, for a machine shared with other test runs
RUN_S = 1800  # hil serve's and the station's duration: the fixture ends both long before
ESTOP_WITHIN_S = 0.5
STOPPED_MPS = 0.02  # a robot slower than this counts as stopped (moving robots here go 0.1-0.4 m/s)
MIN_SPAN_S = 0.05  # two ground-truth states at least this far apart in simulated time give a speed


def _end(proc: subprocess.Popen[bytes], how: int) -> None:
    """End a process we started, by its PID: ``how`` (SIGINT for hil serve, which then ends its firmware and
    finishes its files; SIGTERM for the station, which stops the robots first), SIGKILL after 20 s."""
    if proc.poll() is None:
        proc.send_signal(how)
        try:
            proc.wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10.0)


def _lines_until(proc: subprocess.Popen[bytes], marker: str, timeout_s: float, seen: list[str]) -> str:
    """Read proc's output (bounded in time) until a line containing marker; returns that line."""
    deadline = time.monotonic() + timeout_s
    fd = proc.stdout.fileno()  # type: ignore[union-attr]
    buf = b""
    while time.monotonic() < deadline:
        for line in seen:
            if marker in line:
                return line
        if proc.poll() is not None and not select.select([fd], [], [], 0)[0]:
            break
        if not select.select([fd], [], [], 0.5)[0]:
            continue
        chunk = os.read(fd, 4096)
        if not chunk:
            break
        buf += chunk
        *done, rest = buf.split(b"\n")
        buf = rest
        seen += [line.decode(errors="replace") for line in done]
    raise AssertionError(f"no line with {marker!r} in: {''.join(x + chr(10) for x in seen)}")


class Watcher(ConsoleProbe):
    """The console's states as a view-only client sees them (station.viz.console_probe), started at once, with the
    waits the tests need."""

    def __init__(self, url: str) -> None:
        super().__init__(url)
        self.start()

    def latest(self) -> dict[str, Any]:
        assert self.states, f"no state from {self.url}"
        return self.states[-1][1]

    def wait(self, predicate: Any, what: str, timeout_s: float = WAIT_S) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.states and predicate(self.states[-1][1]):
                return self.states[-1][1]
            time.sleep(0.1)
        last = self.states[-1][1] if self.states else None
        raise AssertionError(f"{self.url}: waited {timeout_s:g} s for {what}; last state: {last}")

    def after(self, t_s: float, what: str) -> dict[str, Any]:
        """The first state at or after simulated time t_s (waiting for it)."""
        self.wait(lambda s: s["t_s"] >= t_s, what)
        return next(s for _, s in self.states if s["t_s"] >= t_s)

    def samples(self) -> list[dict[str, Any]]:
        """Every state once, in simulated time order (a console repeats its latest state when the run lags)."""
        out: list[dict[str, Any]] = []
        for _, s in self.states:
            if not out or s["t_s"] >= out[-1]["t_s"] + MIN_SPAN_S:
                out.append(s)
        return out

    def close(self) -> None:
        self.stop()


async def _send_control(url: str, message: dict[str, Any], origin: str | None) -> tuple[int, dict[str, Any] | None]:
    """Open a WebSocket (with this Origin), send one message, return (HTTP status, the result message)."""
    headers = {"Origin": origin} if origin else {}
    async with aiohttp.ClientSession() as session:
        try:
            async with session.ws_connect(url, headers=headers) as ws:
                await ws.send_str(json.dumps(message))
                for _ in range(50):
                    msg = await ws.receive(timeout=5.0)
                    data = json.loads(msg.data)
                    if data.get("type") == "result":
                        return 101, data
        except aiohttp.WSServerHandshakeError as exc:
            return exc.status, None
    return 101, None


def _centroid(state: dict[str, Any]) -> tuple[float, float]:
    robots = state["robots"]
    return (sum(r["x"] for r in robots) / len(robots), sum(r["y"] for r in robots) / len(robots))


def _speeds(a: dict[str, Any], b: dict[str, Any]) -> list[float]:
    dt = b["t_s"] - a["t_s"]
    assert dt >= MIN_SPAN_S, (a["t_s"], b["t_s"])
    return [math.hypot(rb["x"] - ra["x"], rb["y"] - ra["y"]) / dt for ra, rb in zip(a["robots"], b["robots"],
                                                                                     strict=True)]


def _recent_speeds(truth: Watcher, span_s: float) -> list[float]:
    """Each robot's mean speed over the last span_s of simulated time the ground truth has shown."""
    end = truth.latest()
    start = truth.after(end["t_s"] - span_s, "an earlier state")
    return _speeds(start, end)


def _sim_time_at(truth: Watcher, wall_s: float) -> float:
    """The ground truth's simulated time at Unix time wall_s, interpolated between the states the HIL stamped
    with the wall-clock time of their tick (hil serve runs on the wall clock, lagging it under load)."""
    stamped = [s for _, s in truth.states if s.get("wall_time_s") is not None]
    before = [s for s in stamped if s["wall_time_s"] <= wall_s]
    later = [s for s in stamped if s["wall_time_s"] > wall_s]
    assert before and later, "no ground-truth states around the click"
    a, b = before[-1], later[0]
    return a["t_s"] + (wall_s - a["wall_time_s"]) * (b["t_s"] - a["t_s"]) / (b["wall_time_s"] - a["wall_time_s"])


@pytest.fixture(scope="module")
def system(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    if not HOST_BINARY.is_file():
        pytest.fail(f"{HOST_BINARY} is missing: build it with `make firmware`")
    if not (CHROMIUM.is_file() and CHROMEDRIVER.is_file()):
        pytest.fail("chromium and chromium-driver are missing: `make setup` installs them (Debian packages)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    tmp = tmp_path_factory.mktemp("console")
    token_file = tmp / "console.token"
    token_file.write_text("browser-test-token-0123456789\n")
    token_file.chmod(0o600)
    serve = subprocess.Popen(
        [sys.executable, "-m", "hil", "serve", str(SCENARIO), "--duration", str(RUN_S), "--workdir", str(tmp / "work"),
         "--out", str(tmp / "serve-out"), "--console", "127.0.0.1:0"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, bufsize=0)
    station = driver = truth = station_watch = None
    serve_lines: list[str] = []
    station_lines: list[str] = []
    try:
        command = _lines_until(serve, "start the station with: python -m station", STARTUP_TIMEOUT_S, serve_lines)
        truth_url = _lines_until(serve, "console (view only):", WAIT_S, serve_lines).split("view only): ")[1].split()[0]
        station = subprocess.Popen(
            [sys.executable, "-m", "station", *command.split("python -m station", 1)[1].split(), "--quiet",
             "--duration", str(RUN_S), "--console", "127.0.0.1:0", "--console-token-file", str(token_file),
             "--foxglove", "127.0.0.1:0",
             "--log", str(tmp / "station-logs")],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, bufsize=0)
        foxglove_line = _lines_until(station, "Foxglove: open a connection to ", STARTUP_TIMEOUT_S, station_lines)
        foxglove_url = foxglove_line.split("connection to ")[1].split()[0]
        console_line = _lines_until(station, "console: http://", STARTUP_TIMEOUT_S, station_lines)
        console_url = console_line.split("console: ")[1].split()[0]
        base_url = console_url.split("#")[0]
        truth = Watcher(truth_url.replace("http://", "ws://") + "ws")
        station_watch = Watcher(base_url.replace("http://", "ws://") + "ws")
        options = webdriver.ChromeOptions()
        options.binary_location = str(CHROMIUM)
        for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={tmp / 'chromium-profile'}"):
            options.add_argument(flag)
        driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
        driver.set_page_load_timeout(WAIT_S)
        yield {"driver": driver, "console_url": console_url, "base_url": base_url, "truth": truth,
               "station_watch": station_watch, "token": token_file.read_text().strip(), "tmp": tmp,
               "serve": serve, "station": station, "station_lines": station_lines, "foxglove_url": foxglove_url,
               "robots": len(load_scenario(SCENARIO).robots)}
    finally:
        if driver is not None:
            driver.quit()
        for watcher in (truth, station_watch):
            if watcher is not None:
                watcher.close()
        if station is not None:
            _end(station, signal.SIGTERM)
        _end(serve, signal.SIGINT)
        shutil.rmtree(tmp / "chromium-profile", ignore_errors=True)


def _page_state(driver: Any) -> dict[str, Any] | None:
    return driver.execute_script("return page.state;")


def _wait_page(driver: Any, script: str, what: str, timeout_s: float = WAIT_S) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = driver.execute_script(script)
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"waited {timeout_s:g} s in the page for {what}; its state: {_page_state(driver)}")


def test_page_shows_every_robot_moving(system) -> None:
    driver, n = system["driver"], system["robots"]
    driver.get(system["console_url"])
    _wait_page(driver, "return page.state && page.state.phase === 'tracking' && page.authorized;",
               "the mission tracking and the controls unlocked", STARTUP_TIMEOUT_S)
    assert "#token" not in driver.current_url  # the page takes the token out of the address bar
    first = _page_state(driver)
    canvas_before = driver.execute_script("return document.getElementById('map').toDataURL();")
    # The target drives east at 0.05 m/s and the cluster with it: wait for every robot on the page to have moved
    # 0.1 m (the HIL runs on the wall clock, slower than it under load: the distance, not the time, is the test).
    start = json.dumps([[r["x"], r["y"]] for r in first["robots"]])
    _wait_page(driver, f"const s = {start}; return page.state.robots.length === s.length && page.state.robots.every("
                       "(r, i) => Math.hypot(r.x - s[i][0], r.y - s[i][1]) > 0.1);", "every robot to move 0.1 m")
    later = _page_state(driver)
    canvas_after = driver.execute_script("return document.getElementById('map').toDataURL();")
    assert len(first["robots"]) == len(later["robots"]) == n
    assert len(driver.find_elements("css selector", "#robots tbody tr")) == n
    assert canvas_before != canvas_after
    assert driver.find_element("id", "estop").is_enabled()
    driver.save_screenshot(str(system["tmp"] / "console.png"))


def test_a_control_without_the_token_changes_nothing(system) -> None:
    base, truth, watch = system["base_url"], system["truth"], system["station_watch"]
    ws_url = base.replace("http://", "ws://") + "ws"
    origin = base.rstrip("/")
    before = watch.latest()
    for message in ({"type": "control", "command": "estop"}, {"type": "control", "command": "estop", "token": "x"},
                    {"type": "control", "command": "pause", "token": system["token"][:-1]},
                    {"type": "control", "command": "pilot", "token": "", "axes": [1, 0, 0, 0, 0]}):
        status, result = asyncio.run(_send_control(ws_url, message, origin))
        assert status == 101 and result is not None and not result["ok"], (message, result)
        assert "not authorized" in result["error"]
    # The browser's own page without a token: view only, and its forged messages are refused the same way.
    second = system["driver"]
    operator_tab = second.current_window_handle
    second.switch_to.new_window("tab")  # a fresh tab: no opener, so none of the operator tab's session storage
    second.get(base)
    try:
        _wait_page(second, "return page.state !== null;", "the view-only page's first state")
        assert not second.find_element("id", "estop").is_enabled()
        second.execute_script("page.token = 'forged'; control('estop'); control('pause');")
        _wait_page(second, "return document.getElementById('result').textContent.includes('refused');",
                   "the forged controls' answer")
    finally:
        second.close()
        second.switch_to.window(operator_tab)
    # A page of another origin cannot even open the WebSocket, token or not.
    status, _ = asyncio.run(_send_control(ws_url, {"type": "control", "command": "estop",
                                                   "token": system["token"]}, "http://evil.example"))
    assert status == 403
    after = watch.after(before["t_s"] + 1.0, "the station's next second")
    # Still flying the mission (under load the lagging HIL can drop it from tracking to forming for a moment, never
    # to paused or stopped), and every robot drives on.
    flying = ("forming", "tracking")
    assert not after["estopped"] and before["phase"] in flying and after["phase"] in flying, (before, after)
    truth.after(truth.latest()["t_s"] + 3.0, "3 s more of the ground truth")
    speeds = _recent_speeds(truth, 3.0)  # the robots kept driving with the target (0.05 m/s), not stopped
    assert all(0.015 < v < 1.0 for v in speeds), speeds
    assert all(r["armed"] for r in truth.latest()["robots"])


def test_foxglove_live_server_sends_every_channel_with_foxglove_schemas(system) -> None:
    from station.viz.foxglove_probe import FoxgloveProbe

    probe = FoxgloveProbe(system["foxglove_url"]).start()
    try:
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline and not (probe.counts["/station/scene"] >= 10
                                                   and probe.counts["/station/status"] >= 20):
            time.sleep(0.1)
    finally:
        probe.stop()
    assert probe.error is None
    assert probe.schemas["/station/scene"] == "foxglove.SceneUpdate"
    assert probe.schemas["/station/tf"] == "foxglove.FrameTransform"
    assert probe.counts["/station/scene"] >= 10 and probe.counts["/station/status"] >= 20, dict(probe.counts)
    scene, status = probe.counts["/station/scene"], probe.counts["/station/status"]
    # The status every cycle (20 Hz), the scene at SCENE_RATE_HZ (5 Hz): counted over the same subscription.
    assert 0.75 * STATION_HZ / SCENE_RATE_HZ <= status / scene <= 1.25 * STATION_HZ / SCENE_RATE_HZ, (status, scene)
    status_doc = json.loads(probe.last["/station/status"][1])
    # Stamped with Unix time (not the station's own clock, which starts at 0): within minutes of now.
    assert status_doc["phase"] == "tracking" and abs(probe.last["/station/status"][0] / 1e9 - time.time()) < 600


def _hold_key(driver: Any, key: str, truth: Watcher, distance_m: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """Hold ``key`` until the true centroid has moved distance_m; the ground truth before and after."""
    from selenium.webdriver.common.action_chains import ActionChains

    # From rest: the trajectory brakes at the mission's acceleration limit after a key is released, so wait for
    # the cluster to stand before measuring the next direction.
    truth.wait(lambda s: max(_recent_speeds(truth, 0.5)) < 0.05, "the cluster to come to rest")
    start = truth.latest()
    x0, y0 = _centroid(start)
    ActionChains(driver).key_down(key).perform()
    try:
        end = truth.wait(lambda s: math.dist(_centroid(s), (x0, y0)) >= distance_m,
                         f"the centroid to move {distance_m} m while {key!r} is held")
    finally:
        ActionChains(driver).key_up(key).perform()
    return start, end


def test_piloting_keys_move_the_centroid_in_the_commanded_direction(system) -> None:
    from selenium.webdriver.common.keys import Keys

    driver, truth, watch = system["driver"], system["truth"], system["station_watch"]
    driver.find_element("id", "pilot").click()
    watch.wait(lambda s: s["source"] == "pilot", "the station to take the pilot's reference")
    start, end = _hold_key(driver, Keys.ARROW_UP, truth, 0.5)  # north
    (x0, y0), (x1, y1) = _centroid(start), _centroid(end)
    assert y1 - y0 > 0.4 and abs(x1 - x0) < 0.5 * (y1 - y0), ((x0, y0), (x1, y1))
    start, end = _hold_key(driver, Keys.ARROW_LEFT, truth, 0.5)  # west
    (x0, y0), (x1, y1) = _centroid(start), _centroid(end)
    assert x0 - x1 > 0.4 and abs(y1 - y0) < 0.5 * (x0 - x1), ((x0, y0), (x1, y1))
    assert end["robots"] and all(r["armed"] and not r["failsafe"] for r in end["robots"])


def test_estop_stops_every_robot_within_half_a_second_of_the_click(system) -> None:
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    driver, truth, watch = system["driver"], system["truth"], system["station_watch"]
    ActionChains(driver).key_down(Keys.ARROW_RIGHT).perform()  # piloting east: the robots are moving
    try:
        x0 = _centroid(truth.latest())[0]
        truth.wait(lambda s: _centroid(s)[0] > x0 + 0.3, "the cluster to drive east")
        moving = _recent_speeds(truth, 0.5)
        assert max(moving) > 0.1, moving
        button = driver.find_element("id", "estop")
        click_wall = time.time()
        button.click()
        # The click's simulated time: where the ground truth was when the browser was told to click.
        truth.wait(lambda s: s.get("wall_time_s", 0.0) > click_wall + 0.2, "the ground truth after the click")
        click_sim = _sim_time_at(truth, click_wall)
        truth.after(click_sim + ESTOP_WITHIN_S + 2.0, "2 s of ground truth after the e-stop's bound")
    finally:
        ActionChains(driver).key_up(Keys.ARROW_RIGHT).perform()
    after = [s for s in truth.samples() if s["t_s"] >= click_sim + ESTOP_WITHIN_S]
    assert len(after) >= 10, "too few ground-truth samples after the e-stop"
    for a, b in zip(after, after[1:], strict=False):
        assert max(_speeds(a, b)) < STOPPED_MPS, (a["t_s"] - click_sim, _speeds(a, b))
    final = watch.wait(lambda s: s["estopped"], "the station to report the e-stop")
    assert final["phase"] == "stopped"
    truth.wait(lambda s: not any(r["armed"] for r in s["robots"]), "every robot to report disarmed")
    _wait_page(driver, "return page.state && page.state.estopped;", "the page to show the e-stop")
    assert not driver.find_element("id", "pilot").is_enabled()


def _key_forms(key: bytes) -> list[bytes]:
    return [key, key.hex().encode(), key.hex().upper().encode(), base64.b64encode(key),
            ", ".join(str(b) for b in key).encode()]


def _mcap_blobs(path: Path) -> list[bytes]:
    """The file as stored, and every message, schema and channel decompressed by the reader."""
    blobs = [path.read_bytes()]
    with path.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            blobs += [message.data, schema.data, json.dumps(channel.metadata).encode()]
    return blobs


def test_console_traffic_and_mcap_never_carry_the_signing_key(system) -> None:
    tmp = system["tmp"]
    key = (tmp / "work" / "signing.key").read_bytes()
    assert len(key) == 32
    import urllib.request

    assets = [urllib.request.urlopen(system["base_url"] + name, timeout=10).read()  # noqa: S310 (loopback)
              for name in ("", "console.js", "console.css")]
    traffic = [t.encode() for t in system["truth"].raw + system["station_watch"].raw]
    assert len(traffic) > 100
    _end(system["station"], signal.SIGTERM)  # the MCAP files are finished when the processes end
    _end(system["serve"], signal.SIGINT)
    station_mcaps = list((tmp / "station-logs").glob("*.mcap"))
    assert len(station_mcaps) == 1
    blobs = assets + traffic + _mcap_blobs(station_mcaps[0]) + _mcap_blobs(tmp / "serve-out" / "run.mcap")
    for form in _key_forms(key):
        assert not any(form in blob for blob in blobs), f"the key ({len(form)}-byte form) leaked"
    # The station's MCAP is stamped with the wall clock and holds the e-stop.
    with station_mcaps[0].open("rb") as f:
        logs = [(m.log_time, m.data) for _, c, m in make_reader(f).iter_messages() if c.topic == "/station/log"]
    assert any(b"E-STOP from the operator console" in data for _, data in logs)
    assert all(abs(t / 1e9 - time.time()) < 600 for t, _ in logs)
