"""Mission files: the examples load; bad files are rejected with the field and the reason in one line."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from station.missions import EXAMPLES_DIR, KINDS, MissionError, load_mission, parse_mission


def example(kind: str) -> dict:
    return tomllib.loads((EXAMPLES_DIR / f"{kind}.toml").read_text())


@pytest.mark.parametrize("kind", KINDS)
def test_every_example_mission_loads_with_its_kind(kind: str) -> None:
    m = load_mission(EXAMPLES_DIR / f"{kind}.toml")
    assert m.kind == kind and m.name == kind
    assert set(m.gains) == {"xc", "yc", "thc", "p", "q", "beta"}
    assert m.robot_speed_mps > 0 and math.isclose(m.shape.beta_rad, math.radians(60.0))


def test_patrol_rate_and_entrapment_shapes_are_converted_to_radians() -> None:
    assert math.isclose(load_mission(EXAMPLES_DIR / "patrol.toml").omega_radps, math.radians(6.0))
    m = load_mission(EXAMPLES_DIR / "entrapment.toml")
    assert m.safe_shape is not None and m.safe_shape.p_m == 3.0 and m.shape.p_m == 1.2 and m.tighten_rate_mps == 0.1


def mutate(kind: str, path: tuple[str, ...], value: object) -> dict:
    data = example(kind)
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


DELETE = object()


@pytest.mark.parametrize(
    ("kind", "path", "value", "field", "reason"),
    [
        ("escort", ("kind",), "escrot", "kind", "must be one of"),
        ("escort", ("shape", "p_m"), -1.0, "shape.p_m", "must be > 0"),
        ("escort", ("shape", "q_m"), "2", "shape.q_m", "must be a number"),
        ("escort", ("shape", "beta_deg"), 0.5, "shape", "singular shape"),
        ("escort", ("shape", "beta_deg"), 200.0, "shape.beta_deg", "must be in"),
        ("escort", ("shape", "p_m"), 0.01, "shape", "robots 1 and 2 coincide"),
        ("escort", ("shape",), DELETE, "shape", "is missing"),
        ("escort", ("gains", "thc"), DELETE, "gains.thc", "is missing"),
        ("escort", ("gains", "p", "kp"), -0.5, "gains.p.kp", "must be in"),
        ("escort", ("gains", "xc", "kp"), 1e6, "gains.xc.kp", "must be in [0, 10]"),
        ("escort", ("gains", "yc", "ki"), 50.0, "gains.yc.ki", "must be in [0, 10]"),
        ("escort", ("gains", "beta", "kd"), 3.0, "gains.beta.kd", "must be in [0, 1]"),
        ("escort", ("gains", "q", "i_limit"), math.inf, "gains.q.i_limit", "must be finite"),
        ("escort", ("gains", "xc", "kpp"), 1.0, "gains.xc.kpp", "unknown key"),
        ("escort", ("limits", "robot_speed_mps"), 0, "limits.robot_speed_mps", "must be > 0"),
        ("escort", ("limits", "robot_speed_mps"), True, "limits.robot_speed_mps", "must be a number"),
        ("escort", ("orientation", "omega_degps"), 5.0, "orientation.omega_degps", "only a patrol rotates"),
        ("escort", ("signed_beta",), "yes", "signed_beta", "true or false"),
        ("escort", ("entrapment",), {"rate_mps": 0.1}, "entrapment", "only kind"),
        ("escort", ("tracker", "gate_chi2"), math.nan, "tracker.gate_chi2", "must be finite"),
        ("patrol", ("orientation", "omega_degps"), DELETE, "orientation.omega_degps", "is missing"),
        ("patrol", ("orientation", "omega_degps"), 90.0, "orientation.omega_degps", "turn_rate_degps"),
        ("entrapment", ("entrapment", "safe", "q_m"), DELETE, "entrapment.safe.q_m", "is missing"),
        ("entrapment", ("entrapment", "rate_mps"), 5.0, "entrapment.rate_mps", "shape_rate_mps"),
        ("oriented_escort", ("orientation", "min_target_speed_mps"), -1.0, "orientation.min_target_speed_mps", "> 0"),
    ],
)
def test_bad_field_is_rejected_naming_the_field_and_the_reason(
    kind: str, path: tuple[str, ...], value: object, field: str, reason: str
) -> None:
    with pytest.raises(MissionError) as err:
        parse_mission(mutate(kind, path, value), "m.toml")
    message = str(err.value)
    assert message.startswith(f"m.toml: {field}: ") and reason in message and "\n" not in message


def test_signed_beta_missions_accept_negative_skew_angles() -> None:
    data = mutate("escort", ("shape", "beta_deg"), -60.0)
    data["signed_beta"] = True
    assert math.isclose(parse_mission(data).shape.beta_rad, math.radians(-60.0))


def test_unreadable_and_malformed_files_give_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="cannot read"):
        load_mission(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("kind = \n")
    with pytest.raises(MissionError, match=r"bad\.toml: not valid TOML"):
        load_mission(bad)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe")
    with pytest.raises(MissionError, match="not UTF-8"):
        load_mission(binary)
