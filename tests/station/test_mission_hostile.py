"""Hostile mission files: NaN, Inf and absurd numbers in every numeric field, bad and singular shapes, oversize
obstacle lists, wrong types and broken files are all rejected with one MissionError naming the file, the field and
the reason (never another exception), and the examples still load."""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from station.missions import (
    EXAMPLES_DIR,
    KINDS,
    MAX_SHAPE_SIDE_M,
    MAX_STATIC_OBSTACLES,
    MIN_ROBOT_SPACING_M,
    MissionError,
    load_mission,
    parse_mission,
)


def example(kind: str) -> dict[str, Any]:
    return tomllib.loads((EXAMPLES_DIR / f"{kind}.toml").read_text())


def numeric_paths(node: Any, prefix: tuple[str, ...] = ()) -> Iterator[tuple[str, ...]]:
    """Every path to a number in a parsed mission document."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from numeric_paths(value, (*prefix, key))
    elif isinstance(node, int | float) and not isinstance(node, bool):
        yield prefix


def with_value(data: dict[str, Any], path: tuple[str, ...], value: object) -> dict[str, Any]:
    node = data
    for key in path[:-1]:
        node = node.setdefault(key, {})
    node[path[-1]] = value
    return data


def rejected(data: object, source: str = "hostile.toml") -> str:
    with pytest.raises(MissionError) as info:
        parse_mission(data, source)  # type: ignore[arg-type]
    message = str(info.value)
    assert message.startswith(f"{source}: ") and "\n" not in message
    return message


ALL_NUMERIC = [(kind, path) for kind in KINDS for path in numeric_paths(example(kind))]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize(("kind", "path"), ALL_NUMERIC, ids=[f"{k}:{'.'.join(p)}" for k, p in ALL_NUMERIC])
def test_non_finite_number_in_any_field_is_rejected_naming_that_field(kind, path, bad):
    message = rejected(with_value(example(kind), path, bad))
    assert f": {'.'.join(path)}: must be finite" in message


@pytest.mark.parametrize(("kind", "path"), ALL_NUMERIC, ids=[f"{k}:{'.'.join(p)}" for k, p in ALL_NUMERIC])
def test_integer_too_large_for_a_float_in_any_field_is_rejected_not_an_overflow(kind, path):
    message = rejected(with_value(example(kind), path, 10**400))
    assert f": {'.'.join(path)}: must be finite, got an integer too large" in message


@pytest.mark.parametrize(("kind", "path"), ALL_NUMERIC, ids=[f"{k}:{'.'.join(p)}" for k, p in ALL_NUMERIC])
def test_text_or_list_or_bool_instead_of_a_number_is_rejected_naming_the_field(kind, path):
    for bad in ("1.0", [1.0], True):
        assert f": {'.'.join(path)}: must be a number" in rejected(with_value(example(kind), path, bad))


@pytest.mark.parametrize(
    ("shape", "signed", "reason"),
    [
        ({"p_m": 2.0, "q_m": 2.0, "beta_deg": 0.0}, False, "singular shape"),
        ({"p_m": 2.0, "q_m": 2.0, "beta_deg": 180.0}, False, "singular shape"),
        ({"p_m": 2.0, "q_m": 3.0, "beta_deg": 179.5}, False, "nearly collinear"),
        ({"p_m": 2.0, "q_m": 3.0, "beta_deg": 1e-9}, False, "nearly collinear"),
        ({"p_m": 5e-324, "q_m": 2.0, "beta_deg": 60.0}, False, "robots 1 and 2 coincide"),
        ({"p_m": 2.0, "q_m": 0.01, "beta_deg": 60.0}, False, "robots 1 and 3 coincide"),
        ({"p_m": 0.3, "q_m": 2.0, "beta_deg": 60.0}, False, "robots 1 and 2 would be 0.3 m apart"),
        ({"p_m": 2.0, "q_m": 2.0, "beta_deg": 10.0}, False, "robots 2 and 3 would be"),
        # Signed beta has no 1/sin(beta) singularity, but p = q with beta = 0 puts robots 2 and 3 on one spot.
        ({"p_m": 2.0, "q_m": 2.0, "beta_deg": 0.0}, True, "robots 2 and 3 would be 0 m apart"),
        ({"p_m": 2.0, "q_m": 2.0, "beta_deg": -180.0}, True, "robot 1 on the centroid"),
        ({"p_m": 1e200, "q_m": 2.0, "beta_deg": 60.0}, False, f"shape.p_m: must be in (0, {MAX_SHAPE_SIDE_M:g}]"),
        ({"p_m": 2.0, "q_m": -2.0, "beta_deg": 60.0}, False, "shape.q_m: must be > 0"),
        ({"p_m": 2.0, "q_m": 2.0, "beta_deg": 200.0}, False, "shape.beta_deg: must be in"),
        ({"p_m": 2.0, "q_m": 2.0, "beta_deg": -30.0}, False, "shape.beta_deg: must be in [0, 180]"),
        ({"p_m": 2.0, "q_m": 2.0}, False, "shape.beta_deg: is missing"),
        ({"p_m": 2.0, "q_m": 2.0, "beta_deg": 60.0, "r_m": 1.0}, False, "shape.r_m: unknown key"),
    ],
)
def test_bad_or_singular_shape_is_rejected_with_the_reason(shape, signed, reason):
    data = example("escort")
    data["shape"] = shape
    data["signed_beta"] = signed
    assert reason in rejected(data)


def test_singular_safe_shape_of_an_entrapment_is_rejected_under_its_own_name():
    data = example("entrapment")
    data["entrapment"]["safe"] = {"p_m": 3.0, "q_m": 3.0, "beta_deg": 179.9}
    assert ": entrapment.safe: singular shape" in rejected(data)


def test_shape_spacing_limit_matches_two_robot_bodies():
    assert MIN_ROBOT_SPACING_M == pytest.approx(2 * 0.25)
    data = example("escort")
    data["shape"] = {"p_m": MIN_ROBOT_SPACING_M, "q_m": MIN_ROBOT_SPACING_M, "beta_deg": 60.0}
    # The target's avoidance field must fit inside so small a formation.
    data["avoidance"] = {"target_influence_radius_m": 0.25, "target_collision_radius_m": 0.2}
    assert parse_mission(data, "ok.toml").shape.p_m == MIN_ROBOT_SPACING_M  # equilateral at the limit: allowed


def _static_obstacles(count: int) -> list[dict[str, float]]:
    return [{"x_m": 10.0 + i, "y_m": 0.0, "influence_radius_m": 0.8, "collision_radius_m": 0.4}
            for i in range(count)]


@pytest.mark.parametrize("count", [MAX_STATIC_OBSTACLES + 1, 9, 1000])
def test_oversize_obstacle_list_is_rejected_naming_the_capacity(count):
    # The robots' CS_OBSTACLE list holds 8 entries and one of them is the target.
    data = example("escort")
    data["obstacles"] = _static_obstacles(count)
    assert f"obstacles: at most {MAX_STATIC_OBSTACLES}" in rejected(data)


def test_obstacle_list_at_capacity_is_accepted():
    data = example("escort")
    data["obstacles"] = _static_obstacles(MAX_STATIC_OBSTACLES)
    assert len(parse_mission(data, "ok.toml").obstacles) == MAX_STATIC_OBSTACLES


@pytest.mark.parametrize("field", ["x_m", "y_m", "influence_radius_m", "collision_radius_m"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_obstacle_field_is_rejected_naming_it(field, value):
    data = example("escort")
    data["obstacles"] = _static_obstacles(1)
    data["obstacles"][0][field] = value
    assert field in rejected(data)


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        ([1, 2, 3], "mission: must be a table, got list"),
        ({}, "kind: is missing"),
        ({"kind": 7}, "kind: must be a non-empty string"),
        ({"kind": "escort", "shape": [2.0, 2.0, 60.0]}, "shape: must be a table, got list"),
        ({"kind": "escort", "shape": {"p_m": 2.0, "q_m": 2.0, "beta_deg": 60.0}, "gains": 5},
         "gains: must be a table, got int"),
    ],
)
def test_wrong_document_structure_is_rejected_with_the_field(data, reason):
    assert reason in rejected(data)


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (b"", "kind: is missing"),
        (b"\xff\xfe\x00garbage", "not UTF-8 text"),
        (b"kind = 'escort'\n[shape\np_m = 2", "not valid TOML"),
        (b"kind = \"escort\"\nkind = \"patrol\"\n", "not valid TOML"),
        (bytes(range(256)) * 4, "not UTF-8 text"),
    ],
    ids=["empty", "bad-utf8", "broken-toml", "duplicate-key", "binary"],
)
def test_broken_mission_file_is_rejected_in_one_line(tmp_path: Path, content: bytes, reason: str):
    path = tmp_path / "hostile.toml"
    path.write_bytes(content)
    with pytest.raises(MissionError) as info:
        load_mission(path)
    assert str(info.value).startswith(f"{path}: ") and reason in str(info.value) and "\n" not in str(info.value)


def test_missing_file_and_directory_are_rejected_as_unreadable(tmp_path: Path):
    for path in (tmp_path / "absent.toml", tmp_path):
        with pytest.raises(MissionError, match="cannot read"):
            load_mission(path)


def test_toml_nan_and_inf_literals_in_a_file_are_rejected(tmp_path: Path):
    text = (EXAMPLES_DIR / "patrol.toml").read_text()
    for literal in ("nan", "inf", "-inf", "+nan"):
        path = tmp_path / f"{literal.strip('+-')}.toml"
        path.write_text(text.replace("omega_degps = 6.0", f"omega_degps = {literal}"))
        with pytest.raises(MissionError, match=r"orientation\.omega_degps: must be finite"):
            load_mission(path)


@pytest.mark.parametrize("kind", KINDS)
def test_examples_still_load_after_the_hostile_checks(kind):
    assert load_mission(EXAMPLES_DIR / f"{kind}.toml").kind == kind
