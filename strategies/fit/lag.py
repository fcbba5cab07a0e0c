"""Observation-lag model tests (paper §"Information Cost (Money) Pressure", the DBN inter-slice structure).

    fit = fit_lag(logs, max_lag=10, alpha=0.05)    # logs: sim.log.EpisodeLog, grouped by condition
    fit.conditions["money"].selected_lag            # first m whose lag m+1 model is not better; None: see
    fit.conditions["money"].selection               #   "selected", "above-max-lag" or "not-tested"
    fit.conditions["money"].last_significant_lag    # 1 + the largest m whose test rejects (1: none does)
    fit.conditions["money"].flags                   # strategies.fit.flags.Flag: what the data cannot tell

`selected_lag` is the paper's sequential reading (stop at the first m where lag m+1 is not better).
It stops early when a short-lag test has no power although a longer lag matters (an agent acting on
old observations only); `last_significant_lag` reads past such gaps. Both are reported; neither is
tuned here.

Not tested, and corrected for multiple testing. A test with 0 degrees of freedom (no window in which
both O_{k-m-1} and D_k vary: G = 0 whatever the agent does) is *not tested*: it has no p-value, is never
rejected, and the sequential reading cannot stop on it as if lag m were enough — when it reaches one,
`selected_lag` is None with `selection` "not-tested" and a flag. The tested m form one family, corrected
by Holm–Bonferroni (family-wise error rate α, no assumption on how the tests depend on each other: they
share rows, so they are not independent): both readings use the corrected decisions only. The paper's
sequential reading alone would hold α uncorrected (a fixed-sequence procedure), but the last-rejection
reading does not, and one correction for both keeps the two comparable. Episodes with no row in the
common sample (max_lag + 1 steps or fewer) are left out of `episodes`: their number is
`episodes_without_rows`, and flagged.

The question of the paper: over how many time slices does an observation o(t_k) influence the decisions?
Model m says the decision at step k depends on the last m observations and the previous decision,
P(D_k | D_{k-1}, O_{k-1}, …, O_{k-m}), each conditional a free multinomial (a saturated lagged table).
Model m+1 nests model m, so the likelihood-ratio statistic of "lag m+1 fits no better than lag m" is the
conditional G-test of D_k ⊥ O_{k-m-1} | (D_{k-1}, O_{k-1}, …, O_{k-m}):

    G = 2 Σ n(s, x, d) · ln[n(s, x, d) n(s) / (n(s, x) n(s, d))]   = 2 (LL_{m+1} − LL_m)

with s the window (D_{k-1} and m observations), x = O_{k-m-1}, d = D_k, asymptotically χ² under the null.
Degrees of freedom from the non-empty cells: Σ_s (r_s − 1)(c_s − 1), r_s and c_s the numbers of distinct
x and d values seen in window s (a stratum with one of either adds nothing). pgmpy's G-test
(`pgmpy.estimators.CITests.g_sq`) counts the same per stratum but applies Yates' correction to 2 × 2
strata (scipy's `chi2_contingency` default); the tests check this G against pgmpy where no stratum is
2 × 2 and against scipy's uncorrected per-stratum G everywhere.

Sparse tables and dependent rows. The p-value the selection reads is, by default, the χ²(df) p of G:
the likelihood-ratio test of a Markov chain's order (Anderson & Goodman 1957), which stays valid for the
dependent rows of a time series when the window holds the dependence. It is not pooled (the
correction across m is Holm's, above), and it fails where windows are sparse: a stratum of two rows
where x and d both vary adds G = 4 ln 2 for one degree of freedom, and on noise with ~5 rows a stratum
χ² rejects at α = 0.05 nearly every time (the tests show it; a condition with tests under 5 rows a
window is flagged "sparse-windows"). `permutations` > 0 replaces it by a permutation p — O_{k-m-1} shuffled
within each window, seeded, keeping every margin — which holds its level however sparse the windows
(also shown) but assumes the rows of a window exchangeable; consecutive rows of an episode are not (a
run of identical rows counts as many), and on 20,000 rows of robot logs, with a few hundred windows
and so no sparseness, it rejected more than χ² did. The χ² p is always reported (`p_chi2`).

Row alignment (`sim.log`): step row k holds the action chosen at t_k and the state after the step, so
the observation an agent acted on at row k is the one of row k − 1. Lag 1 is acting on the current
observation; an agent whose perception runs d steps late (`strategies.lagged`) has lag d + 1. All models
of one condition are fitted on the same rows: k ≥ max_lag + 1 of every episode, pooled over episodes.

The variables, discretised from the step rows (and the header's target positions and body limits):

- O_k, the target the agent would attend to after step k — an unclassified one in S_I if there is one
  (as π_I picks it), else the nearest unclassified visible one: none; in S_P only, bearing left / centre
  / right (centre: within ± `centre_bearing_deg`); in S_I with 0, 1 or ≥ 2 features read and one left
  to read with budget left; in S_I with nothing readable (all read, or J ≥ R). Under money each state
  also says whether the budget is spent: 16 states (`OBSERVATION_STATES`).
- D_k, the decision at t_k: the motion class of the requested (v, ω) — turn left / right when
  |ω| ≥ `turn_frac`·ω_max, else straight when v ≥ `move_frac`·v_max, else still — times the test
  decision (none, observe, classify): 12 states (`DECISION_STATES`).

Why these: they are what the paper's intra-slice variables carry (the visible targets o, the spent money
J) reduced to what changes a decision — where the target to pursue is, whether there is something to
read, whether money is left — and what the decision is (how one moves, whether one pays to look). Finer
states (range, several targets) would split the windows into more strata than an episode has rows.
Classes and feature values are not used: the decision to look does not see them. False alarms (a
recognition that detects nothing, logged as `?k.0` in `visible`) are left out of O_k: the log keeps no
position for them, so their bearing cannot be coded, and there is nothing in them to read.

Why D_{k-1} is in every window (the paper's intra-slice network holds the decisions beside o and J; the
option `previous_decision=False` drops it): a decision persists through internal state the observation
does not show (a turn of the explorer in progress, a pursuit begun), and without D_{k-1} that
persistence reads as influence of old observations: without it, forward-explore acting on the current
observation (three human-study episodes) came out at "> 10" slices under no pressure and 9 under money.
What is left is a bias the recovery measures (docs/results.md): a decision that follows a continuous
quantity (the bearing of the pursued target) is better predicted by two slices of its coarse bin than
by one, so the selected lag comes out about one above the true one with ~3 episodes an agent, and
higher with more rows (the saturated tables are a misspecified model of such an agent, and a G-test
finds any misspecification once the data are large enough).

A condition with no rows at k ≥ max_lag + 1 is a ValueError that names it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.stats import chi2

from strategies.fit.flags import Flag, flag_table

SCHEMA = "treasurehunt.fit.lag/1"
# The paper's reading of its Fig. "DBN inter-slice structure hypothesis testing results".
PAPER_SELECTED_LAG = {"none": 1, "money": 9}

TARGET_STATES = ("none", "left", "centre", "right", "read0", "read1", "read2+", "done")
OBSERVATION_STATES = tuple(
    f"{s}{'+spent' if spent else ''}" for spent in (False, True) for s in TARGET_STATES
)
MOTIONS = ("still", "straight", "left", "right")
TESTS = ("none", "observe", "classify")
DECISION_STATES = tuple(f"{m}/{t}" for m in MOTIONS for t in TESTS)
CORRECTION = "Holm-Bonferroni over the tested m (family-wise error rate alpha); 0-df tests are not tested"
# Below this many rows a window the χ² approximation of G rejects noise far above α (module docstring).
SPARSE_ROWS_PER_WINDOW = 5.0


@dataclass(frozen=True)
class Discretisation:
    centre_bearing_deg: float = 5.0  # a target within ± this of the heading is "centre"
    turn_frac: float = 0.1  # |ω| ≥ this fraction of the body's turn limit is a turn
    move_frac: float = 0.05  # v ≥ this fraction of the speed limit (and no turn) is "straight"

    def __post_init__(self) -> None:
        for name in ("centre_bearing_deg", "turn_frac", "move_frac"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class EncodedEpisode:
    """One episode as two code sequences over its step rows (codes index the state tuples above)."""

    condition: str
    observation: np.ndarray  # (n,) int: O_k, the state after step k
    decision: np.ndarray  # (n,) int: D_k, the decision taken at t_k


@dataclass(frozen=True)
class LagTest:
    m: int  # the null model's lag; the alternative is m + 1
    g: float
    df: int
    p_value: float | None  # what the selection reads: permutation p, or p_chi2; None: not tested (df 0)
    log_likelihood_m: float  # of model m on the common rows (nats)
    strata_m: int  # distinct windows of model m seen (D_{k-1} and m observations)
    p_chi2: float | None  # asymptotic χ²(df) p of G: too small on sparse windows (module docstring)
    p_holm: float | None = None  # p_value adjusted by Holm over the tested m; None: not tested

    @property
    def tested(self) -> bool:
        return self.df > 0

    def rejected(self, alpha: float) -> bool:
        """Lag m+1 fits better than lag m, after the correction (an untested m is never rejected)."""
        return self.p_holm is not None and self.p_holm < alpha


@dataclass(frozen=True)
class ConditionResult:
    condition: str
    episodes: int  # episodes with at least one row in the common sample
    rows: int  # rows in the common sample
    tests: tuple[LagTest, ...]  # m = 1..max_lag
    selected_lag: int | None  # first m not rejected (corrected); None: see `selection`
    last_significant_lag: int | None  # 1 + the largest rejected m (1: none); None: no m was tested
    paper_selected_lag: int | None
    selection: str = "selected"  # or "above-max-lag" (every m rejected), "not-tested" (stopped at 0 df)
    episodes_without_rows: int = 0  # given but too short for the common sample: not in `episodes`
    flags: tuple[Flag, ...] = ()


@dataclass(frozen=True)
class LagFit:
    max_lag: int
    alpha: float
    discretisation: Discretisation
    previous_decision: bool
    permutations: int
    conditions: Mapping[str, ConditionResult] = field(default_factory=dict)

    def to_document(self) -> dict[str, Any]:
        """The JSON document `treasurehunt fit lag` writes (schema `treasurehunt.fit.lag/1`)."""
        return {
            "schema": SCHEMA,
            "analysis": "lag",
            "max_lag": self.max_lag,
            "alpha": self.alpha,
            "null_hypothesis": "lag m+1 fits the decisions no better than lag m (conditional G-test)",
            "correction": CORRECTION,
            "selection": "first m in 1..max_lag whose test is not rejected after the correction; null: "
            "every test rejected (lag > max_lag) or the first unrejected m is not tested (see flags)",
            "window": "D_{k-1}, O_{k-1..k-m}" if self.previous_decision else "O_{k-1..k-m}",
            "p_value": f"within-window permutation, {self.permutations} draws"
            if self.permutations
            else "asymptotic chi2(df)",
            "df_rule": "sum over windows of (distinct O_{k-m-1} - 1)(distinct D_k - 1), non-empty cells",
            "discretisation": {
                "centre_bearing_deg": self.discretisation.centre_bearing_deg,
                "turn_frac": self.discretisation.turn_frac,
                "move_frac": self.discretisation.move_frac,
                "observation_states": list(OBSERVATION_STATES),
                "decision_states": list(DECISION_STATES),
            },
            "conditions": {
                name: {
                    "episodes": c.episodes,
                    "episodes_without_rows": c.episodes_without_rows,
                    "rows": c.rows,
                    "selected_lag": c.selected_lag,
                    "selection": c.selection,
                    "last_significant_lag": c.last_significant_lag,
                    "paper_selected_lag": c.paper_selected_lag,
                    "tests": [
                        {
                            "m": t.m,
                            "G": t.g,
                            "df": t.df,
                            "tested": t.tested,
                            "p_value": t.p_value,
                            "p_chi2": t.p_chi2,
                            "p_holm": t.p_holm,
                            "rejected": t.rejected(self.alpha),
                            "log_likelihood_m": t.log_likelihood_m,
                            "strata_m": t.strata_m,
                        }
                        for t in c.tests
                    ],
                    "flags": flag_table(c.flags),
                }
                for name, c in self.conditions.items()
            },
        }


# ------------------------------------------------------------------------------------------------
def encode_episode(log: Any, disc: Discretisation | None = None) -> EncodedEpisode:
    """The observation and decision codes of every step row of an `EpisodeLog`."""
    disc = disc or Discretisation()
    header = log.header
    try:
        condition = str(header["condition"]["name"])
        budget = header["condition"]["budget"]
        v_max = float(header["body"]["max_speed_mps"])
        w_max = float(header["body"]["max_turn_rate_radps"])
        positions = {
            t["id"]: (float(t["position_m"][0]), float(t["position_m"][1])) for t in header["targets"]
        }
        n_features = len(header["model"]["features"])
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        raise ValueError(
            f"not an episode log header this analysis can read: missing or bad field {exc}"
        ) from None
    centre = math.radians(disc.centre_bearing_deg)
    classified: set[str] = set()
    revealed: dict[str, int] = {}
    n = len(log.steps)
    obs = np.empty(n, dtype=np.int64)
    dec = np.empty(n, dtype=np.int64)
    for i, row in enumerate(log.steps):
        try:
            test, outcome = row.get("test"), row.get("outcome")
            kind = test.get("kind") if test else None
            if kind is not None and outcome is not None and outcome.get("accepted"):
                if kind == "classify":
                    classified.add(test["target"])
                elif kind == "observe":
                    revealed[test["target"]] = revealed.get(test["target"], 0) + 1
            dec[i] = _decision_code(row, kind, v_max, w_max, disc)
            spent = budget is not None and row["J"] >= budget
            state = _target_state(row, positions, classified, revealed, n_features, spent, centre)
            obs[i] = state + (len(TARGET_STATES) if spent else 0)
        except (KeyError, TypeError, IndexError, ValueError) as exc:
            raise ValueError(
                f"step row k={i}: missing or bad field {exc} (not an episode log step)"
            ) from None
    return EncodedEpisode(condition, obs, dec)


def _decision_code(row: Mapping[str, Any], kind: str | None, v_max: float, w_max: float, disc) -> int:
    v, w = float(row["action"]["v_mps"]), float(row["action"]["w_radps"])
    if w >= disc.turn_frac * w_max:
        motion = 2
    elif w <= -disc.turn_frac * w_max:
        motion = 3
    elif abs(v) >= disc.move_frac * v_max:
        motion = 1
    else:
        motion = 0
    test = {None: 0, "observe": 1, "classify": 2}.get(kind, 0)
    return motion * len(TESTS) + test


def _target_state(row, positions, classified, revealed, n_features, spent, centre) -> int:
    # nearest first; a false alarm ("?k.0") is left out: the log keeps no position to code its bearing by
    visible = [tid for tid in row.get("visible") or () if tid not in classified and tid in positions]
    active = set(row.get("active") or ())
    for tid in visible:  # a target to read comes first, as for π_I; then the nearest one to pursue
        if tid in active:
            read = revealed.get(tid, 0)
            return 7 if spent or read >= n_features else 4 + min(read, 2)
    if not visible:
        return 0
    x, y, theta = row["pose"]
    tx, ty = positions[visible[0]]
    bearing = math.remainder(math.atan2(ty - y, tx - x) - theta, math.tau)
    return 1 if bearing > centre else (3 if bearing < -centre else 2)


# ------------------------------------------------------------------------------------------------
def lagged_windows(
    episodes: Sequence[EncodedEpisode], max_lag: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The common sample: for every row k ≥ max_lag + 1 of every episode, the observations
    O_{k-1}, …, O_{k-max_lag-1} (columns 0..max_lag) and the decision D_k."""
    lags, decisions, previous = [], [], []
    for ep in episodes:
        n = len(ep.decision)
        if n <= max_lag + 1:
            continue
        k = np.arange(max_lag + 1, n)
        lags.append(np.stack([ep.observation[k - j] for j in range(1, max_lag + 2)], axis=1))
        decisions.append(ep.decision[k])
        previous.append(ep.decision[k - 1])
    if not lags:
        empty = np.empty(0, dtype=np.int64)
        return np.empty((0, max_lag + 1), dtype=np.int64), empty, empty
    return np.concatenate(lags), np.concatenate(decisions), np.concatenate(previous)


def lagged_table(episodes: Sequence[EncodedEpisode], lag: int) -> np.ndarray:
    """Counts of (O_{k-lag}, D_k) over all rows k ≥ lag: the marginal lagged table, observation × decision."""
    if lag < 1:
        raise ValueError(f"lag must be ≥ 1, got {lag!r}")
    table = np.zeros((len(OBSERVATION_STATES), len(DECISION_STATES)), dtype=np.int64)
    for ep in episodes:
        if len(ep.decision) > lag:
            np.add.at(table, (ep.observation[:-lag], ep.decision[lag:]), 1)
    return table


def conditional_g_test(d: np.ndarray, x: np.ndarray, strata: np.ndarray) -> tuple[float, int]:
    """G statistic and degrees of freedom of D ⊥ X | S from integer codes (df from non-empty cells)."""
    d, x = np.asarray(d, dtype=np.int64), np.asarray(x, dtype=np.int64)
    if len(d) == 0:
        return 0.0, 0
    s = np.unique(strata, return_inverse=True)[1].ravel()
    nx, nd = int(x.max()) + 1, int(d.max()) + 1
    sx, sd = s * nx + x, s * nd + d
    cells, n_sxd = np.unique(sx * nd + d, return_counts=True)
    cell_sx, cell_s, cell_d = cells // nd, cells // (nx * nd), cells % nd
    u_sx, c_sx = np.unique(sx, return_counts=True)
    u_sd, c_sd = np.unique(sd, return_counts=True)
    n_s = np.bincount(s)
    n_sx = c_sx[np.searchsorted(u_sx, cell_sx)]
    n_sd = c_sd[np.searchsorted(u_sd, cell_s * nd + cell_d)]
    g = 2.0 * float(np.sum(n_sxd * (np.log(n_sxd) + np.log(n_s[cell_s]) - np.log(n_sx) - np.log(n_sd))))
    r = np.bincount(u_sx // nx, minlength=len(n_s))  # distinct x seen in each stratum
    c = np.bincount(u_sd // nd, minlength=len(n_s))  # distinct d seen in each stratum
    return max(g, 0.0), int(np.sum((r - 1) * (c - 1)))


def _log_likelihood(d: np.ndarray, strata: np.ndarray) -> float:
    """Σ n(s, d) ln(n(s, d) / n(s)) of the saturated table; `strata` are compact ids 0..S-1."""
    _, n_sd = np.unique(strata * (int(d.max()) + 1) + d, return_counts=True)
    n_s = np.bincount(strata)
    n_s = n_s[n_s > 0]
    return float(np.sum(n_sd * np.log(n_sd)) - np.sum(n_s * np.log(n_s)))


def _xlogx(counts: np.ndarray) -> float:
    c = counts[counts > 0].astype(float)
    return float(np.sum(c * np.log(c)))


def permutation_p(
    d: np.ndarray, x: np.ndarray, strata: np.ndarray, g: float, draws: int, rng: np.random.Generator
) -> float:
    """p of G under D ⊥ X | S by shuffling X within each stratum (`strata`: compact ids 0..S-1).

    A shuffle keeps every margin n(s, x), n(s, d), n(s), so only Σ n(s, x, d) ln n(s, x, d) changes:
    G_perm = G + 2 (Σ n ln n of the shuffled cells − Σ n ln n of the observed ones)."""
    nx, nd = int(x.max()) + 1, int(d.max()) + 1
    base = _xlogx(np.bincount((strata * nx + x) * nd + d))
    order = np.argsort(strata, kind="stable")  # rows grouped by stratum
    hits = 0
    for _ in range(draws):
        shuffled = np.argsort(strata + rng.random(len(strata)))  # same groups, random order within each
        x_perm = np.empty_like(x)
        x_perm[order] = x[shuffled]
        g_perm = g + 2.0 * (_xlogx(np.bincount((strata * nx + x_perm) * nd + d)) - base)
        hits += g_perm >= g - 1e-9 * max(1.0, g)
    return (1 + hits) / (1 + draws)


def lag_tests(
    episodes: Sequence[EncodedEpisode],
    max_lag: int = 10,
    previous_decision: bool = True,
    *,
    permutations: int = 0,
    rng: np.random.Generator | None = None,
) -> tuple[int, tuple[LagTest, ...]]:
    """Rows of the common sample and the tests of lag m+1 against m, m = 1..max_lag; with
    `permutations` > 0 each p_value is a within-window permutation p (`rng` needed)."""
    if permutations and rng is None:
        raise ValueError("permutation p-values need a seeded rng")
    windows, d, d_prev = lagged_windows(episodes, max_lag)
    n_codes = len(OBSERVATION_STATES)
    first = windows[:, 0] + (n_codes * d_prev if previous_decision else 0)  # model 1: O_{k-1} (, D_{k-1})
    strata = np.unique(first, return_inverse=True)[1].ravel()
    tests = []
    for m in range(1, max_lag + 1):
        x = windows[:, m]  # O_{k-m-1}
        g, df = conditional_g_test(d, x, strata)
        p_chi2 = float(chi2.sf(g, df)) if df > 0 else None  # 0 df: G = 0 whatever the data, no test
        p = p_chi2
        if permutations and df > 0:
            p = permutation_p(d, x, strata, g, permutations, rng)
        n_strata = int(strata.max()) + 1 if len(strata) else 0
        ll = _log_likelihood(d, strata) if len(d) else 0.0
        tests.append(LagTest(m, g, df, p, ll, n_strata, p_chi2))
        strata = np.unique(strata * n_codes + x, return_inverse=True)[1].ravel()  # the window grows
    return len(d), holm_adjusted(tests)


def holm_adjusted(tests: Iterable[LagTest]) -> tuple[LagTest, ...]:
    """The tests with `p_holm` set: Holm's step-down adjustment of `p_value` over the tested ones,
    p_holm(i) = max over j ≤ i of min(1, (n − j + 1) p(j)) with p(1) ≤ … ≤ p(n); untested: None."""
    tests = tuple(tests)
    tested = sorted((t for t in tests if t.tested), key=lambda t: t.p_value)
    adjusted: dict[int, float] = {}
    running = 0.0
    for rank, t in enumerate(tested):
        running = max(running, min(1.0, (len(tested) - rank) * t.p_value))
        adjusted[t.m] = running
    return tuple(replace(t, p_holm=adjusted.get(t.m)) for t in tests)


def sequential_stop(tests: Iterable[LagTest], alpha: float) -> tuple[int | None, str]:
    """Where the paper's reading stops: (m, "selected") at the first m not rejected after the correction,
    (m, "not-tested") when that first unrejected m has no degree of freedom, (None, "above-max-lag")
    when every test rejects."""
    for t in tests:
        if not t.tested:
            return t.m, "not-tested"
        if not t.rejected(alpha):
            return t.m, "selected"
    return None, "above-max-lag"


def select_lag(tests: Iterable[LagTest], alpha: float) -> int | None:
    """The paper's reading on the corrected tests: the first m not rejected; None when every test is
    rejected or the walk reaches an untested m first (`sequential_stop` says which)."""
    m, status = sequential_stop(tests, alpha)
    return m if status == "selected" else None


def last_significant_lag(tests: Iterable[LagTest], alpha: float) -> int | None:
    """1 + the largest m whose corrected test rejects (lag m+1 better than m); 1 when none does; None
    when no m was tested at all (nothing to read)."""
    tests = tuple(tests)
    if not any(t.tested for t in tests):
        return None
    return 1 + max((t.m for t in tests if t.rejected(alpha)), default=0)


def condition_flags(
    tests: Sequence[LagTest],
    alpha: float,
    rows: int,
    episodes_without_rows: int,
    episodes_given: int,
    max_lag: int,
    chi2_p: bool,
) -> tuple[Flag, ...]:
    """What one condition's tests cannot tell, one flag per parameter and reason."""
    flags = [
        Flag(
            f"test m={t.m}",
            "not-tested",
            f"0 degrees of freedom (G = 0): in no window of D_(k-1), O_(k-1..k-{t.m}) do both "
            f"O_(k-{t.m + 1}) and D_k vary, so the {rows} rows cannot tell lag {t.m + 1} from lag {t.m}",
        )
        for t in tests
        if not t.tested
    ]
    m, status = sequential_stop(tests, alpha)
    if status == "not-tested":
        flags.append(
            Flag(
                "selected_lag",
                "not-tested",
                f"the sequential reading stops at test m={m}, which is not tested (0 df): whether lag "
                f"{m + 1} fits better than lag {m} is unknown, so no lag is selected",
            )
        )
    elif status == "above-max-lag":
        flags.append(
            Flag(
                "selected_lag",
                "above-max-lag",
                f"every test m=1..{max_lag} rejects after the correction: the lag is > {max_lag}",
            )
        )
    if not any(t.tested for t in tests):
        flags.append(Flag("last_significant_lag", "not-tested", "no test has a degree of freedom"))
    if chi2_p:
        sparse = [t.m for t in tests if t.tested and rows < SPARSE_ROWS_PER_WINDOW * t.strata_m]
        if sparse:
            flags.append(
                Flag(
                    "p_value",
                    "sparse-windows",
                    f"tests m={', '.join(map(str, sparse))} have fewer than {SPARSE_ROWS_PER_WINDOW:g} rows "
                    "a window, where the chi2 p rejects noise far above alpha (--permutations holds its "
                    "level there)",
                )
            )
    if episodes_without_rows:
        flags.append(
            Flag(
                "episodes",
                "skipped",
                f"{episodes_without_rows} of {episodes_given} episodes have no row in the common sample "
                f"(it needs more than {max_lag + 1} steps) and are not counted",
            )
        )
    return tuple(flags)


def fit_lag(
    logs: Sequence[Any],
    *,
    max_lag: int = 10,
    alpha: float = 0.05,
    discretisation: Discretisation | None = None,
    previous_decision: bool = True,
    permutations: int = 0,
    seed: int = 0,
) -> LagFit:
    """The lag tests per condition of the given `EpisodeLog`s (see the module docstring).

    `permutations` > 0: p-values by shuffling O_{k-m-1} within windows that many times (seeded by
    `seed`), which holds its level on sparse windows where the χ² approximation does not."""
    if isinstance(max_lag, bool) or not isinstance(max_lag, int) or not 1 <= max_lag <= 50:
        raise ValueError(f"max_lag must be an integer in 1..50, got {max_lag!r}")
    if not (isinstance(alpha, int | float) and 0 < alpha < 1):
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    if isinstance(permutations, bool) or not isinstance(permutations, int) or permutations < 0:
        raise ValueError(f"permutations must be a non-negative integer, got {permutations!r}")
    if not logs:
        raise ValueError("no episode logs to fit")
    rng = np.random.default_rng(seed)
    disc = discretisation or Discretisation()
    by_condition: dict[str, list[EncodedEpisode]] = {}
    for log in logs:
        ep = encode_episode(log, disc)
        by_condition.setdefault(ep.condition, []).append(ep)
    results = {}
    for name, episodes in by_condition.items():
        rows, tests = lag_tests(episodes, max_lag, previous_decision, permutations=permutations, rng=rng)
        if rows == 0:
            longest = max(len(e.decision) for e in episodes)
            raise ValueError(
                f"condition {name!r}: no usable rows: the lag tests need episodes of more than "
                f"{max_lag + 1} steps, the longest of its {len(episodes)} has {longest}"
            )
        with_rows = sum(len(e.decision) > max_lag + 1 for e in episodes)  # as `lagged_windows` keeps them
        m, status = sequential_stop(tests, alpha)
        results[name] = ConditionResult(
            name,
            with_rows,
            rows,
            tests,
            m if status == "selected" else None,
            last_significant_lag(tests, alpha),
            PAPER_SELECTED_LAG.get(name),
            selection=status,
            episodes_without_rows=len(episodes) - with_rows,
            flags=condition_flags(
                tests, alpha, rows, len(episodes) - with_rows, len(episodes), max_lag, not permutations
            ),
        )
    return LagFit(max_lag, float(alpha), disc, previous_decision, permutations, results)
