"""Checks of user input, shared by the station and the HIL: settings, TOML documents and command-line numbers.

One wording everywhere: a message names the field (dotted, with the file first for documents) and the reason, in one
line, e.g. ``missions/escort.toml: shape.p_m: must be > 0, got 0.0`` or ``RadioConfig.baud must be a whole number > 0,
got 1.5``. Each user-facing layer raises its own subclass of ``ValidationError`` (``MissionError``, ``ScenarioError``)
so its callers catch that layer's mistakes and nothing else; ``ValidationError`` is a ``ValueError``.

- ``setting`` and ``check_settings``: the numeric fields of a settings dataclass, each with its range and unit.
- ``check_number``, ``check_choice``: one value (an API argument, a field with a rule of its own).
- ``Table``: one table of a parsed TOML document (typed getters, dotted names, unknown keys refused).
- ``positive_float``, ``nonnegative_float``, ``positive_int``, ``nonnegative_int``: ``argparse`` types; infinity and
  NaN are never numbers on a command line. ``host_port``: an ``argparse`` type for a listening address HOST:PORT.
"""

from __future__ import annotations

import argparse
import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from typing import Any, NoReturn

__all__ = ["NumberRule", "Table", "ValidationError", "check_choice", "check_number", "check_settings",
           "host_port", "nonnegative_float", "nonnegative_int", "number_problem", "positive_float", "positive_int",
           "setting"]


class ValidationError(ValueError):
    """A value or document was refused; str() is one line naming the field and the reason."""


def _interval(minimum: float, maximum: float, positive: bool) -> str:
    low = max(minimum, 0.0) if positive else minimum
    if low == -math.inf:
        return f"<= {maximum:g}"
    if maximum == math.inf:
        return "> 0" if positive and minimum <= 0.0 else f">= {low:g}"
    opening = "(" if positive and minimum <= 0.0 else "["
    return f"in {opening}{low:g}, {maximum:g}]"


def number_problem(value: object, *, minimum: float = -math.inf, maximum: float = math.inf, positive: bool = False,
                   integer: bool = False, unit: str = "") -> str | None:
    """Why ``value`` is not an acceptable number ("must be > 0, got 0.0"), or None when it is: a real number (not a
    bool), finite, an integer type when ``integer``, > 0 when ``positive``, within [minimum, maximum]; ``unit``
    follows the bound ("must be > 0 Hz")."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return f"must be a number, got {value!r}"
    try:
        number = float(value)
    except OverflowError:  # a TOML or JSON integer of hundreds of digits
        return "must be finite, got an integer too large for a float"
    if not math.isfinite(number):
        return f"must be finite, got {value!r}"
    if integer and not isinstance(value, numbers.Integral):
        return f"must be a whole number, got {value!r}"
    after = f" {unit}" if unit else ""
    if positive and number <= 0.0:
        return f"must be > 0{after}, got {value!r}"
    if not minimum <= number <= maximum:
        return f"must be {_interval(minimum, maximum, positive)}{after}, got {value!r}"
    return None


def check_number(name: str, value: object, *, minimum: float = -math.inf, maximum: float = math.inf,
                 positive: bool = False, integer: bool = False, unit: str = "",
                 error: type[ValidationError] = ValidationError) -> float:
    """Return ``value`` as a float after the checks of ``number_problem``; raises ``error`` ("NAME must be ...")."""
    problem = number_problem(value, minimum=minimum, maximum=maximum, positive=positive, integer=integer, unit=unit)
    if problem is not None:
        raise error(f"{name} {problem}")
    return float(value)  # type: ignore[arg-type]


@dataclass(frozen=True)
class NumberRule:
    """The range and unit of a numeric setting (see ``setting``)."""

    minimum: float = -math.inf
    maximum: float = math.inf
    positive: bool = False
    integer: bool = False
    unit: str = ""
    optional: bool = False  # None is allowed (no value)


def setting(default: Any, *, minimum: float = -math.inf, maximum: float = math.inf, positive: bool = False,
            integer: bool = False, unit: str = "", optional: bool = False) -> Any:
    """A dataclass field holding a number, with its range and unit: ``rate_hz: float = setting(10.0, positive=True,
    unit="Hz")``. ``check_settings`` (called from ``__post_init__``) checks every such field."""
    rule = NumberRule(minimum, maximum, positive, integer, unit, optional)
    return field(default=default, metadata={"rule": rule})


def check_settings(obj: Any, error: type[ValidationError] = ValidationError) -> None:
    """Check every field of the dataclass instance ``obj`` declared with ``setting``; raises ``error`` naming
    ``Class.field`` and the reason for the first bad one."""
    for f in fields(obj):
        rule = f.metadata.get("rule")
        if rule is None:
            continue
        value = getattr(obj, f.name)
        if value is None and rule.optional:
            continue
        problem = number_problem(value, minimum=rule.minimum, maximum=rule.maximum, positive=rule.positive,
                                 integer=rule.integer, unit=rule.unit)
        if problem is not None:
            raise error(f"{type(obj).__name__}.{f.name} {problem}")


def check_choice(name: str, value: object, choices: Iterable[str],
                 error: type[ValidationError] = ValidationError) -> str:
    """Return ``value`` when it is one of ``choices``; raises ``error`` listing them."""
    options = tuple(choices)
    if not isinstance(value, str) or value not in options:
        raise error(f"{name} must be one of {', '.join(options)}, got {value!r}")
    return value


class Table:
    """One table of a parsed TOML document: typed getters that track the dotted field name and the keys used.

    ``source`` names the document (its path) in messages, ``path`` is the table's dotted name ("" at the top),
    ``error`` the layer's ValidationError subclass, ``root`` what the whole document is called in a message about it.
    Call ``finish()`` after the getters: any key no getter asked for is refused as unknown.
    """

    def __init__(self, source: str, path: str, data: object, error: type[ValidationError] = ValidationError,
                 root: str = "document") -> None:
        self.source, self.path, self.error, self.root = source, path, error, root
        if not isinstance(data, dict):
            self.fail("", f"must be a table, got {type(data).__name__}")
        self.data: dict[str, Any] = data  # type: ignore[assignment]
        self.used: set[str] = set()

    def child(self, path: str, data: object) -> Table:
        """A table of the same document and layer at dotted name ``path``."""
        return Table(self.source, path, data, self.error, self.root)

    def field(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def fail(self, key: str, reason: str) -> NoReturn:
        name = self.field(key) if key else (self.path or self.root)
        raise self.error(f"{self.source}: {name}: {reason}")

    def has(self, key: str) -> bool:
        return key in self.data

    def number(self, key: str, *, default: float | None = None, minimum: float = -math.inf,
               maximum: float = math.inf, positive: bool = False) -> float:
        """A finite number (an integer or a float, not a bool) within the bounds; ``default`` when absent (None:
        required)."""
        self.used.add(key)
        if key not in self.data:
            if default is None:
                self.fail(key, "is missing")
            return float(default)
        value = self.data[key]
        problem = number_problem(value, minimum=minimum, maximum=maximum, positive=positive)
        if problem is not None:
            self.fail(key, problem)
        return float(value)

    def whole(self, key: str, lowest: int, highest: int, what: str, *, default: int | None = None) -> int:
        """A whole number in lowest..highest (1.5 is refused naming ``what``; 2.0 reads as 2)."""
        value = int(self.number(key, default=None if default is None else float(default), minimum=lowest,
                                maximum=highest))
        if key in self.data and self.data[key] != value:
            self.fail(key, f"must be a whole {what} {lowest}..{highest}, got {self.data[key]!r}")
        return value

    def text(self, key: str, *, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        self.used.add(key)
        value = self.data.get(key, default)
        if value is None:
            self.fail(key, "is missing")
        if not isinstance(value, str) or not value:
            self.fail(key, f"must be a non-empty string, got {value!r}")
        if choices and value not in choices:
            self.fail(key, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def boolean(self, key: str, *, default: bool) -> bool:
        self.used.add(key)
        value = self.data.get(key, default)
        if not isinstance(value, bool):
            self.fail(key, f"must be true or false, got {value!r}")
        return value

    def point(self, key: str) -> tuple[float, float]:
        """A required ``[x_m, y_m]`` pair of finite numbers."""
        self.used.add(key)
        value = self.data.get(key)
        if not (isinstance(value, list) and len(value) == 2 and all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
            self.fail(key, f"must be [x_m, y_m] (two finite numbers), got {value!r}")
        return float(value[0]), float(value[1])

    def tables(self, key: str) -> list[Table]:
        """The array of tables ``key`` ([[key]] in TOML); a missing one is an empty list."""
        self.used.add(key)
        value = self.data.get(key, [])
        if not isinstance(value, list):
            self.fail(key, f"must be an array of tables ([[{key}]]), got {type(value).__name__}")
        return [self.child(f"{self.field(key)}[{k}]", item) for k, item in enumerate(value)]

    def table(self, key: str, *, required: bool = True) -> Table:
        """The sub-table ``key``; a missing one is an error when required, else an empty table."""
        self.used.add(key)
        if key not in self.data:
            if required:
                self.fail(key, "is missing (a table)")
            return self.child(self.field(key), {})
        return self.child(self.field(key), self.data[key])

    def forbid(self, key: str, reason: str) -> None:
        if key in self.data:
            self.fail(key, f"not allowed: {reason}")

    def finish(self) -> None:
        """Refuse the first key (in sorted order) that no getter asked for."""
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            self.fail(unknown[0], f"unknown key (known here: {', '.join(sorted(self.used))})")


# -- command-line numbers (argparse types) ------------------------------------------------------------------------
def _cli_number(text: str, *, integer: bool, minimum: float, positive: bool) -> float:
    what = "a whole number" if integer else "a finite number"
    bound = "> 0" if positive else f">= {minimum:g}"
    try:
        value = float(int(text)) if integer else float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what} {bound}, got {text!r}") from None
    if not math.isfinite(value) or (positive and value <= 0) or value < minimum:
        raise argparse.ArgumentTypeError(f"must be {what} {bound}, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (``inf`` and ``nan`` refused)."""
    return _cli_number(text, integer=False, minimum=-math.inf, positive=True)


def nonnegative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    return _cli_number(text, integer=False, minimum=0.0, positive=False)


def positive_int(text: str) -> int:
    """argparse type: a whole number > 0 (written without a decimal point)."""
    return int(_cli_number(text, integer=True, minimum=-math.inf, positive=True))


def nonnegative_int(text: str) -> int:
    """argparse type: a whole number >= 0 (written without a decimal point)."""
    return int(_cli_number(text, integer=True, minimum=0.0, positive=False))


def host_port(text: str) -> tuple[str, int]:
    """argparse type: a listening address HOST:PORT or [IPv6]:PORT as (host, port), port 0..65535 (0: any free
    port). The host is not resolved here: the server that binds it says when it cannot."""
    host, sep, port_text = text.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not sep or not host or ":" in host and not text.startswith("["):
        raise argparse.ArgumentTypeError(f"must be HOST:PORT (an IPv6 address in brackets, [::1]:PORT), e.g. "
                                         f"127.0.0.1:8080, got {text!r}")
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise argparse.ArgumentTypeError(f"the port must be a whole number 0..65535, got {port_text!r} in {text!r}")
    return host, int(port_text)
