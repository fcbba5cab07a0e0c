"""The choice-only fits of one cue table: (a) the decision-model enumeration over cue subsets and (b) λ
of ProbGain, LogOdds and InfoFree by profile likelihood, per participant × level (`fit_group`) and
pooled per level (`fit_levels`).

(a) Decision-model enumeration: for each of the 2^n cue subsets S, naive Bayes on S (the sign of
Σ_{l∈S} d_l logit(w_l)) with its own ε. Models are compared by BIC = -2 ln L + k ln N (k = 1 for ε, 0 for
the empty subset, whose choices are all ties; N = answered trials) and posterior model probabilities
∝ exp(-BIC / 2) under a uniform prior over the 2^n subsets. BIC rather than cross-validated likelihood:
ε's maximum likelihood is closed form, all non-empty subsets have the same single parameter (so BIC ranks
them by likelihood and only charges the empty model less), BIC approximates the marginal likelihood and so
gives the posterior model probabilities asked for, and cross-validating a deterministic rule on ~240 trials
mostly measures fold noise. Each subset's information value is I(Y; d_S) in bits under the same table.

(b) λ of ProbGain, LogOdds, InfoFree: λ enters only through γ = exp(-λ / t_T), so λ is fitted on a grid of
γ (`GAMMA_GRID`, 1 down to 0.01) and reported as λ = -t_T ln γ, with t_T the level's deadline. The
heuristics' outputs are step functions of γ, so the profile likelihood (ε maximised at each γ) is piecewise
constant: the "identified interval" is the range of grid γ that attain the maximum (λ is identified only up
to it), the point estimate is the middle grid point of that set, and a 95 % profile-likelihood interval
(ln L >= max - 1.92) is reported beside it. Per level, the groups' profiles are summed (one λ for the
level, each participant keeping his own ε). Heuristics are ranked by likelihood; all have k = 2 (γ, ε),
so BIC ranks them alike and is comparable with the subsets' BIC. Because every heuristic realises only a
few choice rules over all γ (`FitTables.n_choice_rules`) and those rules are shared (at small γ all three
use one feature), maximum likelihood often ties; the second ranking, by evidence (the likelihood averaged
over the γ grid, i.e. a uniform prior on γ), breaks such ties in favour of the heuristic that produces the
observed rule over more of its parameter range. BIC's regularity assumptions fail on a step-function
likelihood; the evidence does not need them, but it depends on the prior (uniform in γ on the grid).

"Features used": a heuristic's is `decide`'s n_used per trial at the fitted γ (mean per group); a
participant's is |S| of the subset with the highest posterior probability for that participant × level
(one number per participant: what the participant's choices identify). Per level both are summarised as
mean ± s.d. over participants.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from strategies.fit.passive.model import HEURISTICS, FitTables
from strategies.fit.passive.profile import (
    LR_95,
    lambda_of,
    lambda_range,
    log_mean_exp,
    not_identified,
    plateau,
    rule_fit,
    winner,
)
from strategies.fit.passive.trials import TrialGroup


@dataclass(frozen=True)
class SubsetFit:
    """Naive Bayes on one cue subset, with its lapse rate."""

    cues: tuple[str, ...]
    n_features: int
    info_bits: float
    lapse: float
    loglik: float
    n_params: int
    bic: float
    posterior: float


@dataclass(frozen=True)
class HeuristicFit:
    """One heuristic's profile-likelihood fit of γ (and so λ) with a lapse rate."""

    name: str
    gamma: float
    lambda_s: float | None  # None without a deadline
    gamma_interval: tuple[float, float]  # the maximum-likelihood plateau on the grid (lo, hi)
    lambda_interval_s: tuple[float, float | None] | None  # hi None: unbounded above (γ -> 0)
    lambda_ci95_s: tuple[float, float | None] | None
    lapse: float
    loglik: float
    bic: float
    features_used_mean: float  # at the point estimate, mean over the group's answered trials
    features_used_sd: float
    features_used_interval: tuple[float, float]  # min, max of that mean over the plateau
    log_evidence: float  # ln of the mean likelihood over the γ grid (uniform prior on γ, ε profiled)
    profile: np.ndarray = field(repr=False)  # ln L per GAMMA_GRID point (ε profiled)
    not_identified: Mapping[str, str] = field(default_factory=dict)  # parameter -> why the data cannot


@dataclass(frozen=True)
class GroupFit:
    participant: str
    level: str
    deadline_ms: float | None
    n_trials: int
    n_answered: int
    n_timed_out: int
    n_interrupted: int
    subsets: tuple[SubsetFit, ...]  # in `PairModel.subsets` order
    best_subset: int  # index into subsets (highest posterior)
    heuristics: tuple[HeuristicFit, ...]  # empty without a deadline
    best_heuristic: str  # by maximum likelihood: name, "A = B" when tied, "" without heuristics
    best_heuristic_evidence: str  # by `HeuristicFit.log_evidence` (ties only where profiles coincide)
    patterns: np.ndarray = field(repr=False)  # pattern index of each answered trial
    n_duplicates: int = 0

    @property
    def features_used(self) -> int:
        """The participant's features used: |S| of the most probable subset."""
        return self.subsets[self.best_subset].n_features


def _fit_heuristic(name, sides, used, left, right, gammas, t_s, n) -> HeuristicFit:
    """One heuristic's profile over the γ grid (ε at its maximum at each γ) and what it identifies."""
    eps, ll, ties = rule_fit(sides, left, right)
    best = np.flatnonzero(ll >= ll.max() - 1e-9)
    g = int(best[len(best) // 2])
    weights = left + right
    fu = used[g].astype(float)
    mean = float(fu @ weights / n)
    sd = float(math.sqrt(max(0.0, (fu**2) @ weights / n - mean**2)))
    flat_top = plateau(ll, gammas, 1e-9)
    on_plateau = used[best].astype(float) @ weights / n
    ci = plateau(ll, gammas, LR_95)
    timed = t_s is not None
    return HeuristicFit(
        name=name,
        gamma=float(gammas[g]),
        lambda_s=lambda_of(gammas[g], t_s) if timed else None,
        gamma_interval=flat_top,
        lambda_interval_s=lambda_range(*flat_top, gammas, t_s) if timed else None,
        lambda_ci95_s=lambda_range(*ci, gammas, t_s) if timed else None,
        lapse=float(eps[g]),
        loglik=float(ll[g]),
        bic=float(-2 * ll[g] + 2 * math.log(n)),
        features_used_mean=mean,
        features_used_sd=sd,
        features_used_interval=(float(on_plateau.min()), float(on_plateau.max())),
        log_evidence=log_mean_exp(ll),
        profile=ll,
        not_identified=not_identified(ll, gammas, t_s if timed else None, float(ties[g]), n),
    )


def fit_group(tables: FitTables, group: TrialGroup) -> GroupFit:
    """Fit (a) and (b) to one group; `tables` = `FitTables.of(model)`. A group without answered trials is a
    ValueError (callers skip it)."""
    n = group.n_answered
    if n == 0:
        raise ValueError(f"participant {group.participant!r} at {group.level}: no answered trials")
    model = tables.model
    left, right = group.counts(3**model.n_cues)
    eps, ll, _ = rule_fit(tables.subset_signs, left, right)
    n_params = np.where(tables.subsets.any(axis=1), 1, 0)
    bic = -2 * ll + n_params * math.log(n)
    post = np.exp(-(bic - bic.min()) / 2)
    post /= post.sum()
    subsets = tuple(
        SubsetFit(
            cues=tuple(nm for nm, b in zip(model.names, mask, strict=True) if b),
            n_features=int(mask.sum()),
            info_bits=float(tables.info_bits[i]),
            lapse=float(eps[i]),
            loglik=float(ll[i]),
            n_params=int(n_params[i]),
            bic=float(bic[i]),
            posterior=float(post[i]),
        )
        for i, mask in enumerate(tables.subsets)
    )
    heuristics: tuple[HeuristicFit, ...] = ()
    if group.deadline_ms is not None and group.deadline_ms > 0:
        t_s = group.deadline_ms / 1000.0
        heuristics = tuple(
            _fit_heuristic(name, *tables.heuristic[name], left, right, tables.gammas, t_s, n)
            for name in HEURISTICS
        )
    return GroupFit(
        participant=group.participant,
        level=group.level,
        deadline_ms=group.deadline_ms,
        n_trials=group.n_trials,
        n_answered=n,
        n_timed_out=group.n_timed_out,
        n_interrupted=group.n_interrupted,
        subsets=subsets,
        best_subset=int(np.argmax(post)),
        heuristics=heuristics,
        best_heuristic=winner([h.name for h in heuristics], [h.loglik for h in heuristics])
        if heuristics
        else "",
        best_heuristic_evidence=winner([h.name for h in heuristics], [h.log_evidence for h in heuristics])
        if heuristics
        else "",
        patterns=group.patterns,
        n_duplicates=group.n_duplicates,
    )


@dataclass(frozen=True)
class LevelHeuristic:
    """One heuristic at one level: λ shared by the level's participants (profiles summed)."""

    name: str
    gamma: float
    lambda_s: float | None
    lambda_interval_s: tuple[float, float | None] | None
    lambda_ci95_s: tuple[float, float | None] | None
    loglik: float
    bic: float  # -2 ln L + (1 + n_participants) ln N: one γ and one ε per participant
    features_used_mean: float  # at the level's γ: mean over participants of each one's trial mean
    features_used_sd: float  # s.d. over participants
    features_used_interval: tuple[float, float]  # range of that mean over the level's plateau
    n_best: float  # participants this heuristic fits best (a tie shares the participant)
    log_evidence: float  # Σ over participants of their log evidence
    not_identified: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class LevelFit:
    level: str
    deadline_ms: float | None
    participants: tuple[str, ...]
    n_answered: int
    participant_features_mean: float
    participant_features_sd: float
    best_subset_counts: Mapping[str, int]  # subset ("colour+shape") -> participants whose best it is
    pooled_subsets: tuple[SubsetFit, ...]  # one subset for the whole level (logliks summed, ε each)
    pooled_best_subset: int  # index into pooled_subsets (highest posterior)
    heuristics: tuple[LevelHeuristic, ...]
    best_heuristic: str  # by likelihood (λ shared by the level)
    best_heuristic_evidence: str  # by summed log evidence


def _sd(values: Sequence[float]) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else 0.0


def _pool_subsets(fs: Sequence[GroupFit], n: int) -> tuple[SubsetFit, ...]:
    """The level's participants all on one subset, each with his own ε: ln L summed, k = one ε per
    participant (0 for the empty subset), BIC on the level's N answered trials; `lapse` is the mean ε."""
    ll = np.sum([[s.loglik for s in f.subsets] for f in fs], axis=0)
    k = np.sum([[s.n_params for s in f.subsets] for f in fs], axis=0)
    bic = -2 * ll + k * math.log(n)
    post = np.exp(-(bic - bic.min()) / 2)
    post /= post.sum()
    return tuple(
        SubsetFit(
            cues=s.cues,
            n_features=s.n_features,
            info_bits=s.info_bits,
            lapse=float(np.mean([f.subsets[i].lapse for f in fs])),
            loglik=float(ll[i]),
            n_params=int(k[i]),
            bic=float(bic[i]),
            posterior=float(post[i]),
        )
        for i, s in enumerate(fs[0].subsets)
    )


def fit_levels(tables: FitTables, fits: Sequence[GroupFit]) -> tuple[LevelFit, ...]:
    """Pool the group fits of each level (ordered by deadline, longest first)."""
    by_level: dict[tuple[str, float | None], list[GroupFit]] = {}
    for f in fits:
        by_level.setdefault((f.level, f.deadline_ms), []).append(f)
    out = []
    for (level, ms), fs in sorted(by_level.items(), key=lambda kv: -(kv[0][1] or math.inf)):
        n = sum(f.n_answered for f in fs)
        heur = []
        for i, name in enumerate(HEURISTICS):
            if not all(f.heuristics for f in fs):
                break
            profile = np.sum([f.heuristics[i].profile for f in fs], axis=0)
            best = np.flatnonzero(profile >= profile.max() - 1e-9)
            g = int(best[len(best) // 2])
            t_s = ms / 1000.0
            gammas = tables.gammas
            wins = [f.best_heuristic.split(" = ") for f in fs]
            # features used at the level's γ: each participant's mean over his trials, per grid point
            used = tables.heuristic[name][1]
            per = np.array([used[:, f.patterns].mean(axis=1) for f in fs])  # (participants, grid)
            on_plateau = per[:, best].mean(axis=0)
            heur.append(
                LevelHeuristic(
                    name=name,
                    gamma=float(gammas[g]),
                    lambda_s=lambda_of(gammas[g], t_s),
                    lambda_interval_s=lambda_range(*plateau(profile, gammas, 1e-9), gammas, t_s),
                    lambda_ci95_s=lambda_range(*plateau(profile, gammas, LR_95), gammas, t_s),
                    loglik=float(profile[g]),
                    bic=float(-2 * profile[g] + (1 + len(fs)) * math.log(n)),
                    features_used_mean=float(per[:, g].mean()),
                    features_used_sd=_sd(per[:, g]),
                    features_used_interval=(float(on_plateau.min()), float(on_plateau.max())),
                    n_best=float(sum(1 / len(w) for w in wins if name in w)),
                    log_evidence=float(sum(f.heuristics[i].log_evidence for f in fs)),
                    not_identified=not_identified(profile, gammas, t_s),
                )
            )
        pooled = _pool_subsets(fs, n)
        counts: dict[str, int] = {}
        for f in fs:
            key = "+".join(f.subsets[f.best_subset].cues) or "(none)"
            counts[key] = counts.get(key, 0) + 1
        out.append(
            LevelFit(
                level=level,
                deadline_ms=ms,
                participants=tuple(f.participant for f in fs),
                n_answered=n,
                participant_features_mean=float(np.mean([f.features_used for f in fs])),
                participant_features_sd=_sd([f.features_used for f in fs]),
                best_subset_counts=dict(sorted(counts.items(), key=lambda kv: -kv[1])),
                pooled_subsets=pooled,
                pooled_best_subset=int(np.argmax([s.posterior for s in pooled])),
                heuristics=tuple(heur),
                best_heuristic=winner([h.name for h in heur], [h.loglik for h in heur]) if heur else "",
                best_heuristic_evidence=winner([h.name for h in heur], [h.log_evidence for h in heur])
                if heur
                else "",
            )
        )
    return tuple(out)
