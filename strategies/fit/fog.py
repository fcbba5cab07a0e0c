"""AdaptiveSwitch and ForwardExplore fitted to logged episodes by maximum likelihood.

Contract: `replay_episode(log, scenario)` rebuilds the observations an agent had at each logged step (the
log keeps poses and actions, not the depth rays) by running the logged actions through `sim.episode` on
the logged scenario, condition and seed, and refuses a log whose poses do not come back. `fit_adaptive`
and `fit_forward` take those replayed episodes and return frozen results: the maximum-likelihood
parameters (as the strategies' own parameter classes, ready for `strategies.params.save_params`) and each
episode's log-likelihood. `loglik_adaptive` / `loglik_forward` score given parameters. No file I/O here.

What is scored, per step:
- the action symbol: the motion class (`strategies.exploration.motion_class`: still, spin left/right,
  forward, arc left/right) and the test decision (none, observe target j, classify j as y). Motion is
  scored by class, not by a density on (v, ω): see `strategies.exploration`'s docstring.
- its probability under the strategy, from the strategy's own code: the greedy target policies
  (`GreedyTargets.action`, deterministic, the same for both models), and, when they pass, the heuristic's
  `action_probability` (AdaptiveSwitch: the latent heuristic g ∈ {π1, π2, π3}; ForwardExplore: one).
- with a lapse ε: P = (1 − ε)·P_model + ε/18 (18 symbols), so that no single step can rule a model out.

AdaptiveSwitch's latent state. The times at which Algorithm 1 draws a heuristic do not depend on which
heuristic was drawn: the counter k and the flag g > 0 move with the greedy steps alone (`choice_due`), so
given K the episode splits into segments, each run by one heuristic restarted at its start. The heuristics
are scored on every segment once per K (`_segments`; AreaCoverage twice, as its U-turn side survives its
restarts); a forward algorithm over (g, U-turn side, Π) — Π carries the history of discounts — then gives
the episode likelihood for any (b, γ, β) in milliseconds (`_forward`, using `adaptive.next_probabilities`,
the code `act` runs). K is searched over a wide grid (a factor of two apart), the values the data
vote for (`_k_votes`: every restart that shows, for every m-th timeout it may be) and around the best so
far (`_around`: ±1, ±2, half, twice) until the best stays; (b2/(b2 + b3), γ, β, ε) by Nelder–Mead at the
best K. The likelihood is sharply peaked in K (one step off costs about as much as a wrong grid value),
so the votes, not the grid, find it.

The lapse ε is fitted with the rest (held when given): the heuristics' per-step probabilities are kept
(`_Segments.q`), so a new ε costs a logarithm per step, not a new scoring. `Flag`s name what the data
leave undetermined (a bound, a flat direction, the edge of the K search, a poor fit per step).

Not identifiable, structurally: b1. Line 19 or 21 overwrites Π[1] at every choice that is not a timeout,
and the first choice never is, so b1 never reaches a probability; only b2 : b3 matters (`b_ratio`
= b2/(b2 + b3)). The fitted b is written as (1/3, 2/3·b_ratio, 2/3·(1 − b_ratio)).
The heuristics' own parameters (wall side and distance, lane, mean leg, ...) and the target policies' are
held at the given base parameters (defaults): they are not fitted.

ForwardExplore: turn_probability is fitted (bounded 1-D search); the class probabilities of ForwardMotion
are linear in it (every draw but the turn-start is independent of it), so the heuristic is run once at
turn_probability 0 and 1 and the likelihood at any p is exact from the two.

One file, over 600 lines: both fits read the same replayed episodes, score the greedy target policies
alike, mix in the same lapse and raise the same `Flag`s; the AdaptiveSwitch part is most of it (segments,
the forward algorithm, the K search, in that order below), and this docstring is its map.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from sim.episode import Episode
from sim.interface import Action, Classify, Observation, Observe, TaskInfo
from sim.log import EpisodeLog, logged_scenario
from sim.world import Scenario
from strategies.adaptive import AdaptiveSwitch, AdaptiveSwitchParams, next_probabilities
from strategies.exploration import (
    MOTION_CLASSES,
    ForwardExploreParams,
    ReplayDepth,
    forward_explore_strategy,
    motion_class,
)

N_SYMBOLS = len(MOTION_CLASSES) * 3  # motion class × test kind (none, observe, classify)
from strategies.fit.fog_defaults import DEFAULT_K_GRID, DEFAULT_LAPSE  # noqa: E402 (kept beside the rest)
from strategies.fit.workers import ChunkWorkers, DaskChunks  # noqa: E402

DEFAULT_K_CANDIDATES = 8
LAPSE_BOUNDS = (1e-4, 0.5)  # ε's range when it is fitted
BETA_BOUNDS = (1e-3, 1e3)  # β's: beyond, the data cannot tell (it acts at a handful of choices)
POOR_LAPSE = 0.1  # a fitted ε above this: more than one step in ten is not explained by the model
LR_95 = 1.920729410347062  # χ²₁(0.95) / 2
_PRUNE_NATS = 20.0  # forward-algorithm hypotheses this far below the total are dropped
_BEAM = 24  # and at most this many are kept (the most probable)


@dataclass(frozen=True)
class ReplayedEpisode:
    """A logged episode with the observations its agent had before each step."""

    source: str
    task: TaskInfo
    observations: tuple[Observation, ...]
    classes: np.ndarray  # observed motion class per step
    tests: tuple[tuple | None, ...]  # observed test decision per step (`test_key`)
    modes: tuple[str | None, ...]  # the logged mode labels (robot logs; not used by the fit)
    # what it was replayed from: pickled, it is sent as these and replayed again where it arrives (a Dask
    # worker): ~220 bytes a step, where a step's depth rays alone are 800
    log: EpisodeLog | None = dataclasses.field(default=None, repr=False, compare=False)
    scenario: Scenario | None = dataclasses.field(default=None, repr=False, compare=False)

    def __reduce__(self):
        if self.log is None or self.scenario is None:
            raise TypeError(f"{self.source}: a replayed episode without its log cannot be sent elsewhere")
        return replay_episode, (self.log, self.scenario, self.source)

    @functools.cached_property
    def depth(self) -> ReplayDepth:
        """The depth readings of its observations, shared by every heuristic that scores them."""
        return ReplayDepth(self.task, self.observations)


def test_key(test: Observe | Classify | dict | None) -> tuple | None:
    """A test decision as a comparable key: ("observe", target), ("classify", target, label) or None."""
    if test is None:
        return None
    if isinstance(test, Observe):
        return ("observe", test.target_id)
    if isinstance(test, Classify):
        return ("classify", test.target_id, test.label)
    if test.get("kind") == "observe":
        return ("observe", test.get("target"))
    return ("classify", test.get("target"), test.get("label"))


def _logged_action(row: dict) -> Action:
    test = row.get("test")
    decision: Observe | Classify | None = None
    if test is not None:
        decision = (
            Observe(test["target"], test.get("feature"))
            if test["kind"] == "observe"
            else Classify(test["target"], test["label"])
        )
    return Action(row["action"]["v_mps"], row["action"]["w_radps"], decision, row.get("mode"))


def replay_episode(log: EpisodeLog, scenario: Scenario, source: str = "<log>") -> ReplayedEpisode:
    """Replay the logged actions on the logged scenario, condition and seed, from the logged start pose
    (`sim.log.logged_scenario`); collect the observations.

    ValueError when the scenario is not the logged one (content hash), the log has no steps, or a replayed
    pose departs from the logged one (the log was written by another version of the world)."""
    header = log.header
    if scenario.content_hash != header["scenario"]["content_hash"]:
        raise ValueError(
            f"{source}: logged on scenario {header['scenario']['id']!r} with content hash "
            f"{header['scenario']['content_hash']!r}, not {scenario.content_hash!r}"
        )
    if not log.steps:
        raise ValueError(f"{source}: the episode has no steps: nothing to fit")
    given = scenario
    try:  # from the logged start (a study hunt's is drawn), under the logged horizon and budget
        scenario = logged_scenario(scenario, header)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None
    episode = Episode(scenario, header["condition"]["name"], header["seed"], known_map=header["known_map"])
    obs = episode.reset()
    observations, classes, tests, modes = [], [], [], []
    body = scenario.agent
    for row in log.steps:
        action = _logged_action(row)
        observations.append(obs)
        classes.append(
            motion_class(
                action.speed_mps, action.turn_rate_radps, body.max_speed_mps, body.max_turn_rate_radps
            )
        )
        tests.append(test_key(row.get("test")))
        modes.append(row.get("mode"))
        result = episode.step(action)
        if max(abs(a - b) for a, b in zip(result.pose, row["pose"], strict=True)) > 1e-6:
            raise ValueError(
                f"{source}: step k={row['k']}: the replayed pose {list(result.pose)} is not the logged "
                f"{row['pose']}: the log does not replay on this scenario"
            )
        if result.done:
            break
        obs = result.observation
    return ReplayedEpisode(
        source, episode.task, tuple(observations), np.array(classes), tuple(tests), tuple(modes), log, given
    )


# ------------------------------------------------------------------------------------------------
def _emissions(q: np.ndarray, lapse: float) -> np.ndarray:
    return np.log((1.0 - lapse) * q + lapse / N_SYMBOLS)


@dataclass(frozen=True)
class _Greedy:
    """What the greedy target policies say at each step (None: they pass), scored once per episode: they
    are deterministic, so only how many of their steps match the logged symbol matters."""

    mode: tuple[str | None, ...]
    n_match: int
    n_miss: int

    def loglik(self, lapse: float) -> float:
        return self.n_match * math.log(1.0 - lapse + lapse / N_SYMBOLS) + (
            self.n_miss * math.log(lapse / N_SYMBOLS) if self.n_miss else 0.0
        )


def _greedy(ep: ReplayedEpisode, targets) -> _Greedy:
    modes, match, miss = [], 0, 0
    limits = (ep.task.agent.max_speed_mps, ep.task.agent.max_turn_rate_radps)
    for obs, c, test in zip(ep.observations, ep.classes, ep.tests, strict=True):
        action = targets.action(obs)
        if action is None:
            modes.append(None)
            continue
        modes.append(action.mode)
        same = motion_class(action.speed_mps, action.turn_rate_radps, *limits) == c
        if same and test_key(action.test) == test:
            match += 1
        else:
            miss += 1
    return _Greedy(tuple(modes), match, miss)


# --- AdaptiveSwitch ------------------------------------------------------------------------------
_CARRIES = (1.0, -1.0)  # AreaCoverage's U-turn side, which survives its restarts (`AreaCoverage.carry`)


@dataclass(frozen=True)
class _Segments:
    """An episode's heuristic segments under one K. Per segment: whether the choice opening it discounts
    the heuristic that ran before (a timeout), whether the agent was near a wall then, π2's U-turn side
    after it (entering with +1, −1) and its first step; per exploring step the probability of the logged
    symbol under π1, π2 entering with carry +1, π2 with −1, π3 (`q`, rows of a segment from `bounds`).
    The lapse enters only through `loglik`, so ε is fitted without scoring the heuristics again."""

    timed_out: tuple[bool, ...]
    near_wall: tuple[bool, ...]
    carry_out: tuple[tuple[float, float], ...]
    start_k: tuple[int, ...]
    q: np.ndarray
    bounds: np.ndarray

    def loglik(self, lapse: float) -> np.ndarray:
        """(segments, 4): each segment's log-likelihood under each column of `q`."""
        if not len(self.bounds):
            return np.zeros((0, 4))
        return np.add.reduceat(_emissions(self.q, lapse), self.bounds, axis=0)


def _segments(ep: ReplayedEpisode, params: AdaptiveSwitchParams, greedy: _Greedy) -> _Segments:
    """The heuristic segments of the episode under K = params.K, each scored under all three heuristics
    (π2 twice: its U-turn side carries over from its last run, which the latent path decides)."""
    agent = AdaptiveSwitch(params)
    agent.reset(task=ep.task, seed=0, depth=ep.depth)
    wall, area, walk = agent.heuristics
    scorers = (wall, area, copy.copy(area), walk)
    timed, near, carries, starts, bounds, rows = [], [], [], [], [], []
    k, started = 0, False
    opened = False

    def close() -> None:
        if opened:
            carries.append((scorers[1].carry, scorers[2].carry))

    for step, (obs, c, test) in enumerate(zip(ep.observations, ep.classes, ep.tests, strict=True)):
        mode = greedy.mode[step]
        if mode is not None:
            if mode == "pursue":  # line 9
                k, started = 0, False
            continue
        if agent.choice_due(1 if started else 0, k):  # the counter logic of `AdaptiveSwitch.act`
            close()
            timed.append(k >= params.K)
            near.append(agent.close_to_wall(obs))
            starts.append(step)
            bounds.append(len(rows))
            opened = True
            scorers[1].carry, scorers[2].carry = _CARRIES
            for h in scorers:
                h.restart(obs)
            k, started = 0, True
        k += 1
        rows.append([h.action_probability(obs, int(c)) if test is None else 0.0 for h in scorers])
    close()
    q = np.array(rows, dtype=float).reshape(-1, 4)
    return _Segments(
        tuple(timed), tuple(near), tuple(carries), tuple(starts), q, np.array(bounds, dtype=np.intp)
    )


def _logsumexp(values: Sequence[float]) -> float:
    top = max(values)
    return top + math.log(sum(math.exp(v - top) for v in values))


def _logaddexp(a: float, b: float) -> float:
    return a + math.log1p(math.exp(b - a)) if a >= b else b + math.log1p(math.exp(a - b))


def _forward(
    segs: _Segments, loglik: np.ndarray, params: AdaptiveSwitchParams, posteriors: bool = False
) -> tuple[float, list[np.ndarray]]:
    """log P(segments | b, γ, β), given each segment's log-likelihood per heuristic (`_Segments.loglik`),
    and (`posteriors`) the posterior over g of each segment given it and the past.

    A hypothesis is (g, carry, Π) — the heuristic that ran the last segment, π2's U-turn side and Π after
    the choice that started it; hypotheses that reach the same state are merged, those `_PRUNE_NATS`
    below the total and beyond the `_BEAM` most probable are dropped (a bound on the work when segments
    do not tell the heuristics apart). Plain floats and tuples throughout: it runs once per segment per
    point the optimiser tries, and a 100-participant study has 10⁴–10⁵ segments."""
    hyps: list[tuple[float, int, float, tuple[float, ...]]] = [(0.0, 0, 1.0, tuple(map(float, params.b)))]
    total = 0.0
    filtered = []
    log = math.log
    for seg_ll, timed_out, near_wall, carry_out in zip(
        loglik.tolist(), segs.timed_out, segs.near_wall, segs.carry_out, strict=True
    ):
        new: dict[tuple, list] = {}
        done: dict[tuple, tuple] = {}  # per (g, Π): the next Π, its key, its logs (g matters if timed out)
        for logw, g, carry, Pi in hyps:
            memo = (g if timed_out else 0, Pi)
            got = done.get(memo)
            if got is None:
                nxt = next_probabilities(params, Pi, g, timed_out, near_wall)
                key_pi = tuple(round(v, 12) for v in nxt)
                got = done[memo] = (nxt, key_pi, tuple(log(v) if v > 0 else None for v in nxt))
            nxt, key_pi, log_nxt = got
            side = 1 if carry > 0 else 2
            for g2, column, carry2 in ((1, 0, carry), (2, side, carry_out[side - 1]), (3, 3, carry)):
                log_p = log_nxt[g2 - 1]
                if log_p is None:
                    continue
                w = logw + log_p + seg_ll[column]
                key = (g2, carry2, key_pi)
                entry = new.get(key)
                if entry is None:
                    new[key] = [w, g2, carry2, nxt]
                else:
                    entry[0] = _logaddexp(entry[0], w)
        norm = _logsumexp([v[0] for v in new.values()])
        total += norm
        hyps = [(w - norm, g, cy, Pi) for w, g, cy, Pi in new.values() if w - norm > -_PRUNE_NATS]
        if len(hyps) > _BEAM:
            hyps = sorted(hyps, key=lambda h: h[0], reverse=True)[:_BEAM]
        if posteriors:
            post = [0.0, 0.0, 0.0]
            for w, g, _, _ in hyps:
                post[g - 1] += math.exp(w)
            filtered.append(np.array(post) / (post[0] + post[1] + post[2]))
    return total, filtered


def _with(base: AdaptiveSwitchParams, b_ratio: float, K: int, gamma: float, beta: float):
    return dataclasses.replace(
        base, b=(1 / 3, 2 / 3 * b_ratio, 2 / 3 * (1 - b_ratio)), K=int(K), gamma=gamma, beta=beta
    )


@dataclass(frozen=True)
class Flag:
    """A fitted value the data do not pin down, or a fit that explains the steps poorly."""

    parameter: str
    code: str  # "at-bound", "flat", "poor-fit", "k-at-search-edge"
    message: str


@dataclass(frozen=True)
class AdaptiveFit:
    params: AdaptiveSwitchParams  # the maximum-likelihood parameters (b1 arbitrary: see the docstring)
    b_ratio: float  # b2 / (b2 + b3)
    lapse: float  # ε: fitted, or the value given
    lapse_fitted: bool
    loglik: float
    episode_loglik: tuple[float, ...]
    k_profile: tuple[tuple[int, float], ...]  # (K, max log-likelihood at that K)
    n_steps: int
    flags: tuple[Flag, ...] = ()
    baseline_loglik: float = math.nan  # the symbols' own frequencies, observations ignored
    n_free: int = 5  # b_ratio, K, γ, β, ε (4 when ε is given)


def _prepare(episodes: Sequence[ReplayedEpisode], base) -> list[_Greedy]:
    if not episodes:
        raise ValueError("no episodes to fit")
    agent = AdaptiveSwitch(base)
    out = []
    for ep in episodes:
        agent.reset(task=ep.task, seed=0)
        out.append(_greedy(ep, agent.targets))
    return out


def _sigmoid(v: float) -> float:
    return 1 / (1 + math.exp(-max(-50.0, min(50.0, v))))


def _logit(p: float) -> float:
    return math.log(p / (1 - p))


def _lapse_of(z: float) -> float:
    lo, hi = LAPSE_BOUNDS
    return lo + (hi - lo) * _sigmoid(z)


def _lapse_z(lapse: float) -> float:
    lo, hi = LAPSE_BOUNDS
    return _logit(min(1 - 1e-9, max(1e-9, (lapse - lo) / (hi - lo))))


def _unpack(x: np.ndarray, lapse: float | None) -> tuple[float, float, float, float]:
    """(b_ratio, γ, β, ε) from the free vector; ε from x[3] unless given."""
    b_ratio = _sigmoid(x[0])
    gamma = min(1.0, max(1e-6, _sigmoid(x[1])))
    lo, hi = (math.log(b) for b in BETA_BOUNDS)
    beta = math.exp(max(lo, min(hi, x[2])))
    return b_ratio, gamma, beta, (_lapse_of(x[3]) if lapse is None else lapse)


def _k_votes(
    episodes: Sequence[ReplayedEpisode], base: AdaptiveSwitchParams, greedy: Sequence[_Greedy]
) -> list[tuple[int, int]]:
    """Values of K the data point at, with their votes, the most surprising first (below).

    From each start of exploring (the episode's, and after each pursuit: the state is known there), the
    heuristics run without restarts; when the last of them fails to explain a step (at the run's
    exploring step i), a restart happened at or a few steps before: the scorers restart there and run
    on, so a run gives one failure per restart that shows. Algorithm 1's counter restarts a heuristic at
    the run's exploring steps m·(K + 1) + 1 (m = 1, 2, ...), and a restart that shows does so at that
    step or up to three after; not every restart shows (the same heuristic drawn again going on alike),
    so a failure is the m-th timeout for an unknown m and votes for K = (i − 1 − j)/m − 1, j = 0..3,
    for every m that divides. The true K collects a vote from every failure; its divisors do too (their
    boundaries include K's), and the likelihood tells them apart. K that every failure votes for (K <= 3)
    are not returned: the grid and the search around the best K reach them if the likelihood points there."""
    votes: dict[int, int] = {}
    failures: list[int] = []
    for ep, gr in zip(episodes, greedy, strict=True):
        agent = AdaptiveSwitch(base)
        agent.reset(task=ep.task, seed=0, depth=ep.depth)
        scorers = agent.heuristics
        alive: list[bool] | None = None
        i = 0

        def vote(i: int) -> None:
            failures.append(i)
            cast = set()
            for j in range(4):
                span = i - 1 - j
                for m in range(1, span // 2 + 1):
                    if span % m == 0 and span // m - 1 >= 1:
                        cast.add(span // m - 1)
            for K in cast:
                votes[K] = votes.get(K, 0) + 1

        for step, (obs, c, test) in enumerate(zip(ep.observations, ep.classes, ep.tests, strict=True)):
            mode = gr.mode[step]
            if mode == "pursue":
                alive = None
                continue
            if mode is not None:
                continue
            if alive is None:
                alive, i = [True, True, True], 0
                scorers[1].carry = 1.0
                for h in scorers:
                    h.restart(obs)
            i += 1
            for n, h in enumerate(scorers):
                if alive[n] and (test is not None or h.action_probability(obs, int(c)) == 0.0):
                    alive[n] = False
            if not any(alive):  # the last survivor failed here: a restart at or before this step
                vote(i)
                alive = [True, True, True]
                for h in scorers:
                    h.restart(obs)
                    alive[scorers.index(h)] = test is None and h.action_probability(obs, int(c)) > 0.0
                if not any(alive):  # nothing explains this step even restarted (a lapse): go on
                    alive = [True, True, True]
    n = len(failures)

    def surprise(kv: tuple[int, int]) -> float:
        # a failure at a random step votes for K with probability about 4/(K + 1) (one j of four in every
        # K + 1 steps): small K collect votes from everything, so rank by votes above that chance
        chance = _vote_chance(kv[0])
        return (kv[1] - n * chance) / math.sqrt(n * chance * (1 - chance))

    # K <= 3 gets a vote from every failure (one of four consecutive spans divides by K + 1): its votes
    # say nothing, and a capped chance made it the most "surprising" as failures grew (a 100-participant
    # study proposed K = 1, 2, 3, each segment two to four steps long: half the fit's time, never the best)
    informative = [kv for kv in votes.items() if _vote_chance(kv[0]) < 1.0]
    return sorted(informative, key=lambda kv: (-surprise(kv), -kv[0]))


def _vote_chance(K: int) -> float:
    """The probability that a failure at a random step votes for K (`_k_votes`)."""
    return min(1.0, 4 / (K + 1))


def _longest_run(greedy: _Greedy) -> int:
    """The most exploring steps between two pursuits (Algorithm 1's counter k never gets further)."""
    longest = run = 0
    for mode in greedy.mode:
        if mode == "pursue":
            run = 0
        elif mode is None:
            run += 1
            longest = max(longest, run)
    return longest


def _around(K: int) -> set[int]:
    """Where to look next to a best K: its neighbours, and half and twice as long a heuristic run (in
    units of K + 1, the steps between two timeouts)."""
    out = {K - 2, K - 1, K + 1, K + 2, 2 * (K + 1) - 1, round((K + 1) / 2) - 1}
    return {k for k in out if k >= 1}


def fit_adaptive(
    episodes: Sequence[ReplayedEpisode],
    *,
    base: AdaptiveSwitchParams | None = None,
    k_grid: Sequence[int] = DEFAULT_K_GRID,
    k_candidates: int = DEFAULT_K_CANDIDATES,
    lapse: float | None = None,
    progress: Callable[[int], None] | None = None,
    jobs: int = 1,
    client: Any = None,
) -> AdaptiveFit:
    """Maximum likelihood of (b2 : b3, K, γ, β, ε) over all `episodes` jointly (one parameter set); ε is
    held at `lapse` when that is given.

    K: the log-likelihood at (b2 : b3, γ, β) = (½, ½, 1), ε maximised, for every K of `k_grid` and the
    `k_candidates` most voted by `_k_votes` (K changes the likelihood by hundreds of nats, the others by
    tens); then around the best so far (`_around`: ±3, half, twice, a third, three times) until the best
    stays. Nelder–Mead on (b2 : b3, γ, β, ε) from two starts at the best K (and the runner-up if it is
    within 50 nats). The reported profile is the log-likelihood of every K tried at the fitted
    (b2 : b3, γ, β, ε). `progress(1)` is called per K. With `jobs` > 1 the episodes are held by that many
    worker processes (`strategies.fit.workers`), which score their segments under each K (every step by
    every heuristic) and sum their log-likelihoods at each point tried; given a Dask `client`, by the
    workers of its cluster (`DaskChunks`; `jobs` is then not used). The result is the same, sums in the
    same order."""
    if lapse is not None and not 0 < lapse < 1:
        raise ValueError(f"lapse must be in (0, 1), got {lapse!r}")
    base = base or AdaptiveSwitchParams()
    greedy = _prepare(episodes, base)
    held = [_Held(ep, g) for ep, g in zip(episodes, greedy, strict=True)]
    with ChunkWorkers(held, jobs) if client is None else DaskChunks(held, client) as workers:
        return _fit_adaptive(episodes, base, greedy, k_grid, k_candidates, lapse, progress, workers)


@dataclass
class _Held:
    """An episode as `_fit_adaptive`'s workers hold it: replayed, its greedy steps scored, and its segments
    under each K still kept (mutable: the K search adds and drops them where the episode lives)."""

    episode: ReplayedEpisode
    greedy: _Greedy
    segs: dict[int, _Segments] = dataclasses.field(default_factory=dict)


def _hold_segments(item: _Held, params: AdaptiveSwitchParams, keep: frozenset[int]) -> None:
    item.segs = {k: s for k, s in item.segs.items() if k in keep}
    item.segs[params.K] = _segments(item.episode, params, item.greedy)


def _segment_loglik(item: _Held, params: AdaptiveSwitchParams, lapse: float) -> float:
    segs = item.segs[params.K]
    return _forward(segs, segs.loglik(lapse), params)[0]


def _fit_adaptive(episodes, base, greedy, k_grid, k_candidates, lapse, progress, workers) -> AdaptiveFit:
    free = lapse is None

    def total(x: np.ndarray, K: int) -> float:
        b_ratio, gamma, beta, eps = _unpack(x, lapse)
        p = _with(base, b_ratio, K, gamma, beta)
        return sum(workers.map(_segment_loglik, p, eps)) + sum(g.loglik(eps) for g in greedy)

    x0 = np.array([0.0, 0.0, 0.0, _lapse_z(DEFAULT_LAPSE)])
    tried: dict[int, tuple[float, np.ndarray]] = {}
    kept: set[int] = set()  # the K whose segments the workers hold

    def screen(K: int) -> None:
        workers.map(_hold_segments, dataclasses.replace(base, K=K), frozenset(kept))
        x = x0.copy()
        if free:  # ε maximised at the screening point: a K's fit must not hinge on a fixed ε
            res = minimize_scalar(
                lambda z: -total(np.array([0.0, 0.0, 0.0, z]), K),
                bounds=(-12.0, 12.0),
                method="bounded",
                options={"xatol": 0.05},
            )
            x[3] = float(res.x)
        tried[K] = (total(x, K), x)
        kept.add(K)
        for k in sorted(kept, key=lambda k: tried[k][0])[:-3]:  # the heuristics' scores: the best 3 K
            kept.discard(k)
        if progress is not None:
            progress(1)

    # a K beyond the longest exploring run never times out: all such K are one model, K = that length
    k_cap = max(1, max(_longest_run(g) for g in greedy))
    proposed = [k for k, _ in _k_votes(episodes, base, greedy)[:k_candidates]]
    for K in sorted({min(int(k), k_cap) for k in k_grid} | {min(k, k_cap) for k in proposed}):
        screen(K)
    for _ in range(4):
        best_k = max(tried, key=lambda k: tried[k][0])
        new = sorted({min(k, k_cap) for k in _around(best_k)} - set(tried))
        for K in new:
            screen(K)
        if max(tried, key=lambda k: tried[k][0]) == best_k:
            break
    best: tuple[float, int, np.ndarray] | None = None
    ranked = sorted(tried, key=lambda k: tried[k][0], reverse=True)
    # the runner-up only if it is close: K moves the likelihood by far more than the other parameters
    for K in [k for k in ranked if k in kept][:2]:
        if tried[K][0] < tried[ranked[0]][0] - 50.0:
            continue
        for start in (tried[K][1], np.array([1.0, -1.0, 0.5, tried[K][1][3]])):
            dims = slice(None) if free else slice(0, 3)
            res = minimize(
                lambda v, K=K, start=start: -total(np.concatenate([v, start[len(v) :]]), K),
                start[dims],
                method="Nelder-Mead",
                options={"xatol": 1e-2, "fatol": 1e-2, "maxiter": 200 if free else 150},
            )
            x = np.concatenate([res.x, start[len(res.x) :]])
            if best is None or -float(res.fun) > best[0]:
                best = (-float(res.fun), K, x)
    assert best is not None
    ll, K, x = best
    b_ratio, gamma, beta, eps = _unpack(x, lapse)
    params = _with(base, b_ratio, K, gamma, beta)
    profile = tuple((k, ll if k == K else (total(x, k) if k in kept else tried[k][0])) for k in sorted(tried))
    per_episode = tuple(
        seg + g.loglik(eps) for seg, g in zip(workers.map(_segment_loglik, params, eps), greedy, strict=True)
    )
    n_steps = sum(len(ep.classes) for ep in episodes)
    baseline = _baseline_loglik(episodes)
    flags = _adaptive_flags(
        lambda v: total(v, K),
        x,
        free,
        K,
        k_cap,
        sorted(tried),
        ll,
        n_steps,
        baseline,
        b_ratio,
        gamma,
        beta,
        eps,
    )
    return AdaptiveFit(
        params, b_ratio, eps, free, ll, per_episode, profile, n_steps, flags, baseline, 5 if free else 4
    )


def _baseline_loglik(episodes: Sequence[ReplayedEpisode]) -> float:
    """The log-likelihood of the logged symbols under their own frequencies (observations ignored): a
    model that does not beat it per step explains nothing of what the agent saw."""
    counts: dict[tuple, int] = {}
    for ep in episodes:
        for c, test in zip(ep.classes.tolist(), ep.tests, strict=True):
            key = (c, None if test is None else test[0])
            counts[key] = counts.get(key, 0) + 1
    n = sum(counts.values())
    return float(sum(v * math.log(v / n) for v in counts.values()))


def _poor_fit(model: str, ll: float, n_steps: int, baseline: float, eps: float) -> list[Flag]:
    out = []
    if ll <= baseline:
        out.append(
            Flag(
                model,
                "poor-fit",
                f"{model}: log-likelihood per step {ll / n_steps:.3f} is no better than the symbols' own "
                f"frequencies ({baseline / n_steps:.3f}): the model does not explain the steps",
            )
        )
    if eps > POOR_LAPSE:
        out.append(
            Flag(
                "lapse",
                "poor-fit",
                f"{model}: lapse ε = {eps:.3f} > {POOR_LAPSE}: more than {POOR_LAPSE:.0%} of the steps are "
                "explained only as lapses",
            )
        )
    return out


def _adaptive_flags(
    total, x, free, K, k_cap, tried_k, ll, n_steps, baseline, b_ratio, gamma, beta, eps
) -> tuple[Flag, ...]:
    """Bounds, flat directions (the log-likelihood at both ends of a parameter's range, the others held,
    within 1.92 nats of the maximum: the data say nothing about it), the K search's edge, poor fits."""
    flags: list[Flag] = []
    if k_cap == K:
        flags.append(
            Flag(
                "K",
                "no-timeout",
                f"K = {K} is the longest exploring run: no heuristic timed out in these episodes, so K is "
                "only bounded below",
            )
        )
    elif K in (tried_k[0], tried_k[-1]):
        flags.append(
            Flag(
                "K",
                "k-at-search-edge",
                f"K = {K} is the {'smallest' if tried_k[0] == K else 'largest'} "
                f"value tried ({tried_k[0]}..{tried_k[-1]}): widen --k-grid",
            )
        )
    lo_beta, hi_beta = (math.log(b) for b in BETA_BOUNDS)
    ends = {
        "b_ratio": (0, -12.0, 12.0, b_ratio, b_ratio < 0.01 or b_ratio > 0.99),
        "gamma": (1, -12.0, 12.0, gamma, gamma < 0.01 or gamma > 0.99),
        "beta": (2, lo_beta, hi_beta, beta, abs(math.log(beta)) > hi_beta - 0.1),
    }
    if free:
        ends["lapse"] = (3, -12.0, 12.0, eps, False)
    for name, (i, lo, hi, value, at_bound) in ends.items():
        if at_bound:
            flags.append(Flag(name, "at-bound", f"{name} = {value:.4g} is at the bound of its range"))
        drops = []
        for end in (lo, hi):
            y = np.array(x, dtype=float)
            y[i] = end
            drops.append(ll - total(y))
        if max(drops) < LR_95:
            flags.append(
                Flag(
                    name,
                    "flat",
                    f"{name} = {value:.4g} is not identified: the log-likelihood changes by "
                    f"less than {LR_95:.2f} over its whole range (the others held at the fit)",
                )
            )
    flags += _poor_fit("adaptive-switch", ll, n_steps, baseline, eps)
    return tuple(flags)


def loglik_adaptive(
    episodes: Sequence[ReplayedEpisode], params: AdaptiveSwitchParams, lapse: float = DEFAULT_LAPSE
) -> tuple[float, ...]:
    """Each episode's log-likelihood under the given parameters."""
    greedy = _prepare(episodes, params)
    return tuple(
        _forward(s, s.loglik(lapse), params)[0] + g.loglik(lapse)
        for s, g in ((_segments(ep, params, g), g) for ep, g in zip(episodes, greedy, strict=True))
    )


def latent_heuristics(
    ep: ReplayedEpisode, params: AdaptiveSwitchParams, lapse: float = DEFAULT_LAPSE
) -> list[tuple[int, int]]:
    """(start step, most probable heuristic 1..3 given the past) per segment: a check of the latent
    inference against a robot log's mode labels."""
    greedy = _prepare([ep], params)[0]
    segs = _segments(ep, params, greedy)
    _, filtered = _forward(segs, segs.loglik(lapse), params, posteriors=True)
    # the filter at a segment has seen that segment's own steps: its argmax is the heuristic that ran it
    return [(s, int(np.argmax(f)) + 1) for s, f in zip(segs.start_k, filtered, strict=True)]


# --- ForwardExplore ------------------------------------------------------------------------------
TURN_BOUNDS = (1e-4, 0.5)


@dataclass(frozen=True)
class ForwardFit:
    params: ForwardExploreParams
    lapse: float
    lapse_fitted: bool
    loglik: float
    episode_loglik: tuple[float, ...]
    n_steps: int
    flags: tuple[Flag, ...] = ()
    baseline_loglik: float = math.nan
    n_free: int = 2  # turn_probability, ε (1 when ε is given)


def _forward_terms(ep: ReplayedEpisode, base: ForwardExploreParams, greedy: _Greedy):
    """Per exploring step, (q at turn_probability 0, q at 1) of the observed symbol."""
    agents = []
    for p_turn in (0.0, 1.0):
        agent = forward_explore_strategy(dataclasses.replace(base, turn_probability=p_turn))
        agent.reset(task=ep.task, seed=0)
        agents.append(agent.explorer)
    q0, q1 = [], []
    exploring = False
    for step, (obs, c, test) in enumerate(zip(ep.observations, ep.classes, ep.tests, strict=True)):
        if greedy.mode[step] is not None:
            exploring = False
            continue
        if not exploring:  # `Greedy.act`: the explorer restarts after the target policies let go
            for a in agents:
                a.restart(obs)
            exploring = True
        qs = [a.action_probability(obs, int(c)) if test is None else 0.0 for a in agents]
        q0.append(qs[0])
        q1.append(qs[1])
    return np.array(q0), np.array(q1)


def _forward_ll(terms, p: float, lapse: float) -> float:
    q0, q1 = terms
    q = (1 - p) * q0 + p * q1
    return float(np.log((1.0 - lapse) * q + lapse / N_SYMBOLS).sum())


def _turn_of(z: float) -> float:
    lo, hi = (math.log(b) for b in TURN_BOUNDS)
    return math.exp(lo + (hi - lo) * _sigmoid(z))


def fit_forward(
    episodes: Sequence[ReplayedEpisode],
    *,
    base: ForwardExploreParams | None = None,
    lapse: float | None = None,
) -> ForwardFit:
    """Maximum likelihood of ForwardExplore's turn_probability (and ε unless `lapse` is given) over all
    `episodes` jointly."""
    base = base or ForwardExploreParams()
    greedy = _prepare_forward(episodes, base)
    terms = [_forward_terms(ep, base, g) for ep, g in zip(episodes, greedy, strict=True)]
    free = lapse is None

    def total(p: float, eps: float) -> float:
        return sum(_forward_ll(t, p, eps) + g.loglik(eps) for t, g in zip(terms, greedy, strict=True))

    def best_turn(eps: float) -> tuple[float, float]:
        res = minimize_scalar(
            lambda z: -total(_turn_of(z), eps),
            bounds=(-12.0, 12.0),
            method="bounded",
            options={"xatol": 1e-3},
        )
        return float(res.x), -float(res.fun)

    if free:  # profile: the turn probability maximised at each ε
        res = minimize_scalar(
            lambda z: -best_turn(_lapse_of(z))[1],
            bounds=(-12.0, 12.0),
            method="bounded",
            options={"xatol": 1e-2},
        )
        eps = _lapse_of(float(res.x))
    else:
        eps = lapse
    z, ll = best_turn(eps)
    p = _turn_of(z)
    params = dataclasses.replace(base, turn_probability=p)
    per_episode = tuple(_forward_ll(t, p, eps) + g.loglik(eps) for t, g in zip(terms, greedy, strict=True))
    n_steps = sum(len(ep.classes) for ep in episodes)
    baseline = _baseline_loglik(episodes)
    flags: list[Flag] = []
    if p < TURN_BOUNDS[0] * 1.05 or p > TURN_BOUNDS[1] * 0.95:
        flags.append(
            Flag(
                "turn_probability", "at-bound", f"turn_probability = {p:.4g} is at the bound of {TURN_BOUNDS}"
            )
        )
    flags += _poor_fit("forward-explore", ll, n_steps, baseline, eps)
    return ForwardFit(
        params,
        eps,
        free,
        float(sum(per_episode)),
        per_episode,
        n_steps,
        tuple(flags),
        baseline,
        2 if free else 1,
    )


def _prepare_forward(episodes, base: ForwardExploreParams) -> list[_Greedy]:
    if not episodes:
        raise ValueError("no episodes to fit")
    return [_greedy(ep, base.greedy_targets(ep.task)) for ep in episodes]


def loglik_forward(
    episodes: Sequence[ReplayedEpisode], params: ForwardExploreParams, lapse: float = DEFAULT_LAPSE
) -> tuple[float, ...]:
    greedy = _prepare_forward(episodes, params)
    return tuple(
        _forward_ll(_forward_terms(ep, params, g), params.turn_probability, lapse) + g.loglik(lapse)
        for ep, g in zip(episodes, greedy, strict=True)
    )


def bic(loglik: float, n_free: int, n_steps: int) -> float:
    return -2.0 * loglik + n_free * math.log(max(n_steps, 1))
