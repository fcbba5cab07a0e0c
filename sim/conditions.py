"""Experimental conditions: no pressure, time, money, fog, and their combinations.

A condition is written `none` or as terms joined by `+`, each optionally with a value that overrides
the scenario's: `time[=horizon_s]`, `money[=budget]`, `fog[=radius_m]` — e.g. `fog`, `fog+money`,
`time=120+money=10`.

| term  | effect                                                                          |
|-------|---------------------------------------------------------------------------------|
| none  | horizon T = the scenario's `horizon_s`; unlimited budget; clear view             |
| time  | T = the scenario's `time_pressure_horizon_s` (or the given seconds)             |
| money | budget R = the scenario's `budget` (or the given integer); J ≤ R is enforced     |
| fog   | S_P radius cut to the fog radius, S_I capped at it, pose only from odometry     |

A value that is not a number, infinite, negative (zero for time and fog) or a horizon beyond
`MAX_HORIZON_S` is a `ValueError` that quotes the term and says what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.world import Scenario

TERMS = ("time", "money", "fog")
MAX_HORIZON_S = 86400.0  # a day: longer horizons are not experiments (and T/dt steps must fit in memory)


@dataclass(frozen=True, slots=True)
class Condition:
    time: bool = False
    money: bool = False
    fog: bool = False
    horizon_s: float | None = None  # overrides (None = the scenario's)
    budget: int | None = None
    fog_radius_m: float | None = None

    @property
    def name(self) -> str:
        parts = []
        for term, on, value in (
            ("time", self.time, self.horizon_s),
            ("money", self.money, self.budget),
            ("fog", self.fog, self.fog_radius_m),
        ):
            if on:
                parts.append(term if value is None else f"{term}={_text(value)}")
        return "+".join(parts) or "none"

    @classmethod
    def parse(cls, text: str) -> Condition:
        if not isinstance(text, str) or not text.strip():
            raise ValueError(f"condition must be 'none' or terms like 'fog+money', got {text!r}")
        text = text.strip().lower()
        if text == "none":
            return cls()
        values: dict[str, object] = {}
        for term in text.split("+"):
            key, _, raw = term.strip().partition("=")
            if key not in TERMS:
                raise ValueError(
                    f"unknown condition term {term.strip()!r} in {text!r}; expected none, time, money, fog "
                    "or a combination such as 'fog+money' (values: time=SECONDS, money=BUDGET, fog=METRES)"
                )
            if key in values:
                raise ValueError(f"condition term {key!r} given twice in {text!r}")
            values[key] = raw or None
        horizon = _number(
            values.get("time"), "time", "the horizon in seconds", positive=True, maximum=MAX_HORIZON_S
        )
        budget = _number(values.get("money"), "money", "the budget", integer=True)
        fog = _number(values.get("fog"), "fog", "the fog radius in metres", positive=True)
        return cls(
            "time" in values,
            "money" in values,
            "fog" in values,
            horizon,
            None if budget is None else int(budget),
            fog,
        )

    def resolve(self, scenario: Scenario) -> ResolvedCondition:
        """The horizon, budget and fog radius in effect for this scenario."""
        if self.time:
            horizon = (
                self.horizon_s if self.horizon_s is not None else scenario.limits.time_pressure_horizon_s
            )
        else:
            horizon = scenario.limits.horizon_s
        budget = (self.budget if self.budget is not None else scenario.limits.budget) if self.money else None
        fog = (
            (self.fog_radius_m if self.fog_radius_m is not None else scenario.sensors.fog_radius_m)
            if self.fog
            else None
        )
        return ResolvedCondition(self.name, horizon, budget, fog)


def _text(value: float | int) -> str:
    """A value as the name writes it: short (120, not 120.0), exact (parses back to the same number), and
    without a '+' (1e308, not 1e+308), since '+' joins the terms."""
    if isinstance(value, int):
        return str(value)
    short = f"{value:g}"
    return (short if float(short) == value else repr(value)).replace("e+", "e")


@dataclass(frozen=True, slots=True)
class ResolvedCondition:
    name: str
    horizon_s: float
    budget: int | None
    fog_radius_m: float | None


def _number(
    raw: object,
    term: str,
    what: str,
    *,
    positive: bool = False,
    integer: bool = False,
    maximum: float | None = None,
) -> float | None:
    if raw is None:
        return None
    allowed = f"{'> 0' if positive else '>= 0'}" + (f" and <= {maximum:g}" if maximum is not None else "")
    try:
        value = int(str(raw)) if integer else float(str(raw))
    except ValueError:
        kind = "an integer" if integer else "a number"
        raise ValueError(f"condition term '{term}={raw}': {what} must be {kind} {allowed}") from None
    if math.isnan(value):
        raise ValueError(f"condition term '{term}={raw}': {what} is not a number; it must be {allowed}")
    if math.isinf(value):
        raise ValueError(f"condition term '{term}={raw}': {what} must be finite and {allowed}")
    if value < 0 or (positive and value == 0) or (maximum is not None and value > maximum):
        raise ValueError(f"condition term '{term}={raw}': {what} must be {allowed}")
    return value
