"""In-process test robots for the station runtime: each speaks real signed MAVLink on its own station.link Link
(python-can `virtual` CAN FD bus, shared with the station) and integrates ideal kinematic motion. Not the firmware
(that runs in the HIL tests): just enough of its link behaviour (boot nonce, arming through CS_SESSION_OPEN,
watchdog, telemetry) to close the loop. The positioning system signs its fixes with a key of its own.
"""

from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field

import numpy as np

from station.clock import SimClock
from station.cluster import wrap_pi
from station.command_pack import decode_velocities
from station.link import Link, open_link
from station.link.codec import dialect
from station.runtime import POSITIONING_SYSTEM_ID, station_unsigned_msgids

KEY = bytes(range(7, 39))
FIX_KEY = bytes(range(100, 132))
WATCHDOG_S = 0.5
_channels = itertools.count()


def unicycle_step(poses: np.ndarray, velocities: np.ndarray, dt_s: float) -> None:
    """Move differential-drive robots (rows x, y, th) one step under velocity commands (rows xdot, ydot), in place:
    each turns toward its command (heading loop, at most 3 rad/s) and drives along its heading."""
    for i in range(len(poses)):
        speed = math.hypot(*velocities[i])
        if speed > 1e-9:
            err = wrap_pi(math.atan2(velocities[i, 1], velocities[i, 0]) - poses[i, 2])
            poses[i, 2] = wrap_pi(poses[i, 2] + max(-3.0, min(3.0, 8.0 * err)) * dt_s)
            fwd = speed * max(0.0, math.cos(err))
            poses[i, 0] += fwd * math.cos(poses[i, 2]) * dt_s
            poses[i, 1] += fwd * math.sin(poses[i, 2]) * dt_s


def new_channel() -> str:
    return f"can:virtual:runtime{os.getpid()}_{next(_channels)}"


@dataclass
class SimRobot:
    """A robot that needs arming, obeys its slot of CS_VELOCITY_BROADCAST and reports CS_ROBOT_STATE every step."""

    robot_id: int
    link: Link
    pose: np.ndarray
    silent: bool = False
    armed: bool = False
    command: tuple[float, float] = (0.0, 0.0)
    command_t: float = -1e9
    commands_seen: list[tuple[float, float, float]] = field(default_factory=list)  # (t, xdot, ydot)
    obstacles: dict[int, tuple[float, float, float, float]] = field(default_factory=dict)
    obstacle_count: int = -1
    arm_commands: int = 0
    disarms_to_drop: int = 0  # the next that many disarm commands are ignored, as if lost on the link
    boot_nonce: int = 0  # 0: draw one from the robot id on the first step
    sessions: int = 0
    _status_sent: bool = False

    def reboot(self, nonce: int) -> None:
        """A new boot: disarmed, a new nonce, reported at the next step."""
        self.boot_nonce, self.armed, self._status_sent = nonce, False, False

    def step(self, t: float, dt: float) -> None:
        mav = dialect()
        for _ in range(1000):
            msg = self.link.recv(0.0)
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "CS_VELOCITY_BROADCAST" and self.robot_id in (mine := decode_velocities(msg)):
                self.command = mine[self.robot_id]
                self.command_t = t
                self.commands_seen.append((t, *self.command))
            elif kind == "CS_SESSION_OPEN" and msg.target_system == self.robot_id:
                if msg.boot_nonce == self.boot_nonce:
                    self.sessions += 1
                    self.arm_commands += 1
                    self.armed = msg.arm == 1
                    if not self.silent:
                        self.link.send(mav.MAVLink_command_ack_message(mav.MAV_CMD_COMPONENT_ARM_DISARM,
                                                                       mav.MAV_RESULT_ACCEPTED))
            elif kind == "COMMAND_LONG" and msg.target_system == self.robot_id:
                if msg.command == mav.MAV_CMD_COMPONENT_ARM_DISARM and msg.param1 == 0.0:
                    if self.disarms_to_drop > 0:
                        self.disarms_to_drop -= 1
                        continue
                    self.arm_commands += 1
                    self.armed = False
                    if not self.silent:
                        self.link.send(mav.MAVLink_command_ack_message(msg.command, mav.MAV_RESULT_ACCEPTED))
            elif kind == "CS_OBSTACLE":
                self.obstacle_count = msg.count
                if msg.count:
                    self.obstacles[msg.index] = (msg.x_m, msg.y_m, msg.influence_radius_m, msg.collision_radius_m)
        if self.armed and t - self.command_t <= WATCHDOG_S:
            self.pose[0:2] += np.array(self.command) * dt
        if not self.boot_nonce:
            self.boot_nonce = 0x1000 + self.robot_id
        if not self.silent and (not self._status_sent or int(t * 20) % 20 == 0):  # at boot, then about 1 Hz
            self._status_sent = True
            self.link.send(mav.MAVLink_cs_link_status_message(int(t * 1e6), 0, self.boot_nonce, *([0] * 13)))
        if not self.silent:
            status = mav.CS_ROBOT_STATUS_ARMED if self.armed else 0
            x, y, th = (float(v) for v in self.pose)
            self.link.send(mav.MAVLink_cs_robot_state_message(x, y, round(math.degrees(wrap_pi(th)) * 100), status, 0))


class Testbed:
    __test__ = False  # not a pytest class
    """SimRobots (one per row of poses, ids 1..N) and a positioning system on one virtual CAN FD bus with the
    station's link."""

    def __init__(self, poses: np.ndarray, clock: SimClock, *, station_tlog: str | None = None) -> None:
        self.url = url = new_channel()
        self.station_link = open_link(url, key=KEY, tlog=station_tlog, unsigned_msgids=station_unsigned_msgids(),
                                      source_keys={POSITIONING_SYSTEM_ID: FIX_KEY})
        self.robots = [SimRobot(i + 1, open_link(url, key=KEY, system_id=i + 1, component_id=1),
                                np.array(poses[i], dtype=float)) for i in range(len(poses))]
        # The positioning system signs with its own key, on the station's clock (its fixes' age is checked).
        self.positioning = open_link(url, key=FIX_KEY, system_id=POSITIONING_SYSTEM_ID, component_id=1,
                                     clock_10us=clock.signing_timestamp_10us)

    def step(self, t: float, dt: float, target_xy: np.ndarray | None) -> None:
        for robot in self.robots:
            robot.step(t, dt)
        if target_xy is not None:
            self.positioning.send(dialect().MAVLink_cs_target_fix_message(
                int(t * 1e6), float(target_xy[0]), float(target_xy[1]), 1, 100))

    def poses(self) -> np.ndarray:
        return np.concatenate([r.pose for r in self.robots])

    def close(self) -> None:
        for link in [self.station_link, self.positioning, *(r.link for r in self.robots)]:
            link.close()
