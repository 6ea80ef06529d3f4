"""What a sweep keeps: DIR/results.jsonl, one line per finished trial (its key, id, point, seed, parameters, status,
error and report), appended and flushed to disk as each trial ends, so a rerun after Ctrl-C or a crash finds every
finished trial by its key (parameters and seed) and runs only the others; and DIR/trials.csv, one row per trial of
the plan with every scalar of its report.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

__all__ = ["FIXED_COLUMNS", "ResultStore", "flatten", "write_trials_csv"]

FIXED_COLUMNS = ("trial", "point", "replicate", "seed", "status", "error", "wall_s")


def flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    """The scalars of a JSON document by dotted path: tables by key, arrays of scalars by index ("a.b[0]"); arrays
    that hold tables (lists of events, collisions) are left out."""
    out: dict[str, Any] = {}
    if isinstance(data, dict):
        for key, value in data.items():
            out.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
    elif isinstance(data, list):
        if all(not isinstance(v, dict | list) for v in data):
            for i, value in enumerate(data):
                out[f"{prefix}[{i}]"] = value
    else:
        out[prefix] = data
    return out


class ResultStore:
    """DIR/results.jsonl: load what earlier runs finished, add each finished trial."""

    def __init__(self, out_dir: Path) -> None:
        self.path = out_dir / "results.jsonl"
        self.records: dict[str, dict[str, Any]] = {}
        self.unreadable_lines = 0

    def load(self) -> int:
        """Read the file (a line cut short by a crash is skipped and counted); returns the records read."""
        if not self.path.is_file():
            return 0
        with self.path.open(encoding="utf-8") as f:
            for line in f:
                try:
                    record = json.loads(line)
                    self.records[record["key"]] = record
                except (ValueError, KeyError, TypeError):
                    self.unreadable_lines += 1
        return len(self.records)

    def finished(self, key: str, retry_failed: bool = False) -> dict[str, Any] | None:
        record = self.records.get(key)
        if record is None or (retry_failed and record["status"] != "ok"):
            return None
        return record

    def add(self, record: dict[str, Any]) -> None:
        """Append one record and flush it to disk before returning."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(record, separators=(",", ":")) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.records[record["key"]] = record


def _cell(value: Any) -> Any:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict | list):
        return json.dumps(value, separators=(",", ":"))
    return value


def write_trials_csv(path: Path, records: Iterable[dict[str, Any]], param_names: list[str]) -> Path:
    """One row per record: the fixed columns, the swept parameters, then every report scalar (union over the rows,
    in the order first seen; empty where a row has none)."""
    rows = list(records)
    columns = list(FIXED_COLUMNS) + [p for p in param_names if p not in FIXED_COLUMNS]
    flat = [flatten(r.get("report") or {}) for r in rows]
    seen = set(columns)
    for f in flat:
        for key in f:
            if key not in seen:
                seen.add(key)
                columns.append(key)
    with path.open("w", newline="", encoding="utf-8") as out:
        writer = csv.writer(out)
        writer.writerow(columns)
        for record, report in zip(rows, flat, strict=True):
            base = {"trial": record["id"], "point": record["point"], "replicate": record["replicate"],
                    "seed": record["seed"], "status": record["status"], "error": record.get("error"),
                    "wall_s": record.get("wall_s"), **record.get("params", {})}
            writer.writerow([_cell(base[c] if c in base else report.get(c)) for c in columns])
    return path
