"""``python -m hil serve``: the world, the sensors and the robots' firmware in real time, for a station started by hand.

The robots run in lockstep with the HIL exactly as in ``hil run``; the loop is paced to the wall clock (a tick every
10 ms) and the station is not in the process: its end of the radio is a loopback TCP server or a pseudo-terminal that
``python -m station --link ...`` (or any MAVLink ground station) opens like a radio modem, and with ``--link can``
a user-space CAN FD bus (hil.links.canbus.BusServer) that python-can's ``clusterspace`` interface joins. The HIL moves
the station's bytes (frames) through the same radio channel (CAN bus) model at the tick's time. Target fixes go to the
station as CS_TARGET_FIX at its end of the link, between whole MAVLink packets (no airtime).

It prints what to start: the endpoint, the key files (the user's, with --key-file and --fix-key-file, or new ones in
the work directory) and the mission file (the scenario's mission with its changes and obstacles, written out), e.g.

    python -m station --link tcp:127.0.0.1:40123 --mission /tmp/hil-serve-x/mission.toml --key-file /tmp/.../key \
        --fix-key-file /tmp/.../positioning.key

Signing times follow the wall clock (MAVLink's epoch): the positioning system's fixes and, until the station opens
their sessions, the robots sign with the wall-clock time of the run's start plus the simulated time, so a station
or a passive reader (pymavlink, MAVProxy) with the key accepts them. With --monitor a second radio on the channel,
listening to everything on air, is a loopback TCP server too: a monitoring ground station (MAVProxy) connects there.
"""

from __future__ import annotations

import argparse
import math
import select
import socket
import tempfile
import time
from collections import deque
from pathlib import Path
from typing import Any

from hil.links.canbus.server import BusServer
from hil.links.lockstep import HIL_SYSTEM_ID
from hil.links.radio import PtyEndpoint, StationEndpoint, TcpEndpoint
from hil.report.summary import summary_lines, write_outputs
from hil.run.scenario import Scenario, load_scenario
from hil.run.sim import RunOptions, Simulation
from hil.run.tomlwrite import dumps as toml_dumps
from station.clock import WallClock
from station.link import canfd
from station.link.can_stream import priority_for

MAX_SLEEP_S = 0.05
MAX_LAG_S = 0.05  # behind the wall clock by more than this (5 ticks): the time is dropped, not caught up
MAX_FRAMES_PER_TICK = 4096
MONITOR_ENDPOINT = "monitor"


class MavlinkFramer:
    """Splits a byte stream into whole MAVLink 1/2 packets (other bytes pass one by one), so that packets from
    elsewhere can be put between them without cutting one."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[bytes]:
        buf = self._buf
        buf += data
        out: list[bytes] = []
        for _ in range(len(buf)):
            if not buf:
                break
            stx = buf[0]
            if stx not in (0xFD, 0xFE):
                out.append(bytes(buf[:1]))
                del buf[:1]
                continue
            if len(buf) < 3:
                break
            total = (12 + buf[1] + (13 if buf[2] & 0x01 else 0)) if stx == 0xFD else 8 + buf[1]
            if len(buf) < total:
                break
            out.append(bytes(buf[:total]))
            del buf[:total]
        return out

    @property
    def at_boundary(self) -> bool:
        return not self._buf


class ServeSimulation(Simulation):
    """A Simulation paced to the wall clock whose station is outside the process (see the module docstring)."""

    paced = True

    def __init__(self, scenario: Scenario, options: RunOptions, radio_kind: str, monitor: bool = False) -> None:
        super().__init__(scenario, options)
        self.radio_kind = radio_kind
        self.monitor_radio = monitor
        self.monitor_endpoint: TcpEndpoint | None = None
        self._sign_base_10us = WallClock().signing_timestamp_10us()
        self.endpoint: StationEndpoint | None = None
        self.bus_server: BusServer | None = None
        self._bus_client: socket.socket | None = None
        self._framer = MavlinkFramer()
        self._fixes: deque[bytes] = deque()
        self._fix_segmenter = canfd.Segmenter(HIL_SYSTEM_ID)
        self._wall_start = math.nan
        self.dropped_lag_s = 0.0  # wall time the loop fell behind and did not catch up (see _drop_lag)
        self.announcement: list[str] = []

    def _nonce_seed(self) -> int | None:
        return None  # real time, real robots' behaviour: every boot draws a random nonce

    def _extra_endpoints(self) -> list[str]:
        return [MONITOR_ENDPOINT] if self.monitor_radio and self.options.link == "serial" else []

    def signing_time_10us(self, t_s: float) -> int:
        """Wall-clock signing time (MAVLink's epoch): the loop's start plus the simulated time (and any lag dropped)."""
        return self._sign_base_10us + int(round(t_s * 100_000))

    # -- station side ---------------------------------------------------------------------------------------------
    def _setup_station(self, key: bytes, fix_key: bytes) -> None:
        mission_path = self.workdir / "mission.toml"
        mission_path.write_text(toml_dumps(self.scenario.mission_data), encoding="utf-8")
        key_path = self.key_path
        if self.monitor_radio and self.options.link != "serial":
            raise ValueError("--monitor needs --link serial (a second radio on the channel)")
        if self.options.link == "serial":
            self.endpoint = TcpEndpoint() if self.radio_kind == "tcp" else PtyEndpoint()
            url = self.endpoint.address
            where = f"radio endpoint {url}"
        else:
            bus_path = self.workdir / "bus.sock"
            self.bus_server = BusServer(str(bus_path)).start()
            client = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            client.connect(str(bus_path))
            client.setblocking(False)
            self._bus_client = client
            url = f"can:clusterspace:{bus_path}"
            where = f"CAN bus {bus_path} (python-can: interface 'clusterspace', channel '{bus_path}')"
        self.announcement = [
            f"hil serve: {self.scenario.name}: {where}",
            f"hil serve: key file {key_path}, positioning key file {self.fix_key_path}, mission {mission_path}",
            f"hil serve: start the station with: python -m station --link {url} --mission {mission_path} "
            f"--key-file {key_path} --fix-key-file {self.fix_key_path}",
        ]
        if self.monitor_radio:
            self.monitor_endpoint = TcpEndpoint()
            self.announcement.append(f"hil serve: monitoring radio: {self.monitor_endpoint.address} (listens to "
                                     "everything on air; e.g. mavproxy.py --master=tcp:...)")

    def _on_ready(self) -> None:
        self._sign_base_10us = WallClock().signing_timestamp_10us()  # the loop starts now: t = 0
        for line in self.announcement:
            print(line, flush=True)

    def _station_tick(self, k: int, t: float) -> None:
        if self.monitor_endpoint is not None and self.radio is not None:
            heard = self.monitor_endpoint.read()
            if heard:
                self.radio.push(MONITOR_ENDPOINT, heard, t)
            on_air = self.radio.receive(MONITOR_ENDPOINT, t)
            if on_air:
                self.monitor_endpoint.write(on_air)
        if self.endpoint is not None and self.radio is not None:
            data = self.endpoint.read()
            if data:
                self.radio.push("station", data, t)
            out: list[bytes] = []
            for packet in self._framer.feed(self.radio.receive("station", t)):
                out.append(packet)
            if self._framer.at_boundary:
                out.extend(self._fixes)
                self._fixes.clear()
            if out:
                self.endpoint.write(b"".join(out))
        elif self._bus_client is not None and self.canbus is not None:
            for _ in range(MAX_FRAMES_PER_TICK):
                try:
                    raw = self._bus_client.recv(128)
                except (BlockingIOError, InterruptedError):
                    break
                if not raw:
                    break
                self.canbus.push("station", raw, t)
            frames = self.canbus.receive("station", t) + self._fix_frames()
            for raw in frames:
                try:
                    self._bus_client.send(raw)
                except (BlockingIOError, InterruptedError):
                    select.select([], [self._bus_client], [], MAX_SLEEP_S)
                    self._bus_client.send(raw)

    def _fix_frames(self) -> list[bytes]:
        """The pending target fixes as CAN frames of the positioning system's node (its own stream)."""
        frames = []
        for packet in self._fixes:
            frames += [f.to_canfd_bytes() for f in self._fix_segmenter.segment(packet, priority_for(None))]
        self._fixes.clear()
        return frames

    def _inject_fix(self, packet: bytes) -> None:
        self._fixes.append(packet)

    def _after_tick(self, t_next: float) -> None:
        if math.isnan(self._wall_start):
            self._wall_start = time.monotonic()
        remaining = self._wall_start + t_next - time.monotonic()
        if remaining < -MAX_LAG_S:
            self._drop_lag(-remaining)
            return
        for _ in range(100):
            if remaining <= 0:
                break
            time.sleep(min(remaining, MAX_SLEEP_S))
            remaining = self._wall_start + t_next - time.monotonic()

    def _drop_lag(self, lag_s: float) -> None:
        """The loop fell behind the wall clock (the process stalled, or a loaded machine starved it): go on from now
        instead of catching up. Catching up would run the robots' clocks faster than the station's, and a robot's
        estimate of the station's clock, which follows the newest command at once but comes back only at the drift
        bound, would stay ahead by the lag: every later command would look older than CMD_MAX_AGE (measured: a 1.5 s
        stall made every robot refuse all of the next 15 s of commands as stale). The signing time (the target
        fixes') moves on by the lag too, so it stays on the wall clock."""
        self._wall_start += lag_s
        self._sign_base_10us += int(round(lag_s * 100_000))
        self.dropped_lag_s += lag_s

    def _teardown(self) -> None:
        try:
            super()._teardown()
        finally:
            if self.endpoint is not None:
                self.endpoint.close()
            if self.monitor_endpoint is not None:
                self.monitor_endpoint.close()
            if self._bus_client is not None:
                self._bus_client.close()
            if self.bus_server is not None:
                self.bus_server.stop()


def serve(args: argparse.Namespace) -> int:
    """The ``serve`` command (see the module docstring): runs until the scenario's duration (or --duration) ends."""
    scenario = load_scenario(args.scenario)
    with tempfile.TemporaryDirectory(prefix="hil-serve-") as tmp:
        out = Path(args.out) if args.out else Path(tmp) / "out"
        options = RunOptions(seed=scenario.seed if args.seed is None else args.seed, link=args.link or scenario.link,
                             out_dir=out, firmware=getattr(args, "firmware", "host"),
                             duration_s=args.duration, workdir=Path(args.workdir) if args.workdir else None,
                             firmware_spin_us=0,  # a step every 10 ms of wall time: spinning would only burn CPU
                             key_file=args.key_file, fix_key_file=args.fix_key_file)
        sim = ServeSimulation(scenario, options, args.radio, monitor=args.monitor)
        viz = None
        if args.out or args.foxglove or args.console:
            from hil.run.viz import attach  # foxglove and aiohttp load only for a run that uses them

            viz = attach(sim, mcap_path=out / "run.mcap" if args.out else None, foxglove=args.foxglove,
                         console=args.console, log=lambda text: print(text, flush=True))
        try:
            with sim.stop_on_signals():  # Ctrl-C and SIGTERM alike: end the run, then report it
                report: dict[str, Any] = sim.run()
        finally:
            if viz is not None:
                viz.close()
        write_outputs(sim.record, report)
        if sim.stop_signal is not None:
            print(f"hil serve: stopped by {sim.stop_signal} after {sim.sim_time_s:.2f} s of "
                  f"{sim.scenario.duration_s:g} s", flush=True)
        if sim.dropped_lag_s > 0.0:
            print(f"hil serve: fell behind the wall clock by {sim.dropped_lag_s:.2f} s in all (not caught up: the "
                  "simulated time went on from the wall clock)", flush=True)
        print("\n".join(summary_lines(report, out)), flush=True)
    return 0


__all__ = ["MavlinkFramer", "ServeSimulation", "serve"]
