"""Fault schedules of HIL scenarios: the ``[[faults]]`` tables and the ``[checks]`` table of a scenario file.

Each fault has a ``kind``, a ``start_s`` (simulated seconds) and, for the kinds that end, a ``duration_s``:

    [[faults]]
    kind = "radio_loss"        # packet loss on the emulated radio: every air packet is lost for each receiver
    start_s = 15.0             # independently with loss_prob (serial link only)
    duration_s = 20.0
    loss_prob = 0.1
    kind = "radio_outage"      # the radio carries nothing at all for duration_s (serial link only)
    kind = "station_kill"      # the in-process station stops cycling at start_s and sends nothing more (no duration)
    kind = "firmware_restart"  # robot N's firmware process is killed by its PID at start_s (motors unpowered) and
    robot = 2                  # a new one is started and wired in duration_s later (its state starts from scratch)
    kind = "uwb_outage"        # robot N gets no UWB fixes for duration_s
    kind = "target_lost"       # no target fixes reach the station for duration_s
    kind = "rogue"             # a rogue node on the radio channel / the CAN bus (hil.faults.rogue) sends forged,
    period_s = 1.0             # wrongly signed and replayed commands, one round every period_s, replaying genuine
    replay_delay_s = 2.0       # station packets it recorded at least replay_delay_s earlier; on CAN it sends from
    can_node_id = 66           # this node id (255: the station's, so its frames interleave with the station's)
    kind = "fake_fixes"        # fake target fixes (hil.faults.spoofer) every period_s (default 0.1), on the
    route = "link"             # run's radio or CAN ("link") or at the station's end of the wire ("wired"), in the
    ways = ["unsigned"]        # ways unsigned, wrong_key, replayed (genuine fixes replay_delay_s old), implausible
    kind = "fake_headers"      # a fake 255-byte MAVLink 2 header on the radio every period_s (default 0.1)

    [checks]
    read_params_s = 36.0       # the station asks each robot for all its parameters (PARAM_REQUEST_LIST), then
                               # re-requests what it missed (station.params); the report lists the answers
    read_params_every_s = 1.0  # between two robots' first requests (0: all at once, their answers interleave on air)

``parse_faults`` validates (one line per mistake: "FILE: faults[i].field: reason"); hil.faults.injector runs them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from station.validation import Table

__all__ = ["FAULT_KINDS", "FIX_ROUTES", "FIX_WAYS", "RADIO_FAULTS", "ROBOT_FAULTS", "SPOOFER_FAULTS", "Fault",
           "parse_checks", "parse_faults"]

FAULT_KINDS = ("radio_loss", "radio_outage", "station_kill", "firmware_restart", "uwb_outage", "target_lost", "rogue",
               "fake_fixes", "fake_headers")
RADIO_FAULTS = ("radio_loss", "radio_outage")
FIX_WAYS = ("unsigned", "wrong_key", "replayed", "implausible")
FIX_ROUTES = ("link", "wired")
ROBOT_FAULTS = ("firmware_restart", "uwb_outage")
_ENDLESS = ("station_kill",)
SPOOFER_FAULTS = ("fake_fixes", "fake_headers")  # attackers of hil.faults.spoofer
_ONE_OF_A_KIND = ("station_kill", "rogue", *SPOOFER_FAULTS)
ROGUE_CAN_NODE_ID = 66  # a node id of its own (hil.faults.rogue.ROGUE_SYSTEM_ID)
_FIELDS = {
    "radio_loss": {"loss_prob"},
    "rogue": {"period_s", "replay_delay_s", "can_node_id"},
    "fake_fixes": {"period_s", "replay_delay_s", "route", "ways"},
    "fake_headers": {"period_s"},
    "firmware_restart": {"robot"},
    "uwb_outage": {"robot"},
}


@dataclass(frozen=True)
class Fault:
    """One scheduled fault (see the module docstring); robot is 1..3 for robot faults, 0 otherwise."""

    kind: str
    start_s: float
    duration_s: float = math.inf
    robot: int = 0
    loss_prob: float = 1.0
    period_s: float = 1.0
    replay_delay_s: float = 2.0
    can_node_id: int = ROGUE_CAN_NODE_ID
    route: str = "link"
    ways: tuple[str, ...] = FIX_WAYS

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def active(self, t_s: float) -> bool:
        """True at simulated time t_s within [start_s, start_s + duration_s)."""
        return self.start_s <= t_s < self.end_s


def _one(t: Table, duration_s: float, robots: int) -> Fault:
    kind = t.text("kind", choices=FAULT_KINDS)
    for key in t.data:
        if key not in {"kind", "start_s", "duration_s"} | _FIELDS.get(kind, set()):
            t.fail(key, f"unknown key for a {kind} fault")
    start = t.number("start_s", minimum=0.0)
    if start >= duration_s:
        t.fail("start_s", f"must be below the scenario's duration_s ({duration_s:g})")
    if kind in _ENDLESS:
        return Fault(kind, start)
    length = t.number("duration_s", positive=True)
    robot = t.whole("robot", 1, robots, "robot number") if kind in ROBOT_FAULTS else 0
    loss = t.number("loss_prob", positive=True, maximum=1.0) if kind == "radio_loss" else 1.0
    period = 1.0
    if kind == "rogue":
        period = t.number("period_s", default=1.0, minimum=0.05, maximum=60.0)
    elif kind in SPOOFER_FAULTS:
        period = t.number("period_s", default=0.1, minimum=0.01, maximum=60.0)
    delay = 2.0
    if kind in ("rogue", "fake_fixes"):
        delay = t.number("replay_delay_s", default=2.0 if kind == "rogue" else 1.0, minimum=0.1, maximum=600.0)
    rogue_node = kind == "rogue" and t.has("can_node_id")
    node = t.whole("can_node_id", 0, 255, "CAN node id") if rogue_node else ROGUE_CAN_NODE_ID
    route, ways = "link", FIX_WAYS
    if kind == "fake_fixes":
        route = t.text("route", default="link", choices=FIX_ROUTES)
        ways = _ways(t)
    return Fault(kind, start, length, robot, loss, period, delay, node, route, ways)


def _ways(t: Table) -> tuple[str, ...]:
    """The fake_fixes fault's ``ways``: a non-empty list of distinct names of FIX_WAYS (default: all)."""
    t.used.add("ways")
    value = t.data.get("ways", list(FIX_WAYS))
    if not isinstance(value, list) or not value or any(w not in FIX_WAYS for w in value) or \
            len(set(value)) != len(value):
        t.fail("ways", f"must be a list of distinct names among {', '.join(FIX_WAYS)}, got {value!r}")
    return tuple(value)


def parse_faults(top: Table, duration_s: float, robots: int) -> tuple[Fault, ...]:
    """The scenario's ``[[faults]]`` (none when absent), validated; raises the document's error naming the field."""
    top.used.add("faults")
    raw = top.data.get("faults", [])
    if not isinstance(raw, list):
        top.fail("faults", "must be an array of tables [[faults]] with kind, start_s, ...")
    out: list[Fault] = []
    for i, item in enumerate(raw):
        t = top.child(f"faults[{i}]", item)
        fault = _one(t, duration_s, robots)
        t.finish()
        for j, other in enumerate(out):
            same_robot = fault.kind in ROBOT_FAULTS and other.kind == fault.kind and other.robot == fault.robot
            exclusive = fault.kind in _ONE_OF_A_KIND and other.kind == fault.kind
            radio = fault.kind in RADIO_FAULTS and other.kind in RADIO_FAULTS
            overlap = fault.start_s < other.end_s and other.start_s < fault.end_s
            if exclusive or ((same_robot or radio) and overlap):
                t.fail("start_s", f"overlaps faults[{j}] ({other.kind} from {other.start_s:g} s)")
        out.append(fault)
    return tuple(out)


def parse_checks(top: Table, duration_s: float) -> tuple[float | None, float]:
    """``[checks] read_params_s`` (None when absent; it must leave the robots time to answer) and
    ``read_params_every_s`` (the time between two robots' requests, default 1 s; 0: all at once)."""
    t = top.table("checks", required=False)
    value = t.number("read_params_s", minimum=0.0, maximum=duration_s) if t.has("read_params_s") else None
    every = t.number("read_params_every_s", default=1.0, minimum=0.0, maximum=5.0)
    t.finish()
    if value is not None and value > duration_s - 4.0:
        t.fail("read_params_s", f"must be at most duration_s - 4 ({duration_s - 4.0:g}): the robots' answers and "
                                "the re-requests of what they missed take a few seconds")
    return value, every
