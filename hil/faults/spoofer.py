"""Attackers on the positioning feed and on the radio's framing, for fault scenarios (hil.faults.schedule kinds
"fake_fixes" and "fake_headers"); the HIL's fault injector (hil.faults.injector) runs them on simulated time.

FixSpoofer sends fake CS_TARGET_FIX claiming the positioning system's system id (250), one round every period_s,
either on the run's link (the radio channel or the CAN bus, from its own endpoint "spoofer": someone with a radio
modem or a CAN node) or on the wire at the station's end (route "wired": someone on the positioning network). Each
round sends, by the fault's ways:

- "unsigned": a fix of a fake target that starts where the real target was when the fault began and walks away at
  FAKE_WALK_MPS (the attack that once moved the cluster metres away), time_us = 2^64 - 1 so that a station keeping
  the "newest" fix would always take it;
- "wrong_key": the same fake, signed with the spoofer's own key on the network's time base;
- "replayed": the newest genuine fix (tapped from the wire) at least replay_delay_s old, byte for byte;
- "implausible": unsigned fixes no real target can produce: alternately the real target's position moved by
  JUMP_M and a fake starting JUMP_M away and running away at FAST_MPS (what a station that allows unsigned fixes
  must still refuse).

HeaderFlooder sends, every period_s, one 10-byte MAVLink 2 header claiming 255 payload bytes of a message that may be
that long (ENCAPSULATED_DATA): a receiver that trusts the length swallows the next 267 bytes of genuine packets.

``counters`` say how many of each went out. Deterministic: no randomness but the key given.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from hil.faults.schedule import Fault
from station.constants import POSITIONING_COMPONENT_ID, POSITIONING_SYSTEM_ID
from station.link.codec import Encoder, dialect

__all__ = ["FAKE_HEADER", "FAKE_WALK_MPS", "FAST_MPS", "JUMP_M", "SPOOFER_ENDPOINT", "FixSpoofer", "HeaderFlooder",
           "SpooferCounters"]

SPOOFER_ENDPOINT = "spoofer"
FAKE_WALK_MPS = 0.15
FAST_MPS = 2.0
JUMP_M = 3.0
TIME_US_MAX = (1 << 64) - 1
RECORDED_FIXES = 256
# start byte, payload length 255, no flags, seq 0, system 66 component 1, message id 131 (ENCAPSULATED_DATA: 255 bytes)
FAKE_HEADER = bytes([0xFD, 0xFF, 0x00, 0x00, 0x00, 66, 1, 131, 0, 0])


@dataclass
class SpooferCounters:
    """Packets the spoofer sent, by way; genuine fixes it tapped."""

    sent: dict[str, int] = field(default_factory=dict)
    tapped: int = 0
    rounds: int = 0

    def as_dict(self) -> dict[str, object]:
        return {"sent": dict(sorted(self.sent.items())), "tapped": self.tapped, "rounds": self.rounds}


class FixSpoofer:
    """See the module docstring. send(packet, msgid, t_s) puts a packet on the chosen route; target_xy(t_s) is the real
    target's position (ground truth: the spoofer saw where it was); clock_10us(t_s) the network's time base."""

    def __init__(self, fault: Fault, *, send: Callable[[bytes, int, float], None],
                 target_xy: Callable[[float], tuple[float, float]], own_key: bytes,
                 clock_10us: Callable[[float], int]) -> None:
        self.fault = fault
        self._send = send
        self._target_xy = target_xy
        self._clock_10us = clock_10us
        self._unsigned = Encoder(POSITIONING_SYSTEM_ID, POSITIONING_COMPONENT_ID, key=None)
        self._signed = Encoder(POSITIONING_SYSTEM_ID, POSITIONING_COMPONENT_ID, key=own_key)
        self._recorded: deque[tuple[float, bytes]] = deque(maxlen=RECORDED_FIXES)
        self._origin: tuple[float, float] | None = None
        self._next_round_s = fault.start_s
        self.counters = SpooferCounters()

    def tapped(self, packet: bytes, t_s: float) -> None:
        """A genuine fix packet that went to the station at t_s (the spoofer listens on the wire)."""
        self._recorded.append((t_s, bytes(packet)))
        self.counters.tapped += 1

    def tick(self, t_s: float) -> None:
        if self.fault.active(t_s) and t_s >= self._next_round_s - 1e-9:
            self._round(t_s)
            self._next_round_s += self.fault.period_s

    def _fix(self, t_s: float, xy: tuple[float, float]) -> object:
        return dialect().MAVLink_cs_target_fix_message(TIME_US_MAX, float(xy[0]), float(xy[1]), 1, 100)

    def _round(self, t_s: float) -> None:
        if self._origin is None:
            self._origin = self._target_xy(t_s)
        ox, oy = self._origin
        elapsed = t_s - self.fault.start_s
        fake = (ox, oy + FAKE_WALK_MPS * elapsed)
        msgid = dialect().MAVLINK_MSG_ID_CS_TARGET_FIX
        for way in self.fault.ways:
            packet: bytes | None = None
            if way == "unsigned":
                packet = self._unsigned.encode(self._fix(t_s, fake))
            elif way == "wrong_key":
                packet = self._signed.encode(self._fix(t_s, fake), self._clock_10us(t_s))
            elif way == "replayed":
                old = [p for t_rec, p in self._recorded if t_rec <= t_s - self.fault.replay_delay_s]
                packet = old[-1] if old else None
            elif way == "implausible":
                tx, ty = self._target_xy(t_s)
                far = (tx + JUMP_M, ty) if self.counters.rounds % 2 == 0 else (ox + JUMP_M + FAST_MPS * elapsed, oy)
                packet = self._unsigned.encode(self._fix(t_s, far))
            if packet is not None:
                self._send(packet, msgid, t_s)
                self.counters.sent[way] = self.counters.sent.get(way, 0) + 1
        self.counters.rounds += 1


class HeaderFlooder:
    """See the module docstring. send(packet, msgid, t_s) puts the bytes on the radio."""

    def __init__(self, fault: Fault, *, send: Callable[[bytes, int, float], None]) -> None:
        self.fault = fault
        self._send = send
        self._next_round_s = fault.start_s
        self.counters = SpooferCounters()

    def tick(self, t_s: float) -> None:
        if self.fault.active(t_s) and t_s >= self._next_round_s - 1e-9:
            self._send(FAKE_HEADER, 131, t_s)
            self.counters.sent["fake_header"] = self.counters.sent.get("fake_header", 0) + 1
            self.counters.rounds += 1
            self._next_round_s += self.fault.period_s
