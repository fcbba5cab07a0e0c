"""strategies.fit.passive.recovery: the synthetic participants check their arguments; recovery statistics
and confusion matrices."""

from __future__ import annotations

import math

import pytest

from strategies.fit.passive.recovery import (
    confusion,
    recovery,
    simulate_heuristic_agent,
    simulate_subset_agent,
)
from strategies.stimuli import DEFAULT_CUES


def test_simulated_agents_check_their_arguments():
    with pytest.raises(ValueError, match="unknown heuristic 'Greedy'"):
        simulate_heuristic_agent("Greedy", "none", 0.1, 0.0, seed=0, cues=DEFAULT_CUES)
    with pytest.raises(ValueError, match="lapse must be in"):
        simulate_subset_agent([1, 0, 0, 0], "none", 1.5, seed=0, cues=DEFAULT_CUES)
    with pytest.raises(ValueError, match="mask of 4 cues"):
        simulate_subset_agent([1, 0], "none", 0.1, seed=0, cues=DEFAULT_CUES)


def test_recovery_and_confusion():
    r = recovery("x", [0.0, 1.0, 2.0], [0.5, 1.5, 2.5])
    assert r.pearson_r == pytest.approx(1.0) and r.bias == pytest.approx(0.5) and r.rmse == pytest.approx(0.5)
    assert math.isnan(recovery("x", [1.0, 1.0], [0.0, 2.0]).pearson_r)
    m = confusion(["a", "a", "b"], ["a", "tie", "b"], ["a", "b"], ["a", "b", "tie"])
    assert m.tolist() == [[1, 0, 1], [0, 1, 0]]
    with pytest.raises(ValueError, match="'c'"):
        confusion(["c"], ["a"], ["a"], ["a"])
