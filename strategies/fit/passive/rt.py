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
pressing), k (per feature read) and σ are **shared by all participants of a deadline** (population
constants; across deadlines, below): with t0 and k free per participant, InfoFree — which reads ⌈pγ⌉
features on every trial — would leave t0 + k·n_used as the only identified quantity and its λ
unidentified by construction. Each participant × level keeps its own heuristic, γ (so λ = −t_T ln γ)
and ε.

Across deadlines, three forms of those constants, fitted each and chosen by AIC (2·parameters − 2 ln L;
`form` forces one): `shared`, one (t0, k, σ) for every deadline; `scaled`, one set at the longest deadline
T_ref and each deadline's that set times T / T_ref (people who answer faster under a shorter deadline, in
proportion); `per_deadline`, a set per deadline (3 parameters each). With the pooled form forced on data
whose times scale with the deadline, λ came out uncorrelated with the truth (r −0.11 on 45 synthetic
participants): the form is a modelling choice the output states, with its AIC beside the others'.

Goodness of fit, per deadline: the answered response times against the model's distribution of them (a
mixture over those trials of Normal(t0 + k·n_used, σ²) cut at the deadline, n_used at each participant's
best heuristic and γ): the Kolmogorov–Smirnov distance D and the deciles observed and predicted; D above
the 1 % critical value (1.628 / √n) flags a poor fit. The parameters come from the same data, so the test
is conservative (a poor fit flagged is poor; a fit passed is not proven good).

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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize
from scipy.special import log_ndtr, ndtr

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
    "RT_FORMS",
    "RtFit",
    "RtForm",
    "RtGoodness",
    "RtGroupFit",
    "RtHeuristicFit",
    "RtLevelFit",
    "RtParams",
    "RtTable",
    "fit_rt",
    "rt_loglik",
    "rt_table",
    "simulate_rts",
    "simulate_rts_scaled",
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


RT_FORMS = ("shared", "scaled", "per_deadline")  # how t0, k, σ go across deadlines (module docstring)
KS_CRITICAL_01 = 1.628  # the Kolmogorov–Smirnov 1 % critical value times √n (large n)
DECILES = tuple(round(0.1 * i, 1) for i in range(1, 10))


@dataclass(frozen=True)
class RtForm:
    """One form's fit: its ln L (choices and response times), parameters and AIC."""

    form: str
    loglik: float
    n_params: int
    aic: float
    params_by_deadline: tuple[tuple[float, RtParams], ...]  # longest deadline first


@dataclass(frozen=True)
class RtGoodness:
    """A deadline's answered response times against the fitted model's distribution of them."""

    deadline_ms: float
    n: int
    ks_d: float
    ks_critical: float  # 1 % (KS_CRITICAL_01 / √n)
    poor: bool  # D above the critical value
    quantiles: tuple[tuple[float, float, float], ...]  # (q, observed ms, predicted ms) per decile


@dataclass(frozen=True)
class RtFit:
    form: str  # the form chosen (by AIC unless forced)
    forms: tuple[RtForm, ...]  # every form fitted, for the comparison
    params_by_deadline: tuple[tuple[float, RtParams], ...]  # the chosen form's, longest deadline first
    loglik: float  # Σ over groups of each group's best joint ln L
    groups: tuple[RtGroupFit, ...]
    levels: tuple[RtLevelFit, ...]
    n_rt: int
    n_censored: int
    goodness: tuple[RtGoodness, ...] = ()

    def params_at(self, deadline_ms: float) -> RtParams:
        return dict(self.params_by_deadline)[deadline_ms]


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
    form: str | None = None,
) -> RtFit | None:
    """The joint fit (module docstring): every form, the one of least AIC kept unless `form` names one;
    (t0, k, σ) held at `params` when given (every deadline: the `shared` form). None when no group has
    a deadline and a response time or a timeout to fit."""
    if form is not None and form not in RT_FORMS:
        raise ValueError(f"response-time form must be one of {RT_FORMS}, got {form!r}")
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
    deadlines = sorted({float(w[1].deadline_ms) for w in work}, reverse=True)
    if params is not None:
        candidates = [_form_of("shared", [(d, params) for d in deadlines], work, n_params=0)]
    else:
        names = [
            name
            for name in (RT_FORMS if len(deadlines) > 1 else ("shared",))  # one deadline: they coincide
            if form is None or name == form or len(deadlines) == 1
        ]
        # each deadline's own constants first: where the pooled forms start too (scaled, to the longest
        # deadline's scale), so that a pooled form is never left short of its optimum by a stalled start
        own = _fit_form("per_deadline", work, deadlines) if len(deadlines) > 1 else None
        starts = [] if own is None else [p for _, p in own.params_by_deadline]
        scaled_starts = (
            [] if own is None else [_scaled(p, deadlines[0] / d) for d, p in own.params_by_deadline]
        )
        candidates = [
            own
            if name == "per_deadline"
            else _fit_form(name, work, deadlines, scaled_starts if name == "scaled" else starts)
            for name in names
        ]
    chosen = min(candidates, key=lambda c: c.aic)
    theta_at = dict(chosen.params_by_deadline)
    out_groups = []
    total = 0.0
    for f, g, t, choice in work:
        prof = _joint(theta_at[float(g.deadline_ms)], g, t, choice)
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
        chosen.form,
        tuple(candidates),
        chosen.params_by_deadline,
        total,
        tuple(out_groups),
        tuple(levels),
        sum(r.n_rt for r in out_groups),
        sum(r.n_censored for r in out_groups),
        tuple(
            _goodness(
                tables,
                theta_at[d],
                [(w, r) for w, r in zip(work, out_groups, strict=True) if r.deadline_ms == d],
            )
            for d in deadlines
        ),
    )


def _joint(theta: RtParams, g: TrialGroup, t: Sequence[RtTable], choice: np.ndarray) -> np.ndarray:
    """(heuristics, γ): joint ln L of one group."""
    return np.array([choice[i] + rt_loglik(ti, theta, g.deadline_ms)[ti.index] for i, ti in enumerate(t)])


def _scaled(theta: RtParams, factor: float) -> RtParams:
    return RtParams(theta.t0_ms * factor, theta.ms_per_feature * factor, theta.sd_ms * factor)


def _maximise(
    work, theta_of: Callable[[RtParams, float], RtParams], starts: Sequence[RtParams] = ()
) -> RtParams:
    """(t0, k, σ) maximising Σ over `work` of each group's best joint ln L, a group's own parameters being
    `theta_of(θ, its deadline)` (Nelder–Mead from a few starts, and from `starts`: the objective is a max
    over a γ grid, piecewise smooth, where one start can stall)."""

    def objective(v: np.ndarray) -> float:
        theta = _theta(v)
        return -sum(
            float(_joint(theta_of(theta, float(g.deadline_ms)), g, t, c).max()) for _, g, t, c in work
        )

    ys = [g.rts_ms[np.isfinite(g.rts_ms)] for _, g, _, _ in work if g.rts_ms is not None]
    y = np.concatenate(ys) if ys else np.zeros(0)
    mean = float(y.mean()) if y.size else 300.0
    sd = float(y.std()) if y.size > 1 else 50.0
    best = None
    initial = [
        np.array([max(0.0, mean - 2 * k), math.log(k), math.log(max(5.0, sd / 2))])
        for k in (20.0, 60.0, 150.0)
    ]
    initial += [np.array([p.t0_ms, math.log(max(p.ms_per_feature, 1e-4)), math.log(p.sd_ms)]) for p in starts]
    for start in initial:
        res = minimize(objective, start, method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-3})
        if best is None or res.fun < best.fun:
            best = res
    return _theta(best.x)


def _fit_form(name: str, work, deadlines: Sequence[float], starts: Sequence[RtParams] = ()) -> RtForm:
    """One form's fit; `starts`: more starting points (each deadline's own fit, for the pooled forms)."""
    if name == "shared":
        theta = _maximise(work, lambda th, _d: th, starts)
        return _form_of(name, [(d, theta) for d in deadlines], work, n_params=3)
    if name == "scaled":
        ref = deadlines[0]
        theta = _maximise(work, lambda th, d: _scaled(th, d / ref), starts)
        return _form_of(name, [(d, _scaled(theta, d / ref)) for d in deadlines], work, n_params=3)
    per = []
    for d in deadlines:
        mine = [w for w in work if float(w[1].deadline_ms) == d]
        per.append((d, _maximise(mine, lambda th, _d: th)))
    return _form_of(name, per, work, n_params=3 * len(deadlines))


def _form_of(name: str, params: Sequence[tuple[float, RtParams]], work, *, n_params: int) -> RtForm:
    theta_at = dict(params)
    loglik = sum(float(_joint(theta_at[float(g.deadline_ms)], g, t, c).max()) for _, g, t, c in work)
    return RtForm(name, loglik, n_params, 2 * n_params - 2 * loglik, tuple(params))


def _goodness(tables: FitTables, theta: RtParams, members) -> RtGoodness:
    """A deadline's answered response times against the model's distribution of them (module docstring)."""
    ys, mus = [], []
    deadline = math.nan
    for (_, g, _, _), r in members:
        deadline = float(g.deadline_ms)
        if g.rts_ms is None:
            continue
        has = np.isfinite(g.rts_ms)
        name = _winner_name(r)
        h = next(x for x in r.heuristics if x.name == name)
        gi = int(np.argmin(np.abs(tables.gammas - h.gamma)))
        used = tables.heuristic[name][1][gi][g.patterns[has]]
        ys.append(g.rts_ms[has])
        mus.append(theta.t0_ms + theta.ms_per_feature * used)
    y = np.sort(np.concatenate(ys)) if ys else np.zeros(0)
    n = int(y.size)
    if n == 0:
        return RtGoodness(deadline, 0, math.nan, math.nan, False, ())
    # n_used takes a few values: the mixture over trials is one over those, weighted by their counts
    mu, counts = np.unique(np.concatenate(mus), return_counts=True)
    weights = counts / counts.sum()
    sd = theta.sd_ms
    cut = ndtr((deadline - mu) / sd)  # P(answered in time) at each

    def cdf(x: np.ndarray) -> np.ndarray:  # the mixture of the trials' answered-time distributions
        z = (np.asarray(x, dtype=float)[:, None] - mu[None, :]) / sd
        return (np.minimum(ndtr(z), cut) / np.maximum(cut, 1e-300)) @ weights

    f_at = cdf(y)
    i = np.arange(1, n + 1)
    d = float(max(np.max(i / n - f_at), np.max(f_at - (i - 1) / n)))
    grid = np.linspace(min(y[0], float(mu.min() - 4 * sd)), deadline, 2001)
    f_grid = cdf(grid)
    quantiles = tuple((q, float(np.quantile(y, q)), float(np.interp(q, f_grid, grid))) for q in DECILES)
    critical = KS_CRITICAL_01 / math.sqrt(n)
    return RtGoodness(deadline, n, d, critical, d > critical, quantiles)


def _winner_name(r: RtGroupFit) -> str:
    """The group's best heuristic (the first of a tie)."""
    return r.best_heuristic.split(" = ")[0]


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


def simulate_rts_scaled(
    n_used: np.ndarray,
    params: RtParams,
    deadline_ms: np.ndarray,
    rng: np.random.Generator,
    *,
    ref_ms: float = 2000.0,
) -> np.ndarray:
    """Response times [ms] not of the fit's form (for recovery against a model it does not assume): in
    proportion to the trial's deadline, (t0 + k·n_used)·T/ref_ms, times lognormal noise of log-sd
    σ/(t0 + k) (so about σ at one feature read, at the reference deadline), its mean 1."""
    n = np.asarray(n_used, dtype=float)
    scale = np.asarray(deadline_ms, dtype=float) / ref_ms
    s = params.sd_ms / max(params.t0_ms + params.ms_per_feature, 1e-9)
    noise = np.exp(rng.normal(-0.5 * s**2, s, size=n.shape))
    return (params.t0_ms + params.ms_per_feature * n) * scale * noise
