"""Tests of hil.model.sensors: rates, noise statistics, latency, dropouts, outliers, seeding and config validation."""

import math

import numpy as np
import pytest

from hil.model.sensors import CompassConfig, GyroConfig, SensorConfig, Sensors, UwbConfig, _wrap_int32
from hil.model.targets import ScriptedTarget, line_trajectory
from hil.model.world import MAX_WHEEL_SPEED_RADPS, TRACK_WIDTH_M, WHEEL_RADIUS_M, World


def _run(sensors: Sensors, world: World, seconds: float, dt_s: float = 0.01):
    frames = [sensors.poll(world)]
    for _ in range(round(seconds / dt_s)):
        world.step(dt_s)
        frames.append(sensors.poll(world))
    return frames


def _world_with_target() -> World:
    target = ScriptedTarget(line_trajectory((0.0, 5.0), 0.0, 0.5, start_s=0.0, stop_s=100.0))
    return World(np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 1.0]]), target=target)


def test_uwb_fixes_come_at_10_hz_for_every_robot_and_the_target():
    cfg = SensorConfig(uwb=UwbConfig(dropout_prob=0.0, outlier_prob=0.0, latency_s=0.0))
    sensors = Sensors(cfg, 2, np.random.default_rng(1))
    fixes = [f for fr in _run(sensors, _world_with_target(), 10.0) for f in fr.uwb]
    for tag in (0, 1, "target"):
        times = [f.t_s for f in fixes if f.tag == tag]
        assert len(times) == 101  # t = 0.0, 0.1, ..., 10.0
        np.testing.assert_allclose(np.diff(times), 0.1, atol=1e-9)


def test_uwb_noise_has_configured_sigma_and_no_bias():
    cfg = SensorConfig(uwb=UwbConfig(rate_hz=100.0, sigma_m=0.05, dropout_prob=0.0, outlier_prob=0.0))
    world = World(np.array([[1.0, -2.0, 0.0]]))
    sensors = Sensors(cfg, 1, np.random.default_rng(2))
    fixes = [f for fr in _run(sensors, world, 40.0) for f in fr.uwb]
    err = np.array([[f.x_m - 1.0, f.y_m + 2.0] for f in fixes])
    assert err.shape[0] > 3900
    np.testing.assert_allclose(err.std(axis=0), 0.05, rtol=0.06)
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=0.004)


def test_uwb_fix_is_delivered_after_latency_and_describes_the_earlier_position():
    cfg = SensorConfig(uwb=UwbConfig(sigma_m=1e-9, latency_s=0.25, dropout_prob=0.0, outlier_prob=0.0))
    world = _world_with_target()
    sensors = Sensors(cfg, 2, np.random.default_rng(3))
    for _ in range(400):
        world.step(0.01)
        for fix in sensors.poll(world).uwb:
            assert world.t_s - fix.t_s == pytest.approx(0.25, abs=0.011)
            if fix.tag == "target":
                assert fix.x_m == pytest.approx(0.5 * fix.t_s, abs=1e-6)  # the target moves at 0.5 m/s along x


def test_uwb_dropouts_and_outliers_follow_their_probabilities():
    cfg = SensorConfig(uwb=UwbConfig(rate_hz=100.0, latency_s=0.0, dropout_prob=0.2, outlier_prob=0.1,
                                     outlier_sigma_m=2.0))
    sensors = Sensors(cfg, 1, np.random.default_rng(4))
    fixes = [f for fr in _run(sensors, World(np.zeros((1, 3))), 30.0) for f in fr.uwb]
    c = sensors.counters
    total = c.uwb_fixes + c.uwb_dropouts
    assert c.uwb_fixes == len(fixes)
    assert c.uwb_dropouts / total == pytest.approx(0.2, abs=0.025)
    assert c.uwb_outliers / c.uwb_fixes == pytest.approx(0.1, abs=0.02)
    outliers = np.array([[f.x_m, f.y_m] for f in fixes if f.is_outlier])
    assert outliers.std() == pytest.approx(2.0, rel=0.15)


def test_gyro_reads_true_rate_plus_bias_and_noise():
    cfg = SensorConfig(gyro=GyroConfig(bias_radps=0.01, bias_std_radps=0.0, bias_walk_radps_per_sqrt_s=0.0,
                                       noise_std_radps=0.002))
    world = World(np.zeros((1, 3)))
    world.set_duties(np.array([[-0.5, 0.5]]))
    world.step(2.0)  # settle the motor lag
    sensors = Sensors(cfg, 1, np.random.default_rng(5))
    readings = [g.rate_radps for fr in _run(sensors, world, 5.0) for g in fr.gyros]
    omega = WHEEL_RADIUS_M * MAX_WHEEL_SPEED_RADPS / TRACK_WIDTH_M
    assert len(readings) == 501
    assert np.mean(readings) == pytest.approx(omega + 0.01, abs=0.0005)
    assert np.std(readings) == pytest.approx(0.002, rel=0.15)


def test_compass_reading_is_wrapped_heading_with_offset():
    cfg = SensorConfig(compass=CompassConfig(offset_rad=0.2, noise_std_rad=0.0))
    world = World(np.array([[0.0, 0.0, 3.1]]))
    sensors = Sensors(cfg, 1, np.random.default_rng(6))
    readings = [c for fr in _run(sensors, world, 1.0) for c in fr.compasses]
    assert len(readings) == 11
    assert readings[0].heading_rad == pytest.approx(3.3 - 2 * math.pi)


def test_encoder_readings_wrap_like_a_32_bit_counter():
    assert _wrap_int32(2**31) == -(2**31)
    assert _wrap_int32(-(2**31) - 1) == 2**31 - 1
    world = World(np.zeros((1, 3)))
    world.set_duties(np.array([[1.0, -1.0]]))
    sensors = Sensors(SensorConfig(), 1, np.random.default_rng(7))
    frames = _run(sensors, world, 1.0)
    last = [e for fr in frames for e in fr.encoders][-1]
    assert (last.left_counts, last.right_counts) == tuple(int(c) for c in world.encoder_counts()[0])
    assert last.left_counts > 0 > last.right_counts


def test_same_seed_gives_same_readings_and_other_seed_differs():
    def fixes(seed: int) -> list[tuple[float, float]]:
        sensors = Sensors(SensorConfig(), 2, np.random.default_rng(seed))
        return [(f.x_m, f.y_m) for fr in _run(sensors, _world_with_target(), 3.0) for f in fr.uwb]

    assert fixes(11) == fixes(11)
    assert fixes(11) != fixes(12)


def test_sensor_config_from_dict_sets_fields_and_rejects_bad_ones():
    cfg = SensorConfig.from_dict({"uwb": {"sigma_m": 0.1, "rate_hz": 5}, "gyro": {"bias_radps": -0.01}})
    assert cfg.uwb.sigma_m == 0.1 and cfg.uwb.rate_hz == 5 and cfg.gyro.bias_radps == -0.01
    assert cfg.compass == CompassConfig()
    with pytest.raises(ValueError, match="sensors.lidar: unknown sensor"):
        SensorConfig.from_dict({"lidar": {}})
    with pytest.raises(ValueError, match="sensors.uwb.sigma: unknown field"):
        SensorConfig.from_dict({"uwb": {"sigma": 0.1}})
    with pytest.raises(ValueError, match="sigma_m must be >= 0"):
        SensorConfig.from_dict({"uwb": {"sigma_m": -0.1}})
    with pytest.raises(ValueError, match=r"dropout_prob must be in \[0, 1\]"):
        SensorConfig.from_dict({"uwb": {"dropout_prob": 1.5}})
    with pytest.raises(ValueError, match="rate_hz must be > 0"):
        SensorConfig.from_dict({"compass": {"rate_hz": 0}})
    with pytest.raises(ValueError, match="latency_s must be a number"):
        SensorConfig.from_dict({"uwb": {"latency_s": "fast"}})


@pytest.mark.slow
def test_an_hour_of_simulated_time_takes_every_sensors_samples_exactly():
    """The world's clock is whole microseconds and each schedule is computed from its sample count, so after 3,600 s
    every sensor has taken exactly rate x 3,600 samples, one per period at its due time (a clock summed 0.01 s at a
    time used to fire the 10 Hz compass and UWB twice per period after 269.5 s)."""
    rates = {"encoder": 100.0, "gyro": 50.0, "compass": 30.0, "uwb": 10.0}  # 30 Hz: a period of 33,333.3 us
    tables = {name: {"rate_hz": rate} for name, rate in rates.items()}
    tables["uwb"].update(dropout_prob=0.0)  # every epoch gives a fix: the count is exact
    cfg = SensorConfig.from_dict(tables)
    target = ScriptedTarget(line_trajectory((0.0, 5.0), 0.0, 0.1, start_s=0.0, stop_s=1.0))
    world = World(np.array([[0.0, 0.0, 0.0]]), target=target)
    sensors = Sensors(cfg, 1, np.random.default_rng(3))
    stamps: dict[str, list[float]] = {name: [] for name in rates}
    uwb_delivered = 0
    seconds, tick_s = 3600, 0.01
    for _ in range(round(seconds / tick_s)):
        frame = sensors.poll(world)
        for name, readings in (("encoder", frame.encoders), ("gyro", frame.gyros), ("compass", frame.compasses)):
            stamps[name] += [r.t_s for r in readings]
        stamps["uwb"] += [f.t_s for f in frame.uwb if f.tag == 0]
        uwb_delivered += len(frame.uwb)
        world.step(tick_s)
    assert sensors.counters.uwb_fixes == 2 * seconds * rates["uwb"]  # the robot and the target, every epoch
    assert uwb_delivered == sensors.counters.uwb_fixes  # the last epoch's fixes (latency 0.05 s) came before the end
    for name, rate in rates.items():
        expected = round(seconds * rate)
        got = np.array(stamps[name])
        assert got.size == expected, (name, got.size, expected)
        # Each sample is taken at the first tick at or after its due time k / rate: never twice, never skipped.
        due = np.arange(expected) / rate
        assert np.all(got >= due - 1e-9) and np.all(got - due < tick_s - 1e-9), name
    assert world.t_us == seconds * 1_000_000 and world.t_s == float(seconds)
