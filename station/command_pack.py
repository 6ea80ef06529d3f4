"""The one place where per-robot velocity commands become link messages (and where a robot's system id is checked
against what those messages can carry).

The wire message is CS_VELOCITY_BROADCAST (protocol/clusterspace.xml): one signed broadcast per cycle for the whole
cluster, robots with system ids 1..MAX_COMMANDED_ROBOT_ID (32). The robot with id k reads elements 2(k-1) (east) and
2(k-1)+1 (north) of velocity_mmps when bit k-1 of robot_mask is set; each velocity is an int16 in mm/s
(VELOCITY_UNIT_MPS, from the dialect's units), rounded to the nearest count, so the command a robot applies is at
most half a count (0.5 mm/s) per axis from the station's. Elements above the highest id are zero, which MAVLink 2
trims from the wire: the broadcast of a cluster with ids 1..N has at most 14 + 4 N payload bytes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from station.constants import MAX_COMMANDED_ROBOTS, VELOCITY_UNIT_MPS

__all__ = ["MAX_COMMAND_MPS", "MAX_COMMANDED_ROBOT_ID", "check_robot_ids", "command_counts", "decode_velocities",
           "pack_velocity_commands"]

MAX_COMMANDED_ROBOT_ID = MAX_COMMANDED_ROBOTS  # robot_mask bits of CS_VELOCITY_BROADCAST (protocol/clusterspace.xml)
_COUNT_MAX = 32767  # int16
MAX_COMMAND_MPS = _COUNT_MAX * VELOCITY_UNIT_MPS  # the largest speed per axis the broadcast carries (32.767 m/s)


def check_robot_ids(robot_ids: Sequence[object], robot_count: int) -> tuple[int, ...]:
    """The ids as a tuple after checking them: robot_count distinct integers in 1..MAX_COMMANDED_ROBOT_ID.
    Raises ValueError naming robot_ids and the reason."""
    ids = tuple(robot_ids)
    if len(ids) != robot_count or len(set(ids)) != robot_count or not all(
            isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= MAX_COMMANDED_ROBOT_ID for i in ids):
        raise ValueError(f"robot_ids: need {robot_count} distinct system ids in 1..{MAX_COMMANDED_ROBOT_ID} (the "
                         f"mission has {robot_count} robots; CS_VELOCITY_BROADCAST carries robot ids 1.."
                         f"{MAX_COMMANDED_ROBOT_ID}), got {robot_ids!r}")
    return ids  # type: ignore[return-value]


def command_counts(velocity_mps: float) -> int:
    """One velocity (m/s) as the broadcast's fixed-point count: rounded to the nearest VELOCITY_UNIT_MPS, limited to
    the int16 range (+-MAX_COMMAND_MPS). Raises ValueError for a value that is not finite."""
    if not math.isfinite(velocity_mps):
        raise ValueError(f"velocity: must be finite, got {velocity_mps!r}")
    return max(-_COUNT_MAX - 1, min(_COUNT_MAX, round(velocity_mps / VELOCITY_UNIT_MPS)))


def pack_velocity_commands(mav: Any, time_us: int, seq: int, robot_ids: Sequence[int],
                           commands: Sequence[Sequence[float]]) -> list[Any]:
    """The messages that carry one cycle's commands: commands[k] = (xdot, ydot) in m/s for the robot with system
    id robot_ids[k] (ids already checked by check_robot_ids). mav: the generated dialect module; seq: the command
    sequence number (0..65535). One CS_VELOCITY_BROADCAST. Raises ValueError for a velocity that is not finite."""
    velocity = [0] * (2 * MAX_COMMANDED_ROBOT_ID)
    mask = 0
    for rid, (vx, vy) in zip(robot_ids, commands, strict=True):
        velocity[2 * rid - 2], velocity[2 * rid - 1] = command_counts(float(vx)), command_counts(float(vy))
        mask |= 1 << (rid - 1)
    return [mav.MAVLink_cs_velocity_broadcast_message(time_us, mask, seq, velocity)]


def decode_velocities(msg: Any) -> dict[int, tuple[float, float]]:
    """The (xdot, ydot) m/s of every robot id a received CS_VELOCITY_BROADCAST commands (as a robot reads it)."""
    mask, counts = int(msg.robot_mask), list(msg.velocity_mmps)
    return {k + 1: (counts[2 * k] * VELOCITY_UNIT_MPS, counts[2 * k + 1] * VELOCITY_UNIT_MPS)
            for k in range(MAX_COMMANDED_ROBOT_ID) if mask >> k & 1}
