"""The score of the last `make mutation` run: mutants killed out of those mutmut checked, per module and in all.

    python -m tests.mutation_score [--survivors]

Reads mutmut's results in mutants/ (its status names: killed, survived, no tests, timeout, ...) for the modules of
pyproject.toml's [tool.mutmut] only_mutate (results left in mutants/ by a run with other settings are not counted).
A timeout counts as killed (the mutant made a test hang); "no tests" counts against the score (no test runs that
code).
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from collections import Counter
from pathlib import Path

from mutmut.stats import status_by_exit_code

ROOT = Path(__file__).resolve().parents[1]
MUTANTS = ROOT / "mutants"
KILLED = ("killed", "timeout", "caught by type check", "segfault")


def results() -> dict[str, dict[str, str]]:
    """module -> mutant name -> status, for the modules mutmut is set to mutate."""
    modules = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]["only_mutate"]
    out: dict[str, dict[str, str]] = {}
    for module in modules:
        meta = MUTANTS / f"{module}.meta"
        if meta.exists():
            codes = json.loads(meta.read_text())["exit_code_by_key"]
            out[module] = {name: status_by_exit_code[code] for name, code in codes.items()}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.mutation_score", description=__doc__.splitlines()[0])
    parser.add_argument("--survivors", action="store_true", help="list the mutants that survived")
    args = parser.parse_args(argv)
    by_module = results()
    if not by_module:
        print("mutation: no results in mutants/ (run make mutation)", file=sys.stderr)
        return 1
    total: Counter[str] = Counter()
    for module, statuses in by_module.items():
        counts = Counter(statuses.values())
        total.update(counts)
        checked = sum(n for s, n in counts.items() if s != "not checked")
        killed = sum(counts[s] for s in KILLED)
        print(f"mutation: {module:24s} {killed:5d} of {checked:5d} killed ({100 * killed / max(1, checked):5.1f} %), "
              + ", ".join(f"{s} {n}" for s, n in sorted(counts.items()) if s not in KILLED))
        if args.survivors:
            for name, status in statuses.items():
                if status in ("survived", "no tests"):
                    print(f"    {status}: {name}")
    checked = sum(n for s, n in total.items() if s != "not checked")
    killed = sum(total[s] for s in KILLED)
    print(f"mutation score: {killed} of {checked} mutants killed, {100 * killed / max(1, checked):.1f} %"
          + (f" ({total['not checked']} not checked)" if total["not checked"] else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
