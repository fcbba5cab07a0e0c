"""The likelihood of a deterministic choice rule with a lapse rate, and what its profile over the γ grid
identifies: the plateau of the maximum, λ from γ, the 95 % interval, the evidence, ties between rules.

Every model is a deterministic choice rule with a lapse rate ε: with probability ε the participant answers
at random, so P(the rule's side) = 1 - ε/2; on a tie (the rule's evidence is exactly 0) both sides have
probability 1/2. With k agreeing and m disagreeing non-tie trials, the maximum-likelihood ε is
min(1, 2m / (k + m)) in closed form. λ enters the heuristics only through γ = exp(-λ / t_T), so a profile
is a log-likelihood per point of the γ grid, piecewise constant (the rules are step functions of γ).
The choice-only fit (`choices`) and the joint fit with response times (`rt`) read their profiles alike.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

LR_95 = 1.920729410347062  # χ²₁(0.95) / 2: the profile-likelihood interval's drop


def lapse_fit(agree, disagree, ties) -> tuple[np.ndarray, np.ndarray]:
    """Maximum-likelihood lapse rate ε and the log-likelihood, per entry: P(agree) = 1 - ε/2,
    P(disagree) = ε/2, P(a tie's answer) = 1/2. ε = min(1, 2 m / (k + m)); 0 when there is no non-tie
    trial (ε then does not matter)."""
    k, m, t = (np.asarray(a, dtype=float) for a in (agree, disagree, ties))
    with np.errstate(divide="ignore", invalid="ignore"):
        eps = np.where(k + m > 0, np.minimum(1.0, 2 * m / (k + m)), 0.0)
        half = eps / 2
        ll = (
            t * math.log(0.5)
            + np.where(k > 0, k * np.log1p(-half), 0.0)
            + np.where(m > 0, m * np.log(np.where(half > 0, half, 1.0)), 0.0)
        )
    return eps, ll


def rule_fit(sides: np.ndarray, left: np.ndarray, right: np.ndarray):
    """(ε, ln L, ties) of rules ``sides`` (R, P) given answer counts per pattern."""
    pos, neg, tie = (sides > 0).astype(float), (sides < 0).astype(float), (sides == 0).astype(float)
    agree = pos @ left + neg @ right
    disagree = pos @ right + neg @ left
    ties = tie @ (left + right)
    eps, ll = lapse_fit(agree, disagree, ties)
    return eps, ll, ties


def plateau(profile: np.ndarray, gammas: np.ndarray, drop: float) -> tuple[float, float]:
    """(lowest, highest) γ of the grid points within `drop` of the profile's maximum."""
    ok = np.flatnonzero(profile >= profile.max() - drop)
    return float(gammas[ok].min()), float(gammas[ok].max())


def lambda_of(gamma: float, t_s: float) -> float:
    """λ = -t_T ln γ, with γ = 1 giving 0.0 (not -0.0, which prints as "-0.0")."""
    return 0.0 - t_s * math.log(gamma) + 0.0


def lambda_range(gamma_lo: float, gamma_hi: float, gammas: np.ndarray, t_s: float):
    """λ interval from a γ interval; unbounded above when it reaches the grid's smallest γ."""
    hi = None if gamma_lo <= gammas.min() else lambda_of(gamma_lo, t_s)
    return (lambda_of(gamma_hi, t_s), hi)


FLAT_LAMBDA = (
    "not identified: the likelihood is the same over the whole γ grid (γ = 1 to {lo:g}, λ = 0 to "
    "{hi:.3g} s): the data do not depend on λ for this heuristic"
)
TIED_LAPSE = (
    "not identified: every answered trial is a tie for this rule, so ε does not change the likelihood"
)


def not_identified(profile: np.ndarray, gammas: np.ndarray, t_s: float | None, ties=None, n=None) -> dict:
    """Parameter -> reason, for the parameters these data leave undetermined."""
    out = {}
    if t_s is not None and float(np.ptp(profile)) < 1e-9:
        out["lambda_s"] = FLAT_LAMBDA.format(lo=float(gammas.min()), hi=lambda_of(float(gammas.min()), t_s))
    if ties is not None and n is not None and ties >= n:
        out["lapse"] = TIED_LAPSE
    return out


def log_mean_exp(a: np.ndarray) -> float:
    """ln of the mean of exp(a): a profile's evidence under a uniform prior on the grid."""
    top = float(a.max())
    return top + math.log(float(np.mean(np.exp(a - top))))


def winner(names: Sequence[str], logliks: Sequence[float]) -> str:
    """The name of the best, or "A = B" for names tied (within 1e-9) at the top."""
    top = max(logliks)
    return " = ".join(nm for nm, ll in zip(names, logliks, strict=True) if ll >= top - 1e-9)
