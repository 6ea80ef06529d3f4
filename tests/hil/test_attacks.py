"""Attacks on the positioning feed and on the radio's framing, in lockstep HIL with the robots' firmware and the
station runtime in the loop; each attacked run is compared with the same scenario without the attacker. Which
firmware: the library in-process (``lib``: the firmware core the attacks meet is the binaries',
tests/hil/test_firmware_lib.py); the binaries' own links are attacked in tests/firmware/test_robot_attacks.py.

- Fake target fixes (hil/scenarios/faults/fake_fixes.toml, hil.faults.spoofer): unsigned and wrongly signed fixes of a
  target walking away, and replays of genuine fixes, ten a second for 25 s, claiming the positioning system. On the
  wire at the station's end they move the cluster 0 m (the run is identical to the clean one); on the radio and on CAN
  the station's target estimate is identical and the robots drift only by the airtime the fakes take. Every fake is
  counted by its reason.
- Implausible fixes with --allow-unsigned-fixes (an unsigned wired feed): jumps of 3 m and a fake running away at
  2 m/s are refused by the tracker's speed bound: 0 m again.
- A fake 255-byte header on the radio every 0.1 s (fake_headers.toml): the parsers resynchronise; no failsafe, no
  pause, tracking as without it, and every fake header counted once by every receiver.

The runs sign with fixed keys drawn from the seed, so each is the same run every time: after a fake header a
receiver scans the bytes the header swallowed again, and a real packet's signature among them can start a phantom
frame (one CRC error more, or one that swallows the next fake header); with fresh keys the count is 250 +- 1 in
about one run of twenty.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

from hil.run.scenario import SCENARIOS_DIR, parse_scenario
from hil.run.sim import RunOptions, Simulation
from station.constants import STATION_SYSTEM_ID
from tests.hil.runs import ATTACK_SEED, fault_variant, largest_deviation_m

FAULTS_DIR = SCENARIOS_DIR / "faults"
SEED = ATTACK_SEED
REJECTED_AS = {"unsigned": "unsigned", "wrong_key": "bad_signature", "replayed": "replayed",
               "implausible": "implausible"}


@pytest.fixture
def runs(attack_runs: Any) -> Any:
    """The shared attack runs (tests/hil/conftest.py: each happens once per session, with runs.ATTACK_SEED)."""
    return attack_runs


def _assert_every_fake_counted(report: dict[str, Any]) -> None:
    (spoofer,) = report["faults"]["spoofers"]
    expected = {REJECTED_AS[way]: n for way, n in spoofer["sent"].items()}
    assert spoofer["rounds"] == 250 and all(n >= 240 for n in expected.values()), spoofer
    assert report["link"]["fixes_rejected"] == expected, (report["link"]["fixes_rejected"], spoofer)


def test_fake_fixes_on_the_wire_move_the_cluster_zero_metres_and_are_all_counted(runs) -> None:
    attacked, sim_a = runs("fake_fixes", route="wired", ways=["unsigned", "wrong_key", "replayed"])
    clean, sim_c = runs("fake_fixes", clean=True)
    _assert_every_fake_counted(attacked)
    assert largest_deviation_m(sim_a, sim_c) == 0.0
    assert attacked["tracking"] == clean["tracking"]
    assert attacked["link"]["fixes_used"] == clean["link"]["fixes_used"] > 300
    # The station's .tlog holds its own CS_LINK_STATUS once a second, with the rejected fixes counted.
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(sim_a.options.out_dir / "station.tlog"), dialect="clusterspace")
    own = []
    for _ in range(100_000):
        msg = log.recv_match(type="CS_LINK_STATUS")
        if msg is None:
            break
        if msg.get_srcSystem() == STATION_SYSTEM_ID:
            own.append(msg)
    log.close()
    assert own and own[-1].fixes_rejected == sum(attacked["link"]["fixes_rejected"].values())  # logged after the attack
    assert own[-1].rx_bad_signature == own[-1].rx_unsigned == own[-1].rx_replayed == own[-1].fixes_rejected // 3


@pytest.mark.parametrize("link", ["serial", "can"])
def test_fake_fixes_on_the_radio_and_on_can_leave_the_target_estimate_untouched(runs, link: str) -> None:
    attacked, sim_a = runs("fake_fixes", link=link)
    clean, sim_c = runs("fake_fixes", link=link, clean=True)
    _assert_every_fake_counted(attacked)
    # Their airtime delays genuine packets a little (radio: ~60 B every 0.1 s), so the robots differ by
    # centimetres; what the fakes would steer, the station's idea of the target, is exactly the clean run's.
    assert sim_a.faults is not None and sim_c.faults is None
    assert attacked["tracking"]["measured_rms_x_m"] == pytest.approx(clean["tracking"]["measured_rms_x_m"], abs=0.01)
    assert largest_deviation_m(sim_a, sim_c) < (0.1 if link == "serial" else 0.01)
    assert attacked["tracking"]["rms_y_m"] < clean["tracking"]["rms_y_m"] + 0.01
    assert attacked["collisions"] == 0 and attacked["station_pauses"] == 0


def test_implausible_fixes_are_refused_even_when_unsigned_fixes_are_allowed(runs) -> None:
    attacked, sim_a = runs("fake_fixes", allow_unsigned=True, route="wired", ways=["implausible"])
    clean, sim_c = runs("fake_fixes", allow_unsigned=True, clean=True)
    _assert_every_fake_counted(attacked)
    assert largest_deviation_m(sim_a, sim_c) == 0.0


def test_fake_header_flood_causes_no_failsafe_no_pause_and_every_header_is_counted(runs) -> None:
    attacked, sim_a = runs("fake_headers")
    clean, _ = runs("fake_headers", clean=True)
    (flood,) = attacked["faults"]["spoofers"]
    sent = flood["sent"]["fake_header"]
    assert sent == 250
    assert attacked["failsafe_events"] == 0 and attacked["station_pauses"] == 0
    attack_events = [(e["t_s"], e["kind"]) for e in attacked["events"] if e["kind"].startswith("fault_attack")]
    fault = attacked["faults"]["schedule"][0]
    assert [kind for _, kind in attack_events] == ["fault_attack_started", "fault_attack_ended"], attack_events
    assert [t for t, _ in attack_events] == pytest.approx([fault["start_s"], fault["start_s"] + fault["duration_s"]])
    assert attacked["collisions"] == 0
    for axis in ("rms_x_m", "rms_y_m"):
        assert attacked["tracking"][axis] < clean["tracking"][axis] + 0.01, (attacked["tracking"], clean["tracking"])
    link = attacked["link"]
    assert link["station_counters"]["rx_crc_errors"] == sent
    assert all(status["rx_crc_errors"] == sent for status in link["robot_link_status"].values()), link
    assert clean["link"]["station_counters"]["rx_crc_errors"] == 0


def test_fake_fixes_fault_entries_are_validated_naming_the_field() -> None:
    from hil.run.scenario import ScenarioError

    for fault, words in ((dict(route="air"), "faults[0].route: must be one of"),
                         (dict(ways=["unsigned", "unsigned"]), "faults[0].ways: must be a list of distinct"),
                         (dict(ways=[]), "faults[0].ways"), (dict(period_s=0.0), "faults[0].period_s")):
        with pytest.raises(ScenarioError, match=r"faults\[0\]") as err:
            fault_variant("fake_fixes", **fault)
        assert words in str(err.value)
    data = tomllib.loads((FAULTS_DIR / "fake_headers.toml").read_text())
    with pytest.raises(ValueError, match="fake_headers needs --link serial"):
        Simulation(parse_scenario(data, "x.toml", FAULTS_DIR), RunOptions(seed=1, link="can", out_dir=Path("/tmp")))
