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
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from hil.faults.rogue import ROGUE_SEQ_BASE
from hil.report.summary import summary_lines, write_outputs
from hil.run.firmware import HOST_BINARY
from hil.run.scenario import load_scenario
from hil.run.sim import RunOptions, Simulation
from hil.run.viz import attach
from tests.hil.runs import ROGUE, ROGUE_SEED, largest_deviation_m

pytestmark = pytest.mark.slow  # whole fault scenarios: left out of make test-fast

REPO = Path(__file__).resolve().parents[2]
PARAM_COUNT = 25
SEED = ROGUE_SEED


@pytest.fixture
def runs(rogue_runs: Any) -> Any:
    """The shared rogue runs (tests/hil/conftest.py: each happens once per session, with runs.ROGUE_SEED)."""
    return rogue_runs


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
    assert largest_deviation_m(sim_a, sim_c) < (0.1 if link == "serial" else 0.01)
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
    assert largest_deviation_m(sim_s, sim_c) < 0.01


def _assert_no_forged_command_taken(faults: dict[str, Any]) -> None:
    """No forged command was ever accepted (its seq would be reported) and no robot was disarmed."""
    assert all(seq < ROGUE_SEQ_BASE for seq in faults["robot_cmd_seq_max"]), faults["robot_cmd_seq_max"]
    assert faults["robot_armed_last"] == [True, True, True]


def _assert_every_robot_counted_every_rogue_packet(faults: dict[str, Any]) -> None:
    rogue = faults["rogue"]
    for rejects in faults["robot_rejects"]:
        assert rejects == {"crc": 0, "unsigned": rogue["unsigned"], "bad_signature": rogue["bad_signature"],
                           "replayed": rogue["replayed"]}, (rejects, rogue)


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
    for form in _key_forms(key):
        leaks = [name for name, blob in blobs.items() if form in blob]
        assert not leaks, f"the key ({len(form)}-byte form) appears in {leaks}"


def test_no_key_file_is_tracked_and_a_key_made_in_a_checkout_is_ignored(tmp_path: Path) -> None:
    """The repository holds no key (a fresh random key could never be found in it: what is checked is that none is
    committed and that git ignores one a user makes in the checkout)."""
    from station.link.keys import create_key_file

    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout.decode()
    names = [n for n in tracked.split("\0") if n]
    assert names and not [n for n in names if n.endswith(".key")]
    assert not [n for n in names if (REPO / n).is_file() and (REPO / n).stat().st_size == 32 and
                not (REPO / n).read_bytes().isascii()], "a tracked 32-byte binary file looks like a key"
    made = REPO / "cs-leak-check.key"
    try:
        create_key_file(made)
        ignored = subprocess.run(["git", "check-ignore", "-q", str(made)], cwd=REPO, check=False)
        assert ignored.returncode == 0, "a key file in the checkout would show up in git status"
    finally:
        made.unlink(missing_ok=True)
