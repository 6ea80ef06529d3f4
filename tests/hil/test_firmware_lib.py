"""The firmware library in-process (``--firmware lib``) against the real host binaries as processes: same scenario,
seed and keys, the same run: every report field but the wall-clock ones (and the processes' PIDs, which the library
has none of), the station's .tlog and the CAN log byte for byte. A fault scenario restarts a robot's firmware (the
library initialises its instance again with the next boot's nonce). The host runs here are the references; the
binaries themselves, their links and QEMU are tested in tests/firmware and by the test modules that pick them.

SAME_RUN lists the scenarios (the paper's 3-robot missions, a fault, 10 robots on the radio, 12 on CAN FD); one line
adds a scenario.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from hil.run.firmware import HOST_BINARY
from hil.run.scenario import SCENARIOS_DIR, load_scenario
from hil.run.sim import RunOptions, Simulation
from station.link.keys import create_key_file
from tests.hil.sweep_support import descendants

pytestmark = pytest.mark.slow  # a host-firmware run per scenario

WALL_CLOCK = ("wall_time_s", "real_time_factor", "wall_breakdown_s")
SAME_RUN: list[tuple[str, str, float | None]] = [
    # scenario (a name in hil/scenarios/ or a path below it), link, simulated seconds (None: the scenario's)
    ("fig6_escort", "serial", 120.0),
    ("fig7_patrol", "serial", 120.0),
    ("faults/firmware_restart", "serial", None),
    ("fig6_escort", "can", 30.0),
    ("entrapment", "serial", 30.0),
    ("escort_10", "serial", 30.0),
    ("escort_12_can", "can", 20.0),
]


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Fixed key files for every run of the module (hil run draws fresh ones otherwise)."""
    folder = tmp_path_factory.mktemp("keys")
    link, fixes = folder / "link.key", folder / "positioning.key"
    create_key_file(link)
    create_key_file(fixes)
    return link, fixes


class _ChildCount:
    """A RunObserver that counts this process's children once everything is started."""

    def __init__(self) -> None:
        self.children: dict[int, int] | None = None

    def on_start(self, sim: Simulation) -> None:
        self.children = descendants(os.getpid())

    def on_tick(self, sim: Simulation, k: int) -> None:
        """Nothing per tick."""

    def on_station(self, sim: Simulation, status: object) -> None:
        """Nothing per station cycle."""

    def on_end(self, sim: Simulation) -> None:
        """Nothing at the end."""


def _run(name: str, link: str, duration: float | None, firmware: str, out: Path,
         keys: tuple[Path, Path]) -> tuple[dict[str, Any], _ChildCount]:
    scenario = load_scenario(SCENARIOS_DIR / f"{name}.toml" if "/" in name else name)
    sim = Simulation(scenario, RunOptions(seed=scenario.seed, link=link, firmware=firmware, out_dir=out,
                                          duration_s=duration, key_file=keys[0], fix_key_file=keys[1],
                                          workdir=out / "work"))
    count = _ChildCount()
    sim.observers.append(count)
    return sim.run(), count


def _comparable(report: dict[str, Any]) -> dict[str, Any]:
    """The report without the wall-clock fields, the firmware kind's name and the firmware processes' PIDs."""
    out = json.loads(json.dumps(report))  # a deep copy, NaN kept as NaN
    for key in (*WALL_CLOCK, "firmware"):
        out.pop(key)
    for m in (out.get("faults") or {}).get("measurements", []):
        m.pop("pids", None)
    return out


@pytest.mark.parametrize(("name", "link", "duration"), SAME_RUN, ids=[f"{n}-{lk}" for n, lk, _ in SAME_RUN])
def test_the_library_in_process_runs_the_very_run_of_the_host_binaries(tmp_path: Path, keys: tuple[Path, Path],
                                                                       name: str, link: str,
                                                                       duration: float | None) -> None:
    if not HOST_BINARY.is_file():
        pytest.fail(f"{HOST_BINARY} is missing: build it with `make firmware` (make test does)")
    host, host_children = _run(name, link, duration, "host", tmp_path / "host", keys)
    lib, lib_children = _run(name, link, duration, "lib", tmp_path / "lib", keys)
    assert lib["firmware"] == "lib" and host["firmware"] == "host"
    assert _comparable(lib) == _comparable(host)
    assert (tmp_path / "lib" / "station.tlog").read_bytes() == (tmp_path / "host" / "station.tlog").read_bytes()
    if link == "can":
        can_log = (tmp_path / "lib" / "can.log").read_bytes()
        assert can_log == (tmp_path / "host" / "can.log").read_bytes() and can_log.count(b"\n") > 1000
    # A real run, not two empty ones: the robots reported and moved, nothing was refused.
    assert lib["link"]["station_received"].get("CS_ROBOT_STATE", 0) > 100 and lib["link"]["rejected"] == 0
    assert max(lib["robot_travel_m"]) > 0.5
    # No process and no socket: the library's robots are in this process (the host run had one a robot).
    assert lib_children.children == {} and host_children.children and len(host_children.children) >= 3
    assert not list((tmp_path / "lib" / "work").glob("*.sock"))
    if name == "faults/firmware_restart":
        (m,) = lib["faults"]["measurements"]
        assert m["pids"] == [None, None] and m["rearmed_s"] is not None and m["station_resumed_s"] is not None
