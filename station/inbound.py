"""What the station accepts from the link: every field of every message it reads, with the values it takes.

A message that arrives signed and intact can still carry values no robot or positioning system sends: NaN, an
infinity, a position 1000 km away, a status bit that does not exist, a result code outside MAV_RESULT. The station
refuses such a message whole (nothing of it is used, the caller counts it) and says which field was wrong.
``FIELD_RULES`` names a rule for each field of CS_ROBOT_STATE, CS_LINK_STATUS, CS_TARGET_FIX, COMMAND_ACK,
PARAM_VALUE and HEARTBEAT (a field any value of which is meaningful, such as a counter, says so); ``problem(msg)``
applies them and the few rules that tie two fields together.

    reason = problem(msg)     # None: use it; else e.g. "CS_ROBOT_STATE.x_m: nan is not finite"
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from station.constants import ROBOT_STATUS
from station.fleet import MAX_HEADING_CDEG
from station.link.codec import dialect

__all__ = ["FIELD_RULES", "MAX_HEADING_CDEG", "MAX_POSITION_M", "Rule", "bad_values", "problem"]

MAX_POSITION_M = 1.0e4  # |x|, |y| of a pose or a fix: 10 km, far beyond any positioning system's range
MAX_CPU_LOAD = 1000  # decipercent
MAX_QUALITY_PERCENT = 100
PARAM_NAME_MAX = 16


@dataclass(frozen=True)
class Rule:
    """One field's accepted values: ``kind`` is "finite" (a float with |value| <= limit), "range" (an integer in
    [low, high]), "bits" (an integer with no bit outside ``mask``), "one_of" (an integer in ``values``), "name" (ASCII
    letters, digits and underscores, 1..16 of them) or "any" (every value of the type means something: ``why``)."""

    kind: str
    limit: float = math.inf
    low: int = 0
    high: int = 0
    mask: int = 0
    values: frozenset[int] = frozenset()
    why: str = ""

    def check(self, value: Any) -> str | None:
        """None when value is accepted, else the reason."""
        if self.kind == "finite":
            v = float(value)
            if not math.isfinite(v):
                return f"{v} is not finite"
            return None if abs(v) <= self.limit else f"{v:g} is beyond +-{self.limit:g}"
        if self.kind == "range":
            return None if self.low <= int(value) <= self.high else f"{int(value)} is not in [{self.low}, {self.high}]"
        if self.kind == "bits":
            extra = int(value) & ~self.mask
            return None if not extra else f"bits 0x{extra:x} are not defined"
        if self.kind == "one_of":
            return None if int(value) in self.values else f"{int(value)} is not one of {sorted(self.values)}"
        if self.kind == "name":
            text = value.decode("ascii", "replace") if isinstance(value, bytes) else str(value)
            text = text.rstrip("\x00")
            ok = 0 < len(text) <= PARAM_NAME_MAX and all(ch.isascii() and (ch.isalnum() or ch == "_") for ch in text)
            return None if ok else f"{text!r} is not a parameter name"
        return None

    def bad(self) -> list[Any]:
        """Values this rule refuses (for tests): NaN, the infinities and one past the limit, or integers outside."""
        if self.kind == "finite":
            return [math.nan, math.inf, -math.inf] + ([self.limit * 1.5] if math.isfinite(self.limit) else [])
        if self.kind == "range":
            return ([self.low - 1] if self.low != 0 else []) + [self.high + 1]
        if self.kind == "bits":
            return [1 << b for b in range(16) if not self.mask & (1 << b)][:1]
        if self.kind == "one_of":
            return [max(self.values) + 1]
        if self.kind == "name":
            return [b"", b"BAD NAME!"]
        return []


def _finite(limit: float = math.inf) -> Rule:
    return Rule("finite", limit=limit)


def _any(why: str) -> Rule:
    return Rule("any", why=why)


def _enum(name: str) -> Rule:
    d = dialect()
    return Rule("one_of", values=frozenset(v for v, e in d.enums[name].items() if not e.name.endswith("_ENUM_END")))


def _rules() -> dict[str, dict[str, Rule]]:
    status_mask = 0
    for bit in ROBOT_STATUS.values():
        status_mask |= bit
    counter = _any("a counter: every value, wrapping")
    return {
        "CS_ROBOT_STATE": {
            "x_m": _finite(MAX_POSITION_M), "y_m": _finite(MAX_POSITION_M),
            "heading_cdeg": Rule("range", low=-MAX_HEADING_CDEG, high=MAX_HEADING_CDEG),
            "status": Rule("bits", mask=status_mask), "cmd_seq": _any("a sequence number: every value, wrapping"),
        },
        "CS_LINK_STATUS": {
            "time_us": _any("the sender's clock, informative"),
            "session_time_us": _any("the opening's station time as the robot took it, informative"),
            "boot_nonce": Rule("range", low=1, high=0xFFFFFFFF),
            **{name: counter for name in ("rx_crc_errors", "rx_unsigned", "rx_bad_signature", "rx_replayed",
                                          "rx_stale", "rx_old_session", "rx_unknown_msgid", "rx_bad_flags",
                                          "rx_bad_length", "rx_can_gaps", "rx_streams_full", "fixes_rejected")},
            "cpu_load": Rule("range", low=0, high=MAX_CPU_LOAD),
        },
        "CS_TARGET_FIX": {
            "time_us": _any("the positioning system's clock, not trusted (the signature's time is)"),
            "x_m": _finite(MAX_POSITION_M), "y_m": _finite(MAX_POSITION_M),  # checked when valid = 1
            "valid": Rule("range", low=0, high=1), "quality": Rule("range", low=0, high=MAX_QUALITY_PERCENT),
        },
        "COMMAND_ACK": {
            "command": _any("the command answered: the station acts only on MAV_CMD_COMPONENT_ARM_DISARM"),
            "result": _enum("MAV_RESULT"), "progress": _any("informative"),
            "result_param2": _any("informative"),
            "target_system": _any("whom the answer is for: one for another ground station is not the station's"),
            "target_component": _any("informative"),
        },
        "PARAM_VALUE": {
            "param_id": Rule("name"), "param_value": _finite(),
            "param_type": Rule("one_of", values=frozenset({dialect().MAV_PARAM_TYPE_REAL32})),
            "param_count": Rule("range", low=1, high=0xFFFE),
            "param_index": Rule("range", low=0, high=0xFFFE),  # and below param_count
        },
        "HEARTBEAT": {
            "type": _enum("MAV_TYPE"), "autopilot": _enum("MAV_AUTOPILOT"),
            "base_mode": _any("mode flags, informative"), "custom_mode": _any("the firmware's own status word"),
            "system_status": _enum("MAV_STATE"), "mavlink_version": Rule("one_of", values=frozenset({3})),
        },
    }


FIELD_RULES: dict[str, dict[str, Rule]] = _rules()
_SKIPPED_UNLESS_VALID = ("x_m", "y_m")


def problem(msg: Any) -> str | None:
    """Why the station must refuse msg (one of the messages of FIELD_RULES), naming the field; None to accept it.
    Other message types are not judged here (None)."""
    kind = msg.get_type()
    rules = FIELD_RULES.get(kind)
    if rules is None:
        return None
    for field, rule in rules.items():
        if kind == "CS_TARGET_FIX" and field in _SKIPPED_UNLESS_VALID and int(msg.valid) != 1:
            continue  # a "lost" fix carries no position
        reason = rule.check(getattr(msg, field))
        if reason is not None:
            return f"{kind}.{field}: {reason}"
    if kind == "CS_TARGET_FIX" and int(msg.valid) == 0 and int(msg.quality) != 0:
        return f"CS_TARGET_FIX.quality: {int(msg.quality)} with valid = 0 (a lost fix has quality 0)"
    if kind == "PARAM_VALUE" and int(msg.param_index) >= int(msg.param_count):
        return f"PARAM_VALUE.param_index: {int(msg.param_index)} is not below param_count {int(msg.param_count)}"
    return None


def bad_values(kind: str, field: str) -> list[Any]:
    """Values of one field the station refuses (FIELD_RULES), for the tests that send them."""
    return FIELD_RULES[kind][field].bad()
