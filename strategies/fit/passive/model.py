"""The passive task's cue table seen through pairs, and the tables every fit of one cue table reads.

The choice as naive Bayes over pairs
------------------------------------
A trial shows two stimuli; exactly one is the treasure. Per cue l the only thing that bears on the side is
the difference d_l = left_l - right_l ∈ {-1, 0, +1}: under the cue table of the log's header (validity w_l
= P(treasure | cue shows values[1]), prior 1/2, the model of `strategies.stimuli`)

    P(d_l = +1, 0, -1 | treasure left) = w_l², 2 w_l (1 - w_l), (1 - w_l)²   (mirrored for right),

so log P(left | d) / P(right | d) = Σ_l d_l · 2 logit(w_l): naive Bayes with class "side" and three-valued
features. (The generator redraws identical pairs; that conditions both sides alike and changes no
posterior.) The heuristics (`strategies.passive`) are given exactly these tables through
`fit_tables` and decide each of the 3^n difference patterns; nothing of their logic is copied here. A cue
both stimuli share has v_I = 0: the heuristics sort it last, and a side with no used cue differing is a tie.

`PairModel` enumerates the 3^n difference patterns and the 2^n cue subsets; `FitTables.of(model)` computes
once per cue table what every group's fit reads: each subset's rule and information value, and each
heuristic's rule and features used at every point of the γ grid (`GAMMA_GRID`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from strategies.passive import InfoFree, LogOdds, ProbGain
from strategies.time_pressure import category_grid

HEURISTICS: Mapping[str, type] = {"ProbGain": ProbGain, "LogOdds": LogOdds, "InfoFree": InfoFree}
# γ from 1 (λ = 0) down in steps of 0.0033: the heuristics' switching points (k / p for InfoFree, ratios of
# prefix scores for ProbGain and LogOdds) are resolved to that step, and the lower end (γ = 0.01,
# λ = 4.6 t_T) is "one feature" for all three on up to 8 cues.
GAMMA_GRID = np.linspace(1.0, 0.01, 300)
MAX_CUES = 8  # 3^n difference patterns and 2^n subsets are enumerated
TIE = 1e-9  # |log-odds| below this is a tie (exact zero up to the rounding of a sum)


@dataclass(frozen=True)
class PairModel:
    """The header's cue table seen through pairs: per-cue difference tables, patterns, subsets."""

    names: tuple[str, ...]
    validities: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.validities)
        if not 1 <= n <= MAX_CUES or len(self.names) != n:
            raise ValueError(f"the passive fit enumerates 1 to {MAX_CUES} cues, got {n}")
        if any(not 0 < w < 1 for w in self.validities):
            raise ValueError(f"cue validities must be in (0, 1), got {list(self.validities)!r}")

    @classmethod
    def from_header(cls, header: Mapping, source: str = "<log>") -> PairModel:
        prior = float(header["prior"])
        if abs(prior - 0.5) > 1e-12:
            # Validities are P(treasure | cue) with P(treasure) = 1/2 (strategies.stimuli); another prior
            # leaves P(cue | treasure) undetermined, so the pair tables cannot be built.
            raise ValueError(f"{source}: the passive fit needs prior 0.5 (the stimuli model), got {prior!r}")
        cues = header["cues"]
        return cls(tuple(str(c["name"]) for c in cues), tuple(float(c["validity"]) for c in cues))

    @property
    def n_cues(self) -> int:
        return len(self.validities)

    @property
    def llr(self) -> np.ndarray:
        """log P(left | d_l = +1) / P(right | d_l = +1) per cue = 2 logit(w_l)."""
        w = np.asarray(self.validities)
        return 2 * np.log(w / (1 - w))

    def feature_prob(self) -> list[np.ndarray]:
        """Per cue, rows (left, right) × columns d = -1, 0, +1 (category codes 0, 1, 2)."""
        tables = []
        for w in self.validities:
            left = [(1 - w) ** 2, 2 * w * (1 - w), w**2]
            tables.append(np.array([left, left[::-1]]))
        return tables

    def patterns(self) -> np.ndarray:
        """All 3^n difference patterns as category codes (d + 1), row i = pattern index i."""
        return category_grid(np.full(self.n_cues, 3))

    def pattern_index(self, left: Sequence[int], right: Sequence[int]) -> int:
        idx = 0
        for a, b in zip(left, right, strict=True):
            idx = idx * 3 + (a - b + 1)
        return idx

    def subsets(self) -> np.ndarray:
        """All 2^n cue subsets as boolean masks, by size then in cue order (row 0 is the empty set)."""
        n = self.n_cues
        masks = [tuple(bool(i >> (n - 1 - j) & 1) for j in range(n)) for i in range(1 << n)]
        masks.sort(key=lambda m: (sum(m), [not b for b in m]))
        return np.array(masks, dtype=bool).reshape(-1, n)

    def subset_signs(self) -> np.ndarray:
        """(2^n, 3^n): the side naive Bayes on each subset picks per pattern: +1 left, -1 right, 0 tie."""
        d = self.patterns() - 1
        lo = (self.subsets() * self.llr) @ d.T
        return np.where(np.abs(lo) < TIE, 0, np.sign(lo)).astype(np.int8)

    def information_bits(self) -> np.ndarray:
        """I(side; d_S) in bits per subset, under the table (identical pairs excluded, as generated)."""
        pats = self.patterns()
        tabs = self.feature_prob()
        p = np.ones((2, pats.shape[0]))
        for j, t in enumerate(tabs):
            p *= t[:, pats[:, j]]
        p[:, np.all(pats == 1, axis=1)] = 0.0
        joint = 0.5 * p / p.sum(axis=1, keepdims=True)  # (side, pattern)
        out = []
        for mask in self.subsets():
            key = (pats[:, mask] * (3 ** np.arange(mask.sum())[::-1])).sum(axis=1) if mask.any() else 0
            keys = np.broadcast_to(key, (pats.shape[0],))
            pj = np.stack([np.bincount(keys, weights=joint[y]) for y in (0, 1)])  # (side, key)
            px = pj.sum(axis=0, keepdims=True)
            with np.errstate(divide="ignore", invalid="ignore"):
                terms = np.where(pj > 0, pj * np.log2(pj / (px * 0.5)), 0.0)
            out.append(float(terms.sum()))
        return np.array(out)

    def heuristic_tables(self, name: str, gammas: np.ndarray = GAMMA_GRID) -> tuple[np.ndarray, np.ndarray]:
        """For heuristic ``name`` at each γ: (side per pattern (+1, -1, 0 tie), features used per pattern),
        both of shape (len(gammas), 3^n), from the heuristic's own `decide`."""
        est = HEURISTICS[name](deadline_s=1.0, class_prior="equal").fit_tables(
            self.feature_prob(), classes=("left", "right")
        )
        pats = self.patterns()
        sides = np.empty((len(gammas), pats.shape[0]), dtype=np.int8)
        used = np.empty((len(gammas), pats.shape[0]), dtype=np.int8)
        for g, gamma in enumerate(gammas):
            # t_T = 1 s, so λ = -ln γ; the heuristics see only the ratio λ / t_T.
            est.set_params(lambda_s=float(-math.log(gamma)))
            dec = est.decide(pats)
            lo = np.log(dec.proba[:, 0]) - np.log(dec.proba[:, 1])
            sides[g] = np.where(np.abs(lo) < TIE, 0, np.sign(lo))
            used[g] = dec.n_used
        return sides, used


@dataclass(frozen=True)
class FitTables:
    """Per cue table, computed once: subset rules and information, heuristic rules over the γ grid."""

    model: PairModel
    subsets: np.ndarray
    subset_signs: np.ndarray
    info_bits: np.ndarray
    heuristic: Mapping[str, tuple[np.ndarray, np.ndarray]]
    gammas: np.ndarray

    @classmethod
    def of(cls, model: PairModel, gammas: np.ndarray = GAMMA_GRID) -> FitTables:
        return cls(
            model=model,
            subsets=model.subsets(),
            subset_signs=model.subset_signs(),
            info_bits=model.information_bits(),
            heuristic={name: model.heuristic_tables(name, gammas) for name in HEURISTICS},
            gammas=np.asarray(gammas, dtype=float),
        )

    def n_choice_rules(self, name: str) -> int:
        """How many different choice rules (side per pattern) heuristic ``name`` realises over the γ grid:
        the most its λ can be told apart by choices alone."""
        return int(np.unique(self.heuristic[name][0], axis=0).shape[0])
