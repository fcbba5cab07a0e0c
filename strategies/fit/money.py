"""Maximum-entropy IRL of the weights ω_B, ω_D, ω_J of V = Σ ω_B B − ω_D D − ω_J J (§Money pressure).

The model is **sample-based MaxEnt over candidate decisions**, not a discretised grid MDP:

| piece | what it is |
|---|---|
| decision point | the moment an agent commits to its next target: the first step after its previous visit |
|                | ended (or the episode began) at which a detected, unclassified target exists |
| candidate | (target j, k): go to detected unclassified target j, read its next k features, classify it; |
|           | k = 0..min(features left, R − J). k = 0 is "classify it now", which needs no travel |
| feature counts | f = (ΔB, ΔD, ΔJ): ΔB = I(Y; X_1..r+k) − I(Y; X_1..r) in bits (r already read), |
|                | ΔD = max(0, ‖pose − target‖ − reach_m) in metres (0 when k = 0), ΔJ = k |
| choice rule | P(candidate | decision point) ∝ exp(β_B ΔB − β_D ΔD − β_J ΔJ): Ziebart et al. (2008)'s |
|             | P(τ) ∝ exp(θ·f_τ) with each decision's candidates as the set of "paths" |
| fit | maximum likelihood (Newton on the concave log-likelihood; gradient = observed minus expected |
|     | feature counts, Ziebart's gradient) with a weak ridge (1e-4) that keeps separable data finite |
| uncertainty | percentile bootstrap over episodes (episodes are the independent units, decisions are not), |
|             | only from `MIN_BOOTSTRAP_EPISODES` episodes on (below: no interval, flagged) |

Why not the grid MDP (cells × heading × budget left × targets' revealed state): the revealed state of 30
targets with 3 features each has 4^30 values, so any exact tabular MDP must drop it — and with it the test
decisions that carry ω_J. `irl-maxent` also needs a dense (states × states × actions) transition tensor.
The candidate model keeps the test decision (how many features) and the action decision (which target,
how far) coupled, as the paper's reading says they are, at a cost linear in the number of candidates.

What is identifiable: only β = ω / τ, where τ is the rationality temperature (multiplying ω and τ by the
same number leaves every choice probability unchanged). The scale-free ratios I_IG = ω_B/ω_D [m/bit] and
I_IC = ω_B/ω_J [features/bit] are identifiable and are what the paper reports. β_B and β_J are told apart
only because ΔB is concave in k (the third feature adds little information); β_D by the spread of target
distances. The model is myopic: a choice's value is its own (ΔB, ΔD, ΔJ), not the position or budget it
leaves for later choices. `strategies.softmax_money` is the agent that behaves exactly as this model says
(the recovery agent); a human's decisions are read through the same model, which for them is an
approximation.

Log reading (`decisions_from_log`): an EpisodeLog's step row k holds the action chosen at t_k and the state
after it, so the state an agent saw when deciding at step k is row k−1's. Step 0's observation is not in
the log, so decision points start at step 1. Refused tests are ignored. A visit is a run of accepted tests
on one target; it ends with that target's classification (or with a test on another target: a visit left
unclassified, whose target stays a candidate). A visit still open when the episode ends is censored (its k
is unknown) and dropped.

What little data cannot tell (`MoneyFit.flags`, `strategies.fit.flags.Flag`; listed in docs/results.md):

- *no-interval*: a bootstrap over fewer than `MIN_BOOTSTRAP_EPISODES` = 5 episodes is not run. Resampling
  n units draws the same unit n times with probability n^(1−n) — 50 % at 2, 11 % at 3, 1.6 % at 4, 0.16 %
  at 5 — so below 5 the 2.5 % and 97.5 % ends are fits of one repeated episode (one episode: the interval
  is the estimate itself, of zero width), not a sampling distribution. The estimate is kept, the interval
  is null. An interval of zero width or with both ends unbounded is not reported either.
- *not-identified*: β_B and β_J are told apart only by how many features a visit reads (ΔB is concave in
  k). With fewer than `MIN_READING_DECISIONS` = 20 decisions that read a feature, the recovery in
  docs/results.md gives r 0.28 (β_B) and 0.15 (β_J) against 0.95 from 20 on: the data fix only the net
  value of the first feature, β_B·v(1) − β_J. Both are flagged, and so are I_IG and I_IC, which hold β_B.
- *flat*: a weight whose feature is the same for every candidate of every decision has a flat likelihood.
- *wrong-sign*: a β < 0 contradicts the model (information is worth having, distance and money cost);
  a ratio whose denominator is ≤ 0 is *undefined*, null with its interval.
- *unstable*: without a bootstrap, a ratio whose denominator is within 1.96 model-based standard errors
  (the log-likelihood's curvature) of 0 — its value can be any size (β_J = 0.07 ± 0.2 gives I_IC ≈ 380).

One file, just over 600 lines, for one estimator: the candidate decisions, the likelihood, its bootstrap
and the flags all read the same feature counts, and splitting them would share private names.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.special import logsumexp

from sim.log import EpisodeLog
from sim.model import MeasurementModel
from strategies.fit.flags import Flag, flag_table

FEATURES = ("B_bits", "D_m", "J")
WEIGHTS = ("omega_B", "omega_D", "omega_J")  # of V = ω_B B − ω_D D − ω_J J, per bit, per metre, per feature
INDICES = ("I_IG", "I_IC")  # ω_B/ω_D [m/bit], ω_B/ω_J [features/bit]
_SIGN = np.array([1.0, -1.0, -1.0])  # utility = f · (SIGN * β)
MIN_BOOTSTRAP_EPISODES = 5  # fewer: no bootstrap interval (the module docstring says why 5)
MIN_READING_DECISIONS = 20  # fewer decisions that read a feature: β_B and β_J not identified (docstring)
# Flags that make a weight unfit for a parameter file (an agent run from it would not be this person).
UNFIT_FOR_PARAMS = frozenset({"not-identified", "flat", "wrong-sign"})


@dataclass(frozen=True)
class CandidateModel:
    """The choice set's geometry: the distance within which a target's features can be read."""

    reach_m: float = 1.0  # inside S_I's 1.5 m radius (the scenarios' default), with room to face the target

    def __post_init__(self) -> None:
        if not (math.isfinite(self.reach_m) and self.reach_m >= 0):
            raise ValueError(f"CandidateModel.reach_m must be a finite number >= 0, got {self.reach_m!r}")


def information_table(model: MeasurementModel) -> np.ndarray:
    """v[k] = I(Y; X_1..X_k) in bits for k = 0..n: the information of the first k features (fixed order)."""
    mi = model.compiled.mutual_information_bits
    return np.array([mi[(1 << k) - 1] for k in range(model.n_features + 1)])


def candidates(
    position_m: tuple[float, float],
    targets: Sequence[tuple[str, float, float, int]],
    budget_left: int | None,
    info_bits: np.ndarray,
    model: CandidateModel = CandidateModel(),
) -> tuple[list[tuple[str, int]], np.ndarray]:
    """The choice set at a decision point and its feature counts (ΔB, ΔD, ΔJ), one row per candidate.

    `targets` are the detected unclassified ones as (id, x_m, y_m, features already read).
    """
    n_features = len(info_bits) - 1
    choices: list[tuple[str, int]] = []
    rows: list[tuple[float, float, float]] = []
    px, py = position_m
    for tid, x, y, read in targets:
        approach = max(0.0, math.hypot(x - px, y - py) - model.reach_m)
        left = n_features - read
        if budget_left is not None:
            left = min(left, budget_left)
        for k in range(left + 1):
            choices.append((tid, k))
            rows.append((float(info_bits[read + k] - info_bits[read]), approach if k else 0.0, float(k)))
    return choices, np.array(rows, dtype=float).reshape(-1, 3)


def choice_probabilities(features: np.ndarray, beta: Sequence[float]) -> np.ndarray:
    """P(candidate) ∝ exp(β_B ΔB − β_D ΔD − β_J ΔJ) over the rows of `features`."""
    u = features @ (_SIGN * np.asarray(beta, dtype=float))
    return np.exp(u - logsumexp(u))


@dataclass(frozen=True)
class Decision:
    episode: int  # index of the episode among those given
    k: int  # step index of the decision point (the state is row k−1's)
    target: str
    n_read: int  # features read in the visit (the k of the chosen candidate)
    choices: tuple[tuple[str, int], ...]
    features: np.ndarray  # (len(choices), 3): ΔB, ΔD, ΔJ
    chosen: int  # index into choices


def _condition(log: EpisodeLog) -> str:
    return str(log.header.get("condition", {}).get("name", "?"))


def decisions_from_log(
    log: EpisodeLog,
    episode: int = 0,
    model: CandidateModel = CandidateModel(),
    skipped: list[tuple[int, int, str]] | None = None,
) -> list[Decision]:
    """The decision points of one episode log (see the module docstring for how they are read).

    A visit that is not a candidate of its decision point (its target was never in a logged view before
    it, say) is left out; `skipped`, when given, gets (episode, step, target) of each, and so do censored
    visits (still open when the episode ended)."""
    header = log.header
    try:
        targets = {t["id"]: (float(t["position_m"][0]), float(t["position_m"][1])) for t in header["targets"]}
        info = information_table(MeasurementModel.from_spec(header["model"]))
        budget = header["condition"]["budget"]
        start = header["start_pose"]
    except (KeyError, TypeError, IndexError) as exc:
        raise ValueError(f"episode {episode}: the header lacks what the money fit needs ({exc!r})") from None
    steps = log.steps
    n = len(steps)
    detect_step: dict[str, int] = {}  # first k whose state (row k−1) has the target in view
    reads: dict[str, list[int]] = {tid: [] for tid in targets}  # rows of accepted observes
    classified_row: dict[str, int] = {}
    tests: list[tuple[int, str, str]] = []  # (row, kind, target) of accepted tests
    for r, row in enumerate(steps):
        for tid in row.get("visible") or ():
            if tid in targets:  # a false alarm ("?k.0") has no position and pays nothing: not a candidate
                detect_step.setdefault(tid, r + 1)
        test, outcome = row.get("test"), row.get("outcome")
        if test and outcome and outcome.get("accepted"):
            tid = test["target"]
            if tid not in targets:
                raise ValueError(f"episode {episode}: step {r} tests unknown target {tid!r}")
            tests.append((r, test["kind"], tid))
            # accepted, so in reach when it was chosen (row r-1's state, or the start's, which no row logs)
            detect_step[tid] = min(detect_step.get(tid, r), r)
            if test["kind"] == "observe":
                reads[tid].append(r)
            elif test["kind"] == "classify":
                classified_row.setdefault(tid, r)

    def state(k: int) -> tuple[tuple[float, float], list[tuple[str, float, float, int]], int | None]:
        pose = start if k == 0 else steps[k - 1]["pose"]
        spent = 0 if k == 0 else int(steps[k - 1]["J"])
        todo = [
            (tid, *targets[tid], sum(1 for rr in reads[tid] if rr < k))
            for tid, d in detect_step.items()
            if d <= k and classified_row.get(tid, n) >= k
        ]
        return (float(pose[0]), float(pose[1])), todo, (None if budget is None else int(budget) - spent)

    out: list[Decision] = []
    pending = 1
    visit: list[Any] | None = None  # [target, decision k, features read]

    def close(visit: list[Any]) -> None:
        tid, k_d, read = visit
        pos, todo, left = state(k_d)
        choices, feats = candidates(pos, sorted(todo), left, info, model)
        try:
            chosen = choices.index((tid, read))
        except ValueError:  # e.g. never detected in a logged row: not a choice this model can explain
            if skipped is not None:
                skipped.append((episode, k_d, tid))
            return
        out.append(Decision(episode, k_d, tid, read, tuple(choices), feats, chosen))

    for r, kind, tid in tests:
        if visit is not None and visit[0] != tid:
            close(visit)  # left for another target without classifying
            visit, pending = None, r
        if visit is None:
            visit = [tid, min(max(pending, detect_step.get(tid, r)), r), 0]
        if kind == "observe":
            visit[2] += 1
        else:
            close(visit)
            visit, pending = None, r + 1
    if visit is not None and skipped is not None:  # censored: its k is unknown
        skipped.append((episode, visit[1], visit[0]))
    return out


Interval = tuple[float, float]


@dataclass(frozen=True)
class MoneyFit:
    """β = ω/τ of one condition (per bit, per metre, per feature), with bootstrap intervals where the
    episodes allow one, and the flags of what the data leave undetermined."""

    condition: str
    n_episodes: int
    n_decisions: int
    n_candidates: int  # summed over decision points
    beta: tuple[float, float, float]  # (ω_B, ω_D, ω_J) / τ
    log_likelihood: float
    log_likelihood_null: float  # uniform choice among the candidates
    beta_ci: tuple[Interval | None, ...] = (None, None, None)  # 95 % percentile; None: not reported
    I_IG: float = math.nan  # ω_B / ω_D [m/bit]; nan: undefined (ω_D ≤ 0)
    I_IC: float = math.nan  # ω_B / ω_J [features/bit]; nan: undefined (ω_J ≤ 0)
    I_IG_ci: Interval | None = None  # an upper end of inf: unbounded (flagged)
    I_IC_ci: Interval | None = None
    n_bootstrap: int = 0  # resamples made (0 when there were too few episodes)
    bootstrap: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)
    n_reading_decisions: int = 0  # decisions that read ≥ 1 feature: what tells β_B from β_J
    flags: tuple[Flag, ...] = ()

    def unfit_for_params(self) -> tuple[Flag, ...]:
        """The flags that keep these weights out of a parameter file (unidentified or of the wrong sign)."""
        return tuple(f for f in self.flags if f.parameter in WEIGHTS and f.flag in UNFIT_FOR_PARAMS)

    def as_dict(self) -> dict[str, Any]:
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        def interval(ci: Interval | None) -> list[float | None] | None:
            return None if ci is None else [num(ci[0]), num(ci[1])]  # a null end: unbounded (flagged)

        return {
            "n_episodes": self.n_episodes,
            "n_decisions": self.n_decisions,
            "n_reading_decisions": self.n_reading_decisions,
            "n_candidates": self.n_candidates,
            **{w: num(b) for w, b in zip(WEIGHTS, self.beta, strict=True)},
            **{f"{w}_ci95": interval(ci) for w, ci in zip(WEIGHTS, self.beta_ci, strict=True)},
            "I_IG": num(self.I_IG),
            "I_IG_ci95": interval(self.I_IG_ci),
            "I_IC": num(self.I_IC),
            "I_IC_ci95": interval(self.I_IC_ci),
            "log_likelihood": self.log_likelihood,
            "log_likelihood_uniform": self.log_likelihood_null,
            "n_bootstrap": self.n_bootstrap,
            "flags": flag_table(self.flags),
        }


@dataclass(frozen=True)
class _Stacked:
    """All candidates of many decisions in one array, for a vectorised likelihood."""

    features: np.ndarray  # (C, 3)
    starts: np.ndarray  # (N,) first row of each decision
    chosen_rows: np.ndarray  # (N,)
    group: np.ndarray  # (C,) decision index of each row
    episode: np.ndarray  # (N,) episode index of each decision

    @classmethod
    def of(cls, decisions: Sequence[Decision]) -> _Stacked:
        sizes = np.array([len(d.choices) for d in decisions], dtype=int)
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)
        return cls(
            np.concatenate([d.features for d in decisions]),
            starts,
            starts + np.array([d.chosen for d in decisions], dtype=int),
            np.repeat(np.arange(len(decisions)), sizes),
            np.array([d.episode for d in decisions], dtype=int),
        )


def _log_likelihood(
    beta: np.ndarray, data: _Stacked, weights: np.ndarray, *, derivatives: bool = True
) -> tuple[float, np.ndarray, np.ndarray]:
    """Weighted log-likelihood of the chosen candidates, its gradient and Hessian in β (Ziebart's
    gradient: observed minus expected feature counts, here with utility signs folded in)."""
    x = data.features * _SIGN  # utility = x · β
    u = x @ beta
    top = np.maximum.reduceat(u, data.starts)
    e = np.exp(u - top[data.group])
    z = np.add.reduceat(e, data.starts)
    ll = float(weights @ (u[data.chosen_rows] - top - np.log(z)))
    if not derivatives:
        return ll, np.zeros(3), np.zeros((3, 3))
    p = e / z[data.group]
    # 1-D reduceat per column (and per product of columns) is ~10× faster than reduceat over axis 0.
    px = p[:, None] * x
    mean = np.column_stack([np.add.reduceat(px[:, j], data.starts) for j in range(3)])  # (N, 3)
    grad = weights @ (x[data.chosen_rows] - mean)
    hess = np.zeros((3, 3))
    for i in range(3):
        for j in range(i, 3):
            second = np.add.reduceat(px[:, i] * x[:, j], data.starts)
            hess[i, j] = hess[j, i] = -(weights @ (second - mean[:, i] * mean[:, j]))
    return ll, grad, hess


def _maximise(data: _Stacked, weights: np.ndarray, ridge: float, start: np.ndarray) -> np.ndarray:
    """Newton's method with step halving on the concave penalised log-likelihood (3 parameters: a few
    iterations; scipy's L-BFGS-B spent ~6 ms per iteration in its Fortran core here)."""
    beta = np.asarray(start, dtype=float).copy()

    def objective(b: np.ndarray) -> float:
        return _log_likelihood(b, data, weights, derivatives=False)[0] - 0.5 * ridge * b @ b

    value = objective(beta)
    for _ in range(100):
        _, grad, hess = _log_likelihood(beta, data, weights)
        grad = grad - ridge * beta
        hess = hess - ridge * np.eye(3)
        try:
            step = -np.linalg.solve(hess, grad)
        except np.linalg.LinAlgError:
            step = grad  # flat direction: fall back to gradient ascent
        t = 1.0
        while True:
            candidate = beta + t * step
            new = objective(candidate)
            if new >= value - 1e-12 or t < 1e-8:
                break
            t *= 0.5
        converged = abs(new - value) < 1e-10 * max(1.0, abs(value)) and np.max(np.abs(t * step)) < 1e-8
        beta, value = candidate, max(new, value)
        if converged or np.max(np.abs(grad)) < 1e-9:
            break
    return beta


def _ratio(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.asarray(b) > 0, np.asarray(a) / np.asarray(b), np.nan)


def _interval(samples: np.ndarray) -> tuple[float, float]:
    """95 % percentile interval. A ratio whose denominator was <= 0 is unbounded: it counts as +inf, so
    the upper end is inf when that happened in more than 2.5 % of the resamples."""
    if len(samples) == 0:
        return (math.nan, math.nan)
    lo, hi = np.quantile(np.where(np.isnan(samples), np.inf, samples), [0.025, 0.975], method="inverted_cdf")
    return (float(lo), float(hi))


def _reported(name: str, ci: Interval | None, flags: list[Flag]) -> Interval | None:
    """The interval as reported: None (with a flag) when it says nothing — zero width, or both ends
    unbounded; an unbounded upper end is kept and flagged."""
    if ci is None:
        return None
    lo, hi = ci
    if not math.isfinite(lo):
        flags.append(
            Flag(name, "undefined", "the ratio's denominator was <= 0 in over 97.5 % of the resamples")
        )
        return None
    if hi - lo == 0:
        flags.append(
            Flag(name, "no-interval", f"every resample gave {lo:.4g}: an interval of zero width is not one")
        )
        return None
    if not math.isfinite(hi):
        flags.append(
            Flag(
                name,
                "unbounded-interval",
                "the ratio's denominator was <= 0 in over 2.5 % of the resamples: no upper end (null)",
            )
        )
    return ci


def _identification_flags(decisions: Sequence[Decision], beta: np.ndarray, n_reading: int) -> list[Flag]:
    flags: list[Flag] = []
    names = dict(zip(WEIGHTS, ("beta_B", "beta_D", "beta_J"), strict=True))
    varying = [sum(bool(np.ptp(d.features[:, j]) > 0) for d in decisions) for j in range(3)]
    for j, w in enumerate(WEIGHTS):
        if varying[j] == 0:
            flags.append(
                Flag(
                    w,
                    "flat",
                    f"{FEATURES[j]} is the same for every candidate of all {len(decisions)} decisions: "
                    f"the likelihood does not depend on {names[w]}",
                )
            )
    if n_reading < MIN_READING_DECISIONS:
        why = (
            f"{n_reading} of {len(decisions)} decisions read a feature (< {MIN_READING_DECISIONS}): "
            "beta_B and beta_J are told apart only by how many features a visit reads, so the data fix "
            "only the net value of the first feature, beta_B*v(1) - beta_J"
        )
        flagged = {f.parameter for f in flags}
        flags += [Flag(w, "not-identified", why) for w in ("omega_B", "omega_J") if w not in flagged]
        flags += [Flag(i, "not-identified", "a ratio of omega_B, which is not identified") for i in INDICES]
    for j, w in enumerate(WEIGHTS):
        if beta[j] < 0:
            flags.append(
                Flag(
                    w,
                    "wrong-sign",
                    f"{names[w]} = {beta[j]:.3g} < 0: the model V = w_B B - w_D D - w_J J has every weight "
                    ">= 0 (information is worth having, distance and money cost); the data do not fit it",
                )
            )
    for index, j in (("I_IG", 1), ("I_IC", 2)):
        if not beta[j] > 0:
            why = f"its denominator {names[WEIGHTS[j]]} = {beta[j]:.3g} <= 0"
            flags.append(Flag(index, "undefined", why))
    return flags


def _denominator_flags(beta: np.ndarray, hessian: np.ndarray, undefined: set[str]) -> list[Flag]:
    """`unstable` for a ratio whose denominator is within 1.96 model-based standard errors of 0 (from the
    unpenalised log-likelihood's curvature, decisions taken as independent given their states): its
    upper end is then unbounded, as a bootstrap would show, and the point value can be any size."""
    try:
        cov = np.linalg.inv(-hessian)
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.inf)
    flags = []
    for name, j, label in (("I_IG", 1, "beta_D"), ("I_IC", 2, "beta_J")):
        se = math.sqrt(cov[j, j]) if np.isfinite(cov[j, j]) and cov[j, j] > 0 else math.inf
        if name not in undefined and beta[j] - 1.96 * se <= 0:
            flags.append(
                Flag(
                    name,
                    "unstable",
                    f"its denominator {label} = {beta[j]:.3g} is within 1.96 standard errors "
                    f"(se {se:.3g}, from the likelihood's curvature) of 0: the ratio is unbounded above",
                )
            )
    return flags


def fit_decisions(
    decisions: Sequence[Decision],
    *,
    condition: str = "?",
    n_bootstrap: int = 200,
    seed: int = 0,
    ridge: float = 1e-4,
) -> MoneyFit:
    """β by maximum likelihood of the chosen candidates; CIs by resampling episodes with replacement,
    from `MIN_BOOTSTRAP_EPISODES` episodes on; flags for what the data cannot tell (module docstring)."""
    if not decisions:
        raise ValueError(f"condition {condition!r}: no decision points to fit (no accepted test on a target)")
    if n_bootstrap < 0:
        raise ValueError(f"n_bootstrap must be >= 0, got {n_bootstrap!r}")
    data = _Stacked.of(decisions)
    ones = np.ones(len(decisions))
    beta = _maximise(data, ones, ridge, np.zeros(3))
    ll = _log_likelihood(beta, data, ones, derivatives=False)[0]
    sizes = np.diff(np.append(data.starts, len(data.features)))
    episodes, index = np.unique(data.episode, return_inverse=True)
    n_reading = sum(d.n_read > 0 for d in decisions)
    flags = _identification_flags(decisions, beta, n_reading)
    undefined = {f.parameter for f in flags if f.flag == "undefined"}
    quantities = (*WEIGHTS, *INDICES)
    resamples = n_bootstrap if len(episodes) >= MIN_BOOTSTRAP_EPISODES else 0
    if n_bootstrap == 0:
        why = "no bootstrap asked for (0 resamples)"
        flags += [Flag(q, "no-interval", why) for q in quantities if q not in undefined]
    elif resamples == 0:
        n = len(episodes)
        why = (
            "a bootstrap over 1 episode returns that episode: no interval"
            if n == 1
            else f"a bootstrap over {n} episodes, fewer than {MIN_BOOTSTRAP_EPISODES} independent units, "
            f"draws one episode {n} times in {n ** (1 - n):.1%} of its resamples: no interval"
        )
        flags += [Flag(q, "no-interval", why) for q in quantities if q not in undefined]
    rng = np.random.default_rng(seed)
    boot = np.zeros((resamples, 3))
    for b in range(resamples):
        counts = np.bincount(rng.integers(0, len(episodes), len(episodes)), minlength=len(episodes))
        boot[b] = _maximise(data, counts[index].astype(float), ridge, beta)
    cis: dict[str, Interval | None] = dict.fromkeys(quantities)
    if resamples:
        for j, w in enumerate(WEIGHTS):
            cis[w] = _reported(w, _interval(boot[:, j]), flags)
        for name, j in (("I_IG", 1), ("I_IC", 2)):
            if name not in undefined:
                cis[name] = _reported(name, _interval(_ratio(boot[:, 0], boot[:, j])), flags)
    else:  # no bootstrap to show a ratio's denominator near 0: the model's own curvature does
        flags += _denominator_flags(beta, _log_likelihood(beta, data, ones)[2], undefined)
    return MoneyFit(
        condition=condition,
        n_episodes=len(episodes),
        n_decisions=len(decisions),
        n_candidates=int(sizes.sum()),
        beta=(float(beta[0]), float(beta[1]), float(beta[2])),
        log_likelihood=ll,
        log_likelihood_null=float(-np.log(sizes).sum()),
        beta_ci=tuple(cis[w] for w in WEIGHTS),
        I_IG=float(_ratio(beta[0], beta[1])),
        I_IC=float(_ratio(beta[0], beta[2])),
        I_IG_ci=cis["I_IG"],
        I_IC_ci=cis["I_IC"],
        n_bootstrap=resamples,
        bootstrap=boot,
        n_reading_decisions=n_reading,
        flags=tuple(flags),
    )


def decisions_by_condition(
    logs: Iterable[EpisodeLog],
    model: CandidateModel = CandidateModel(),
    skipped: dict[str, list[tuple[int, int, str]]] | None = None,
) -> dict[str, list[Decision]]:
    """The decision points of every episode, grouped by the header's condition name (sorted by name);
    episodes are numbered by their place in `logs`. A condition with no decision point is a ValueError.
    `skipped`, when given, gets the visits left out, by condition (see `decisions_from_log`)."""
    by_condition: dict[str, list[Decision]] = {}
    for i, log in enumerate(logs):
        c = _condition(log)
        left_out = skipped.setdefault(c, []) if skipped is not None else None
        by_condition.setdefault(c, []).extend(decisions_from_log(log, i, model, left_out))
    if not by_condition:
        raise ValueError("no episode logs to fit")
    empty = sorted(c for c, d in by_condition.items() if not d)
    if empty:
        raise ValueError(
            f"condition(s) {empty}: no decision points in their episodes (no accepted observe or classify of "
            "a target): nothing to fit"
        )
    return {c: by_condition[c] for c in sorted(by_condition)}


def fit_money(
    logs: Sequence[EpisodeLog],
    *,
    model: CandidateModel = CandidateModel(),
    n_bootstrap: int = 200,
    seed: int = 0,
    ridge: float = 1e-4,
) -> dict[str, MoneyFit]:
    """One fit per condition (the header's condition name), in sorted order of the names."""
    return {
        c: fit_decisions(d, condition=c, n_bootstrap=n_bootstrap, seed=seed, ridge=ridge)
        for c, d in decisions_by_condition(logs, model).items()
    }


def recovery_table(true: np.ndarray, recovered: np.ndarray, names: Sequence[str]) -> list[dict[str, Any]]:
    """Pearson r, Spearman's rank r (robust to the few wild estimates of an agent that seldom reads), bias
    (mean recovered − true) and RMSE per column, over the finite pairs."""
    from scipy.stats import spearmanr

    rows = []
    for j, name in enumerate(names):
        t, r = true[:, j], recovered[:, j]
        ok = np.isfinite(t) & np.isfinite(r)
        enough = ok.sum() > 2 and np.std(r[ok]) > 0 and np.std(t[ok]) > 0
        pearson = float(np.corrcoef(t[ok], r[ok])[0, 1]) if enough else math.nan
        rows.append(
            {
                "quantity": name,
                "n": int(ok.sum()),
                "pearson_r": pearson,
                "spearman_r": float(spearmanr(t[ok], r[ok]).statistic) if enough else math.nan,
                "bias": float(np.mean(r[ok] - t[ok])) if ok.any() else math.nan,
                "rmse": float(np.sqrt(np.mean((r[ok] - t[ok]) ** 2))) if ok.any() else math.nan,
            }
        )
    return rows


def summary(fits: Mapping[str, MoneyFit]) -> dict[str, Any]:
    return {c: f.as_dict() for c, f in fits.items()}
