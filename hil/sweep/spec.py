"""Sweep files: a scenario, seeds per point, and the points: fixed changes, a grid and random ranges over any field of
the scenario by its dotted TOML path. ``load_sweep(path) -> Sweep`` (validated, every point's scenario checked by the
scenario loader; ``SweepError`` with one line "FILE: field: reason").

    name = "uwb_noise"            # optional, default: the file's stem
    description = "..."           # optional
    scenario = "fig6_escort"      # a scenario file: a path relative to this file, or a name in hil/scenarios/
    seeds = 20                    # trials per point
    seed = 1                      # the sweep's seed (default 1): every trial's run seed derives from it
    seeding = "common"            # "common" (default): trial r of every point runs with the seed derived from
                                  # (seed, r): common random numbers, so differences between points are not drowned
                                  # in seed-to-seed noise; "independent": derived from (seed, r, the point's values)
    firmware = "lib"              # the firmware mode of every trial (as python -m hil run --firmware)
    link = "serial"               # serial | can
    spin_us = 0                   # host firmware's polling for its next step (RunOptions.firmware_spin_us)
    timeout_s = 600.0             # wall seconds a trial may take (default 120 + 2 x its simulated seconds)
    files = "report"              # what each trial keeps: "report" (report.json, scenario.toml) or "all" (also
                                  # trajectory.png and station.tlog)
    [set]                         # changes made in every trial: "dotted.path" = value
    duration_s = 120.0
    [grid]                        # every combination of the arrays (axes in file order)
    "sensors.uwb.sigma_m" = [0.01, 0.05, 0.1]
    speeds = [{ "target.speed_mps" = 0.05, duration_s = 300.0 }, { "target.speed_mps" = 0.1, duration_s = 150.0 }]
                                  # an array of tables: fields that change together, one axis named by its key
    [random]                      # `samples` draws (each crossed with every grid point), one value per field:
    samples = 10
    "radio.packet_loss_prob" = { uniform = [0.0, 0.3] }   # or log_uniform = [lo, hi] (lo > 0),
                                  # integers = [lo, hi] (both included), choice = [v1, v2, ...]

A dotted path names a field of the scenario's TOML document, its base files merged in: tables by key, arrays of
tables by index (``"robots[0].x_m"``, ``"faults[0].loss_prob"``), the mission by ``mission`` (another mission file)
or ``mission_changes.*`` (merged into the mission file). Unquoted dotted keys (``[set] sensors.uwb.sigma_m = 0.1``)
read the same. A missing table on the way is created; the scenario loader then refuses unknown or bad fields with
its own message. One derived field: ``robots.count = N`` makes the cluster N robots in the scenario format of N-robot
clusters: it sets ``mission_changes.robots = N`` (the mission's size; a mission whose shape is for one size only, such
as the paper's p, q, beta, is then refused by the loader) and, for a scenario with [robots_start], leaves the placing
to it (N robots evenly on its circle); a scenario with [[robots]] tables gets [robots_start] instead, about their
centroid with their mean distance from it, robot 1 at its bearing and heading (numbered counter-clockwise). N equal
to the number of [[robots]] tables changes nothing.

Each trial's run seed derives from the sweep's seed and the trial's index in its point (``seeding``); its key, under
which a rerun finds it finished, is a hash of its scenario document (every change applied), seed, firmware and link.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hil.run.firmware import DEFAULT_SPIN_US, MAX_SPIN_US
from hil.run.scenario import ScenarioError, parse_scenario, scenario_document
from hil.run.sim import RunOptions
from station.validation import Table, ValidationError

__all__ = ["DERIVED_FIELDS", "SWEEPS_DIR", "Axis", "Point", "Sweep", "SweepError", "Trial", "assign", "load_sweep",
           "parse_sweep", "run_seed", "trial_document"]

SWEEPS_DIR = Path(__file__).resolve().parents[1] / "sweeps"
SEEDINGS = ("common", "independent")
FILES = ("report", "all")
DISTRIBUTIONS = ("uniform", "log_uniform", "integers", "choice")
MAX_SEEDS = 100_000
MAX_TRIALS = 1_000_000
MAX_SAMPLES = 100_000
MAX_INDEX = 10_000  # array indices in a dotted path
MAX_ROBOTS = 64
_SEGMENT = re.compile(r"^([^.\[\]\s]+)((?:\[\d+\])*)$")
_RANDOM_SALT = 0x52414E44  # "RAND": sample k's values come from SeedSequence([seed, _RANDOM_SALT, k])


class SweepError(ValidationError):
    """A sweep file is unreadable or invalid; str() is one line naming the file, the field and the reason."""


@dataclass(frozen=True)
class Axis:
    """One swept dimension: ``label`` (its key in [grid] or [random]), the dotted paths it sets and ``kind``
    ("grid", "linked": an array of tables in [grid], or "random")."""

    label: str
    paths: tuple[str, ...]
    kind: str


@dataclass(frozen=True)
class Point:
    """A parameter point: ``values`` of the swept paths (in axis order), ``changes`` every assignment of a trial at
    this point in the order applied ([set], then the axes)."""

    index: int
    values: dict[str, Any]
    changes: tuple[tuple[str, Any], ...]

    @property
    def label(self) -> str:
        return ", ".join(f"{k} = {_show(v)}" for k, v in self.values.items()) or "(no swept field)"


@dataclass(frozen=True)
class Trial:
    """One run: point, replicate (its index in the point), run seed, key (see the module docstring)."""

    id: str
    point: int
    replicate: int
    seed: int
    key: str


@dataclass(frozen=True)
class Sweep:
    """A validated sweep (see the module docstring); ``document`` is the scenario's (base files merged)."""

    name: str
    description: str
    source: str
    scenario_path: Path
    document: dict[str, Any]
    seeds: int
    seed: int
    seeding: str
    firmware: str
    link: str
    spin_us: int
    timeout_s: float | None
    files: str
    fixed: tuple[tuple[str, Any], ...]
    axes: tuple[Axis, ...]
    points: tuple[Point, ...]
    trials: tuple[Trial, ...] = ()
    durations_s: tuple[float, ...] = field(default=())  # each point's simulated seconds

    def trial(self, trial_id: str) -> Trial:
        """The trial with this id; raises SweepError listing the range of ids."""
        for t in self.trials:
            if t.id == trial_id:
                return t
        raise SweepError(f"{self.source}: no trial {trial_id!r} (ids {self.trials[0].id} .. {self.trials[-1].id})")

    def trial_timeout_s(self, trial: Trial) -> float:
        return self.timeout_s if self.timeout_s is not None else 120.0 + 2.0 * self.durations_s[trial.point]

    def trial_spec(self, trial: Trial, out_dir: Path | None, document: dict[str, Any] | None = None) -> dict[str, Any]:
        """What a worker needs to run the trial, as JSON data (hil.sweep.trial.run_trial); ``document``: the
        point's scenario document if already made (``trial_document``; shared by the point's trials, not changed)."""
        if document is None:
            document = trial_document(self.document, self.points[trial.point].changes)
        return {"id": trial.id, "key": trial.key, "point": trial.point, "replicate": trial.replicate,
                "seed": trial.seed, "document": document,
                "source": str(self.scenario_path), "base_dir": str(self.scenario_path.parent),
                "firmware": self.firmware, "link": self.link, "spin_us": self.spin_us, "files": self.files,
                "out_dir": None if out_dir is None else str(out_dir)}


def _show(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else json.dumps(value) if isinstance(value, str) else str(value)


# -- dotted paths --------------------------------------------------------------------------------------------------
def _segments(path: str) -> list[str | int]:
    """"robots[0].x_m" -> ["robots", 0, "x_m"]; raises ValueError for a malformed path."""
    out: list[str | int] = []
    for part in path.split("."):
        m = _SEGMENT.match(part)
        if m is None:
            raise ValueError("is not a dotted path (key.key[index].key)")
        out.append(m.group(1))
        for index in re.findall(r"\[(\d+)\]", m.group(2)):
            if int(index) > MAX_INDEX:
                raise ValueError(f"index {index} is above {MAX_INDEX}")
            out.append(int(index))
    return out


def assign(document: dict[str, Any], path: str, value: Any) -> None:
    """Set the field at dotted ``path`` of ``document`` (in place) to a copy of ``value``, creating missing tables
    on the way; a derived field (DERIVED_FIELDS) computes its changes. Raises ValueError with the reason."""
    if path in DERIVED_FIELDS:
        DERIVED_FIELDS[path](document, value)
        return
    segs = _segments(path)
    node: Any = document
    walked = ""
    for seg, nxt in zip(segs, segs[1:] + [None], strict=True):
        where = walked or "the scenario"
        if isinstance(seg, int):
            if not isinstance(node, list):
                raise ValueError(f"{where} is not an array")
            if seg >= len(node):
                raise ValueError(f"{where} has {len(node)} entries (indices 0..{len(node) - 1})")
        elif not isinstance(node, dict):
            raise ValueError(f"{where} is not a table")
        if nxt is None:
            node[seg] = json.loads(json.dumps(value))
            return
        if isinstance(seg, str) and seg not in node:
            if isinstance(nxt, int):
                raise ValueError(f"{walked + '.' if walked else ''}{seg} is not in the scenario (no array to index)")
            node[seg] = {}
        node = node[seg]
        walked = f"{walked}[{seg}]" if isinstance(seg, int) else f"{walked}.{seg}" if walked else seg


def _robot_count(document: dict[str, Any], value: Any) -> None:
    """``robots.count = N``: see the module docstring."""
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_ROBOTS:
        raise ValueError(f"must be a whole number of robots 1..{MAX_ROBOTS}, got {value!r}")
    robots = document.get("robots")
    if "robots_start" in document:
        if robots is not None:
            raise ValueError("the scenario gives both [[robots]] and [robots_start]")
    elif isinstance(robots, list) and robots and all(
            isinstance(r, dict) and isinstance(r.get("x_m"), int | float) and isinstance(r.get("y_m"), int | float)
            for r in robots):
        if len(robots) == value:
            return
        document["robots_start"] = _ring_of(robots)
        del document["robots"]
    else:
        raise ValueError("needs the scenario's [robots_start], or [[robots]] tables with x_m and y_m to place the "
                         "robots about")
    changes = document.setdefault("mission_changes", {})
    if not isinstance(changes, dict):
        raise ValueError("needs mission_changes to be a table")
    changes["robots"] = value


def _ring_of(robots: list[dict[str, Any]]) -> dict[str, float]:
    """[robots_start] for robots placed as these: their centroid, their mean distance from it, robot 1's bearing
    (degrees clockwise from north, as the cluster's thc) and heading."""
    xy = np.array([[r["x_m"], r["y_m"]] for r in robots], dtype=float)
    centre = xy.mean(axis=0)
    offsets = xy - centre
    radius = float(np.mean(np.hypot(offsets[:, 0], offsets[:, 1])))
    if not radius > 0.0:
        raise ValueError("the scenario's [[robots]] all start at one point: no circle to place the robots on")
    bearing = math.degrees(math.atan2(offsets[0, 0], offsets[0, 1]))
    return {"x_m": round(float(centre[0]), 6), "y_m": round(float(centre[1]), 6), "radius_m": round(radius, 6),
            "thc_deg": round(bearing, 6), "heading_deg": robots[0].get("heading_deg", 0.0)}  # the loader checks it


DERIVED_FIELDS: dict[str, Callable[[dict[str, Any], Any], None]] = {"robots.count": _robot_count}


def trial_document(document: dict[str, Any], changes: tuple[tuple[str, Any], ...]) -> dict[str, Any]:
    """A copy of the scenario document with the changes applied in order; raises ValueError("PATH: reason")."""
    doc = json.loads(json.dumps(document))
    for path, value in changes:
        try:
            assign(doc, path, value)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
    return doc


# -- the file --------------------------------------------------------------------------------------------------------
def _leaves(t: Table, data: dict[str, Any], prefix: str, is_leaf: Callable[[Any], bool]) -> list[tuple[str, Any]]:
    """(dotted path, value) of a section; nested tables that are not leaves are paths written unquoted."""
    out: list[tuple[str, Any]] = []
    for key, value in data.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict) and not is_leaf(value):
            out += _leaves(t, value, path, is_leaf)
        else:
            out.append((path, value))
    return out


def _check_path(t: Table, path: str) -> None:
    if path in DERIVED_FIELDS:
        return
    try:
        _segments(path)
    except ValueError as exc:
        t.fail(path, str(exc))


def _grid(top: Table) -> tuple[list[Axis], list[list[tuple[tuple[str, Any], ...]]]]:
    """The grid's axes and, per axis, its steps (each step the assignments it makes)."""
    t = top.table("grid", required=False)
    axes, steps = [], []
    t.used.update(t.data)
    for label, values in _leaves(t, t.data, "", lambda v: False):
        if not isinstance(values, list) or not values:
            t.fail(label, f"must be a non-empty array of values, got {values!r}")
        if all(isinstance(v, dict) for v in values):
            rows = []
            for i, row in enumerate(values):
                assigned = _leaves(t, row, "", lambda v: False)
                if not assigned:
                    t.fail(f"{label}[{i}]", "must set at least one field")
                for path, _ in assigned:
                    _check_path(t, f"{label}[{i}].{path}")
                rows.append(tuple(assigned))
            paths = tuple(dict.fromkeys(p for row in rows for p, _ in row))
            if any(tuple(p for p, _ in row) != paths for row in rows):
                t.fail(label, f"every table must set the same fields ({', '.join(paths)})")
            axes.append(Axis(label, paths, "linked"))
            steps.append(rows)
        elif any(isinstance(v, dict) for v in values):
            t.fail(label, "must be an array of values or an array of tables, not both")
        else:
            _check_path(t, label)
            axes.append(Axis(label, (label,), "grid"))
            steps.append([((label, v),) for v in values])
    return axes, steps


def _draw(spec: dict[str, Any], rng: np.random.Generator) -> Any:
    kind = next(iter(spec))
    args = spec[kind]
    if kind == "choice":
        return args[int(rng.integers(len(args)))]
    lo, hi = args
    if kind == "integers":
        return int(rng.integers(int(lo), int(hi) + 1))
    if kind == "log_uniform":
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return float(rng.uniform(lo, hi))


def _random_spec(t: Table, path: str, spec: Any) -> None:
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        t.fail(path, f"must be one of {{ {' | '.join(f'{d} = ...' for d in DISTRIBUTIONS)} }}, got {spec!r}")
    kind, args = next(iter(spec.items()))
    name = f"{path}.{kind}"
    if kind == "choice":
        if not isinstance(args, list) or not args or any(isinstance(v, dict | list) for v in args):
            t.fail(name, f"must be a non-empty array of values, got {args!r}")
        return
    if not (isinstance(args, list) and len(args) == 2 and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in args)):
        t.fail(name, f"must be [low, high] (two finite numbers), got {args!r}")
    lo, hi = args
    if not lo < hi:
        t.fail(name, f"low must be below high, got {args!r}")
    if kind == "integers" and (lo != int(lo) or hi != int(hi)):
        t.fail(name, f"must be two whole numbers, got {args!r}")
    if kind == "log_uniform" and lo <= 0:
        t.fail(name, f"low must be > 0 for a log-uniform range, got {lo!r}")


def _random(top: Table, seed: int) -> tuple[list[Axis], list[tuple[tuple[str, Any], ...]]]:
    """The random fields as axes and the drawn samples (each sample the assignments it makes)."""
    t = top.table("random", required=False)
    if not t.data:
        return [], [()]
    samples = t.whole("samples", 1, MAX_SAMPLES, "number of samples")
    specs = _leaves(t, {k: v for k, v in t.data.items() if k != "samples"}, "",
                    lambda v: not any(isinstance(x, dict) for x in v.values()))
    if not specs:
        t.fail("", "names no field to draw (add e.g. \"radio.packet_loss_prob\" = { uniform = [0.0, 0.3] })")
    t.used.update(t.data)
    for path, spec in specs:
        _check_path(t, path)
        _random_spec(t, path, spec)
    specs.sort(key=lambda item: item[0])
    drawn = []
    for k in range(samples):
        rng = np.random.default_rng(np.random.SeedSequence([seed, _RANDOM_SALT, k]))
        drawn.append(tuple((path, _draw(spec, rng)) for path, spec in specs))
    return [Axis(path, (path,), "random") for path, _ in specs], drawn


def _words(text: str) -> list[int]:
    digest = hashlib.sha256(text.encode("utf-8")).digest()
    return [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]


def _canonical(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def run_seed(sweep_seed: int, replicate: int, seeding: str, values: dict[str, Any]) -> int:
    """The run seed of trial ``replicate`` of a point (see ``seeding`` in the module docstring)."""
    entropy = [sweep_seed, replicate] + (_words(_canonical(values)) if seeding == "independent" else [])
    return int(np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint32)[0])


def _options(top: Table) -> tuple[str, str, int]:
    firmware = top.text("firmware", default="lib")
    link = top.text("link", default="serial")
    spin_us = top.whole("spin_us", 0, MAX_SPIN_US, "number of microseconds", default=DEFAULT_SPIN_US)
    try:
        RunOptions(seed=0, link=link, firmware=firmware, firmware_spin_us=spin_us)
    except ValueError as exc:
        key = "firmware" if "firmware" in str(exc) else "link"
        top.fail(key, str(exc).removeprefix(f"{key} "))
    return firmware, link, spin_us


def _scenario(top: Table, base: Path) -> tuple[dict[str, Any], Path]:
    name = top.text("scenario")
    candidate = base / name
    try:
        document, path = scenario_document(candidate if candidate.exists() else name)
    except ScenarioError as exc:
        top.fail("scenario", str(exc))
    return document, path.resolve()


def parse_sweep(data: dict[str, Any], source: str = "sweep", base: Path | None = None, *,
                firmware: str | None = None, validate: bool = True) -> Sweep:
    """Validate a parsed sweep document; ``source`` names it in messages, ``base`` resolves the scenario path.
    ``firmware`` overrides the file's. ``validate`` checks every point's scenario with the scenario loader (and
    reads each point's duration). Raises SweepError (one line: source, field, reason)."""
    base = base or Path(".")
    data = dict(data) if isinstance(data, dict) else data
    top = Table(source, "", data, SweepError, "sweep")
    name = top.text("name", default=Path(source).stem or "sweep")
    description = top.text("description") if top.has("description") else ""
    document, scenario_path = _scenario(top, base)
    seeds = top.whole("seeds", 1, MAX_SEEDS, "number of seeds")
    seed = top.whole("seed", 0, (1 << 32) - 1, "seed", default=1)
    seeding = top.text("seeding", default="common", choices=SEEDINGS)
    if firmware is not None:
        top.data["firmware"] = firmware
    fw, link, spin_us = _options(top)
    timeout_s = top.number("timeout_s", positive=True) if top.has("timeout_s") else None
    top.used.add("timeout_s")
    files = top.text("files", default="report", choices=FILES)
    set_t = top.table("set", required=False)
    fixed = _leaves(set_t, set_t.data, "", lambda v: False)
    for path, _ in fixed:
        _check_path(set_t, path)
    grid_axes, grid_steps = _grid(top)
    random_axes, samples = _random(top, seed)
    top.finish()
    points = []
    for combo in itertools.product(*grid_steps):
        for sample in samples:
            swept = [a for step in combo for a in step] + list(sample)
            points.append(Point(len(points), dict(swept), tuple(fixed) + tuple(swept)))
    if len(points) * seeds > MAX_TRIALS:
        top.fail("seeds", f"{len(points)} points x {seeds} seeds is more than {MAX_TRIALS} trials")
    sweep = Sweep(name=name, description=description, source=source, scenario_path=scenario_path,
                  document=document, seeds=seeds, seed=seed, seeding=seeding, firmware=fw, link=link,
                  spin_us=spin_us, timeout_s=timeout_s, files=files, fixed=tuple(fixed),
                  axes=tuple(grid_axes + random_axes), points=tuple(points))
    durations = [_check_point(sweep, p) if validate else math.nan for p in points]
    width_p, width_r = len(str(len(points) - 1)), len(str(seeds - 1))
    trials = []
    for p in points:
        try:
            doc = _canonical(trial_document(document, p.changes))
        except ValueError as exc:
            raise SweepError(f"{source}: point {p.index} ({p.label}): {exc}") from None
        for r in range(seeds):
            s = run_seed(seed, r, seeding, p.values)
            identity = f'{{"document":{doc},"seed":{s},"firmware":{fw!r},"link":{link!r}}}'
            key = hashlib.sha256(identity.encode()).hexdigest()[:24]
            trials.append(Trial(f"p{p.index:0{width_p}d}-r{r:0{width_r}d}", p.index, r, s, key))
    return replace(sweep, trials=tuple(trials), durations_s=tuple(durations))


def _check_point(sweep: Sweep, point: Point) -> float:
    """The point's scenario through the scenario loader; returns its duration. Raises SweepError naming the point."""
    where = f"{sweep.source}: point {point.index} ({point.label})"
    try:
        doc = trial_document(sweep.document, point.changes)
        scenario = parse_scenario(doc, str(sweep.scenario_path), sweep.scenario_path.parent)
    except ValueError as exc:  # ScenarioError is a ValueError, and so are the dotted paths' reasons
        raise SweepError(f"{where}: {exc}") from None
    return scenario.duration_s


def load_sweep(path: str | Path, *, firmware: str | None = None, validate: bool = True) -> Sweep:
    """Read and validate a sweep file (a path, or a name in hil/sweeps/; see ``parse_sweep``). Raises SweepError."""
    path = Path(path)
    if not path.exists() and (SWEEPS_DIR / f"{path}.toml").is_file():
        path = SWEEPS_DIR / f"{path}.toml"
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise SweepError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise SweepError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{path}: not valid TOML: {exc}") from None
    return parse_sweep(data, str(path), path.parent, firmware=firmware, validate=validate)
