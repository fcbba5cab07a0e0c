"""strategies.fit.passive.choices (and `fit_passive`): the enumeration and the λ profile fits on synthetic
participants, pooling per level, a flat profile marked not identified."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from strategies.fit.passive.analysis import fit_passive
from strategies.fit.passive.choices import fit_group, fit_levels
from strategies.fit.passive.model import GAMMA_GRID, HEURISTICS
from strategies.fit.passive.recovery import simulate_heuristic_agent, simulate_subset_agent
from strategies.fit.passive.trials import group_trials
from strategies.stimuli import DEFAULT_CUES
from tests.strategies.fit.passive.conftest import MODEL
from tests.strategies.fit.passive.conftest import passive_log as _log

HEURISTICS_LIST = list(HEURISTICS)


@pytest.mark.parametrize(("mask", "lapse"), [([1, 1, 0, 0], 0.1), ([0, 1, 1, 0], 0.05), ([1, 1, 1, 1], 0.2)])
def test_enumeration_recovers_a_subset_agent(tables, mask, lapse):
    trials, answers = simulate_subset_agent(mask, "none", lapse, seed=7, cues=DEFAULT_CUES)
    _, (group, *_) = group_trials([_log(trials, answers)], include_training=True)
    fit = fit_group(tables, group)
    best = fit.subsets[fit.best_subset]
    assert best.cues == tuple(n for n, b in zip(MODEL.names, mask, strict=True) if b)
    assert best.lapse == pytest.approx(lapse, abs=0.08)
    assert sum(s.posterior for s in fit.subsets) == pytest.approx(1.0)
    assert best.bic == min(s.bic for s in fit.subsets)
    assert fit.features_used == sum(mask)


def test_profile_fit_of_a_prob_gain_agent(tables):
    # On the default table Bayes on all cues and take-the-best disagree only when all four cues differ
    # and the best one is outvoted (left [0,1,1,1] against right [1,0,0,0]: 2.90 > 2.77 in log-odds); about
    # one generated trial in 250. Add 20 such trials answered as ProbGain with λ = 0 (all cues: left).
    # ProbGain keeps all four there iff γ^4 S_4 > γ^3 S_3, i.e. γ > S_3 / S_4 (S_i = Σ_{j≤i} v_I), and
    # the other prefixes bind later, so the identified interval is (S_3 / S_4, 1].
    trials, answers = simulate_heuristic_agent("ProbGain", "intense", 0.0, 0.0, seed=3, cues=DEFAULT_CUES)
    first_test = next(t for t in trials if t.phase == "test")
    critical = [
        replace(first_test, trial=1000 + i, left=(0, 1, 1, 1), right=(1, 0, 0, 0), correct_side="left")
        for i in range(20)
    ]
    fit = fit_passive([_log([*trials, *critical], [*answers, *["left"] * 20])])
    (g,) = fit.groups
    h = next(x for x in g.heuristics if x.name == "ProbGain")
    w = np.asarray(MODEL.validities)
    v = np.sort(w**2 / (w**2 + (1 - w) ** 2) - 0.5)[::-1]
    threshold = v[:3].sum() / v.sum()
    step = GAMMA_GRID[0] - GAMMA_GRID[1]
    assert h.gamma_interval[1] == 1.0
    assert threshold < h.gamma_interval[0] <= threshold + step
    assert h.lapse == 0.0 and h.loglik == max(h.profile)
    assert h.lambda_interval_s[0] == 0.0
    assert h.lambda_interval_s[1] == pytest.approx(-0.5 * math.log(h.gamma_interval[0]))
    assert h.lambda_s == pytest.approx(-0.5 * math.log(h.gamma))
    # LogOdds (take-the-best at every γ) must call the 20 critical trials a lapse
    lo = next(x for x in g.heuristics if x.name == "LogOdds")
    assert lo.loglik < h.loglik - 10 and lo.lapse > 0
    assert "ProbGain" in g.best_heuristic and "LogOdds" not in g.best_heuristic
    assert h.log_evidence == pytest.approx(math.log(np.mean(np.exp(h.profile))))


def test_level_pooling_sums_profiles(tables):
    logs = []
    for i, lapse in enumerate((0.0, 0.1, 0.2)):
        trials, answers = simulate_heuristic_agent(
            "InfoFree", "moderate", 0.2, lapse, seed=10 + i, cues=DEFAULT_CUES
        )
        logs.append(_log(trials, answers, participant=f"p{i}"))
    _, groups = group_trials(logs)
    fits = [fit_group(tables, g) for g in groups]
    (level,) = fit_levels(tables, fits)
    assert level.participants == ("p0", "p1", "p2") and level.level == "moderate"
    for i in range(len(HEURISTICS)):
        total = sum(f.heuristics[i].profile for f in fits)
        assert level.heuristics[i].loglik == pytest.approx(total.max())
        g = int(np.flatnonzero(level.heuristics[i].gamma == GAMMA_GRID)[0])
        used = tables.heuristic[HEURISTICS_LIST[i]][1][g]
        assert level.heuristics[i].features_used_mean == pytest.approx(
            np.mean([used[f.patterns].mean() for f in fits])
        )
        assert level.heuristics[i].gamma in GAMMA_GRID[total >= total.max() - 1e-9]
    assert level.participant_features_mean == pytest.approx(np.mean([f.features_used for f in fits]))
    for i, s in enumerate(level.pooled_subsets):
        assert s.loglik == pytest.approx(sum(f.subsets[i].loglik for f in fits))
    assert sum(s.posterior for s in level.pooled_subsets) == pytest.approx(1.0)
    assert level.pooled_subsets[level.pooled_best_subset].bic == min(s.bic for s in level.pooled_subsets)


def test_a_flat_lambda_profile_is_marked_not_identified(tables):
    # LogOdds is take-the-best at every γ on this table: its profile is flat, its λ is not identified;
    # ProbGain's is not flat once a trial tells Bayes from take-the-best (test_profile_fit_...).
    trials, answers = simulate_heuristic_agent("LogOdds", "moderate", 0.1, 0.05, seed=6, cues=DEFAULT_CUES)
    fit = fit_passive([_log(trials, answers)])
    (g,) = fit.groups
    lo = next(h for h in g.heuristics if h.name == "LogOdds")
    assert np.ptp(lo.profile) == 0 and "whole γ grid" in lo.not_identified["lambda_s"]
    (level,) = fit.levels
    assert "lambda_s" in next(h for h in level.heuristics if h.name == "LogOdds").not_identified
    first_test = next(t for t in trials if t.phase == "test")
    critical = [replace(first_test, trial=900 + i, left=(0, 1, 1, 1), right=(1, 0, 0, 0)) for i in range(5)]
    fit = fit_passive([_log([*trials, *critical], [*answers, *["left"] * 5])])
    pg = next(h for h in fit.groups[0].heuristics if h.name == "ProbGain")
    assert np.ptp(pg.profile) > 1 and "lambda_s" not in pg.not_identified
