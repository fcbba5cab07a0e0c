"""strategies.fit.passive.model: the pair model agrees with the stimuli's own model, and the heuristic tables
come from the heuristics at γ = exp(-λ / t_T).

(The test files of this folder are named test_passive_*.py: the test folders have no __init__.py, so two
files of one basename would clash.)
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from strategies.fit.passive.model import GAMMA_GRID
from strategies.passive import BayesOptimal
from strategies.stimuli import CueValidityTable, all_stimuli
from tests.strategies.fit.passive.conftest import MODEL


def test_pair_log_odds_equal_the_stimulus_table():
    table = CueValidityTable()
    x = all_stimuli(4)
    pairs = [(a, b) for a, b in itertools.product(x, x) if (a != b).any()]
    left = np.array([a for a, _ in pairs])
    right = np.array([b for _, b in pairs])
    p_table = table.p_first_is_treasure(left, right)
    p_pair = 1 / (1 + np.exp(-((left - right) @ MODEL.llr)))
    np.testing.assert_allclose(p_pair, p_table, rtol=1e-12)
    for j, t in enumerate(MODEL.feature_prob()):  # columns d = -1, 0, +1; rows left, right
        np.testing.assert_allclose(t.sum(axis=1), 1.0)
        assert math.log(t[0, 2] / t[1, 2]) == pytest.approx(MODEL.llr[j])
        assert math.log(t[0, 0] / t[1, 0]) == pytest.approx(-MODEL.llr[j])
        assert t[0, 1] == t[1, 1]


def test_information_value_of_all_cues_is_that_of_the_pair():
    # I(side; pair) by brute force over ordered stimulus pairs (treasure ~ P(x|T), other ~ P(x|not T),
    # identical pairs excluded), against the enumeration's value for the full subset.
    table = CueValidityTable()
    x = all_stimuli(4)
    pt, pn = table.p_stimulus(True), table.p_stimulus(False)
    joint = {}
    for i, j in itertools.product(range(len(x)), repeat=2):
        if i == j:
            continue
        joint[(i, j, "left")] = 0.5 * pt[i] * pn[j]
        joint[(j, i, "right")] = 0.5 * pt[i] * pn[j]
    z = sum(joint.values())
    pair = {}
    for (a, b, _), p in joint.items():
        pair[(a, b)] = pair.get((a, b), 0.0) + p / z
    info = sum(p / z * math.log2((p / z) / (pair[(a, b)] * 0.5)) for (a, b, _), p in joint.items())
    bits = MODEL.information_bits()
    assert bits[-1] == pytest.approx(info, rel=1e-9)
    assert bits[0] == 0.0
    # more cues never carry less information
    masks = MODEL.subsets()
    for i, j in itertools.product(range(len(masks)), repeat=2):
        if (masks[i] <= masks[j]).all():
            assert bits[i] <= bits[j] + 1e-12


def test_subset_rules_are_naive_bayes_on_the_subset():
    pats = MODEL.patterns()
    signs = MODEL.subset_signs()
    tabs = MODEL.feature_prob()
    for s, mask in enumerate(MODEL.subsets()):
        if not mask.any():
            assert (signs[s] == 0).all()
            continue
        nb = BayesOptimal(class_prior="equal").fit_tables([tabs[j] for j in np.flatnonzero(mask)], ("L", "R"))
        p_left = nb.predict_proba(pats[:, mask])[:, 0]
        expected = np.where(np.isclose(p_left, 0.5, atol=1e-12), 0, np.where(p_left > 0.5, 1, -1))
        np.testing.assert_array_equal(signs[s], expected)


def test_info_free_uses_ceil_p_gamma_on_every_pattern(tables):
    _, used = tables.heuristic["InfoFree"]
    expected = np.maximum(1, np.ceil(4 * GAMMA_GRID - 1e-12)).astype(int)
    np.testing.assert_array_equal(used, np.repeat(expected[:, None], used.shape[1], axis=1))


def test_log_odds_is_take_the_best_on_the_default_table(tables):
    # With validities 0.8/0.7/0.6/0.55 the first differing cue's log-odds exceeds any later sum that
    # could reverse it inside LogOdds' most confident prefix, so LogOdds decides as take-the-best at
    # every γ: one choice rule, λ not identifiable from its choices.
    d = MODEL.patterns() - 1
    ttb = np.array([next((int(v) for v in row if v), 0) for row in d])
    sides, _ = tables.heuristic["LogOdds"]
    assert (sides == ttb).all()
    assert tables.n_choice_rules("LogOdds") == 1
    # ProbGain at γ = 1 adds every differing cue: Bayes on all four
    np.testing.assert_array_equal(tables.heuristic["ProbGain"][0][0], MODEL.subset_signs()[-1])
