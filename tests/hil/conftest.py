"""Session fixtures of the HIL suites: each shared run (tests/hil/runs.py) happens once per session, whichever
tests (the suites' own, the README figures') ask for it first."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from hil.run.sim import Simulation
from tests.hil import runs

Run = tuple[dict[str, Any], Simulation]


def _cached(tmp_path_factory: pytest.TempPathFactory, start: Callable[..., Run]) -> Callable[..., Run]:
    cache: dict[tuple[Any, ...], Run] = {}

    def get(*args: Any, **kwargs: Any) -> Run:
        key = (args, tuple(sorted((k, repr(v)) for k, v in kwargs.items())))
        if key not in cache:
            try:
                cache[key] = start(*args, out_dir=tmp_path_factory.mktemp("run"), **kwargs)
            except RuntimeError as exc:  # the host firmware is not built
                pytest.fail(str(exc))
        return cache[key]

    return get


@pytest.fixture(scope="session")
def mission_runs(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Run]:
    """mission_runs(name) -> (report, sim): the mission scenario for its full duration with its own seed."""
    return _cached(tmp_path_factory, runs.mission)


@pytest.fixture(scope="session")
def fault_runs(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Run]:
    """fault_runs(name) -> (report, sim): hil/scenarios/faults/<name>.toml with runs.FAULT_SEED."""
    return _cached(tmp_path_factory, runs.fault)


@pytest.fixture(scope="session")
def attack_runs(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Run]:
    """attack_runs(name, link=..., allow_unsigned=..., **fault changes or clean=True) -> (report, sim)."""
    return _cached(tmp_path_factory, runs.attack)


@pytest.fixture(scope="session")
def rogue_runs(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Run]:
    """rogue_runs(link, variant) -> (report, sim), variant "rogue", "clean" or "spoofing"."""
    def start(link: str, variant: str, out_dir: Any) -> Run:
        return runs.rogue(link, variant, out_dir)

    return _cached(tmp_path_factory, start)
