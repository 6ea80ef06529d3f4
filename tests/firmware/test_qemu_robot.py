"""build/arm/robot.elf in QEMU (mps2-an386): UART0 = radio, UART1 = HIL link, both as TCP serial ports on loopback.
The test plays the HIL (lockstep steps) and the station (signed MAVLink): HEARTBEAT, the parameter list, arming,
a signed command that moves the motors, and the CPU load from the port's cycle meter in telemetry."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.firmware import qemu_support as q
from tests.firmware import robot_binary_support as rb


@pytest.fixture(scope="module")
def robot_image() -> Path:
    q.build_images()
    return q.ROBOT_ELF


def test_robot_image_runs_lockstep_answers_params_and_drives_on_signed_commands(
        robot_image: Path, tmp_path: Path) -> None:
    key_file, key = rb.make_key(tmp_path)
    expected = rb.firmware_params()
    with q.serial_qemu(robot_image, 2, tmp_path, append=f"--id 2 --key-file {key_file}") as qemu:
        radio, hil_sock = qemu.uarts
        st = rb.Station(key, radio)
        d = st.dialect
        hil = rb.Hil(hil_sock, st)
        st.send(d.MAVLink_param_request_list_message(2, 1))
        st.send(d.MAVLink_command_long_message(2, 1, d.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        got = []
        for _ in range(10):
            act, msgs = hil.step()
            got += msgs
        kinds = [m.get_type() for m in got]
        assert "HEARTBEAT" in kinds and "COMMAND_ACK" in kinds, qemu.log()
        values = {m.param_id: m.param_value for m in got if m.get_type() == "PARAM_VALUE"}
        assert set(values) == set(expected)
        assert act.status & d.CS_ROBOT_STATUS_ARMED
        for i in range(40):
            if i % 5 == 0:
                st.send(d.MAVLink_cs_velocity_cmd_message(0, [0.0, 0.3, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], i, 3))
            act, msgs = hil.step()
            got += msgs
        assert act.left_duty > 0.05 and act.right_duty > 0.05
        assert not act.status & d.CS_ROBOT_STATUS_FAILSAFE
        states = [m for m in got if m.get_type() == "CS_ROBOT_STATE"]
        assert len(states) == 10  # 20 Hz over 50 steps of 10 ms
        assert 0 < states[-1].cpu_load < 1000, states[-1].cpu_load


def test_robot_image_without_options_says_what_is_missing(robot_image: Path) -> None:
    result = q.run_image(robot_image, timeout_s=30.0)
    assert result.returncode == 2
    assert "--id N is required" in result.stdout + result.stderr
