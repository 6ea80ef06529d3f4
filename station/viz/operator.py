"""Between the station's loop and its operator: each cycle goes to Foxglove and the MCAP file (StationView), the
console shows it, and the console's commands are carried out in the station's own thread, between cycles.

    operator = StationOperator(runtime, new_runtime=make_runtime, missions=missions, sink=sink, log=print)
    operator.start_console("127.0.0.1", 8080, token)
    status = operator.run(duration_s, should_stop=..., on_cycle=display.status)   # instead of runtime.run
    operator.close()

Commands: estop (StationRuntime.stop, exactly as at Ctrl-C: zero, pause and disarm, repeated until each robot
reports disarmed; then the station keeps reading the link so the console stays live, and "resume" re-arms with a
new runtime on the same link), pause / resume (StationRuntime.pause, resume), mission NAME (switch_mission; a
mission that lists no obstacles keeps the running mission's, since obstacles belong to the site), pilot AXES and
pilot_end (a station.pilot.PilotSource as the trajectory's reference, the mission's again at the end).
"""

from __future__ import annotations

import dataclasses
import math
import queue
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from foxglove.messages import LogLevel

from station.cluster_n import regulated_indices, regulated_names
from station.constants import STATUS_ARMED, STATUS_FAILSAFE
from station.missions import EXAMPLES_DIR, Mission, MissionError, load_mission
from station.pilot import PilotSource
from station.runtime import RuntimeStatus, StationRuntime
from station.viz.console import ConsoleServer, describe
from station.viz.scene import SceneFrame, frame_state
from station.viz.sinks import ViewSink, warn_if_exposed
from station.viz.station_view import StationView, station_scene

__all__ = ["StationOperator", "mission_choices"]

EVENTS_SHOWN = 12
MAX_COMMANDS_PER_CYCLE = 50


def mission_choices(running: Mission, running_path: Path) -> dict[str, Mission]:
    """The missions the console offers: the running one first, then the examples (station/missions/) for as many
    robots as the running one flies."""
    choices = {running.name: running}
    for path in sorted(EXAMPLES_DIR.glob("*.toml")):
        if path.resolve() == running_path.resolve():
            continue
        try:
            mission = load_mission(path)
        except MissionError:
            continue  # an example the user broke is not offered
        if mission.robot_count != running.robot_count:
            continue
        name = path.stem if path.stem not in choices else f"{path.stem} ({path.name})"
        choices[name] = mission
    return choices


class StationOperator:
    """See the module docstring. ``new_runtime(mission)`` builds a fresh StationRuntime on the same link (after an
    e-stop); ``missions`` maps names to the missions the console offers (mission_choices)."""

    def __init__(self, runtime: StationRuntime, *, new_runtime: Callable[[Mission], StationRuntime],
                 missions: dict[str, Mission], sink: ViewSink | None, log: Callable[[str], None],
                 time_offset_s: float = 0.0) -> None:
        self.runtime = runtime
        self._new_runtime = new_runtime
        self._log = log
        self.missions = dict(missions)
        self._error_names = regulated_names(runtime.mission.robot_count)
        self.sink = sink
        self._rearm = False
        self.view = StationView(sink, runtime, time_offset_s=time_offset_s) if sink is not None else None
        self.console: ConsoleServer | None = None
        self._commands: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
        self._status: RuntimeStatus | None = None
        self._pilot: PilotSource | None = None
        self.estopped = False
        self._rate_prev: tuple[float, list[int]] | None = None
        self._rates: list[float | None] = [None] * len(runtime.robot_ids)
        self._console_cache: tuple[RuntimeStatus, bool, dict[str, Any]] | None = None  # (status, e-stopped, state)
        self._published_state: tuple[dict[str, Any], bool] | None = None  # (state, e-stopped), see _on_scene
        if self.view is not None:
            self.view.on_scene = self._on_scene

    # -- console -------------------------------------------------------------------------------------------------
    def start_console(self, host: str, port: int, token: str) -> ConsoleServer:
        """Serve the console on host:port (ConsoleError if it cannot listen); prints where, with the token."""
        warn_if_exposed("the console", host, port, self._log)
        self.console = ConsoleServer(host, port, token=token, state=self.console_state, control=self.control,
                                     title=f"clusterspace station: {self.runtime.mission.name}", log=self._log)
        self.console.start()
        if self.sink is not None:  # the publishing jobs run in the console's loop (see PublishWorker.run_in)
            self.sink.worker.run_in(self.console.post)
        self._log(describe(self.console))
        return self.console

    def control(self, message: dict[str, Any]) -> str | None:
        """A checked control message from the console's thread: refuse what cannot apply, queue the rest."""
        command = message["command"]
        if command == "mission" and message["name"] not in self.missions:
            return f"unknown mission {message['name']!r}"
        if self.estopped and command not in ("resume", "estop"):
            return "e-stopped: re-arm first (resume)"
        if command == "pilot" and self.runtime.last_step is None:
            return "piloting starts once the cluster flies (after the robots report and the target is seen)"
        self._commands.put(message)
        return None

    def console_state(self) -> dict[str, Any]:
        """The console's state message (called in the console's thread): the one the publishing worker built with
        the last scene while a browser watches (the scene is built once, for Foxglove, the MCAP file and the
        console), else built here."""
        status = self._status
        if status is None:
            return {"t_s": 0.0, "phase": "starting", "fault": None, "robots": [], "target": None, "obstacles": [],
                    "desired": None, "cluster": None, "missions": list(self.missions), "mission": "",
                    "estopped": False, "source": "mission", "events": []}
        published = self._published_state
        if published is not None and published[1] == self.estopped:
            return published[0]
        cached = self._console_cache
        if cached is not None and cached[0] is status and cached[1] == self.estopped:
            return cached[2]  # no cycle since the last push: the same state (the console does not encode it again)
        state = self._state(station_scene(self.runtime.mission, self.runtime.last_step, status), status)
        self._console_cache = (status, self.estopped, state)
        return state

    def _on_scene(self, frame: SceneFrame, status: RuntimeStatus) -> None:
        """In the publishing worker, after each scene: the console's next state, pushed while a browser watches."""
        console = self.console
        if console is not None and console.clients:
            estopped = self.estopped
            state = self._state(frame, status)
            self._published_state = (state, estopped)
            console.push(state)

    def _state(self, frame: SceneFrame, status: RuntimeStatus) -> dict[str, Any]:
        runtime, pilot = self.runtime, self._pilot
        rates = self._robot_rates(status)
        robots = [{"id": r.robot_id, "x": r.pose[0] if r.pose else None, "y": r.pose[1] if r.pose else None,
                   "th": r.pose[2] if r.pose else None, "alive": r.alive, "age_s": r.age_s,
                   "armed": bool(r.status_flags & STATUS_ARMED),
                   "failsafe": bool(r.status_flags & STATUS_FAILSAFE), "arm_state": r.arm_state,
                   "rate_hz": rates[k], "rejected": sum(r.drops.values()), "reboots": r.reboots}
                  for k, r in enumerate(status.robots)]
        names = [n for n, m in self.missions.items() if m is runtime.mission or m.name == runtime.mission.name]
        return {**frame_state(frame), "phase": status.phase, "fault": status.fault, "robots": robots,
                "tracking_error_m": status.tracking_error_m,
                "errors": dict(zip(self._error_names, status.errors, strict=True)),
                "missions": list(self.missions), "mission": names[0] if names else runtime.mission.name,
                "estopped": self.estopped, "source": "pilot" if pilot is not None else "mission",
                "pilot_axes": list(pilot.axes) if pilot is not None else None,
                "link_rejected": status.link_rejected, "events": [list(e) for e in status.events[-EVENTS_SHOWN:]]}

    def _robot_rates(self, status: RuntimeStatus) -> list[float | None]:
        """Telemetry rates over about a second (the console's thread asks STATE_RATE_HZ times a second)."""
        received = [r.states_received for r in status.robots]
        prev = self._rate_prev
        if prev is None:
            self._rate_prev = (status.t_s, received)
        elif status.t_s - prev[0] >= 1.0:
            dt = status.t_s - prev[0]
            self._rates = [(n - p) / dt for n, p in zip(received, prev[1], strict=False)]
            self._rate_prev = (status.t_s, received)
        return self._rates

    # -- the station's thread -----------------------------------------------------------------------------------
    def on_cycle(self, status: RuntimeStatus) -> None:
        """After each cycle: publish it, then carry out the console's commands."""
        self._status = status
        if self.view is not None:
            self.view.source = "pilot" if self._pilot is not None else "mission"
            self.view.publish(status)
        for _ in range(MAX_COMMANDS_PER_CYCLE):
            try:
                message = self._commands.get_nowait()
            except queue.Empty:
                break
            self._apply(message, status.t_s)

    def _say(self, text: str, t_s: float, level: LogLevel = LogLevel.Info) -> None:
        self._log(text)
        if self.view is not None:
            self.view.message(text, t_s, level)

    def _apply(self, message: dict[str, Any], t_s: float) -> None:
        command = message["command"]
        runtime = self.runtime
        if command == "estop":
            if not self.estopped:
                self._say("E-STOP from the operator console", t_s, LogLevel.Warning)
                self._pilot = None
                self.estopped = True
                if self.console is not None:  # shown at once: no cycle runs while the robots are being stopped
                    self.console.push(self.console_state())
                runtime.stop("e-stop from the operator console")
        elif self.estopped:
            if command == "resume":
                self._rearm = True
        elif command == "pause":
            runtime.pause("paused by the operator")
        elif command == "resume":
            runtime.resume()
        elif command == "mission":
            self._switch(message["name"], t_s)
        elif command == "pilot":
            self._fly(message["axes"], t_s)
        elif command == "pilot_end" and self._pilot is not None:
            self._pilot = None
            runtime.station.set_reference(None)
            self._say(f"piloting ended: back to the mission {runtime.mission.name}", t_s)

    def _switch(self, name: str, t_s: float) -> None:
        mission = self.missions[name]
        current = self.runtime.mission
        if not mission.obstacles and current.obstacles:
            mission = dataclasses.replace(mission, obstacles=current.obstacles)
        self._pilot = None
        self.runtime.switch_mission(mission)

    def _fly(self, axes: list[float], t_s: float) -> None:
        runtime = self.runtime
        if self._pilot is None:
            step = runtime.last_step
            if step is None:
                return
            regulated = regulated_indices(runtime.mission.robot_count)
            start = [float(step.desired_c[k]) for k in regulated]
            if not all(math.isfinite(v) for v in start):
                start = [float(step.measured_c[k]) for k in regulated]
            if not all(math.isfinite(v) for v in start):
                return
            self._pilot = PilotSource(runtime.mission, start, t_s)
            runtime.station.set_reference(self._pilot)
            self._say("piloting: the operator drives the cluster (avoidance stays on)", t_s)
        self._pilot.command(t_s, axes)

    def run(self, duration_s: float | None, *, should_stop: Callable[[], bool],
            on_cycle: Callable[[RuntimeStatus], None] | None = None,
            give_up_waiting: Callable[[], bool] | None = None) -> RuntimeStatus:
        """runtime.run with the console's commands; after an e-stop, watch the link until "resume" (a new runtime,
        re-armed) or the end. Returns the last status. give_up_waiting goes to runtime.run (see its stop())."""
        end = None if duration_s is None else time.monotonic() + duration_s

        def cycle(status: RuntimeStatus) -> None:
            if on_cycle is not None:
                on_cycle(status)
            self.on_cycle(status)

        while True:
            remaining = None if end is None else end - time.monotonic()
            if remaining is not None and remaining <= 0:
                return self.runtime.status()
            status = self.runtime.run(remaining, should_stop=lambda: should_stop() or self.estopped, on_cycle=cycle,
                                      give_up_waiting=give_up_waiting)
            if not self.estopped or should_stop():
                return status
            if not self._hold(end, should_stop, cycle):
                return self.runtime.status()
            mission = self.runtime.mission
            self.runtime = self._new_runtime(mission)
            if self.view is not None:
                self.view.rebind(self.runtime)
            self.estopped = False
            self._say("re-armed by the operator: the mission restarts from where the robots stand",
                      self.runtime.clock.now_s())

    def _hold(self, end: float | None, should_stop: Callable[[], bool],
              cycle: Callable[[RuntimeStatus], None]) -> bool:
        """After an e-stop: keep reading the link at the station's rate; True when the operator asks to re-arm."""
        self._rearm = False
        period = 1.0 / self.runtime.config.rate_hz
        while not should_stop() and (end is None or time.monotonic() < end):
            cycle(self.runtime.watch())
            if self._rearm:
                return True
            time.sleep(period)
        return False

    def close(self) -> None:
        """Stop the console and close the sinks (the MCAP file is finished); safe to call twice."""
        if self.sink is not None:
            if self.view is not None:
                self.view.flush()
            self.sink.worker.drain()  # what the console's loop was given runs there, in order
            self.sink.worker.run_in(None)
        if self.console is not None:
            self.console.stop()
            self.console = None
        if self.sink is not None:
            self.sink.close()
            self.sink = None
