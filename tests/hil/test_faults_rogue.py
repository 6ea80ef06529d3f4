"""A rogue node on the radio and on CAN, in lockstep HIL with the robots' firmware.

Which firmware: the attacks run on the firmware library in-process (``lib``: the firmware core that meets the rogue
is the binaries', tests/hil/test_firmware_lib.py); the key-leak check on the host binaries, whose own log files are
among the places the key must not appear.

hil/scenarios/faults/rogue.toml: from 5 s to 30 s the rogue (hil.faults.rogue) sends, once a second, forged velocity
commands, PARAM_SETs (VT_V_MAX 0.01, WD_TIMEOUT 10) and disarm commands, unsigned and signed with its own key, as
the station and as itself, and replays genuine station packets it recorded 2 s or more earlier. Then the station
reads every robot's parameters back (PARAM_REQUEST_LIST). Each run is compared with the same scenario without the
rogue: no robot moved because of it, no parameter changed, no forged command was taken (cmd_seq), every robot stayed
armed, and each packet is counted in the robots' telemetry (rx_unsigned, rx_bad_signature, rx_replayed). The
signing key appears nowhere in the output, the logs, the MCAP file or the repository.
"""

from __future__ import annotations

import subprocess
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from hil.faults.rogue import ROGUE_SEQ_BASE
from hil.report.summary import summary_lines, write_outputs
from hil.run.firmware import HOST_BINARY
from hil.run.scenario import SCENARIOS_DIR, Scenario, load_scenario, parse_scenario
from hil.run.sim import RunOptions, Simulation
from hil.run.viz import attach

pytestmark = pytest.mark.slow  # whole fault scenarios: left out of make test-fast

ROGUE = SCENARIOS_DIR / "faults" / "rogue.toml"
REPO = Path(__file__).resolve().parents[2]
PARAM_COUNT = 25
SEED = 6


def _spoofing_scenario() -> Scenario:
    """rogue.toml with the rogue sending its CAN frames from the station's node id (255)."""
    data = tomllib.loads(ROGUE.read_text())
    data["faults"][0]["can_node_id"] = 255
    return parse_scenario(data, "rogue-spoofing.toml", ROGUE.parent)


def _clean_scenario() -> Scenario:
    """rogue.toml without its [[faults]]: the run without the rogue (the parameter read-back kept)."""
    data = tomllib.loads(ROGUE.read_text())
    data.pop("faults")
    return parse_scenario(data, "rogue-free.toml", ROGUE.parent)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Any:
    cache: dict[tuple[str, str], tuple[dict[str, Any], Simulation]] = {}
    scenarios = {"rogue": lambda: load_scenario(ROGUE), "clean": _clean_scenario, "spoofing": _spoofing_scenario}

    def get(link: str, variant: str) -> tuple[dict[str, Any], Simulation]:
        """variant: "rogue" (rogue.toml), "clean" (without the rogue) or "spoofing" (CAN frames from the station's
        node id)."""
        if (link, variant) not in cache:
            tmp = tmp_path_factory.mktemp(f"{link}-{variant}")
            sim = Simulation(scenarios[variant](), RunOptions(seed=SEED, link=link, firmware="lib", out_dir=tmp))
            cache[(link, variant)] = (sim.run(), sim)
        return cache[(link, variant)]

    return get


@pytest.mark.parametrize("link", ["serial", "can"])
def test_rogue_commands_move_no_robot_and_change_no_parameter(runs, link: str) -> None:
    attacked, sim_a = runs(link, "rogue")
    clean, sim_c = runs(link, "clean")
    for report in (attacked, clean):
        assert report["collisions"] == 0 and report["avoidance_violations"] == 0
    f = attacked["faults"]
    assert f["rogue"]["rounds"] == 25 and f["rogue"]["replayed"] > 25 * 3, f["rogue"]
    _assert_no_forged_command_taken(f)
    # Same motion as without the rogue. On CAN its frames take little bus time (the runs matched exactly when this
    # was written); on the 57600-baud radio its ~1 kB a second of air time delays genuine packets by up to a few
    # ticks, so the closed loop drifts by centimetres (4.8 cm measured with seed 6), far from what a forged 0.4 m/s
    # command, a disarm or VT_V_MAX = 0.01 would do.
    assert _largest_deviation_m(sim_a, sim_c) < (0.1 if link == "serial" else 0.01)
    assert abs(attacked["tracking"]["rms_x_m"] - clean["tracking"]["rms_x_m"]) < 0.01
    # Every parameter read back at the end (PARAM_REQUEST_LIST) as in the clean run: VT_V_MAX and WD_TIMEOUT too.
    read = f["params_read"]
    assert read == clean["faults"]["params_read"]
    for robot in ("1", "2", "3"):
        assert len(read[robot]) == PARAM_COUNT, read[robot]
        assert read[robot]["VT_V_MAX"] == pytest.approx(0.8) and read[robot]["WD_TIMEOUT"] == pytest.approx(0.5)


@pytest.mark.parametrize("link", ["serial", "can"])
def test_every_rogue_packet_is_counted_in_the_robots_telemetry(runs, link: str) -> None:
    attacked, _ = runs(link, "rogue")
    clean, _ = runs(link, "clean")
    rogue = attacked["faults"]["rogue"]
    _assert_every_robot_counted_every_rogue_packet(attacked["faults"])
    assert all(r == {"crc": 0, "unsigned": 0, "bad_signature": 0, "replayed": 0}
               for r in clean["faults"]["robot_rejects"])
    # The report's link block shows them too (the station's view of the robots' counters plus its own rejects).
    assert attacked["link"]["rejected_by_robots"] == 3 * (rogue["unsigned"] + rogue["bad_signature"]
                                                          + rogue["replayed"])


def test_rogue_sending_from_the_stations_can_node_id_is_rejected_and_counted_and_moves_nothing(runs) -> None:
    # Its frames enter the robots' reassembly of the station's own stream (CAN ids are not authenticated): each
    # packet it completes still fails the signature or replay check, and the station's packets still pass.
    spoofed, sim_s = runs("can", "spoofing")
    clean, sim_c = runs("can", "clean")
    f = spoofed["faults"]
    assert f["schedule"][0]["can_node_id"] == 255 and f["rogue"]["rounds"] == 25
    assert spoofed["collisions"] == 0 and spoofed["failsafe_events"] == 0 and spoofed["station_pauses"] == 0
    _assert_no_forged_command_taken(f)
    assert f["params_read"] == clean["faults"]["params_read"]
    _assert_every_robot_counted_every_rogue_packet(f)
    assert _largest_deviation_m(sim_s, sim_c) < 0.01


def _assert_no_forged_command_taken(faults: dict[str, Any]) -> None:
    """No forged command was ever accepted (its seq would be reported) and no robot was disarmed."""
    assert all(seq < ROGUE_SEQ_BASE for seq in faults["robot_cmd_seq_max"]), faults["robot_cmd_seq_max"]
    assert faults["robot_armed_last"] == [True, True, True]


def _assert_every_robot_counted_every_rogue_packet(faults: dict[str, Any]) -> None:
    rogue = faults["rogue"]
    for rejects in faults["robot_rejects"]:
        assert rejects == {"crc": 0, "unsigned": rogue["unsigned"], "bad_signature": rogue["bad_signature"],
                           "replayed": rogue["replayed"]}, (rejects, rogue)


def _largest_deviation_m(sim: Simulation, reference: Simulation) -> float:
    """The largest distance between a robot's position in one run and in the other at the same tick."""
    a = np.array(sim.timeline.robots)[:, :, :2]
    c = np.array(reference.timeline.robots)[:, :, :2]
    assert a.shape == c.shape
    return float(np.max(np.hypot(*(a - c).transpose(2, 0, 1))))


def _key_forms(key: bytes) -> list[bytes]:
    import base64

    return [key, key.hex().encode(), key.hex().upper().encode(), base64.b64encode(key),
            ", ".join(str(b) for b in key).encode()]


def test_signing_key_appears_in_no_output_log_report_or_repository_file(tmp_path: Path, capfd) -> None:
    if not HOST_BINARY.is_file():
        pytest.fail(f"{HOST_BINARY} is missing: build it with `make firmware`")
    work, out = tmp_path / "work", tmp_path / "out"
    sc = load_scenario(ROGUE).with_duration(12.0, 5.0)
    sim = Simulation(sc, RunOptions(seed=SEED, firmware="host", out_dir=out, workdir=work))
    viz = attach(sim, mcap_path=out / "run.mcap")  # as hil run does
    try:
        report = sim.run()
    finally:
        viz.close()
    write_outputs(sim.record, report)
    print("\n".join(summary_lines(report, out)))
    key = (work / "signing.key").read_bytes()
    assert len(key) == 32
    captured = capfd.readouterr()
    files = [p for p in [*out.rglob("*"), *work.rglob("*")] if p.is_file() and p.name != "signing.key"]
    assert any(p.name == "station.tlog" for p in files) and any(p.name.endswith(".log") for p in files)
    blobs = {str(p): p.read_bytes() for p in files}
    with (out / "run.mcap").open("rb") as f:  # its chunks are compressed: search every message as read back
        for k, (schema, channel, message) in enumerate(make_reader(f).iter_messages()):
            blobs[f"run.mcap {channel.topic} #{k}"] = message.data + schema.data
    blobs["stdout"], blobs["stderr"] = captured.out.encode(), captured.err.encode()
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout
    for name in tracked.decode().split("\0"):
        if name and (REPO / name).is_file():
            blobs[name] = (REPO / name).read_bytes()
    for form in _key_forms(key):
        leaks = [name for name, blob in blobs.items() if form in blob]
        assert not leaks, f"the key ({len(form)}-byte form) appears in {leaks}"
