"""The one place where per-robot velocity commands become link messages (and where a robot's system id is checked
against what those messages can carry).

Today's wire message is CS_VELOCITY_CMD: one signed broadcast with MAX_COMMANDED_ROBOT_ID elements, robot id k
reading element k - 1 (protocol/clusterspace.xml). A cluster of any size runs in the station; only robots whose
ids fit those elements can be commanded over the link. A new command message replaces these two functions only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from station.constants import MAX_COMMANDED_ROBOTS

__all__ = ["MAX_COMMANDED_ROBOT_ID", "check_robot_ids", "pack_velocity_commands"]

MAX_COMMANDED_ROBOT_ID = MAX_COMMANDED_ROBOTS  # CS_VELOCITY_CMD.xdot_mps elements (protocol/clusterspace.xml)


def check_robot_ids(robot_ids: Sequence[object], robot_count: int) -> tuple[int, ...]:
    """The ids as a tuple after checking them: robot_count distinct integers in 1..MAX_COMMANDED_ROBOT_ID.
    Raises ValueError naming robot_ids and the reason."""
    ids = tuple(robot_ids)
    if len(ids) != robot_count or len(set(ids)) != robot_count or not all(
            isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= MAX_COMMANDED_ROBOT_ID for i in ids):
        raise ValueError(f"robot_ids: need {robot_count} distinct system ids in 1..{MAX_COMMANDED_ROBOT_ID} (the "
                         f"mission has {robot_count} robots; CS_VELOCITY_CMD carries robot ids 1.."
                         f"{MAX_COMMANDED_ROBOT_ID}), got {robot_ids!r}")
    return ids  # type: ignore[return-value]


def pack_velocity_commands(mav: Any, time_us: int, seq: int, robot_ids: Sequence[int],
                           commands: Sequence[Sequence[float]]) -> list[Any]:
    """The messages that carry one cycle's commands: commands[k] = (xdot, ydot) in m/s for the robot with system
    id robot_ids[k] (ids already checked by check_robot_ids). mav: the generated dialect module; seq: the command
    sequence number (0..65535). Today one CS_VELOCITY_CMD."""
    xdot = [0.0] * MAX_COMMANDED_ROBOT_ID
    ydot = [0.0] * MAX_COMMANDED_ROBOT_ID
    for rid, (vx, vy) in zip(robot_ids, commands, strict=True):
        xdot[rid - 1], ydot[rid - 1] = float(vx), float(vy)
    return [mav.MAVLink_cs_velocity_cmd_message(time_us, xdot, ydot, seq, max(robot_ids))]
