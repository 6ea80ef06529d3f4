"""Mission files: the target's avoidance field and the static obstacles that the runtime sends as the obstacle list."""

from __future__ import annotations

import tomllib

import pytest

from station.missions import EXAMPLES_DIR, MAX_STATIC_OBSTACLES, MissionError, ObstacleSpec, parse_mission


def example(kind: str) -> dict:
    return tomllib.loads((EXAMPLES_DIR / f"{kind}.toml").read_text())


def test_target_field_and_static_obstacles_are_read_with_defaults_for_the_axis_scales() -> None:
    data = example("escort")
    data["avoidance"] = {"target_influence_radius_m": 0.9, "target_collision_radius_m": 0.55, "target_xi": 2.0}
    data["obstacles"] = [{"x_m": 1.0, "y_m": -2.0, "influence_radius_m": 1.6, "collision_radius_m": 0.8},
                         {"x_m": 0.0, "y_m": 5.0, "influence_radius_m": 2.0, "collision_radius_m": 1.0, "nu": 3.0}]
    m = parse_mission(data, "escort.toml")
    assert m.target_avoidance == ObstacleSpec(0.0, 0.0, 0.9, 0.55, 1.0, 2.0)
    assert m.obstacles == (ObstacleSpec(1.0, -2.0, 1.6, 0.8), ObstacleSpec(0.0, 5.0, 2.0, 1.0, 3.0, 1.0))


def test_a_mission_without_avoidance_table_gets_the_default_target_field_and_no_obstacles() -> None:
    data = example("patrol")
    data.pop("avoidance", None)
    m = parse_mission(data, "patrol.toml")
    assert (m.target_avoidance.influence_radius_m, m.target_avoidance.collision_radius_m) == (1.0, 0.6)
    assert m.obstacles == ()


@pytest.mark.parametrize(("table", "field", "value", "reason"), [
    ("avoidance", "target_collision_radius_m", 1.2, "must be below target_influence_radius_m"),
    ("avoidance", "target_influence_radius_m", 1.2, "smallest robot-to-centroid distance (1.155 m)"),
    ("avoidance", "target_nu", 0.0, "must be > 0"),
    ("avoidance", "target_radius_m", 1.0, "unknown key"),
])
def test_bad_target_field_is_rejected_naming_the_field(table: str, field: str, value: object, reason: str) -> None:
    data = example("escort")
    data.setdefault(table, {})[field] = value
    with pytest.raises(MissionError) as err:
        parse_mission(data, "escort.toml")
    message = str(err.value)
    assert f"escort.toml: {table}." in message and reason in message and "\n" not in message


def test_entrapment_target_field_must_fit_inside_the_final_tight_shape() -> None:
    data = example("entrapment")
    data["avoidance"]["target_influence_radius_m"] = 0.8  # the final shape puts robots 0.69 m from the target
    with pytest.raises(MissionError, match=r"avoidance.target_influence_radius_m: .*\(0\.693 m\)"):
        parse_mission(data, "entrapment.toml")


def test_bad_static_obstacles_are_rejected_naming_the_entry_and_field() -> None:
    data = example("escort")
    data["obstacles"] = [{"x_m": 1.0, "y_m": 0.0, "influence_radius_m": 1.0, "collision_radius_m": 1.0}]
    with pytest.raises(MissionError, match=r"obstacles\[0\]\.collision_radius_m: must be below"):
        parse_mission(data, "escort.toml")
    data["obstacles"] = [{"x_m": 1.0, "influence_radius_m": 1.0, "collision_radius_m": 0.5}]
    with pytest.raises(MissionError, match=r"obstacles\[0\]\.y_m: is missing"):
        parse_mission(data, "escort.toml")
    data["obstacles"] = {"x_m": 1.0}
    with pytest.raises(MissionError, match=r"obstacles: must be an array of tables"):
        parse_mission(data, "escort.toml")
    one = {"x_m": 1.0, "y_m": 0.0, "influence_radius_m": 1.0, "collision_radius_m": 0.5}
    data["obstacles"] = [dict(one) for _ in range(MAX_STATIC_OBSTACLES + 1)]
    with pytest.raises(MissionError, match=r"obstacles: at most 7"):
        parse_mission(data, "escort.toml")
