"""The HIL runs the suites share (real firmware binaries in lockstep, the station in the loop), as plain functions:
the session fixtures of tests/hil/conftest.py cache them so that each runs once per session, and
tests/readme_figures.py runs the same ones to produce the README's figures.

Seeds: a mission scenario runs with its own seed (``seed`` in its file), a fault scenario with FAULT_SEED.

Keys: from the seed too (seeded_keys), so that a run is the same run every time, byte for byte.

Firmware: the firmware library in-process (``lib``), which tests/hil/test_firmware_lib.py holds to be byte for byte
the run of the host binaries, except where a firmware process is the point (a restarted firmware: FAULT_FIRMWARE).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hil.run.firmware import HOST_BINARY
from hil.run.scenario import SCENARIOS_DIR, load_scenario
from hil.run.sim import RunOptions, Simulation

FAULTS_DIR = SCENARIOS_DIR / "faults"
FAULT_SEED = 4
# Every three-robot mission scenario of hil/scenarios/ (the paper's cluster; the N-robot ones are
# tests/hil/test_missions_n.py's).
MISSIONS = tuple(sorted(p.stem for p in SCENARIOS_DIR.glob("*.toml") if len(load_scenario(p).robots) == 3))


FAULT_FIRMWARE = {"firmware_restart": "host"}  # a process killed and started again; every other fault: "lib"


def need_host_firmware() -> None:
    if not HOST_BINARY.is_file():
        raise RuntimeError(f"{HOST_BINARY} is missing: build it with `make firmware` (make test does)")


def mission(name: str, out_dir: Path, seed: int | None = None) -> tuple[dict[str, Any], Simulation]:
    """A mission scenario for its full duration on the radio, the firmware library; its own seed unless one is
    given."""
    scenario = load_scenario(name)
    seed = scenario.seed if seed is None else seed
    key_file, fix_key_file = seeded_keys(out_dir.parent / f"{out_dir.name}-keys", seed)
    sim = Simulation(scenario, RunOptions(seed=seed, link="serial", firmware="lib", out_dir=out_dir,
                                          key_file=key_file, fix_key_file=fix_key_file))
    return sim.run(), sim


def fault(name: str, out_dir: Path, seed: int = FAULT_SEED) -> tuple[dict[str, Any], Simulation]:
    """hil/scenarios/faults/<name>.toml on the radio (the scenario's own link settings), FAULT_FIRMWARE's firmware."""
    firmware = FAULT_FIRMWARE.get(name, "lib")
    if firmware == "host":
        need_host_firmware()
    key_file, fix_key_file = seeded_keys(out_dir.parent / f"{out_dir.name}-keys", seed)
    sim = Simulation(load_scenario(FAULTS_DIR / f"{name}.toml"), RunOptions(seed=seed, firmware=firmware,
                                                                             out_dir=out_dir, key_file=key_file,
                                                                             fix_key_file=fix_key_file))
    return sim.run(), sim


ATTACK_SEED = 5
ROGUE_SEED = 6
ROGUE = FAULTS_DIR / "rogue.toml"


def fault_variant(name: str, **fault_changes: Any) -> Any:
    """faults/<name>.toml, its first fault changed (or, with clean=True, removed: the run without the attacker)."""
    import tomllib

    from hil.run.scenario import parse_scenario

    path = FAULTS_DIR / f"{name}.toml"
    data = tomllib.loads(path.read_text())
    if fault_changes.pop("clean", False):
        data.pop("faults")
    else:
        data["faults"][0].update(fault_changes)
    return parse_scenario(data, f"{name}-variant.toml", path.parent)


def attack(name: str, out_dir: Path, link: str = "serial", allow_unsigned: bool = False,
           **changes: Any) -> tuple[dict[str, Any], Simulation]:
    """An attack scenario (fake_fixes, fake_headers) with its fault changed or removed (clean=True), ATTACK_SEED, the
    firmware library. The keys come from the seed too: with fresh random keys a start byte inside a genuine
    signature now and then opens a phantom frame that swallows one fake header, and a count would be off by one."""
    key_file, fix_key_file = seeded_keys(out_dir.parent / f"{out_dir.name}-keys", ATTACK_SEED)
    sim = Simulation(fault_variant(name, **changes), RunOptions(seed=ATTACK_SEED, link=link, firmware="lib",
                                                                out_dir=out_dir, allow_unsigned_fixes=allow_unsigned,
                                                                key_file=key_file, fix_key_file=fix_key_file))
    return sim.run(), sim


def rogue(link: str, variant: str, out_dir: Path) -> tuple[dict[str, Any], Simulation]:
    """rogue.toml on a link: variant "rogue", "clean" (without the rogue) or "spoofing" (its CAN frames from the
    station's node id, 255); ROGUE_SEED."""
    if variant == "rogue":
        scenario = load_scenario(ROGUE)
    elif variant == "clean":
        scenario = fault_variant("rogue", clean=True)
    else:
        scenario = fault_variant("rogue", can_node_id=255)
    key_file, fix_key_file = seeded_keys(out_dir.parent / f"{out_dir.name}-keys", ROGUE_SEED)
    sim = Simulation(scenario, RunOptions(seed=ROGUE_SEED, link=link, firmware="lib", out_dir=out_dir,
                                          key_file=key_file, fix_key_file=fix_key_file))
    return sim.run(), sim


def seeded_keys(directory: Path, seed: int) -> tuple[Path, Path]:
    """The link's and the positioning system's key files, made from the seed (the same keys for every run of it)."""
    import numpy as np

    from station.link.keys import create_key_file

    directory.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    paths = directory / "link.key", directory / "positioning.key"
    for path in paths:
        create_key_file(path, key=rng.bytes(32), overwrite=True)  # a directory used again: the same seed, keys
    return paths


def largest_deviation_m(sim: Simulation, reference: Simulation) -> float:
    """The largest distance between a robot's position in one run and in the other at the same tick."""
    import numpy as np

    a = np.array(sim.timeline.robots)[:, :, :2]
    c = np.array(reference.timeline.robots)[:, :, :2]
    if a.shape != c.shape:
        raise ValueError(f"runs of different lengths: {a.shape} and {c.shape}")
    return float(np.max(np.hypot(*(a - c).transpose(2, 0, 1))))
