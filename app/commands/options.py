"""What the CLI's options accept: the argparse `type=` validators, one copy for every subcommand.

Each takes an option's text and returns its value, or raises `argparse.ArgumentTypeError` saying what was
wrong; argparse then names the option in one line (`treasurehunt fit money: error: argument --bootstrap:
must be >= 0, got '-1' (see ...)`, exit 2). What depends on other options, or on a file, is checked in
the command's handler instead (a `ValueError`: `treasurehunt: error: ...`, exit 2).

| validator | accepts |
|---|---|
| `positive_int` | an integer >= 1 |
| `nonnegative_int` | an integer >= 0 |
| `positive_ints` | comma-separated integers, each >= 1, at least one |
| `comma_separated` | comma-separated names, blanks dropped |
| `open_unit_interval` | a number in (0, 1) |
| `number_at_least(minimum, unit)` | a finite number >= minimum |
| `cue_validities` | comma-separated cue validities, each in [0.5, 1) |
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def positive_int(text: str) -> int:
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def nonnegative_int(text: str) -> int:
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def positive_ints(text: str) -> list[int]:
    try:
        values = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected integers >= 1, got {text!r}")
    return values


def comma_separated(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def open_unit_interval(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got {text!r}") from None
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got {text!r}")
    return value


def number_at_least(minimum: float, unit: str) -> Callable[[str], float]:
    """A finite number >= `minimum`, of `unit` ("metres")."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number of {unit}, got {text!r}") from None
        if not (math.isfinite(value) and value >= minimum):
            raise argparse.ArgumentTypeError(f"must be a finite number >= {minimum:g}, got {text!r}")
        return value

    return parse


def cue_validities(text: str) -> tuple[float, ...]:
    """P(treasure | the cue shows its second value) per cue: 0.5 is an uninformative cue, 1 a certain one
    (excluded: the fits take logarithms of 1 - w)."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values or any(not 0.5 <= v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"validities must be in [0.5, 1), got {text!r}")
    return values
