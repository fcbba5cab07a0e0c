"""strategies.fit.passive.trials: grouping per participant × level, misses counted, a trial given twice
counted once, unusable trials refused naming the trial."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sim.passive_log import PassiveLog
from strategies.fit.passive.recovery import simulate_subset_agent
from strategies.fit.passive.trials import check_trial, group_trials, level_name
from strategies.stimuli import DEFAULT_CUES
from tests.strategies.fit.passive.conftest import MODEL
from tests.strategies.fit.passive.conftest import passive_log as _log


def test_grouping_counts_misses_and_skips_training_by_default():
    trials, answers = simulate_subset_agent([1, 1, 0, 0], "moderate", 0.0, seed=1, cues=DEFAULT_CUES)
    n_train = sum(t.phase == "training" for t in trials)
    log = _log(trials, answers, timed_out={n_train, n_train + 1}, interrupted={n_train + 2})
    model, groups = group_trials([log])
    assert model == MODEL
    assert [(g.level, g.deadline_ms) for g in groups] == [("moderate", 750)]
    (g,) = groups
    assert (g.n_trials, g.n_answered, g.n_timed_out, g.n_interrupted) == (240, 237, 2, 1)
    _, groups = group_trials([log], include_training=True)
    assert [g.level for g in groups] == ["none", "moderate"]  # training at 2 s, longest deadline first
    assert groups[0].n_answered == n_train


def test_grouping_errors_name_the_problem():
    trials, answers = simulate_subset_agent([1, 0, 0, 0], "none", 0.0, seed=2, cues=DEFAULT_CUES)
    tests = [i for i, t in enumerate(trials) if t.phase == "test"]
    with pytest.raises(ValueError, match="no answered test trials"):
        group_trials([_log(trials, answers, timed_out=set(tests))])
    with pytest.raises(ValueError, match=r"prior 0\.5"):
        group_trials([_log(trials, answers, prior=0.6)])
    other = _log(trials, answers, participant="p2")
    other = PassiveLog(
        header={**other.header, "cues": [{**c, "validity": 0.9} for c in other.header["cues"]]},
        trials=other.trials,
        source="p2.jsonl",
    )
    with pytest.raises(ValueError, match=r"p2\.jsonl: cue table"):
        group_trials([_log(trials, answers), other])
    with pytest.raises(ValueError, match="no passive logs"):
        group_trials([])


def test_level_names():
    assert [level_name(ms) for ms in (2000, 750, 500, 600, None)] == [
        "none",
        "moderate",
        "intense",
        "600 ms",
        "no deadline",
    ]


def test_a_log_given_twice_or_a_repeated_row_is_counted_once():
    trials, answers = simulate_subset_agent([1, 1, 0, 0], "moderate", 0.1, seed=4, cues=DEFAULT_CUES)
    log = _log(trials, answers)
    (once,) = group_trials([log])[1]
    (twice,) = group_trials([log, replace(log, source="copy.jsonl")])[1]
    assert once.n_trials == twice.n_trials == 240 and twice.n_duplicates == 240 and once.n_duplicates == 0
    np.testing.assert_array_equal(once.patterns, twice.patterns)
    repeated = replace(log, trials=(*log.trials, log.trials[-1], log.trials[-2]))  # one file, rows again
    (g,) = group_trials([repeated])[1]
    assert (g.n_trials, g.n_answered, g.n_duplicates) == (240, once.n_answered, 2)
    # another participant's trial of the same id is not a duplicate
    other = replace(_log(trials, answers, participant="p2"), source="p2.jsonl")
    assert [g.n_trials for g in group_trials([log, other])[1]] == [240, 240]
    changed = replace(log.trials[-1], response="left" if log.trials[-1].response == "right" else "right")
    with pytest.raises(ValueError, match=r"trial id 't479' is given twice with different contents"):
        group_trials([replace(log, trials=(*log.trials, changed))])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (dict(phase="warmup"), r"phase 'warmup' is not one of \['training', 'test'\]"),
        (dict(deadline_ms=0), "deadline_ms must be > 0, got 0"),
        (dict(timed_out=True), "response 'left' on a trial marked timed_out: true"),
        (dict(interrupted=True), "response 'left' on a trial marked interrupted: true"),
        # these three were taken silently: a miss that dropped out of every count, a late answer fitted as an
        # uncensored response time, a pair with no right side
        (dict(response=None), "no response on a trial marked neither timed_out nor interrupted"),
        (
            dict(rt_ms=4500.0, deadline_ms=1500.0),
            "answered with rt_ms 4500.0 past its deadline of 1500.0 ms: a late answer times out",
        ),
        (
            dict(left_cues=(1, 0, 1, 0), right_cues=(1, 0, 1, 0)),
            r"left and right cues are identical \(\[1, 0, 1, 0\]\)",
        ),
    ],
)
def test_unusable_trials_are_refused_naming_the_trial(change, message):
    trials, _ = simulate_subset_agent([1, 0, 0, 0], "none", 0.0, seed=5, cues=DEFAULT_CUES)
    log = _log(trials, ["left"] * len(trials))
    bad = replace(log, trials=(*log.trials[:7], replace(log.trials[7], **change), *log.trials[8:]))
    assert check_trial(log.trials[7]) is None
    with pytest.raises(ValueError, match=r"p1\.jsonl: trial 't7': " + message):
        group_trials([bad])


def test_one_participant_id_in_two_sessions_is_refused_unless_merged():
    """Another person's file relabelled with the same participant id was merged into one participant of 480
    trials; now it is named, and --merge (``merge=True``) fits the two sessions as one person on purpose."""
    trials, answers = simulate_subset_agent([1, 1, 0, 0], "moderate", 0.1, seed=4, cues=DEFAULT_CUES)
    mine = _log(trials, answers)
    mine = replace(mine, header={**mine.header, "session": "s-1"})
    theirs = replace(mine, header={**mine.header, "session": "s-2"}, source="relabelled.jsonl")
    theirs = replace(theirs, trials=tuple(replace(t, id=t.id + "-b") for t in theirs.trials))
    with pytest.raises(
        ValueError, match=r"participant 'p1' is in two sessions, 's-1' \(p1\.jsonl\) and 's-2'"
    ):
        group_trials([mine, theirs])
    (merged,) = group_trials([mine, theirs], merge=True)[1]
    assert merged.n_trials == 480
    (once,) = group_trials([mine, replace(mine, source="copy.jsonl")])[1]  # the same session twice: one log
    assert once.n_trials == 240
