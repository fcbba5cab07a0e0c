"""A fit's flags: what the data leave undetermined, one row per parameter and reason.

    Flag("omega_J", "wrong-sign", "beta_J = -0.94 < 0: ...")   # parameter, flag, reason

Each analysis that uses them writes its flags as a list of {parameter, flag, reason} in its JSON document
and prints the same rows on the console, so that a reader of either sees the same caveats; the flags and
their meanings are listed in docs/results.md ("Flags").
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class Flag:
    parameter: str  # the reported quantity the flag is about ("omega_J", "selected_lag", "test m=3")
    flag: str  # a short kebab-case code: "not-identified", "no-interval", "not-tested", ...
    reason: str  # one sentence a reader can act on, with the numbers that triggered it

    def as_dict(self) -> dict[str, str]:
        return {"parameter": self.parameter, "flag": self.flag, "reason": self.reason}


def flag_table(flags: Iterable[Flag]) -> list[dict[str, str]]:
    return [f.as_dict() for f in flags]
