"""The HIL's C models against their Python references, value for value on random input: numpy's PCG64 stream, the
radio channel (loss, byte damage, star topology, turnaround, small buffers), the CAN bus (arbitration ties, classic,
remote and malformed datagrams, the candump log's bytes), the sensors (schedules, noise, latency, rescaled
encoders), the evasive target, and the engine's world, target, contacts, safety monitor, records and UWB fixes
against World, SafetyMonitor and Sensors stepped in Python (3 robots up to 32), and whole runs of the firmware
library's robots stepped by the engine. make test-hil-native-san runs these against the sanitizer build of the native
core and the firmware library too."""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest

from hil import native
from hil.links.canbus.frames import encode
from hil.links.canbus.model import CanBusModel
from hil.links.canbus.model_native import NativeCanBusModel
from hil.links.radio import RadioChannel, RadioConfig
from hil.links.radio_native import NativeRadioChannel, pcg64_words
from hil.model.sensors import CompassConfig, EncoderConfig, GyroConfig, SensorConfig, Sensors, UwbConfig
from hil.model.sensors_native import NativeSensors
from hil.model.targets import EvasiveTarget, ScriptedTarget, Waypoint, WaypointTrajectory, line_trajectory
from hil.model.world import ENCODER_COUNTS_PER_WHEEL_REV, Obstacle, SafetyMonitor, World
from hil.run.engine import Engine
from hil.run.scenario import SCENARIOS_DIR, load_scenario
from hil.run.sim import RunOptions, Simulation

NAMES = ["station", "robot1", "robot2", "robot3", "rogue"]


def test_the_c_generator_draws_numpys_doubles_from_its_state() -> None:
    rng = np.random.default_rng(np.random.SeedSequence(11).spawn(3)[1])
    words = (ctypes.c_uint64 * 4)(*pcg64_words(rng))
    out = np.zeros(50_000)
    assert native.load().hil_pcg64_doubles(words, native.double_pointer(out), len(out)) == 0
    assert np.array_equal(out, rng.random(50_000))
    assert tuple(words) == pcg64_words(rng)  # and it ends where numpy does


RADIO_CONFIGS = [
    RadioConfig(),
    RadioConfig(packet_loss_prob=0.1),
    RadioConfig(byte_loss_prob=0.05, byte_corrupt_prob=0.02),
    RadioConfig(topology="star", turnaround_s=0.001, tx_buffer_bytes=600, max_packet_bytes=50, latency_s=0.02),
    RadioConfig(baud=9600, latency_s=0.0),
]


@pytest.mark.parametrize("config", RADIO_CONFIGS, ids=["default", "loss", "damage", "star", "slow"])
def test_the_c_radio_channel_moves_the_bytes_of_the_python_one(config: RadioConfig) -> None:
    py = RadioChannel(config, NAMES, np.random.default_rng(3))
    c = NativeRadioChannel(config, NAMES, np.random.default_rng(3))
    r = np.random.default_rng(4)
    t = 0.0
    for step in range(2500):
        t += float(r.exponential(0.004))
        who = NAMES[int(r.integers(0, len(NAMES)))]
        if r.integers(0, 3) == 0:
            data = r.integers(0, 256, int(r.integers(1, 400)), dtype=np.uint8).tobytes()
            assert py.push(who, data, t) == c.push(who, data, t)
        else:
            assert py.receive(who, t) == c.receive(who, t), step
        if step % 250 == 0:
            loss = [None, 0.3, 0.0][step // 250 % 3]
            py.set_packet_loss(loss)
            c.set_packet_loss(loss)
            assert py.queued_bytes(who) == c.queued_bytes(who)
    py.advance(t + 2.0)
    c.advance(t + 2.0)
    assert py.counters == c.counters and py.utilization() == c.utilization()
    assert c.counters.packets_sent > 70  # at 9600 baud most bytes overflow: the buffers are tested too


def test_the_c_radio_refuses_what_the_python_one_refuses() -> None:
    c = NativeRadioChannel(RadioConfig(), NAMES, np.random.default_rng(0))
    c.push("station", b"x", 1.0)
    with pytest.raises(ValueError, match="never decrease"):
        c.push("station", b"x", 0.5)
    with pytest.raises(ValueError, match="unknown radio endpoint 'nobody'"):
        c.receive("nobody", 2.0)
    with pytest.raises(ValueError, match="packet loss probability"):
        c.set_packet_loss(1.5)


def _random_datagram(r: np.random.Generator) -> bytes:
    kind = int(r.integers(0, 6))
    if kind == 0:
        return r.integers(0, 256, int(r.integers(0, 80)), dtype=np.uint8).tobytes()  # mostly malformed
    if kind == 1:
        return encode(int(r.integers(0, 0x7FF)), bytes(int(r.integers(0, 9))), is_extended=False, is_fd=False)
    if kind == 2:
        return encode(int(r.integers(0, 0x7FF)), b"", is_extended=False, is_fd=False, is_remote=True,
                      remote_len=int(r.integers(0, 9)))
    length = [0, 1, 8, 12, 16, 20, 24, 32, 48, 64][int(r.integers(0, 10))]
    can_id = 0x123 if kind == 5 else int(r.integers(0, 0x1FFFFFFF))  # kind 5: the same id from every node
    return encode(can_id, r.integers(0, 256, length, dtype=np.uint8).tobytes(), brs=bool(r.integers(0, 2)))


def test_the_c_can_bus_delivers_and_logs_the_frames_of_the_python_one(tmp_path: Path) -> None:
    names = ["station", "robot1", "robot2", "robot10", "rogue"]  # "robot10" sorts before "robot2"
    with (tmp_path / "py.log").open("w") as log_py, (tmp_path / "c.log").open("w") as log_c:
        py = CanBusModel(names, 1_000_000, 5_000_000, log=log_py)
        c = NativeCanBusModel(names, 1_000_000, 5_000_000, log=log_c)
        r = np.random.default_rng(5)
        t = 0.0
        for step in range(12_000):
            t += float(r.exponential(0.0002))
            who = names[int(r.integers(0, len(names)))]
            if r.random() < 0.5:
                raw = _random_datagram(r)
                assert py.push(who, raw, t) == c.push(who, raw, t)
            else:
                assert py.receive(who, t) == c.receive(who, t), step
        py.advance(t + 1.0)
        c.advance(t + 1.0)
        c.flush()
        assert py.counters == c.counters and py.utilization() == c.utilization()
    assert (tmp_path / "py.log").read_bytes() == (tmp_path / "c.log").read_bytes()
    assert py.counters.frames_sent > 3000 and py.counters.malformed > 500


SENSOR_CONFIGS = [
    SensorConfig(),
    SensorConfig(uwb=UwbConfig(rate_hz=33.0, latency_s=0.123, dropout_prob=0.2, outlier_prob=0.2),
                 compass=CompassConfig(noise_std_rad=0.0, rate_hz=7.0, offset_rad=0.3), gyro=GyroConfig(rate_hz=60.0),
                 encoder=EncoderConfig(counts_per_rev=1000)),
]


@pytest.mark.parametrize("config", SENSOR_CONFIGS, ids=["default", "odd-rates"])
@pytest.mark.parametrize("with_target", [True, False], ids=["target", "no-target"])
def test_the_c_sensors_read_what_the_python_ones_read(config: SensorConfig, with_target: bool) -> None:
    target = ScriptedTarget(line_trajectory((0.0, -3.0), math.pi / 2, 0.1, start_s=1.0, stop_s=20.0))
    world = World(np.array([[-1.0, -2.4, 0.0], [-1.0, -3.6, 1.0], [1.0, -3.6, 2.0]]),
                  target=target if with_target else None)
    world.set_duties(np.array([[0.2, 0.25], [0.2, 0.15], [-0.3, 0.2]]))
    py = Sensors(config, 3, np.random.default_rng(7))
    c = NativeSensors(config, 3, np.random.default_rng(7), with_target, ENCODER_COUNTS_PER_WHEEL_REV)
    for k in range(2000):
        assert py.poll(world) == c.poll(world), k
        world.step(0.01)
    assert py.counters == c.counters and py.counters.uwb_fixes > 500
    assert np.array_equal(py.gyro_bias_radps, c.gyro_bias_radps)


def test_the_c_evasive_target_takes_the_path_of_the_python_one() -> None:
    lib = native.load()
    r = np.random.default_rng(9)
    py = EvasiveTarget((0.0, 0.0), heading_rad=0.3, speed_mps=0.2, turn_rate_radps=0.8, sense_radius_m=2.5,
                       start_s=0.5)
    state = np.array([0.0, 0.0, 0.3, 0.0])
    params = np.array([0.2, 0.8, 2.5, 0.5])
    robots = r.uniform(-2.0, 2.0, (5, 2))
    t = 0.0
    for _ in range(300):
        times = t + np.arange(1, 11) * 0.001
        before = np.repeat(robots[None], 10, axis=0) + r.normal(0.0, 0.01, (10, 5, 2))
        expected = py.advance_substeps(t, times, before)
        out = np.zeros((10, 2))
        rc = lib.hil_evasive_advance_substeps(native.double_pointer(state), native.double_pointer(params), t,
                                              native.double_pointer(np.ascontiguousarray(times)), 10,
                                              native.double_pointer(np.ascontiguousarray(before)), 5,
                                              native.double_pointer(out))
        assert rc == 0 and np.array_equal(out, expected)
        st = py.state()
        assert (state[0], state[1], state[2]) == (st.x_m, st.y_m, st.heading_rad)
        robots += r.normal(0.0, 0.05, robots.shape)
        t = float(times[-1])


def _ring(n: int) -> np.ndarray:
    """n robots on a circle around the target's start, facing about its centre (they meet there)."""
    angles = np.arange(n) * 2.0 * math.pi / n
    return np.column_stack([2.0 * np.cos(angles), -3.0 + 2.0 * np.sin(angles), angles + math.pi + 0.1])


def _world(target: str, robots: int = 3) -> World:
    targets = {
        "line": ScriptedTarget(line_trajectory((0.0, -3.0), math.pi / 2, 0.3, start_s=0.5, stop_s=20.0)),
        "waypoints": ScriptedTarget(WaypointTrajectory((0.5, 0.0), [Waypoint(0.5, -3.0, 0.4, 1.0),
                                                                   Waypoint(-1.0, -3.0, 0.2)], start_s=0.2)),
        "evasive": EvasiveTarget((0.0, -3.0), heading_rad=1.0, speed_mps=0.3, turn_rate_radps=1.0),
    }
    poses = np.array([[-1.0, -2.4, 0.0], [-1.0, -3.6, 1.0], [1.0, -3.6, 2.0]]) if robots == 3 else _ring(robots)
    return World(poses, target=targets[target], obstacles=[Obstacle(0.0, -1.5), Obstacle(1.0, -2.5, name="post")])


@pytest.mark.parametrize(("target", "robots"), [("line", 3), ("waypoints", 3), ("evasive", 3), ("evasive", 12),
                                                ("line", 32)])
def test_the_engine_steps_the_world_the_monitor_and_the_sensors_as_python_does(target: str, robots: int) -> None:
    """Robots without firmware on held duties, driving through obstacles, each other and the target (3 robots as the
    paper's, and clusters up to the most one velocity broadcast commands)."""
    duties = [(0.35, 0.3), (0.3, 0.32), (-0.25, 0.3)] if robots == 3 else \
        [(0.3 + 0.01 * (i % 5), 0.3 - 0.01 * (i % 3)) for i in range(robots)]
    py_world, c_layout = _world(target, robots), _world(target, robots)
    monitor = SafetyMonitor()
    monitor.update(py_world)
    sensors = Sensors(SensorConfig(), robots, np.random.default_rng(1))
    names = ["station", *[f"robot{i + 1}" for i in range(robots)], "rogue"]
    radio = NativeRadioChannel(RadioConfig(), names, np.random.default_rng(2))
    engine = Engine(c_layout, NativeSensors(SensorConfig(), robots, np.random.default_rng(1), True,
                                            ENCODER_COUNTS_PER_WHEEL_REV), radio, list(range(1, robots + 1)), 10_000,
                    5.0, 7)
    for i, (left, right) in enumerate(duties):
        engine.attach_duties(i, left, right)
    py_world.set_duties(np.array(duties))
    rows: list[tuple[float, np.ndarray]] = []
    fixes = []
    ticks = 700
    for k in range(ticks):
        fixes += sensors.poll(py_world).uwb
        if k > 0:
            monitor.update(py_world)
            rows.append((py_world.t_s, py_world.poses()))
        py_world.step(0.01)
    monitor.update(py_world)
    rows.append((py_world.t_s, py_world.poses()))
    engine.begin_tick()
    drained = [engine.drain()]
    while engine.ticks_begun < ticks:  # in calls of up to 7 ticks, as a run between station cycles
        engine.advance(min(7, ticks - engine.ticks_begun))
        drained.append(engine.drain())
    engine.collect()
    engine.step_world()
    engine.finish()
    drained.append(engine.drain())
    t_s = [t for d in drained for t in d.t_s]
    poses = [p for d in drained for p in d.poses]
    assert t_s == [t for t, _ in rows]
    assert all(np.array_equal(a, b) for a, (_, b) in zip(poses, rows, strict=True))
    assert [f for d in drained for f in d.fixes] == fixes
    contacts = [c for d in drained for c in d.contacts]
    violations = [v for d in drained for v in d.violations]
    assert contacts == py_world.contacts and len(contacts) >= 2
    assert violations == monitor.violations and violations
    assert tuple(engine.monitor_min) == (monitor.min_robot_distance_m, monitor.min_target_distance_m,
                                         monitor.min_obstacle_distance_m)
    assert np.array_equal(engine.poses(), py_world.poses())
    assert np.array_equal(engine.wheel_speeds_radps(), py_world.wheel_speeds_radps())
    ts, es = py_world.target_state(), engine.target_state(py_world.t_s)
    assert es is not None and ts is not None and (es.x_m, es.y_m) == (ts.x_m, ts.y_m)


@pytest.mark.parametrize(("name", "link", "seconds"), [("fig6_escort", "serial", 6.0), ("escort_12_can", "can", 4.0),
                                                       ("faults/firmware_restart", "serial", 22.0)],
                         ids=["3-radio", "12-can", "restart"])
def test_the_engine_runs_the_firmware_library_in_process(tmp_path: Path, name: str, link: str,
                                                         seconds: float) -> None:
    """Whole runs of library robots stepped by the engine (under the sanitizer build too: make
    test-hil-native-san): the robots report over the signed link, move, and a killed robot's instance boots again."""
    scenario = load_scenario(SCENARIOS_DIR / f"{name}.toml" if "/" in name else name)
    report = Simulation(scenario, RunOptions(seed=4, link=link, firmware="lib", out_dir=tmp_path,
                                             duration_s=seconds)).run()
    n = len(scenario.robots)
    assert report["firmware"] == "lib" and report["robot_count"] == n
    assert report["link"]["rejected"] == 0 and report["link"]["station_received"]["CS_ROBOT_STATE"] > 2 * n
    assert min(report["robot_travel_m"]) > 0.05
    if "faults" in report:
        (m,) = report["faults"]["measurements"]
        assert m["rearmed_s"] is not None, m
