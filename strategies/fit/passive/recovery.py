"""Synthetic participants for recovery, and the statistics that compare recovered with true values.

`simulate_heuristic_agent` / `simulate_subset_agent` answer `strategies.stimuli.generate_trials` with a
heuristic (λ) or a cue subset and a lapse rate; `recovery` and `confusion` compare recovered with true
values.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from strategies.fit.passive.model import HEURISTICS, TIE, PairModel
from strategies.stimuli import Cue, CueValidityTable, PassiveDesign, generate_trials


def _answer(trials, side_of: Callable, lapse: float, rng: np.random.Generator) -> list[str]:
    out = []
    for t in trials:
        side = side_of(t)
        if side == 0 or rng.random() < lapse:
            out.append("left" if rng.random() < 0.5 else "right")
        else:
            out.append("left" if side > 0 else "right")
    return out


def _design(design: str | PassiveDesign, cues: Sequence[Cue]) -> PassiveDesign:
    """A time-pressure level's paper design (its test deadline, the paper's trial counts), or the given
    design (trial counts and deadlines, e.g. a protocol's) with these cues."""
    table = CueValidityTable(tuple(cues))
    if isinstance(design, PassiveDesign):
        return replace(design, table=table)
    return PassiveDesign.for_condition(design, table=table)


def simulate_heuristic_agent(
    heuristic: str,
    design: str | PassiveDesign,
    lambda_s: float,
    lapse: float,
    *,
    seed: int,
    cues: Sequence[Cue],
) -> tuple[list, list[str]]:
    """The trials of `generate_trials` (training and test) of `design` (a time-pressure level's name: the
    paper's design at its deadline) and the answers of `heuristic` with λ at each trial's deadline,
    lapsing with probability ``lapse`` (then, and on a tie, a coin flip)."""
    if heuristic not in HEURISTICS:
        raise ValueError(f"unknown heuristic {heuristic!r}; choose from {list(HEURISTICS)!r}")
    if not 0 <= lapse <= 1:
        raise ValueError(f"lapse must be in [0, 1], got {lapse!r}")
    trials = generate_trials(_design(design, cues), seed=seed)
    model = PairModel(tuple(c.name for c in cues), tuple(c.validity for c in cues))
    est = HEURISTICS[heuristic](lambda_s=lambda_s, class_prior="equal").fit_tables(
        model.feature_prob(), classes=("left", "right")
    )
    pats = model.patterns()
    rng = np.random.default_rng([seed, 1])
    table: dict[int, np.ndarray] = {}
    for ms in sorted({t.deadline_ms for t in trials}):
        est.set_params(deadline_s=ms / 1000.0)
        proba = est.decide(pats).proba
        lo = np.log(proba[:, 0]) - np.log(proba[:, 1])
        table[ms] = np.where(np.abs(lo) < TIE, 0, np.sign(lo))
    answers = _answer(
        trials, lambda t: table[t.deadline_ms][model.pattern_index(t.left, t.right)], lapse, rng
    )
    return list(trials), answers


def simulate_subset_agent(
    subset: Sequence[bool], design: str | PassiveDesign, lapse: float, *, seed: int, cues: Sequence[Cue]
) -> tuple[list, list[str]]:
    """The trials of `generate_trials` of `design` (as for `simulate_heuristic_agent`) answered by naive
    Bayes on the cue ``subset`` (mask) with a lapse."""
    model = PairModel(tuple(c.name for c in cues), tuple(c.validity for c in cues))
    mask = np.asarray(subset, dtype=bool)
    if mask.shape != (model.n_cues,):
        raise ValueError(f"subset must be a mask of {model.n_cues} cues, got {list(subset)!r}")
    if not 0 <= lapse <= 1:
        raise ValueError(f"lapse must be in [0, 1], got {lapse!r}")
    trials = generate_trials(_design(design, cues), seed=seed)
    weights = mask * model.llr
    rng = np.random.default_rng([seed, 2])

    def side(t) -> int:
        lo = float(weights @ (np.asarray(t.left) - np.asarray(t.right)))
        return 0 if abs(lo) < TIE else (1 if lo > 0 else -1)

    return list(trials), _answer(trials, side, lapse, rng)


@dataclass(frozen=True)
class Recovery:
    """Recovered against true values of one parameter."""

    name: str
    n: int
    pearson_r: float  # NaN when either side is constant
    bias: float  # mean(fitted - true)
    rmse: float


def recovery(name: str, true: Sequence[float], fitted: Sequence[float]) -> Recovery:
    t, f = np.asarray(true, dtype=float), np.asarray(fitted, dtype=float)
    if t.shape != f.shape or t.ndim != 1:
        raise ValueError(f"{name}: true and fitted must be two 1-D sequences of one length")
    r = math.nan if t.size < 2 or np.ptp(t) == 0 or np.ptp(f) == 0 else float(np.corrcoef(t, f)[0, 1])
    return Recovery(name, int(t.size), r, float(np.mean(f - t)), float(np.sqrt(np.mean((f - t) ** 2))))


def confusion(true: Sequence[str], fitted: Sequence[str], rows: Sequence[str], cols: Sequence[str]):
    """Counts (len(rows), len(cols)): generating label × recovered label. A label outside rows / cols
    is a ValueError."""
    out = np.zeros((len(rows), len(cols)), dtype=int)
    ri, ci = {r: i for i, r in enumerate(rows)}, {c: i for i, c in enumerate(cols)}
    for t, f in zip(true, fitted, strict=True):
        if t not in ri or f not in ci:
            raise ValueError(f"label {t!r} or {f!r} is not among {list(rows)!r} / {list(cols)!r}")
        out[ri[t], ci[f]] += 1
    return out
