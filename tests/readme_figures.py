"""The README's tables of figures, made from the code: the scenario table (every mission scenario for its full
duration, its own seed), the link budget (station.link.budget) and "Safety and failure behaviour" (the fault, attack
and rogue runs of the HIL tests, on the tests' seeds: tests/hil/runs.py). Each table sits in README.md between
``<!-- figures:NAME -->`` and ``<!-- /figures:NAME -->``; tests/hil/test_readme_figures.py checks that the README
holds what this makes from the same runs the other tests do, so a figure cannot drift.

    python -m tests.readme_figures            # run everything (real firmware), rewrite the tables in README.md
    python -m tests.readme_figures --check    # the same, but only say which tables differ (exit 1)

(``make readme-figures`` runs the first.) Rounding is the one each format below states.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hil.faults.spoofer import FAKE_WALK_MPS, FAST_MPS, JUMP_M
from station.link.budget import link_budget
from station.runtime import RuntimeConfig
from tests.hil import runs

README = Path(__file__).resolve().parents[1] / "README.md"
Run = tuple[dict[str, Any], Any]
Getter = Callable[..., Run]
_BLOCK = re.compile(r"(<!-- figures:(?P<name>[a-z_]+) -->\n)(?P<body>.*?)(<!-- /figures:(?P=name) -->)", re.S)


def _m3(v: float) -> str:
    return f"{v:.3f}"


def _cm(v: float) -> str:
    """A drift in centimetres, one decimal; exactly zero says 0 m."""
    return "0 m" if v == 0.0 else f"{100 * v:.1f} cm"


def _ceil(v: float, digits: int) -> str:
    """Rounded up (for "below" and "within")."""
    scale = 10**digits
    return f"{math.ceil(v * scale - 1e-9) / scale:.{digits}f}"


def _within(v: float, digits: int = 1) -> str:
    """How far the robots are from a reference run: exactly on it, or within so many cm (rounded up)."""
    return "robots exactly on" if v == 0.0 else f"robots within {_ceil(100 * v, digits)} cm of"


def _count(n: int, what: str) -> str:
    return f"no {what}" if n == 0 else f"{n} {what}{'s' if n != 1 else ''}"


# --- the scenario table -------------------------------------------------------------------------------------------
def scenario_table(mission_runs: Getter) -> str:
    """One row per mission scenario of hil/scenarios/ (full length, its seed, radio, host firmware). Metres and
    radians to 3 decimals, minimum distances to 2."""
    rows = ["| scenario | tracking RMS x / y (m) | from UWB fixes x / y (m) | shape RMS p / q (m), beta (rad) | "
            "min robot-target (m) | min robot-robot (m) | collisions |",
            "|---|---|---|---|---|---|---|"]
    for name in runs.MISSIONS:
        r, _ = mission_runs(name)
        tr, sh = r["tracking"], r["shape"]
        note = ""
        ent = r.get("entrapment") or {}
        if r["mission_kind"] == "entrapment" and ent.get("samples"):
            note = ("; target always inside the triangle" if ent["outside_samples"] == 0 else
                    f"; target outside the triangle in {ent['outside_samples']} of {ent['samples']} samples")
        rows.append(f"| {name} | {_m3(tr['rms_x_m'])} / {_m3(tr['rms_y_m'])} | {_m3(tr['measured_rms_x_m'])} / "
                    f"{_m3(tr['measured_rms_y_m'])} | {_m3(sh['rms_p_m'])} / {_m3(sh['rms_q_m'])}, "
                    f"{_m3(sh['rms_beta_rad'])} | {r['min_target_distance_m']:.2f} | "
                    f"{r['min_robot_distance_m']:.2f} | {r['collisions']}{note} |")
    return "\n".join(rows) + "\n"


# --- the link budget ------------------------------------------------------------------------------------------------
_TEN_HZ = {"telemetry_rate_hz": 10.0, "obstacle_rate_hz": 2.0}
BUDGET_ROWS = (  # (robots, what, link_budget's keyword arguments)
    (3, "everything at 20 Hz (telemetry, command, obstacle list), heartbeats and CS_LINK_STATUS 1 Hz", {}),
    (3, "telemetry 10 Hz, command 20 Hz, obstacle list 2 Hz (`--telemetry-hz 10 --obstacle-rate-hz 2`)", _TEN_HZ),
    (8, "the same with `--link-status-period-s 5` (the firmware's `LSTAT_PERIOD`)",
     {**_TEN_HZ, "link_status_period_s": 5.0}),
    (10, "the same", {**_TEN_HZ, "link_status_period_s": 5.0}),
)


def budget_table(baud: int = 57600, rate_hz: float = 20.0) -> str:
    """station.link.budget for each row of BUDGET_ROWS: bytes per second to the byte, utilization to 0.1 %; a row
    that does not fit says the highest rate that would and its utilization at twice the baud rate."""
    rows = [f"| {baud} baud, signed | per robot | channel total | utilization |", "|---|---|---|---|"]
    for robots, text, kwargs in BUDGET_ROWS:
        b = link_budget(baud=baud, robots=robots, rate_hz=rate_hz, **kwargs)
        use = f"{100 * b.utilization:.1f} %"
        if b.utilization > 1.0:
            faster = link_budget(baud=2 * baud, robots=robots, rate_hz=rate_hz, **kwargs)
            use = (f"**{use}: does not fit** (at most {b.max_rate_hz:.1f} Hz; at {2 * baud} baud "
                   f"{100 * faster.utilization:.1f} %)")
        rows.append(f"| {robots} robots, {text} | {b.per_robot_bytes_per_s:.0f} B/s | {b.total_bytes_per_s:.0f} B/s "
                    f"| {use} |")
    return "\n".join(rows) + "\n"


# --- safety and failure behaviour ----------------------------------------------------------------------------------
def _m(report: dict[str, Any]) -> dict[str, Any]:
    (m,) = report["faults"]["measurements"]
    return m


def _fault(report: dict[str, Any]) -> dict[str, Any]:
    return report["faults"]["schedule"][0]


def _loss_row(fault_runs: Getter) -> str:
    nominal, l10, l30 = (fault_runs(n)[0] for n in ("nominal", "radio_loss_10", "radio_loss_30"))
    rms = [f"{_m3(r['tracking']['rms_x_m'])}/{_m3(r['tracking']['rms_y_m'])}" for r in (l10, l30, nominal)]
    pauses = l10["station_pauses"] + l30["station_pauses"]
    collisions = l10["collisions"] + l30["collisions"]
    apart = min(l10["min_robot_distance_m"], l30["min_robot_distance_m"])
    p10, p30 = (round(100 * _fault(r)["loss_prob"]) for r in (l10, l30))
    return (f"| radio packet loss {p10} % / {p30} % | formation kept: tracking RMS x/y {rms[0]} m and {rms[1]} m "
            f"against {rms[2]} m without loss; {_count(pauses, 'pause')}, {_count(collisions, 'collision')}, "
            f"robots at least {apart:.2f} m apart |")


def _outage_row(fault_runs: Getter) -> str:
    r, _ = fault_runs("radio_outage")
    m, f = _m(r), _fault(r)
    silent = RuntimeConfig().silent_after_s
    stopped = r["failsafe_events"]
    who = "every robot's watchdog stops it" if stopped == 3 else f"{stopped} of 3 robots' watchdogs stop them"
    return (f"| radio outage of {f['duration_s']:g} s | {who} (failsafe); the station pauses after {silent:g} s "
            f"without telemetry and resumes when it returns; centroid {_m3(m['end_centroid_error_m'])} m from the "
            f"target 5 s later; {_count(r['collisions'], 'collision')} |")


def _kill_row(fault_runs: Getter) -> str:
    r, _ = fault_runs("station_kill")
    robots = _m(r)["robots"]
    lat = sorted(x["stop_latency_s"] for x in robots)
    latency = f"exactly {lat[0]:.2f} s" if f"{lat[0]:.2f}" == f"{lat[-1]:.2f}" else f"{lat[0]:.2f}-{lat[-1]:.2f} s"
    wheels = max(x["wheel_radps_after_0_5s"] for x in robots)
    return (f"| station killed mid-mission | every robot had zero motor duty and the failsafe flag {latency} after the "
            "last command it accepted (its own watchdog, `WD_TIMEOUT`, at most 1 s: a PARAM_SET of 10 s is refused); "
            f"wheels below {_ceil(wheels, 3)} rad/s within another 0.5 s |")


def _restart_row(fault_runs: Getter) -> str:
    r, _ = fault_runs("firmware_restart")
    m, f = _m(r), _fault(r)
    rejected = r["link"]["rejected"]
    return (f"| one robot's firmware restarted ({f['duration_s']:g} s down) | the station notices after "
            f"{m['station_paused_s'] - m['killed_s']:.1f} s, pauses (every robot below "
            f"{_ceil(m['paused_motion']['max_robot_speed_mps'], 3)} m/s), sees the new boot nonce in the new "
            "process's first CS_LINK_STATUS, opens its session again (armed) "
            f"{m['rearmed_s'] - m['restarted_s']:.2f} s after the restart and resumes "
            f"{m['station_resumed_s'] - m['restarted_s']:.2f} s after it; no lunge (largest speed after resume "
            f"{m['max_robot_speed_mps']:.2f} m/s); {'none' if rejected == 0 else rejected} of its packets "
            f"{'is' if rejected in (0, 1) else 'are'} rejected |")


def _uwb_row(fault_runs: Getter) -> str:
    r, _ = fault_runs("uwb_outage")
    m, f = _m(r), _fault(r)
    return (f"| UWB outage of {f['duration_s']:g} s on one robot | its EKF dead-reckons; the estimator-degraded flag "
            f"rises after {m['degraded_from_s'] - m['start_s']:.1f} s (`EST_FIX_TMO`) and clears "
            f"{m['degraded_cleared_s'] - m['end_s']:.1f} s after fixes return; estimate error "
            f"{_m3(m['estimate_error_before_m'])} m before, at most {_m3(m['estimate_error_max_during_m'])} m during, "
            f"{_m3(m['estimate_error_after_m'])} m after; {_count(r['collisions'], 'collision')} |")


def _target_lost_row(fault_runs: Getter) -> str:
    r, _ = fault_runs("target_lost")
    m, f = _m(r), _fault(r)
    return (f"| target lost for {f['duration_s']:g} s | the cluster holds: the station's tracker predicts, the "
            f"desired centroid moves at most {_ceil(m['max_reference_step_m'], 4)} m per cycle, commands stay at or "
            f"below {_ceil(m['max_command_mps_during_and_after'], 2)} m/s; it re-acquires and tracks |")


def _rogue_row(rogue_runs: Getter) -> str:
    radio, sim_r = rogue_runs("serial", "rogue")
    can, sim_c = rogue_runs("can", "rogue")
    _, clean_r = rogue_runs("serial", "clean")
    _, clean_c = rogue_runs("can", "clean")
    rogue = radio["faults"]["rogue"]
    params = min(len(v) for v in radio["faults"]["params_read"].values())
    stale = [radio["link"]["robot_link_status"][k].get("rx_stale", 0) for k in ("1", "2", "3")]
    return (f"| rogue node on the radio and on CAN | {rogue['unsigned']} unsigned, {rogue['bad_signature']} wrongly "
            f"signed and {rogue['replayed']} replayed velocity commands, PARAM_SETs, disarms and session openings: "
            f"no robot moved because of them ({_cm(runs.largest_deviation_m(sim_r, clean_r))} drift on the radio "
            f"from the lost airtime, {_cm(runs.largest_deviation_m(sim_c, clean_c))} on CAN), no parameter changed "
            f"(all {params} read back), every packet counted in the robots' `rx_unsigned`, `rx_bad_signature`, "
            f"`rx_replayed`; on the radio its bursts delay {'/'.join(map(str, stale))} genuine commands of robots "
            "1/2/3 past `CMD_MAX_AGE` (refused as stale, no failsafe) |")


def _spoofing_row(rogue_runs: Getter) -> str:
    spoofed, sim_s = rogue_runs("can", "spoofing")
    _, clean = rogue_runs("can", "clean")
    rogue = spoofed["faults"]["rogue"]
    total = rogue["unsigned"] + rogue["bad_signature"] + rogue["replayed"]
    return (f"| rogue on CAN sending from the station's own node id (255) | the same {total} packets, now inside the "
            "station's reassembly stream: all rejected and counted, no parameter changed, "
            f"{_count(spoofed['failsafe_events'], 'failsafe')}, {_within(runs.largest_deviation_m(sim_s, clean))} "
            "the rogue-free run |")


def _fake_fixes_row(attack_runs: Getter) -> str:
    wired, sim_w = attack_runs("fake_fixes", route="wired", ways=["unsigned", "wrong_key", "replayed"])
    _, clean_w = attack_runs("fake_fixes", clean=True)
    _, sim_r = attack_runs("fake_fixes", link="serial")
    _, sim_c = attack_runs("fake_fixes", link="can")
    _, clean_c = attack_runs("fake_fixes", link="can", clean=True)
    f = _fault(wired)
    rejected = wired["link"]["fixes_rejected"]
    per_s = 1.0 / f["period_s"]
    return (f"| fake target fixes claiming the positioning system (`fake_fixes.toml`: {per_s:g} a second for "
            f"{f['duration_s']:g} s, unsigned and signed with another key, of a fake target walking away at "
            f"{FAKE_WALK_MPS:g} m/s with time_us = 2^64-1, and replays of genuine fixes 1 s old) | all "
            f"{sum(rejected.values())} refused and counted by reason ({rejected.get('unsigned', 0)} unsigned, "
            f"{rejected.get('bad_signature', 0)} bad signature, {rejected.get('replayed', 0)} replayed); on the wire "
            f"at the station's end the cluster moves {_cm(runs.largest_deviation_m(sim_w, clean_w))}; on CAN "
            f"{_cm(runs.largest_deviation_m(sim_c, clean_c))}; on the radio the target estimate is untouched and the "
            f"robots drift {_cm(runs.largest_deviation_m(sim_r, clean_w))} from the fakes' airtime "
            "(`tests/hil/test_attacks.py`) |")


def _implausible_row(attack_runs: Getter) -> str:
    attacked, sim_a = attack_runs("fake_fixes", allow_unsigned=True, route="wired", ways=["implausible"])
    _, clean = attack_runs("fake_fixes", allow_unsigned=True, clean=True)
    n = attacked["link"]["fixes_rejected"].get("implausible", 0)
    return (f"| implausible fixes with `--allow-unsigned-fixes` (unsigned: jumps of {JUMP_M:g} m, and a fake "
            f"{JUMP_M:g} m away running off at {FAST_MPS:g} m/s) | all {n} refused by the tracker's speed bound "
            f"(`implausible`); the cluster moves {_cm(runs.largest_deviation_m(sim_a, clean))} |")


def _headers_row(attack_runs: Getter) -> str:
    attacked, sim_a = attack_runs("fake_headers")
    clean, sim_c = attack_runs("fake_headers", clean=True)
    f = _fault(attacked)
    sent = attacked["faults"]["spoofers"][0]["sent"]["fake_header"]
    a, c = attacked["tracking"], clean["tracking"]
    crc = attacked["link"]["station_counters"]["rx_crc_errors"]
    return (f"| a fake 255-byte MAVLink 2 header on the radio every {f['period_s']:g} s for {f['duration_s']:g} s "
            f"(`fake_headers.toml`) | {_count(attacked['failsafe_events'], 'failsafe')}, "
            f"{_count(attacked['station_pauses'], 'pause')}; tracking RMS x/y {_m3(a['rms_x_m'])}/{_m3(a['rms_y_m'])} "
            f"m against {_m3(c['rms_x_m'])}/{_m3(c['rms_y_m'])} m without it "
            f"({_within(runs.largest_deviation_m(sim_a, sim_c), 0)} the clean run); every receiver counts "
            f"each of the {sent} fake headers once: {crc} CRC errors at the station and at each robot |")


# Rows whose figures are the exact counts their tests assert (tests/firmware/test_robot_attacks.py, the real binary;
# tests/hil/test_canbus.py), or without figures.
FIXED_ROWS = (
    "| made-up CAN node ids flooding the bus | cannot lock the station out: a signed source keeps its reassembly "
    "entry, untrusted ones share the rest |",
    "| a recorded session replayed into a rebooted robot, the station silent (the opening that armed it and 2 s of "
    "commands, 40 packets: paced as recorded, in one burst, or looped 3 times) | the robot never arms and its wheels "
    "never turn (0 encoder counts, `cmd_seq` 0); each packet counted: 40 in `rx_old_session`, the loops' 80 more in "
    "`rx_replayed` (`tests/firmware/test_robot_attacks.py`, the real binary) |",
    "| CAN hold-and-release (a node wedges a frame with a wrong sequence number into each of 10 station commands, "
    "keeps the frames and releases them 1 s later, the station silent) | all 10 released packets complete with good "
    "signatures and all 10 are refused as stale (`rx_stale` 10, `rx_can_gaps` counted); nothing moves, `cmd_seq` "
    "stays at the last command before the hold (real binary on CAN) |",
    "| one packet of every kind a receiver must drop (bad CRC, unsigned, wrongly signed, replayed, stale, another "
    "boot's session, unknown message id, unknown incompatibility flags, impossible length) | each is counted once in "
    "its own CS_LINK_STATUS counter (real binary); the station counts the same reasons (`report.json` "
    "`link.station_counters`) |",
    "| a passive pymavlink reader with the key (mavutil `setup_signing`, as MAVProxy's) | verifies every packet a "
    "robot sends, before and after its session opens (0 bad signatures); MAVProxy 1.8.75 on `hil serve --monitor` "
    "follows the three robots (see Signing keys and sessions) |",
    "| malformed input | the libFuzzer harnesses (`make fuzz`; radio bytes with resynchronisation, CAN frames, full "
    "dispatch into the robot with session openings and stale commands, the watchdog asserted) run under ASan and "
    "UBSan; NaN, Inf and out-of-range values in every message field are refused and counted, nothing moves: at the "
    "robots and at the station (`station.inbound`, `tests/station/test_station_hostile_input.py`); bad mission files "
    "are rejected naming the field and the reason |",
)


def safety_table(fault_runs: Getter, attack_runs: Getter, rogue_runs: Getter) -> str:
    """The fault table: measured rows from the fault (runs.FAULT_SEED), rogue (ROGUE_SEED) and attack (ATTACK_SEED)
    runs, then FIXED_ROWS. Metres to 3 decimals; drifts in cm to 0.1; bounds ("below", "within") rounded up."""
    rows = ["| fault | what happens (measured) |", "|---|---|",
            _loss_row(fault_runs), _outage_row(fault_runs), _kill_row(fault_runs), _restart_row(fault_runs),
            _uwb_row(fault_runs), _target_lost_row(fault_runs), _rogue_row(rogue_runs), _spoofing_row(rogue_runs),
            FIXED_ROWS[0], _fake_fixes_row(attack_runs), _implausible_row(attack_runs), FIXED_ROWS[1], FIXED_ROWS[2],
            _headers_row(attack_runs), *FIXED_ROWS[3:]]
    return "\n".join(rows) + "\n"


# --- README blocks --------------------------------------------------------------------------------------------------
def tables(mission_runs: Getter, fault_runs: Getter, attack_runs: Getter, rogue_runs: Getter) -> dict[str, str]:
    return {"scenarios": scenario_table(mission_runs), "budget": budget_table(),
            "safety": safety_table(fault_runs, attack_runs, rogue_runs)}


def readme_blocks(text: str) -> dict[str, str]:
    """The generated blocks of the README by name (their text between the markers)."""
    return {m.group("name"): m.group("body") for m in _BLOCK.finditer(text)}


def replace_blocks(text: str, made: dict[str, str]) -> str:
    return _BLOCK.sub(lambda m: m.group(1) + made.get(m.group("name"), m.group("body")) + m.group(4), text)


def _runner(tmp: Path, start: Callable[..., Run]) -> Getter:
    cache: dict[tuple[Any, ...], Run] = {}
    counter = iter(range(1_000_000))

    def get(*args: Any, **kwargs: Any) -> Run:
        key = (args, tuple(sorted((k, repr(v)) for k, v in kwargs.items())))
        if key not in cache:
            print(f"readme-figures: running {args} {kwargs}", file=sys.stderr, flush=True)
            cache[key] = start(*args, out_dir=tmp / f"run{next(counter)}", **kwargs)
        return cache[key]

    return get


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.readme_figures", description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="do not write: exit 1 when a table differs")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="readme-figures-") as name:
        tmp = Path(name)
        made = tables(_runner(tmp, runs.mission), _runner(tmp, runs.fault), _runner(tmp, runs.attack),
                      _runner(tmp, lambda link, variant, out_dir: runs.rogue(link, variant, out_dir)))
    text = README.read_text()
    have = readme_blocks(text)
    differ = [k for k in made if have.get(k) != made[k]]
    if args.check:
        for k in differ:
            print(f"readme-figures: the README's {k} table differs from what the code makes now", file=sys.stderr)
        return 1 if differ else 0
    README.write_text(replace_blocks(text, made))
    print(f"readme-figures: {len(made)} tables, {len(differ)} changed: {', '.join(differ) or 'none'}")
    return 0


__all__ = ["budget_table", "readme_blocks", "replace_blocks", "safety_table", "scenario_table", "tables"]

if __name__ == "__main__":
    sys.exit(main())
