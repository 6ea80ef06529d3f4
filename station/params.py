"""Downloading a robot's parameter table over a link that loses packets (a radio modem whose buffer overflows when
several robots answer at once): the MAVLink parameter protocol with retries.

``ParamDownload`` asks with PARAM_REQUEST_LIST, collects the PARAM_VALUEs (each carries its index and the table's
count), and whenever ``retry_s`` pass without a new one it asks again: PARAM_REQUEST_READ by index for every entry
still missing (PARAM_REQUEST_LIST again while it has never heard an answer), at most ``rounds`` times. Pure
bookkeeping like station.fleet: the caller sends the messages ``start`` and ``due`` return and feeds ``take``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from station.inbound import problem
from station.link.codec import dialect
from station.validation import check_settings, setting

__all__ = ["ParamDownload"]


@dataclass
class ParamDownload:
    """One robot's parameter table (see the module docstring); ``values`` maps names to values as they arrive."""

    robot_id: int
    retry_s: float = setting(0.5, positive=True, unit="s")
    rounds: int = setting(5, minimum=0, integer=True)
    values: dict[str, float] = field(default_factory=dict)
    count: int | None = None           # the table's size, from the first PARAM_VALUE
    retries: int = 0                   # rounds of re-requests sent so far
    refused: int = 0                   # PARAM_VALUEs of this robot refused: a field no robot sends (station.inbound)
    _names: dict[int, str] = field(default_factory=dict, init=False, repr=False)
    _last_s: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        check_settings(self)

    @property
    def done(self) -> bool:
        return self.count is not None and len(self._names) >= self.count

    @property
    def missing(self) -> list[int]:
        """Indices not received yet (empty while the count is unknown)."""
        return [] if self.count is None else [i for i in range(self.count) if i not in self._names]

    def start(self, t_s: float) -> list[Any]:
        """The first request (PARAM_REQUEST_LIST to the robot's components), at t_s."""
        self._last_s = t_s
        return [dialect().MAVLink_param_request_list_message(self.robot_id, 0)]

    def take(self, msg: Any, t_s: float) -> bool:
        """Take one accepted message; True when it was a PARAM_VALUE of this robot (used, or refused and counted in
        ``refused``: a field no robot sends, see station.inbound, or a count other than the table's)."""
        if msg.get_type() != "PARAM_VALUE" or msg.get_srcSystem() != self.robot_id:
            return False
        count = int(msg.param_count)
        if problem(msg) is not None or (self.count is not None and count != self.count):
            self.refused += 1  # NaN, a bad name or type, an index past the count, a table that changed its size
            return True
        name = msg.param_id.decode("ascii", "replace") if isinstance(msg.param_id, bytes) else str(msg.param_id)
        self.values[name.rstrip("\x00")] = float(msg.param_value)
        self.count = count
        self._names[int(msg.param_index)] = name
        self._last_s = t_s
        return True

    def due(self, t_s: float) -> list[Any]:
        """The re-requests to send at t_s: none while answers are still coming or when done or out of rounds."""
        if self._last_s is None or self.done or self.retries >= self.rounds or t_s - self._last_s < self.retry_s:
            return []
        self.retries += 1
        self._last_s = t_s
        d = dialect()
        if self.count is None:
            return [d.MAVLink_param_request_list_message(self.robot_id, 0)]
        return [d.MAVLink_param_request_read_message(self.robot_id, 0, b"", index) for index in self.missing]
