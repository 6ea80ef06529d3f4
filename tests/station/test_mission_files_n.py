"""Mission files for N robots: regular and explicit shapes, every Table I kind, the entrapment's escape-window check,
robot-robot avoidance settings; bad files rejected with the field and the reason in one line."""

from __future__ import annotations

import copy
import math
import re
import tomllib
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from station.cluster import forward
from station.cluster_n import regulated_names
from station.formation import Formation, inside_polygon, positions, regular_formation
from station.missions import EXAMPLES_DIR, KINDS, MissionError, Shape, load_mission, parse_mission

N_ROBOT_EXAMPLES = sorted(p.name for p in EXAMPLES_DIR.glob("*.toml") if re.search(r"_\d+\.toml$", p.name))


def example(name: str) -> dict[str, Any]:
    return tomllib.loads((EXAMPLES_DIR / name).read_text())


def with_robots(n: int, kind: str = "escort", **shape: Any) -> dict[str, Any]:
    """The 3-robot example of `kind` turned into an N-robot mission with the given [shape]."""
    data = example(f"{kind}.toml")
    data["robots"] = n
    data["shape"] = shape or {"form": "regular", "radius_m": 1.5}
    del data["gains"]["q"]
    if n == 2:
        del data["gains"]["beta"]
    if kind == "entrapment":
        data["entrapment"]["safe"] = {"form": "regular", "radius_m": 3.0}
    return data


def rejected(data: dict[str, Any], field: str, reason: str) -> str:
    with pytest.raises(MissionError) as info:
        parse_mission(data, "m.toml")
    message = str(info.value)
    assert message.startswith(f"m.toml: {field}: ") and reason in message and "\n" not in message, message
    return message


def test_the_n_robot_examples_cover_every_table_one_kind_and_load() -> None:
    kinds = set()
    for name in N_ROBOT_EXAMPLES:
        m = load_mission(EXAMPLES_DIR / name)
        n = int(name.rsplit("_", 1)[1].removesuffix(".toml"))
        assert m.robot_count == n and m.signed_beta and isinstance(m.shape, Formation)
        assert set(m.gains) == set(regulated_names(n))
        kinds.add(m.kind)
    assert kinds == set(KINDS)
    square = load_mission(EXAMPLES_DIR / "escort_4.toml")
    assert square.formation == regular_formation(4, 1.5)
    np.testing.assert_allclose(square.formation.sides_m, [1.5 * math.sqrt(2), 3.0, 1.5 * math.sqrt(2)])
    np.testing.assert_allclose(square.formation.betas_rad, [math.pi / 4, math.pi / 2])
    pentagon = load_mission(EXAMPLES_DIR / "patrol_5.toml")
    assert pentagon.kind == "patrol" and pentagon.omega_radps == pytest.approx(math.radians(6.0))


def test_explicit_lists_give_the_shape_in_radians() -> None:
    m = parse_mission(with_robots(4, p_m=[2.0, 2.83, 2.0], beta_deg=[45.0, 90.0]))
    assert m.formation == Formation((2.0, 2.83, 2.0), (math.radians(45.0), math.radians(90.0)))
    two = parse_mission(with_robots(2, p_m=[2.4]))
    assert two.formation == Formation((2.4,), ()) and set(two.gains) == {"xc", "yc", "thc", "p2"}
    assert two.gains["p2"] == two.gains.get("p2")


def test_three_robots_in_the_n_robot_forms_are_the_papers_shape_and_path() -> None:
    old = parse_mission(example("escort.toml"))
    for shape in ({"p_m": [2.0, 2.0], "beta_deg": [60.0]}, {"form": "regular", "radius_m": 2.0 / math.sqrt(3.0)}):
        data = example("escort.toml")
        data["shape"] = shape
        m = parse_mission(data)
        assert isinstance(m.shape, Shape) and not m.signed_beta and m.robot_count == 3
        np.testing.assert_allclose([m.shape.p_m, m.shape.q_m, m.shape.beta_rad],
                                   [old.shape.p_m, old.shape.q_m, old.shape.beta_rad], rtol=1e-12)
    assert parse_mission({**example("escort.toml"), "robots": 3}) == old


def test_every_kind_runs_with_any_size() -> None:
    for kind in KINDS:
        for n in (2, 4, 7, 12) if kind != "entrapment" else (3, 4, 7, 12):
            data = with_robots(n, kind, form="regular", radius_m=1.2 if kind == "entrapment" else 2.0)
            if kind == "entrapment" and n == 3:
                data["gains"]["q"] = data["gains"]["p"]
            m = parse_mission(data)
            assert m.kind == kind and m.robot_count == n


@pytest.mark.parametrize(
    ("mutate", "field", "reason"),
    [
        (lambda d: d.update(robots=1), "robots", "must be in [2, 64]"),
        (lambda d: d.update(robots=4.5), "robots", "must be an integer"),
        (lambda d: d.update(robots="4"), "robots", "must be a number"),
        (lambda d: d.update(signed_beta=False), "signed_beta", "signed skew angles"),
        (lambda d: d.update(shape={"p_m": 2.0}), "shape.p_m", "must be a list of the 3 sides p2..p4"),
        (lambda d: d.update(shape={"p_m": [2.0, 2.0], "beta_deg": [45.0, 90.0]}), "shape.p_m",
         "must be a list of 3 numbers (p2..p4), got 2 numbers"),
        (lambda d: d.update(shape={"p_m": [2.0, 2.8, 2.0], "beta_deg": [45.0]}), "shape.beta_deg",
         "must be a list of 2 numbers"),
        (lambda d: d.update(shape={"p_m": [2.0, 2.8, 2.0]}), "shape.beta_deg", "is missing (2 numbers"),
        (lambda d: d.update(shape={"p_m": [2.0, math.nan, 2.0], "beta_deg": [45.0, 90.0]}), "shape.p_m[1]",
         "must be finite"),
        (lambda d: d.update(shape={"p_m": [2.0, -1.0, 2.0], "beta_deg": [45.0, 90.0]}), "shape.p_m[1]",
         "must be > 0"),
        (lambda d: d.update(shape={"p_m": [2.0, 2.8, 2.0], "beta_deg": [45.0, 190.0]}), "shape.beta_deg[1]",
         "must be in [-180, 180]"),
        (lambda d: d.update(shape={"p_m": [2.0, 2.8, 2.0], "beta_deg": [45.0, True]}), "shape.beta_deg[1]",
         "must be a number"),
        (lambda d: d.update(shape={"form": "square", "radius_m": 1.5}), "shape.form", "must be one of regular"),
        (lambda d: d.update(shape={"form": "regular"}), "shape.radius_m", "is missing"),
        (lambda d: d.update(shape={"form": "regular", "radius_m": 1.5, "p_m": [1.0]}), "shape.p_m", "unknown key"),
        (lambda d: d.update(shape={"form": "regular", "radius_m": 0.3}), "shape", "robots 1 and 2 would be 0.424 m"),
        (lambda d: d.update(shape={"p_m": [2.0, 2.0, 2.0], "beta_deg": [120.0, -120.0]}), "shape",
         "robot 1 on the centroid"),
        (lambda d: d.update(shape={"p_m": [2.0, 2.0, 2.0], "beta_deg": [10.0, 90.0]}), "shape",
         "robots 2 and 3 would be 0.349 m apart"),
        (lambda d: d["gains"].update(q={"kp": 1.0}), "gains.q", "unknown key"),
        (lambda d: d["gains"].pop("beta"), "gains.beta", "is missing"),
        (lambda d: d["avoidance"].update(target_influence_radius_m=1.6), "avoidance.target_influence_radius_m",
         "smallest robot-to-centroid distance (1.500 m)"),
        (lambda d: d["avoidance"].update(robot_influence_radius_m=2.2), "avoidance.robot_influence_radius_m",
         "tightest robot spacing (2.121 m)"),
        (lambda d: d["avoidance"].update(robot_collision_radius_m=1.5), "avoidance.robot_collision_radius_m",
         "must be below robot_influence_radius_m"),
        (lambda d: d["avoidance"].update(robot_gain_m2ps=-0.1), "avoidance.robot_gain_m2ps", "must be in [0, 1]"),
        (lambda d: d["avoidance"].update(robot_max_speed_mps=0.0), "avoidance.robot_max_speed_mps", "must be > 0"),
    ],
)
def test_bad_n_robot_fields_are_rejected_naming_the_field_and_the_reason(mutate, field: str, reason: str) -> None:
    data = with_robots(4)
    mutate(data)
    rejected(data, field, reason)


def test_the_shared_gains_serve_three_robots_too_with_q_taking_ps() -> None:
    m = parse_mission(with_robots(3, form="regular", radius_m=2.0))  # xc, yc, thc, p, beta: written for any N
    assert m.robot_count == 3 and set(m.gains) == {"xc", "yc", "thc", "p", "q", "beta"}
    assert m.gains["q"] == m.gains["p"]
    data = with_robots(3, form="regular", radius_m=2.0)
    data["gains"]["q"] = {"kp": 2.0}  # the paper's form: q as given
    assert parse_mission(data).gains["q"].kp == 2.0


def test_two_robots_have_no_skew_angle_gains_or_angles() -> None:
    data = with_robots(2, p_m=[2.4])
    data["gains"]["beta"] = {"kp": 1.0}
    rejected(data, "gains.beta", "unknown key")
    rejected(with_robots(2, p_m=[2.4], beta_deg=[30.0]), "shape.beta_deg", "must be a list of 0 numbers")


def test_entrapment_keeps_the_target_inside_the_robots_polygon_all_the_way() -> None:
    m = parse_mission(with_robots(6, "entrapment", form="regular", radius_m=1.2))
    assert m.safe_formation == regular_formation(6, 3.0)
    # An "M": the polygon 1-2-3-4-5 dips below its own centroid, which lies in the notch: an escape window.
    m_shape = np.array([[-2.0, 0.0, 0.0], [-1.0, 1.5, 0.0], [0.0, 0.3, 0.0], [1.0, 1.5, 0.0], [2.0, 0.0, 0.0]])
    dent = forward(m_shape)[3 + 5:]
    data = with_robots(5, "entrapment", p_m=dent[:4].tolist(), beta_deg=np.degrees(dent[4:]).tolist())
    assert not inside_polygon(positions(Formation(tuple(dent[:4]), tuple(dent[4:]))), np.zeros(2))
    rejected(data, "shape", "at the final shape the target (the centroid) is outside the polygon of robots 1..5")
    data = with_robots(4, "entrapment", p_m=[2.0, 2.0, 2.0], beta_deg=[90.0, 45.0])  # 1-2-3-4 crosses itself
    rejected(data, "shape", "crosses itself (edges 2-3 and 4-1)")
    bad_safe = with_robots(5, "entrapment")
    bad_safe["entrapment"]["safe"] = {"p_m": dent[:4].tolist(), "beta_deg": np.degrees(dent[4:]).tolist()}
    rejected(bad_safe, "entrapment.safe", "at the safe shape the target (the centroid) is outside")
    bad_safe["entrapment"]["safe"] = {"p_m": [2.0, 2.0]}
    rejected(bad_safe, "entrapment.safe.p_m", "must be a list of 4 numbers")


def test_entrapment_path_between_two_good_shapes_is_checked_too() -> None:
    # Both ends are squares around the target, the final one numbered clockwise (negative skew angles): on the way
    # every beta_k passes 0 and robots 2, 3, 4 line up behind each other.
    square = regular_formation(4, 1.5)
    data = with_robots(4, "entrapment", p_m=list(square.sides_m), beta_deg=[-45.0, -90.0])
    alone = parse_mission(with_robots(4, p_m=list(square.sides_m), beta_deg=[-45.0, -90.0]))  # an escort: fine
    assert alone.formation.betas_rad[0] < 0.0
    message = rejected(data, "entrapment.safe", "of the way to the final")
    assert "polygon" in message or "apart" in message


def test_robot_avoidance_defaults_fit_inside_the_formation_and_can_be_switched_off() -> None:
    m = parse_mission(with_robots(4))
    assert m.robot_avoidance is not None
    assert (m.robot_avoidance.influence_radius_m, m.robot_avoidance.collision_radius_m) == (1.0, 0.6)
    data = with_robots(6, form="regular", radius_m=0.7)  # neighbours 0.7 m apart
    data["avoidance"].update(target_influence_radius_m=0.6, target_collision_radius_m=0.4)
    tight = parse_mission(data)
    assert tight.robot_avoidance is not None
    assert tight.robot_avoidance.influence_radius_m == pytest.approx(0.6)
    assert tight.robot_avoidance.collision_radius_m == pytest.approx(0.5)
    data = with_robots(4)
    data["avoidance"]["robot_gain_m2ps"] = 0.0
    assert parse_mission(data).robot_avoidance is None
    paper = load_mission(EXAMPLES_DIR / "escort.toml")
    assert paper.robot_avoidance is not None and paper.robot_avoidance.influence_radius_m == 1.0


def numeric_leaves(node: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every path to a number, list elements included."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from numeric_leaves(value, (*path, key))
    elif isinstance(node, list):
        for k, value in enumerate(node):
            yield from numeric_leaves(value, (*path, k))
    elif isinstance(node, int | float) and not isinstance(node, bool):
        yield path


@pytest.mark.parametrize("name", N_ROBOT_EXAMPLES)
def test_nan_and_infinity_anywhere_in_an_n_robot_example_are_rejected_in_one_line(name: str) -> None:
    for path in numeric_leaves(example(name)):
        for bad in (math.nan, math.inf):
            data = copy.deepcopy(example(name))
            node = data
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = bad
            with pytest.raises(MissionError) as info:
                parse_mission(data, name)
            message = str(info.value)
            dotted = ".".join(str(p) for p in path if not isinstance(p, int))
            assert message.startswith(f"{name}: {dotted}") and "must be" in message and "\n" not in message
