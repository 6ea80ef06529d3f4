"""Rules of the C error convention (firmware/core/cs_common.h) that a compiler does not check: every return code
thrown away with a (void) cast says why in a comment, and the error codes are defined once, by the generated
cs_constants.h from protocol/constants.toml [errors]."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
C_DIRS = ("firmware", "hil/native")
# (void)f(... or (void)p->f(..., not a parameter list such as f(void) __attribute__((noreturn))
DISCARD = re.compile(r"(?<![\w)])\(void\)\s*[A-Za-z_][\w.>\-\[\]]*\s*\(")
STATEMENT_LINES = 5


def _c_files() -> list[Path]:
    return sorted(p for d in C_DIRS for p in (REPO / d).rglob("*.[ch]"))


def _uncommented_discards(text: str) -> list[int]:
    """Line numbers of (void) casts of a call with no comment in the statement or on the line just above."""
    lines = text.split("\n")
    found = []
    for i, line in enumerate(lines):
        if not DISCARD.search(line):
            continue
        end = next((j for j in range(i, min(i + STATEMENT_LINES, len(lines))) if ";" in lines[j]), i)
        statement = "\n".join(lines[i:end + 1])
        above = lines[i - 1].strip() if i > 0 else ""
        if "/*" not in statement and "//" not in statement and not above.endswith("*/"):
            found.append(i + 1)
    return found


def test_every_discarded_return_code_says_why() -> None:
    missing = [f"{p.relative_to(REPO)}:{n}" for p in _c_files() for n in _uncommented_discards(p.read_text())]
    assert not missing, "a (void) cast without a comment saying why: " + ", ".join(missing)


def test_the_rule_finds_an_uncommented_discard() -> None:
    assert _uncommented_discards("int f(void) {\n    (void)g(1);\n    (void)h(2); /* why */\n}") == [2]
    assert _uncommented_discards("    /* why */\n    (void)g(1,\n            2);\n    (void)user;") == []
    assert _uncommented_discards("void f(void) __attribute__((noreturn));") == []


def test_error_codes_are_defined_only_by_the_generated_table() -> None:
    defined = [f"{p.relative_to(REPO)}" for p in _c_files() if re.search(r"#define\s+(CS|HIL)_ERR_", p.read_text())]
    assert defined == [], "CS_ERR_* come from protocol/constants.toml [errors] (cs_constants.h) alone"
