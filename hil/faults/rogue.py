"""A rogue node on the shared radio channel or the CAN bus (a separate endpoint "rogue"), for fault scenarios.

It listens to everything on the channel from the start and records the genuine station packets it hears (signed,
system id 255) by message type. While its fault is active it sends one round every ``period_s``:

- forged commands, each from two identities (spoofing the station: system 255 component 190; and its own system
  ROGUE_SYSTEM_ID) and in two ways (unsigned; signed with a key of its own, not the installation's):
  CS_VELOCITY_BROADCAST (0.4 m/s east and north for every robot, seq ROGUE_SEQ_BASE + round), PARAM_SET of VT_V_MAX to
  0.01 m/s and of WD_TIMEOUT to 10 s (target 0: every robot), COMMAND_LONG disarm with the "force" value (target 0);
- replays: the newest recorded genuine station packet of each type (CS_VELOCITY_BROADCAST, CS_OBSTACLE, COMMAND_LONG,
  PARAM_SET, CS_SESSION_OPEN) that is at least ``replay_delay_s`` old, byte for byte.

``counters`` say how many of each went out, so a test can compare them with the robots' reject counters
(rx_unsigned, rx_bad_signature, rx_replayed). On CAN it sends from the fault's can_node_id, by default its own
ROGUE_SYSTEM_ID (the MAVLink sender inside is spoofed as above); with the station's node id its frames interleave
with the station's in every receiver's reassembly. Deterministic: no randomness but the key given to it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from hil.faults.schedule import ROGUE_CAN_NODE_ID, Fault
from hil.links.canbus.model import CanBusModel
from hil.links.radio import RadioChannel
from hil.links.station_link import CanReceiver
from station.command_pack import MAX_COMMANDED_ROBOT_ID, pack_velocity_commands
from station.constants import STATION_COMPONENT_ID, STATION_SYSTEM_ID
from station.link import canfd
from station.link.can_stream import priority_for
from station.link.codec import IFLAG_SIGNED, Encoder, Parser, dialect

__all__ = ["ROGUE_ENDPOINT", "ROGUE_SEQ_BASE", "ROGUE_SYSTEM_ID", "RogueCounters", "RogueNode"]

ROGUE_ENDPOINT = "rogue"
ROGUE_SYSTEM_ID = ROGUE_CAN_NODE_ID  # its MAVLink system id and, by default, its CAN node id
ROGUE_SEQ_BASE = 40000  # far above the station's seq in a short run: a robot reporting it took a forged command
REPLAYED_TYPES = ("CS_VELOCITY_BROADCAST", "CS_OBSTACLE", "COMMAND_LONG", "PARAM_SET", "CS_SESSION_OPEN")
RECORDED_PER_TYPE = 256
MAV_CMD_COMPONENT_ARM_DISARM = 400
ARM_FORCE = 21196.0


@dataclass
class RogueCounters:
    """Packets the rogue sent, by way (unsigned, bad_signature, replayed) and by message type; packets recorded."""

    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0
    rounds: int = 0
    recorded: int = 0
    by_type: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"unsigned": self.unsigned, "bad_signature": self.bad_signature, "replayed": self.replayed,
                "rounds": self.rounds, "recorded": self.recorded, "by_type": dict(sorted(self.by_type.items()))}


class RogueNode:
    """The rogue (see the module docstring). Call ``tick(t_s)`` every control tick with non-decreasing times."""

    def __init__(self, fault: Fault, *, radio: RadioChannel | None = None, canbus: CanBusModel | None = None,
                 own_key: bytes, clock_10us: Callable[[], int]) -> None:
        if (radio is None) == (canbus is None):
            raise ValueError("RogueNode needs exactly one of radio and canbus")
        self.fault = fault
        self._radio = radio
        self._canbus = canbus
        self._parser = Parser()
        self._can_rx = CanReceiver()
        self._segmenter = canfd.Segmenter(fault.can_node_id)
        self._recorded: dict[str, deque[tuple[float, bytes, int]]] = {
            k: deque(maxlen=RECORDED_PER_TYPE) for k in REPLAYED_TYPES}
        self._encoders = [Encoder(sysid, compid, key=key, clock_10us=clock_10us)
                          for sysid, compid in ((STATION_SYSTEM_ID, STATION_COMPONENT_ID), (ROGUE_SYSTEM_ID, 1))
                          for key in (None, own_key)]
        self.counters = RogueCounters()

    def tick(self, t_s: float) -> None:
        """Listen to what reached the rogue by t_s; send a round when one is due."""
        self._listen(t_s)
        next_round_s = self.fault.start_s + self.counters.rounds * self.fault.period_s  # from the count: no drift
        if self.fault.active(t_s) and t_s >= next_round_s - 1e-9:
            self._round(t_s)

    # -- internals -----------------------------------------------------------------------------------------------
    def _listen(self, t_s: float) -> None:
        msgs: list[Any] = []
        if self._radio is not None:
            data = self._radio.receive(ROGUE_ENDPOINT, t_s)
            msgs = self._parser.feed(data) if data else []
        else:
            assert self._canbus is not None
            for raw in self._canbus.receive(ROGUE_ENDPOINT, t_s):
                msgs += self._can_rx.feed(raw)
        for msg in msgs:
            kind = msg.get_type()
            if kind not in self._recorded or msg.get_srcSystem() != STATION_SYSTEM_ID:
                continue
            buf = bytes(msg.get_msgbuf())
            if buf[0] == 0xFD and buf[2] & IFLAG_SIGNED:
                self._recorded[kind].append((t_s, buf, msg.get_msgId()))
                self.counters.recorded += 1

    def _forged(self, t_s: float) -> list[Any]:
        d = dialect()
        seq = (ROGUE_SEQ_BASE + self.counters.rounds) % 65536
        ids = list(range(1, MAX_COMMANDED_ROBOT_ID + 1))  # every robot the broadcast can reach
        return [
            *pack_velocity_commands(d, int(t_s * 1e6), seq, ids, [(0.4, 0.4)] * len(ids)),
            d.MAVLink_param_set_message(0, 0, b"VT_V_MAX", 0.01, d.MAV_PARAM_TYPE_REAL32),
            d.MAVLink_param_set_message(0, 0, b"WD_TIMEOUT", 10.0, d.MAV_PARAM_TYPE_REAL32),
            d.MAVLink_command_long_message(0, 0, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.0, ARM_FORCE, 0, 0, 0, 0, 0),
        ]

    def _round(self, t_s: float) -> None:
        c = self.counters
        for enc in self._encoders:
            for msg in self._forged(t_s):
                self._send(enc.encode(msg), msg.get_msgId(), msg.get_type(), t_s)
                if enc.signing:
                    c.bad_signature += 1
                else:
                    c.unsigned += 1
        for kind, recorded in self._recorded.items():
            old = [(buf, msgid) for t_rec, buf, msgid in recorded if t_rec <= t_s - self.fault.replay_delay_s]
            if old:
                self._send(old[-1][0], old[-1][1], kind, t_s)
                c.replayed += 1
        c.rounds += 1

    def _send(self, packet: bytes, msgid: int | None, kind: str, t_s: float) -> None:
        self.counters.by_type[kind] = self.counters.by_type.get(kind, 0) + 1
        if self._radio is not None:
            self._radio.push(ROGUE_ENDPOINT, packet, t_s)
            return
        assert self._canbus is not None
        for frame in self._segmenter.segment(packet, priority_for(msgid)):
            self._canbus.push(ROGUE_ENDPOINT, frame.to_canfd_bytes(), t_s)
