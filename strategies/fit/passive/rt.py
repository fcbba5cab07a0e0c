"""λ from response times: the passive task's choices and response times fitted together.

Contract: `fit_rt(tables, groups, fits)` takes the `FitTables`, the `TrialGroup`s and their choice-only
`GroupFit`s (`model`, `trials`, `choices`) and returns a frozen `RtFit`; `simulate_rts` draws response times
from the same model for recovery. No file I/O here.

Why: on the default cue table the three heuristics realise two choice rules between them over all λ, so
choices cannot tell λ, nor the heuristics, apart (`choices`' docstring). They differ in how
many features they read (`decide`'s ``n_used``), and that takes time.

The model — assumed here, beyond the paper (the paper fits choices only and says nothing of how long
reading a feature takes):

    RT = t0 + k · n_used(heuristic, γ, trial) + e,   e ~ Normal(0, σ²),

and a trial whose RT would pass its deadline is the logged timeout: a right-censored observation
(P = 1 − Φ((deadline − t0 − k·n_used) / σ)). The choice on an answered trial follows the heuristic with
the lapse ε of the choice-only fit, independently of the noise e. t0 (time not spent reading: seeing,
pressing), k (per feature read) and σ are **one set for all participants of a fit** (population
constants): with t0 and k free per participant, InfoFree — which reads ⌈pγ⌉ features on every trial —
would leave t0 + k·n_used as the only identified quantity and its λ unidentified by construction. Each
participant × level keeps its own heuristic, γ (so λ = −t_T ln γ) and ε.

Fitting: for a given (t0, k, σ), each group's joint profile over the γ grid is its choice profile (ε
maximised) plus the response-time log-likelihood at each γ's n_used; (t0, k, σ) maximise the sum over
groups of each group's best (heuristic, γ) (Nelder–Mead from a few starts, the sufficient statistics of
each distinct n_used vector precomputed, so an evaluation costs microseconds per group). The profile is
piecewise constant in γ, as the choice-only one: the identified interval is its maximal plateau, the
estimate its middle grid point, and a profile flat over the whole grid is "not identified". Answered
trials without a logged response time count in the choice part only; interrupted trials in neither.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize
from scipy.special import log_ndtr

from strategies.fit.passive.choices import GroupFit
from strategies.fit.passive.model import HEURISTICS, FitTables
from strategies.fit.passive.profile import (
    LR_95,
    lambda_of,
    lambda_range,
    log_mean_exp,
    not_identified,
    plateau,
    winner,
)
from strategies.fit.passive.trials import TrialGroup

__all__ = [
    "RtFit",
    "RtGroupFit",
    "RtHeuristicFit",
    "RtLevelFit",
    "RtParams",
    "RtTable",
    "fit_rt",
    "rt_loglik",
    "rt_table",
    "simulate_rts",
]

_LOG_2PI = math.log(2 * math.pi)


@dataclass(frozen=True)
class RtParams:
    """The response-time model's population constants [ms]."""

    t0_ms: float
    ms_per_feature: float
    sd_ms: float

    def __post_init__(self) -> None:
        if not (self.t0_ms >= 0 and self.ms_per_feature >= 0 and self.sd_ms > 0):
            raise ValueError(f"response-time parameters must be t0 >= 0, k >= 0, sd > 0, got {self!r}")


@dataclass(frozen=True)
class RtHeuristicFit:
    name: str
    gamma: float
    lambda_s: float
    gamma_interval: tuple[float, float]
    lambda_interval_s: tuple[float, float | None]
    lambda_ci95_s: tuple[float, float | None]
    loglik: float  # joint: choices + response times, at the estimate
    loglik_choice: float
    loglik_rt: float
    features_used_mean: float
    not_identified: Mapping[str, str]
    log_evidence: float  # ln of the joint likelihood averaged over the γ grid (uniform prior on γ)
    profile: np.ndarray = field(repr=False)  # joint ln L per γ grid point


@dataclass(frozen=True)
class RtGroupFit:
    participant: str
    level: str
    deadline_ms: float
    n_rt: int  # answered trials with a response time
    n_censored: int  # timed-out trials (response time beyond the deadline)
    heuristics: tuple[RtHeuristicFit, ...]
    best_heuristic: str  # by joint likelihood ("A = B" when tied)
    best_heuristic_evidence: str  # by `RtHeuristicFit.log_evidence`: breaks ties towards the heuristic
    # that predicts the data over more of its γ range (depends on that prior)


@dataclass(frozen=True)
class RtLevelFit:
    level: str
    deadline_ms: float
    participants: tuple[str, ...]
    heuristics: tuple[RtHeuristicFit, ...]  # λ shared by the level: joint profiles summed
    best_heuristic: str


@dataclass(frozen=True)
class RtFit:
    params: RtParams
    loglik: float  # Σ over groups of each group's best joint ln L
    groups: tuple[RtGroupFit, ...]
    levels: tuple[RtLevelFit, ...]
    n_rt: int
    n_censored: int


@dataclass(frozen=True)
class RtTable:
    """One group × heuristic: the distinct n_used vectors over the γ grid, as sufficient statistics."""

    index: np.ndarray  # (γ,) -> row
    stats: np.ndarray  # (rows, 5): Σx, Σx², Σy, Σxy, Σy² over answered trials with a response time
    n: int
    censored: np.ndarray  # (rows, n_cues + 1): timed-out trials by n_used


def rt_table(tables: FitTables, group: TrialGroup, name: str) -> RtTable:
    used = tables.heuristic[name][1]
    rts = group.rts_ms if group.rts_ms is not None else np.full(group.n_answered, math.nan)
    has = np.isfinite(rts)
    pats = group.patterns[has]
    y = rts[has]
    cens = group.censored_patterns if group.censored_patterns is not None else np.zeros(0, np.intp)
    joint = np.concatenate([used[:, pats], used[:, cens]], axis=1)
    rows, index = np.unique(joint, axis=0, return_inverse=True)
    x = rows[:, : len(pats)].astype(float)
    xc = rows[:, len(pats) :]
    stats = np.stack(
        [x.sum(1), (x**2).sum(1), np.full(len(rows), y.sum()), x @ y, np.full(len(rows), y @ y)], 1
    )
    counts = np.zeros((len(rows), tables.model.n_cues + 1))
    for r in range(len(rows)):
        counts[r] = np.bincount(xc[r], minlength=tables.model.n_cues + 1)
    return RtTable(np.asarray(index).reshape(-1), stats, int(has.sum()), counts)


def rt_loglik(t: RtTable, theta: RtParams, deadline_ms: float) -> np.ndarray:
    """(rows,): the response-time log-likelihood of each distinct n_used vector."""
    t0, k, sd = theta.t0_ms, theta.ms_per_feature, theta.sd_ms
    sx, sxx, sy, sxy, syy = t.stats.T
    sse = syy + t.n * t0**2 + k**2 * sxx - 2 * t0 * sy - 2 * k * sxy + 2 * t0 * k * sx
    ll = -0.5 * t.n * (_LOG_2PI + 2 * math.log(sd)) - sse / (2 * sd**2)
    xs = np.arange(t.censored.shape[1])
    surv = log_ndtr((t0 + k * xs - deadline_ms) / sd)  # log P(RT > deadline | n_used = x)
    return ll + t.censored @ surv


def _theta(v: np.ndarray) -> RtParams:
    return RtParams(
        max(0.0, float(v[0])), math.exp(max(-10.0, min(10.0, v[1]))), math.exp(max(-5, min(10, v[2])))
    )


def fit_rt(
    tables: FitTables,
    groups: Sequence[TrialGroup],
    fits: Sequence[GroupFit],
    *,
    params: RtParams | None = None,
) -> RtFit | None:
    """The joint fit (module docstring); (t0, k, σ) held at `params` when given. None when no group has
    a deadline and a response time or a timeout to fit."""
    by_key = {(g.participant, g.deadline_ms): g for g in groups}
    work = []
    for f in fits:
        g = by_key[(f.participant, f.deadline_ms)]
        if not f.heuristics or g.deadline_ms is None:
            continue
        t = [rt_table(tables, g, h.name) for h in f.heuristics]
        if t[0].n + t[0].censored.sum() == 0:
            continue
        work.append((f, g, t, np.array([h.profile for h in f.heuristics])))
    if not work:
        return None

    def joint(theta: RtParams, f, g, t, choice) -> np.ndarray:
        """(heuristics, γ): joint ln L of one group."""
        return np.array([choice[i] + rt_loglik(ti, theta, g.deadline_ms)[ti.index] for i, ti in enumerate(t)])

    def objective(v: np.ndarray) -> float:
        theta = _theta(v)
        return -sum(float(joint(theta, *w).max()) for w in work)

    if params is None:
        ys = np.concatenate([g.rts_ms[np.isfinite(g.rts_ms)] for _, g, _, _ in work if g.rts_ms is not None])
        mean = float(ys.mean()) if ys.size else 300.0
        sd = float(ys.std()) if ys.size > 1 else 50.0
        best = None
        for k in (20.0, 60.0, 150.0):
            start = np.array([max(0.0, mean - 2 * k), math.log(k), math.log(max(5.0, sd / 2))])
            res = minimize(objective, start, method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-3})
            if best is None or res.fun < best.fun:
                best = res
        theta = _theta(best.x)
    else:
        theta = params
    out_groups = []
    total = 0.0
    for f, g, t, choice in work:
        prof = joint(theta, f, g, t, choice)
        total += float(prof.max())
        hs = tuple(
            _heuristic(tables, h.name, prof[i], choice[i], g, f.patterns) for i, h in enumerate(f.heuristics)
        )
        out_groups.append(
            RtGroupFit(
                f.participant,
                f.level,
                float(g.deadline_ms),
                t[0].n,
                0 if g.censored_patterns is None else len(g.censored_patterns),  # not Σ over t's rows
                hs,
                winner([h.name for h in hs], [h.loglik for h in hs]),
                winner([h.name for h in hs], [h.log_evidence for h in hs]),
            )
        )
    levels = []
    for level, ms in sorted({(r.level, r.deadline_ms) for r in out_groups}, key=lambda lm: -lm[1]):
        members = [i for i, r in enumerate(out_groups) if r.deadline_ms == ms]
        hs = []
        for i, name in enumerate(HEURISTICS):
            prof = np.sum([out_groups[m].heuristics[i].profile for m in members], axis=0)
            choice = np.sum([work[m][3][i] for m in members], axis=0)
            pats = np.concatenate([work[m][0].patterns for m in members])
            hs.append(_heuristic(tables, name, prof, choice, work[members[0]][1], pats))
        levels.append(
            RtLevelFit(
                level,
                ms,
                tuple(out_groups[m].participant for m in members),
                tuple(hs),
                winner([h.name for h in hs], [h.loglik for h in hs]),
            )
        )
    return RtFit(
        theta,
        total,
        tuple(out_groups),
        tuple(levels),
        sum(r.n_rt for r in out_groups),
        sum(r.n_censored for r in out_groups),
    )


def _heuristic(tables: FitTables, name: str, prof, choice, group: TrialGroup, patterns) -> RtHeuristicFit:
    gammas = tables.gammas
    t_s = group.deadline_ms / 1000.0
    best = np.flatnonzero(prof >= prof.max() - 1e-9)
    g = int(best[len(best) // 2])
    flat_top = plateau(prof, gammas, 1e-9)
    used = tables.heuristic[name][1][g]
    return RtHeuristicFit(
        name=name,
        gamma=float(gammas[g]),
        lambda_s=lambda_of(gammas[g], t_s),
        gamma_interval=flat_top,
        lambda_interval_s=lambda_range(*flat_top, gammas, t_s),
        lambda_ci95_s=lambda_range(*plateau(prof, gammas, LR_95), gammas, t_s),
        loglik=float(prof[g]),
        loglik_choice=float(choice[g]),
        loglik_rt=float(prof[g] - choice[g]),
        features_used_mean=float(used[patterns].mean()) if len(patterns) else math.nan,
        not_identified=not_identified(prof, gammas, t_s),
        log_evidence=log_mean_exp(prof),
        profile=prof,
    )


def simulate_rts(
    n_used: np.ndarray, params: RtParams, rng: np.random.Generator, min_ms: float = 1.0
) -> np.ndarray:
    """Response times [ms] for trials on which `n_used` features are read: t0 + k·n_used + Normal(0, σ²),
    floored at `min_ms` (the log keeps times >= 0; at the defaults the floor is > 5 σ away)."""
    n = np.asarray(n_used, dtype=float)
    rt = params.t0_ms + params.ms_per_feature * n + rng.normal(0.0, params.sd_ms, size=n.shape)
    return np.maximum(rt, min_ms)
