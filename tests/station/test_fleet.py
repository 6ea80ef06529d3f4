"""station.fleet.RobotTrack on its own: the arming handshake (arm commands due, retries, giving up, the answers),
the boot nonce and reboots, telemetry bookkeeping, refusals and the snapshot; messages are real pymavlink ones."""

from __future__ import annotations

import math

import pytest

from station.constants import STATUS_ARMED, STATUS_FAILSAFE
from station.fleet import (
    LINK_STATUS_COUNTERS,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_IN_PROGRESS,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    RobotTrack,
)
from station.link.codec import dialect

RETRY_S, ATTEMPTS = 1.0, 3


def _state(status: int = 0, pose: tuple[float, float, float] = (1.0, 2.0, 0.5), cmd_seq: int = 7) -> object:
    x, y, heading = pose
    return dialect().MAVLink_cs_robot_state_message(x, y, round(math.degrees(heading) * 100), status, cmd_seq)


def _link_status(nonce: int, *counters: int) -> object:
    values = list(counters) + [0] * (len(LINK_STATUS_COUNTERS) - len(counters))
    return dialect().MAVLink_cs_link_status_message(5, 0, nonce, *values, 0)


def _heard(track: RobotTrack, t: float = 0.0, nonce: int = 0x1234) -> None:
    track.update_link_status(_link_status(nonce))
    assert track.update_state(t, _state())


def test_nothing_is_due_before_the_robot_and_its_boot_nonce_are_heard() -> None:
    track = RobotTrack(2)
    assert not track.arm_due(10.0, RETRY_S, ATTEMPTS)  # never heard
    assert track.update_state(1.0, _state())
    assert not track.arm_due(10.0, RETRY_S, ATTEMPTS)  # heard, but no boot nonce yet
    assert not track.update_link_status(_link_status(0x55))  # the first nonce is not a reboot
    assert track.boot_nonce == 0x55 and track.arm_due(10.0, RETRY_S, ATTEMPTS)


def test_arm_commands_repeat_every_retry_interval_then_the_runtime_gives_up_once() -> None:
    track = RobotTrack(1)
    _heard(track)
    sent = []
    for k in range(50):
        t = 0.1 * k
        if track.arm_due(t, RETRY_S, ATTEMPTS):
            track.arm_sent(t)
            sent.append(round(t, 3))
        if track.arm_gave_up(t, RETRY_S, ATTEMPTS):
            sent.append(("gave up", round(t, 3)))
    assert sent == [0.0, 1.0, 2.0, ("gave up", 3.0)]
    assert track.arm_state == "no_answer" and track.arm_attempts == ATTEMPTS and track.session_nonce == 0x1234
    # Then slowly, every ATTEMPTS x RETRY_S after the last one, never announced again; the first answer arms it.
    assert not track.arm_due(4.99, RETRY_S, ATTEMPTS) and track.arm_due(5.0, RETRY_S, ATTEMPTS)
    track.arm_sent(5.0)
    assert track.arm_state == "no_answer" and not track.arm_gave_up(9.0, RETRY_S, ATTEMPTS)
    assert not track.arm_due(7.99, RETRY_S, ATTEMPTS) and track.arm_due(8.0, RETRY_S, ATTEMPTS)
    assert track.arm_ack(MAV_RESULT_ACCEPTED) is None and track.arm_state == "armed"
    assert not track.arm_due(20.0, RETRY_S, ATTEMPTS)


def test_not_giving_up_before_the_last_attempt_had_its_full_interval() -> None:
    track = RobotTrack(1)
    _heard(track)
    for t in (0.0, 1.0, 2.0):
        track.arm_sent(t)
    assert not track.arm_gave_up(2.99, RETRY_S, ATTEMPTS) and track.arm_state == "pending"
    assert track.arm_gave_up(3.0, RETRY_S, ATTEMPTS)


@pytest.mark.parametrize(("result", "state", "said"), [
    (MAV_RESULT_ACCEPTED, "armed", None),
    (MAV_RESULT_UNSUPPORTED, "not_required", None),
    (MAV_RESULT_TEMPORARILY_REJECTED, "pending", None),
    (MAV_RESULT_IN_PROGRESS, "pending", None),
    (2, "refused", "robot 3 refused to arm (MAV_RESULT 2)"),  # DENIED
    (4, "refused", "robot 3 refused to arm (MAV_RESULT 4)"),  # FAILED
])
def test_arm_answers(result: int, state: str, said: str | None) -> None:
    track = RobotTrack(3)
    _heard(track)
    track.arm_sent(0.0)
    assert track.arm_ack(result) == said
    assert track.arm_state == state
    if state == "pending":
        assert track.arm_due(RETRY_S, RETRY_S, ATTEMPTS)  # retried on the next interval


def test_an_answer_after_the_handshake_settled_changes_nothing() -> None:
    track = RobotTrack(1)
    _heard(track)
    track.arm_sent(0.0)
    assert track.arm_ack(MAV_RESULT_ACCEPTED) is None and track.arm_state == "armed"
    assert track.arm_ack(2) is None and track.arm_state == "armed"  # a late refusal of an earlier attempt
    fresh = RobotTrack(1)
    assert fresh.arm_ack(MAV_RESULT_ACCEPTED) is None and fresh.arm_state == "armed"  # unknown: taken


def test_the_armed_bit_arms_and_losing_it_starts_the_handshake_again() -> None:
    track = RobotTrack(1)
    _heard(track)
    track.arm_sent(0.0)
    assert track.update_state(0.5, _state(STATUS_ARMED))
    assert track.arm_state == "armed" and track.seen_armed_bit
    assert track.update_state(0.6, _state(STATUS_FAILSAFE))  # disarmed (or rebooted) behind the station's back
    assert track.arm_state == "pending" and track.arm_attempts == 0 and track.arm_due(0.6, RETRY_S, ATTEMPTS)
    never = RobotTrack(2)
    _heard(never)
    never.arm_sent(0.0)
    assert never.update_state(0.5, _state(0)) and never.arm_state == "pending"  # no ARMED bit seen yet: waiting


def test_a_new_boot_nonce_is_a_reboot_and_resets_the_handshake() -> None:
    track = RobotTrack(1)
    _heard(track, nonce=0x1111)
    track.arm_sent(0.0)
    track.update_state(0.5, _state(STATUS_ARMED))
    assert not track.update_link_status(_link_status(0x1111))  # the same boot
    assert track.reboots == 0 and track.arm_state == "armed"
    assert track.update_link_status(_link_status(0x2222, 9))
    assert (track.boot_nonce, track.reboots, track.arm_state, track.arm_attempts) == (0x2222, 1, "unknown", 0)
    assert not track.seen_armed_bit and track.arm_sent_s == -math.inf
    assert track.link_status["rx_crc_errors"] == 9 and set(track.link_status) == set(LINK_STATUS_COUNTERS)
    assert track.arm_due(0.6, RETRY_S, ATTEMPTS)


def test_telemetry_is_kept_and_reported_in_the_snapshot() -> None:
    track = RobotTrack(4)
    assert track.age_s(3.0) == math.inf
    _heard(track, t=2.0)
    assert not track.update_link_status(_link_status(0x1234, 1, 2, 3, 4))  # the same boot: counters, no reboot
    assert track.update_state(2.5, _state(STATUS_ARMED, (3.0, -1.0, 0.25), cmd_seq=42))
    assert track.age_s(3.0) == pytest.approx(0.5)
    assert track.refuse("HEARTBEAT") and not track.refuse("HEARTBEAT") and track.refuse("CS_ROBOT_STATE")
    snap = track.snapshot(3.0, silent_after_s=1.0)
    assert snap.alive and snap.pose == pytest.approx((3.0, -1.0, 0.25), abs=1e-4) and snap.cmd_seq == 42
    assert snap.robot_time_us == 5  # the clock of its last CS_LINK_STATUS
    assert snap.status_flags == STATUS_ARMED and snap.states_received == 2 and snap.invalid_states == 1
    assert snap.rx_rejected == {"crc": 1, "unsigned": 2, "bad_signature": 3, "replayed": 4}
    assert snap.refused == {"HEARTBEAT": 2, "CS_ROBOT_STATE": 1} and snap.arm_state == "armed"
    assert not track.snapshot(3.6, silent_after_s=1.0).alive  # silent for more than silent_after_s
    assert track.snapshot(3.5, silent_after_s=1.0).alive  # exactly silent_after_s: still alive


def test_refusals_are_counted_per_type_and_only_the_first_of_a_type_is_worth_telling() -> None:
    track = RobotTrack(2)
    assert track.refuse("CS_ROBOT_STATE") and not track.refuse("CS_ROBOT_STATE")
    assert track.refuse("CS_LINK_STATUS") and not track.refuse("CS_ROBOT_STATE")
    assert track.refused == {"CS_ROBOT_STATE": 3, "CS_LINK_STATUS": 1}
    assert track.invalid_states == 3 and track.snapshot(0.0, 1.0).invalid_states == 3  # only the states count here


def test_the_snapshot_carries_every_link_counter_the_load_and_the_reboots() -> None:
    track = RobotTrack(3)
    _heard(track, t=1.0)
    counters = tuple(range(1, len(LINK_STATUS_COUNTERS) + 1))
    link = dialect().MAVLink_cs_link_status_message(9, 0, 0x5678, *counters, 437)  # another nonce: a reboot
    assert track.update_link_status(link)
    snap = track.snapshot(1.5, silent_after_s=1.0)
    assert snap.link_status == dict(zip(LINK_STATUS_COUNTERS, counters, strict=True)) == snap.drops
    assert snap.cpu_load_dpct == 437 and snap.reboots == 1 and snap.robot_time_us == 9
    snap.link_status["rx_crc_errors"] = -1  # a copy: the track's own counters stay
    assert track.snapshot(1.5, silent_after_s=1.0).link_status["rx_crc_errors"] == 1
    assert track.update_link_status(_link_status(0x9ABC)) and track.snapshot(2.0, 1.0).reboots == 2  # counted each time


def test_a_state_without_the_armed_bit_disarms_only_a_robot_that_reported_it() -> None:
    """An accepted arm command whose robot's next state still lacks the bit (sent before it armed) stays armed; a
    robot that lost the bit is re-armed once, its retries not restarted by every later disarmed state."""
    acked = RobotTrack(1)
    _heard(acked)
    acked.arm_sent(0.0)
    acked.arm_ack(MAV_RESULT_ACCEPTED)
    assert acked.update_state(0.1, _state(0)) and acked.arm_state == "armed"
    lost = RobotTrack(2)
    _heard(lost)
    assert lost.update_state(0.5, _state(STATUS_ARMED)) and lost.update_state(0.6, _state(0))
    assert lost.arm_state == "pending" and lost.arm_due(0.6, RETRY_S, ATTEMPTS)
    lost.arm_sent(0.6)
    assert lost.update_state(0.7, _state(0)) and lost.arm_attempts == 1 and not lost.arm_due(0.7, RETRY_S, ATTEMPTS)


@pytest.mark.parametrize("heading_cdeg", [18000, -18000, 17999])
def test_a_heading_of_plus_or_minus_180_degrees_is_a_pose(heading_cdeg: int) -> None:
    track = RobotTrack(1)
    assert track.update_state(1.0, dialect().MAVLink_cs_robot_state_message(1.0, 2.0, heading_cdeg, 0, 3))
    assert track.pose == pytest.approx((1.0, 2.0, math.radians(heading_cdeg / 100)))
    assert track.invalid_states == 0
    assert not track.update_state(1.1, dialect().MAVLink_cs_robot_state_message(1.0, 2.0, 18001, 0, 4))
    assert track.invalid_states == 1 and track.cmd_seq == 3

