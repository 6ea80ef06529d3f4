"""station.validation: one wording for every refused number, the TOML table reader, settings fields and the command-line
number parsers (which all refuse infinity and NaN)."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np
import pytest

from station.validation import (
    Table,
    ValidationError,
    check_choice,
    check_number,
    check_settings,
    host_port,
    nonnegative_float,
    nonnegative_int,
    number_problem,
    positive_float,
    positive_int,
    setting,
)


@pytest.mark.parametrize(("value", "rules", "reason"), [
    (0.0, {"positive": True}, "must be > 0, got 0.0"),
    (1.5, {"positive": True, "maximum": 1.0}, "must be in (0, 1], got 1.5"),
    (4, {"minimum": 1, "maximum": 3}, "must be in [1, 3], got 4"),
    (-1, {"minimum": 0.0}, "must be >= 0, got -1"),
    (7.0, {"maximum": 5.0}, "must be <= 5, got 7.0"),
    (math.inf, {}, "must be finite, got inf"),
    (math.nan, {}, "must be finite, got nan"),
    (True, {}, "must be a number, got True"),
    ("3", {}, "must be a number, got '3'"),
    (2.0, {"integer": True}, "must be a whole number, got 2.0"),
    (10 ** 400, {}, "must be finite, got an integer too large for a float"),
    (0, {"positive": True, "unit": "Hz"}, "must be > 0 Hz, got 0"),
])
def test_a_refused_number_gets_one_reason(value: object, rules: dict, reason: str) -> None:
    assert number_problem(value, **rules) == reason
    with pytest.raises(ValidationError) as err:
        check_number("speed", value, **rules)
    assert str(err.value) == f"speed {reason}"


@pytest.mark.parametrize("value", [0.5, 3, np.float64(2.5), np.int64(4)])
def test_numbers_of_any_real_type_pass(value: object) -> None:
    assert number_problem(value, positive=True) is None
    assert check_number("x", value) == float(value)  # type: ignore[arg-type]


def test_each_layer_raises_its_own_error_type() -> None:
    class LayerError(ValidationError):
        pass

    with pytest.raises(LayerError):
        check_number("x", -1, minimum=0, error=LayerError)
    with pytest.raises(LayerError, match="mode must be one of a, b, got 'c'"):
        check_choice("mode", "c", ("a", "b"), error=LayerError)
    table = Table("f.toml", "", {"t": {"n": "x"}}, LayerError, "scenario")
    with pytest.raises(LayerError, match=r"^f.toml: t.n: must be a number, got 'x'$"):
        table.table("t").number("n")


def test_table_names_the_file_the_dotted_field_and_refuses_unknown_keys() -> None:
    top = Table("m.toml", "", {"shape": {"p_m": 2.0, "q": 1.0}, "items": [{"x": 1}, {"x": "no"}]}, root="mission")
    shape = top.table("shape")
    assert shape.number("p_m", positive=True) == 2.0
    with pytest.raises(ValidationError, match=r"^m.toml: shape.q: unknown key \(known here: p_m\)$"):
        shape.finish()
    items = top.tables("items")
    assert items[0].number("x") == 1.0
    with pytest.raises(ValidationError, match=r"^m.toml: items\[1\].x: must be a number"):
        items[1].number("x")
    with pytest.raises(ValidationError, match="^m.toml: mission: must be a table, got list$"):
        Table("m.toml", "", [], root="mission")
    with pytest.raises(ValidationError, match="^m.toml: speed: is missing$"):
        top.number("speed")
    assert top.number("speed", default=0.5) == 0.5


def test_table_whole_points_and_text() -> None:
    t = Table("s.toml", "faults[0]", {"robot": 2.0, "bad": 1.5, "start": [1, 2.5], "kind": "x"})
    assert t.whole("robot", 1, 3, "robot number") == 2
    with pytest.raises(ValidationError, match=r"faults\[0\].bad: must be a whole robot number 1..3, got 1.5"):
        t.whole("bad", 1, 3, "robot number")
    assert t.point("start") == (1.0, 2.5)
    with pytest.raises(ValidationError, match=r"faults\[0\].kind: must be one of a, b, got 'x'"):
        t.text("kind", choices=("a", "b"))


@dataclass(frozen=True)
class _Settings:
    rate_hz: float = setting(10.0, positive=True, unit="Hz")
    count: int = setting(3, minimum=1, integer=True)
    limit_s: float | None = setting(None, positive=True, unit="s", optional=True)

    def __post_init__(self) -> None:
        check_settings(self)


def test_settings_fields_carry_their_range_and_unit() -> None:
    assert _Settings().rate_hz == 10.0 and _Settings(limit_s=2.0).limit_s == 2.0
    with pytest.raises(ValidationError, match=r"^_Settings.rate_hz must be > 0 Hz, got -1.0$"):
        _Settings(rate_hz=-1.0)
    with pytest.raises(ValidationError, match=r"^_Settings.count must be a whole number, got 2.5$"):
        _Settings(count=2.5)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match=r"^_Settings.limit_s must be finite, got inf$"):
        _Settings(limit_s=math.inf)


@pytest.mark.parametrize("parse", [positive_float, nonnegative_float, positive_int, nonnegative_int])
@pytest.mark.parametrize("text", ["inf", "-inf", "nan", "Infinity", "many", ""])
def test_every_command_line_parser_refuses_infinity_nan_and_words(parse, text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=f"got {text!r}"):
        parse(text)


def test_command_line_parsers_accept_their_ranges() -> None:
    assert positive_float("0.5") == 0.5 and nonnegative_float("0") == 0.0
    assert positive_int("3") == 3 and nonnegative_int("0") == 0
    for parse, text in ((positive_float, "0"), (positive_int, "0"), (nonnegative_int, "-1"), (positive_int, "2.5"),
                        (nonnegative_float, "-0.1")):
        with pytest.raises(argparse.ArgumentTypeError):
            parse(text)


def test_listening_addresses_are_host_and_port_or_one_line_errors() -> None:
    assert host_port("127.0.0.1:8080") == ("127.0.0.1", 8080)
    assert host_port("[::1]:0") == ("::1", 0)
    assert host_port("localhost:65535") == ("localhost", 65535)
    for bad, why in (("8080", "HOST:PORT"), (":80", "HOST:PORT"), ("::1:80", "in brackets"),
                     ("127.0.0.1:http", "whole number"), ("127.0.0.1:70000", "0..65535"), ("h:-1", "0..65535")):
        with pytest.raises(argparse.ArgumentTypeError, match=why):
            host_port(bad)
