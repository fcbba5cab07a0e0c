"""Episode metrics computed from an event log alone (the README's table says what each means).

| metric | meaning |
|---|---|
| D | path length [m] (true poses, from the start pose) |
| N_v | targets classified |
| correct | classifications that match the hidden class |
| features_correct | features read as their true value (differs from J only under recognition noise) |
| B | Σ_i I(Y_i; X_i,S) over the features revealed [bit] |
| J | features observed |
| η_P = 1/D, η_B = B/D [bit/m], η_J = B/J [bit], η_v = N_v/D [1/m] | efficiencies (None when undefined) |
| time_s | time used [s] |
| collisions | onsets of contact with a wall |
| contact_s | time in contact with a wall [s]: a robot pinned against one for minutes shows one collision |
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from sim.log import EpisodeLog

# Below this path length η figures say little (one target found in 1.4 m gives η_v 0.7): summaries leave
# such episodes out of their η statistics and views flag them. 2 m is four seconds at a robot's top speed.
ETA_MIN_D_M = 2.0


@dataclass(frozen=True, slots=True)
class Metrics:
    n_targets: int
    D_m: float
    N_v: int
    correct: int
    features_correct: int
    B_bits: float
    J: int
    eta_P: float | None
    eta_B: float | None
    eta_J: float | None
    eta_v: float | None
    time_s: float
    collisions: int
    contact_s: float
    steps: int
    refused: int
    end_reason: str | None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _ratio(num: float, den: float) -> float | None:
    return num / den if den > 0 else None


class MetricsAccumulator:
    """The metrics of an episode so far, fed one step row at a time (a live view's counters).

    `metrics_from_log` is this fed with a whole log, so a live view and a log always agree.
    """

    def __init__(self, header: Mapping[str, Any]) -> None:
        self.n_targets = int(header["scenario"]["n_targets"])
        self._x, self._y = header["start_pose"][0], header["start_pose"][1]
        self.distance_m = 0.0
        self.classified = self.correct = self.features_correct = self.collisions = self.refused = 0
        self._in_contact = False
        self.contact_s = 0.0
        self._t_s = 0.0
        self._last: Mapping[str, Any] | None = None
        self.steps = 0

    def add(self, row: Mapping[str, Any]) -> None:
        px, py = row["pose"][0], row["pose"][1]
        self.distance_m += math.hypot(px - self._x, py - self._y)
        self._x, self._y = px, py
        if row["contact"] and not self._in_contact:
            self.collisions += 1
        self._in_contact = row["contact"]
        t_s = float(row["t_s"])
        if row["contact"]:
            self.contact_s += t_s - self._t_s  # the step that ended in contact
        self._t_s = t_s
        self._last = row
        self.steps += 1
        out = row["outcome"]
        if out is None:
            return
        if not out["accepted"]:
            self.refused += 1
        elif row["test"]["kind"] == "classify":
            self.classified += 1
            self.correct += bool(out["correct"])
        elif out["value"] == out["true_value"]:
            self.features_correct += 1

    def metrics(self, end_reason: str | None = None) -> Metrics:
        last = self._last
        b_bits = float(last["B"]) if last else 0.0
        j = int(last["J"]) if last else 0
        distance = self.distance_m
        return Metrics(
            n_targets=self.n_targets,
            D_m=distance,
            N_v=self.classified,
            correct=self.correct,
            features_correct=self.features_correct,
            B_bits=b_bits,
            J=j,
            eta_P=_ratio(1.0, distance),
            eta_B=_ratio(b_bits, distance),
            eta_J=_ratio(b_bits, j),
            eta_v=_ratio(self.classified, distance),
            time_s=float(last["t_s"]) if last else 0.0,
            collisions=self.collisions,
            contact_s=self.contact_s,
            steps=self.steps,
            refused=self.refused,
            end_reason=end_reason,
        )


def metrics_from_log(log: EpisodeLog) -> Metrics:
    acc = MetricsAccumulator(log.header)
    for row in log.steps:
        acc.add(row)
    return acc.metrics(log.end["reason"] if log.end else None)
