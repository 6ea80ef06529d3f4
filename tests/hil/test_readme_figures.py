"""The README's tables equal what the code makes now (tests/readme_figures.py) from the same runs the other HIL
tests do (tests/hil/conftest.py: each runs once per session): the scenario table, the link budget, "Safety and
failure behaviour". A figure that drifts fails here; `make readme-figures` rewrites the tables."""

from __future__ import annotations

import difflib

import pytest

from tests import readme_figures as figures

pytestmark = pytest.mark.slow  # real firmware runs: left out of make test-fast


def _same(name: str, made: str) -> None:
    have = figures.readme_blocks(figures.README.read_text()).get(name)
    assert have is not None, f"README.md has no <!-- figures:{name} --> block"
    diff = "\n".join(difflib.unified_diff(have.splitlines(), made.splitlines(), "README.md", "the code now",
                                          lineterm=""))
    assert have == made, f"the README's {name} table differs from the code (make readme-figures):\n{diff}"


def test_the_link_budget_table_is_the_codes() -> None:
    _same("budget", figures.budget_table())


def test_the_scenario_table_is_what_the_full_length_runs_measure(mission_runs) -> None:
    _same("scenarios", figures.scenario_table(mission_runs))


def test_the_safety_table_is_what_the_fault_and_attack_runs_measure(fault_runs, attack_runs, rogue_runs) -> None:
    _same("safety", figures.safety_table(fault_runs, attack_runs, rogue_runs))


def test_replacing_the_blocks_keeps_everything_else() -> None:
    text = "a\n<!-- figures:x -->\nold\n<!-- /figures:x -->\nb\n"
    assert figures.replace_blocks(text, {"x": "new\n"}) == "a\n<!-- figures:x -->\nnew\n<!-- /figures:x -->\nb\n"
    assert figures.readme_blocks(text) == {"x": "old\n"}
