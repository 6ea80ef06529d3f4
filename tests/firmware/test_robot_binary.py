"""The real host firmware (build/host/robot, sanitized build) over loopback TCP: HEARTBEAT, the session opening and
the PARAM protocol on the wall clock, and HIL lockstep driven by the test (signed commands drive the motors, the
500 ms watchdog, unsigned / wrongly signed / replayed commands ignored and counted, determinism, HIL disconnect)."""

from __future__ import annotations

import struct
import subprocess
from pathlib import Path

import pytest

from station.command_pack import pack_velocity_commands
from tests.firmware import robot_binary_support as rb


@pytest.fixture(scope="module", autouse=True)
def built() -> None:
    rb.build_robot()


def f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def velocity(d, seq: int, vx: float, t_us: int, vy: float = 0.0):
    """A broadcast to robots 1..3 made at station time t_us (the tests' station clock reads the simulated time)."""
    [msg] = pack_velocity_commands(d, t_us, seq, [1, 2, 3], [(vx, vy)] * 3)
    return msg


def open_session_in_lockstep(st: rb.Station, hil: rb.Hil, robot_id: int) -> None:
    """One step (the robot reports its boot nonce on its first tick), then the session opening, armed."""
    hil.step()
    st.open_session(robot_id, hil.time_us)


def param_values(msgs) -> dict[str, tuple[float, int, int]]:
    return {m.param_id: (m.param_value, m.param_index, m.param_count) for m in msgs if m.get_type() == "PARAM_VALUE"}


def test_robot_answers_heartbeat_and_lists_every_parameter_over_tcp(tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    expected = rb.firmware_params()
    assert len(expected) >= 20
    with rb.robot(tmp_path, 2, key_file, hil=False) as r:
        st = rb.Station(key, r.radio)
        d = st.dialect
        st.send(d.MAVLink_heartbeat_message(d.MAV_TYPE_GCS, d.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3), st.unsigned)
        got = st.receive_until(lambda ms: any(m.get_type() == "HEARTBEAT" for m in ms))
        beats = [m for m in got if m.get_type() == "HEARTBEAT"]
        assert beats, r.log()
        assert beats[0].type == d.MAV_TYPE_GROUND_ROVER and beats[0].get_srcSystem() == 2
        assert beats[0].base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED == 0  # boots disarmed
        st.receive_until(lambda ms: 2 in st.boot_nonces)
        st.send(d.MAVLink_param_request_list_message(2, 1))  # before the session opens: ignored
        assert not param_values(st.receive_until(lambda ms: False, timeout_s=0.5))
        st.open_session(2, arm=False)
        st.send(d.MAVLink_param_request_list_message(2, 1))
        got = st.receive_until(lambda ms: len(param_values(ms)) >= len(expected))
        values = param_values(got)
        assert set(values) == set(expected), r.log()
        for name, (value, index, count) in values.items():
            assert value == f32(expected[name]), name
            assert count == len(expected) and 0 <= index < count
        assert sorted(i for _, i, _ in values.values()) == list(range(len(expected)))


def test_param_set_in_range_is_accepted_out_of_range_and_unsigned_are_refused(tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    with rb.robot(tmp_path, 1, key_file, hil=False) as r:
        st = rb.Station(key, r.radio)
        d = st.dialect

        def set_and_answer(value: float, encoder=None) -> list:
            st.send(d.MAVLink_param_set_message(1, 1, b"WD_TIMEOUT", value, d.MAV_PARAM_TYPE_REAL32), encoder)
            return st.receive_until(lambda ms: "WD_TIMEOUT" in param_values(ms), timeout_s=1.0)

        st.receive_until(lambda ms: 1 in st.boot_nonces)
        st.open_session(1, arm=False)
        assert param_values(set_and_answer(0.8))["WD_TIMEOUT"][0] == f32(0.8), r.log()
        assert param_values(set_and_answer(1.0e6))["WD_TIMEOUT"][0] == f32(0.8)  # refused: the old value
        assert param_values(set_and_answer(10.0))["WD_TIMEOUT"][0] == f32(0.8)  # the watchdog's bound is 1 s
        assert "WD_TIMEOUT" not in param_values(set_and_answer(0.3, st.unsigned))  # unsigned: no answer
        st.send(d.MAVLink_param_request_read_message(1, 1, b"WD_TIMEOUT", -1))
        got = st.receive_until(lambda ms: "WD_TIMEOUT" in param_values(ms))
        assert param_values(got)["WD_TIMEOUT"][0] == f32(0.8)
        got = st.receive_until(lambda ms: {"CS_ROBOT_STATE", "CS_LINK_STATUS"} <= {m.get_type() for m in ms})
        state = [m for m in got if m.get_type() == "CS_ROBOT_STATE"][-1]
        assert [m for m in got if m.get_type() == "CS_LINK_STATUS"][-1].rx_unsigned == 1
        assert state.status & d.CS_ROBOT_STATUS_SENSOR_FAULT  # no HIL: no sensors


def run_watchdog_session(tmp_path: Path, key_file: Path, key: bytes,
                         extra_args: tuple[str, ...] = ()) -> tuple[bytes, bytes, list]:
    """Arms, commands at 20 Hz for 1 s, then stops commanding; returns the HIL and radio bytes and per-step data."""
    steps = []
    with rb.robot(tmp_path, 1, key_file, hil=True, extra_args=("--boot-nonce", "12345", *extra_args)) as r:
        st = rb.Station(key, r.radio)
        d = st.dialect
        hil = rb.Hil(r.hil, st)
        open_session_in_lockstep(st, hil, 1)
        for i in range(100):
            if i % 5 == 0:
                st.send(velocity(d, i, 0.3, hil.time_us))
            act, msgs = hil.step()
            steps.append((act.sim_time_us, act.left_duty, act.right_duty, act.status, msgs))
        last_cmd_us = 96 * rb.STEP_US
        while hil.time_us <= last_cmd_us + 600_000:
            act, msgs = hil.step()
            steps.append((act.sim_time_us, act.left_duty, act.right_duty, act.status, msgs))
        st.send(velocity(d, 200, 0.3, hil.time_us))
        act, msgs = hil.step()
        steps.append((act.sim_time_us, act.left_duty, act.right_duty, act.status, msgs))
        return bytes(hil.actuator_log), bytes(hil.radio_log), steps


def test_lockstep_signed_commands_drive_and_motors_stop_500_ms_after_the_last(tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    _, _, steps = run_watchdog_session(tmp_path, key_file, key)
    d = rb.dialect()
    failsafe = d.CS_ROBOT_STATUS_FAILSAFE
    by_time = {t: (left, right, status) for t, left, right, status, _ in steps}
    left, right, status = by_time[910_000]
    assert left > 0.05 and right > 0.05 and not status & failsafe
    assert status & d.CS_ROBOT_STATUS_ARMED
    last_cmd_us = 960_000
    assert not by_time[last_cmd_us + 490_000][2] & failsafe
    left, right, status = by_time[last_cmd_us + 500_000]
    assert status & failsafe and left == 0.0 and right == 0.0
    left, right, status = by_time[max(by_time)]  # commands return
    assert not status & failsafe and left > 0.0
    states = [m for *_, msgs in steps for m in msgs if m.get_type() == "CS_ROBOT_STATE"]
    assert len(states) == len(steps) // 10  # TELEM_HZ 10 (default) on sim time from step 0 (before these steps)
    assert states[-1].cmd_seq == 95  # the last command before the gap (seq 200 came after the last state)


def test_lockstep_is_deterministic_byte_for_byte_sleeping_or_spinning(tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    first = run_watchdog_session(tmp_path, key_file, key)
    second = run_watchdog_session(tmp_path, key_file, key)
    spinning = run_watchdog_session(tmp_path, key_file, key, ("--spin-us", "5000"))
    assert first[0] == second[0] == spinning[0]  # every CS_HIL_ACTUATORS
    assert first[1] == second[1] == spinning[1]  # every radio byte, signatures included


def test_lockstep_ignores_and_counts_unsigned_wrongly_signed_and_replayed_commands(tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    with rb.robot(tmp_path, 3, key_file, hil=True) as r:
        st = rb.Station(key, r.radio)
        d = st.dialect
        hil = rb.Hil(r.hil, st)
        open_session_in_lockstep(st, hil, 3)
        hil.step()
        st.send(velocity(d, 1, 0.3, hil.time_us), st.unsigned)
        st.send(velocity(d, 2, 0.3, hil.time_us), st.wrong)
        for _ in range(20):
            act, _ = hil.step()
        assert act.status & d.CS_ROBOT_STATUS_FAILSAFE and act.left_duty == 0.0
        good = st.send(velocity(d, 3, 0.3, hil.time_us))
        for _ in range(60):  # past the watchdog
            hil.step()
        st.resend(good)  # a replay must not feed the watchdog
        states, statuses = [], []
        for _ in range(110):  # a CS_LINK_STATUS goes with each 1 Hz heartbeat
            act, msgs = hil.step()
            states += [m for m in msgs if m.get_type() == "CS_ROBOT_STATE"]
            statuses += [m for m in msgs if m.get_type() == "CS_LINK_STATUS"]
        assert act.status & d.CS_ROBOT_STATUS_FAILSAFE and act.left_duty == 0.0
        s = statuses[-1]
        assert (s.rx_unsigned, s.rx_bad_signature, s.rx_replayed, states[-1].cmd_seq) == (1, 1, 1, 3)


def test_robot_exits_cleanly_when_the_hil_disconnects(tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    with rb.robot(tmp_path, 1, key_file, hil=True) as r:
        hil = rb.Hil(r.hil, rb.Station(key, r.radio))
        hil.step()
        r.hil.close()
        assert r.proc.wait(timeout=rb.STOP_TIMEOUT_S) == 0
        assert "HIL disconnected after 1 steps" in r.log()


@pytest.mark.parametrize(
    ("args", "status", "text"),
    [
        (["--help"], 0, "usage: robot"),
        (["--id", "1", "--radio", "stdio"], 2, "--key-file FILE is required"),
        (["--id", "33", "--insecure-unsigned", "--radio", "stdio"], 2, "--id must be 1..32"),
        (["--id", "1", "--insecure-unsigned", "--radio", "tcp:192.0.2.1:9"], 2, "only loopback hosts"),
        (["--id", "1", "--insecure-unsigned", "--can", "socketcan:vcan0"], 1, "this kernel has no SocketCAN"),
        (["--id", "1", "--insecure-unsigned"], 2, "--radio or --can is required"),
        (["--id", "1", "--insecure-unsigned", "--radio", "serial:/dev/x"], 2, "unknown endpoint"),
        (["--id", "1", "--insecure-unsigned", "--radio", "stdio", "--spin-us", "100001"], 2, "--spin-us must be"),
        (["--id", "1", "--insecure-unsigned", "--radio", "stdio", "--spin-us", "-1"], 2, "--spin-us must be"),
    ],
)
def test_bad_options_give_one_clear_line_and_a_status(args: list[str], status: int, text: str) -> None:
    result = subprocess.run([str(rb.ROBOT), *args], capture_output=True, text=True, timeout=10, check=False)
    assert result.returncode == status
    assert text in result.stdout + result.stderr
    assert "Traceback" not in result.stderr


def test_key_file_readable_by_others_is_refused(tmp_path: Path) -> None:
    key_file, _ = rb.make_key(tmp_path)
    key_file.chmod(0o644)
    result = subprocess.run([str(rb.ROBOT), "--id", "1", "--key-file", str(key_file), "--radio", "stdio"],
                            capture_output=True, text=True, timeout=10, check=False)
    assert result.returncode == 2 and "chmod 600" in result.stderr
