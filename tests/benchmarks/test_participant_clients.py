"""The headless participants of bench_participants.py (testkit/participant_clients.py): their seeded key
walk."""

from __future__ import annotations

import itertools

import numpy as np

from testkit.participant_clients import key_walk


def test_key_walk_is_seeded_within_the_key_range_and_changes_sometimes():
    a = key_walk(np.random.default_rng([1, 0]), 2000)
    assert a == key_walk(np.random.default_rng([1, 0]), 2000)
    assert a != key_walk(np.random.default_rng([1, 1]), 2000)
    assert {f for f, _ in a} <= {-1, 0, 1} and {t for _, t in a} <= {-1, 0, 1}
    changes = sum(x != y for x, y in itertools.pairwise(a))
    assert 120 < changes < 240  # p_change 0.1, and a redraw repeats the state 1 time in 9: ~178
