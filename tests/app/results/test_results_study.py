"""A study's results (app/results/study.py): who counts, the passive table, every hunt with the metrics of
its log, and ended hunts read once."""

from __future__ import annotations

import pytest

from app.results.study import (
    HUNT_COLUMNS,
    PASSIVE_COLUMNS,
    ResultsCache,
    condition_family,
    study_results,
    wilson,
)
from app.store import UnknownStudy
from sim.log import parse_rows
from sim.metrics import metrics_from_log
from tests.app.results.helpers import CONDITIONS, SLOWED_LAG_S, build_study, hunt_rows


def test_the_counts_leave_out_the_excluded_and_pilots_and_say_who_had_trouble(store):
    built = build_study(store, n=4)
    people = study_results(store, built.study).people
    assert {
        k: people[k] for k in ("entered", "included", "finished", "excluded", "pilots_left_out", "deleted")
    } == {
        "entered": 5,  # the pilot is not listed
        "included": 4,
        "finished": 4,
        "excluded": 1,
        "pilots_left_out": 1,
        "deleted": 0,
    }
    assert (people["interrupted"], people["device_warnings"], people["attention_failures"]) == (1, 1, 1)
    assert people["time_taken_min"]["n"] == 4 and people["time_taken_min"]["median"] >= 0
    assert people["hunts"] == 4 * 3 + 1 and people["passive_trials"] == 4 * 10


def test_a_hunt_that_fell_behind_real_time_is_counted_slowed_with_its_lag(store):
    """The third participant's money hunt ran on an overloaded server: its steps fell 3 s behind real time
    (their `lag_s`), past the paper protocol's max_hunt_lag_s (1 s); the others kept up (20 ms)."""
    built = build_study(store, n=4)
    results = study_results(store, built.study)
    assert results.people["slowed_hunts"] == 1
    lags = {(h["participant_id"], h["condition"], h["attempt"]): h["max_lag_s"] for h in results.hunts}
    assert lags.pop((built.participants[2], "money", 0)) == SLOWED_LAG_S
    assert max(lags.values()) == 0.02  # (the cut hunt stopped before its lag reached that)


def test_the_passive_table_has_one_row_per_group_phase_and_deadline(store):
    built = build_study(store, n=4, hunts=False)
    results = study_results(store, built.study)
    rows = {(r["group"], r["phase"], r["deadline_ms"]): r for r in results.passive}
    assert set(rows) == {
        ("500ms", "training", "none"),
        ("500ms", "test", "500"),
        ("no-pressure", "training", "none"),
        ("no-pressure", "test", "none"),
    }
    assert all(tuple(r) == PASSIVE_COLUMNS for r in results.passive)
    test = rows[("500ms", "test", "500")]
    # two participants x (5 answered, 3 of them right; 1 timed out)
    assert (test["trials"], test["answered"], test["timed_out"]) == (12, 10, 2)
    assert test["accuracy"] == pytest.approx(6 / 10) and test["timed_out_share"] == pytest.approx(2 / 12)
    assert test["accuracy_low"] < 0.6 < test["accuracy_high"]
    assert sorted(results.rts[("500ms", "test", "500")]) == sorted(
        300.0 + 10 * k + i for i in (0, 2) for k in range(5)
    )
    assert test["rt_median_ms"] == pytest.approx(321.0)
    training = rows[("500ms", "training", "none")]
    assert training["accuracy"] == pytest.approx(6 / 8)


def test_each_hunt_has_its_participant_condition_attempt_and_the_metrics_of_its_log(store):
    built = build_study(store, n=2)
    results = study_results(store, built.study)
    assert all(tuple(h) == HUNT_COLUMNS for h in results.hunts)
    first = [h for h in results.hunts if h["participant_id"] == built.participants[0]]
    assert [(h["condition"], h["attempt"], h["end_reason"]) for h in first] == [
        ("none", 0, "time_up"),
        ("money", 0, "time_up"),
        ("fog", 0, "stopped"),  # cut, then repeated
        ("fog", 1, "time_up"),
    ]
    expected = metrics_from_log(parse_rows(hunt_rows("money", seed=1)))
    money = next(h for h in first if h["condition"] == "money")
    assert (money["N_v"], money["J"], money["D_m"], money["B_bits"]) == pytest.approx(
        (expected.N_v, expected.J, expected.D_m, expected.B_bits)
    )
    assert money["seed"] == "1" and isinstance(money["seed"], str)
    path = results.hunt_paths[results.hunts.index(money)]
    assert len(path) == 41 and path[-1] == pytest.approx(tuple(hunt_rows("money", seed=1)[-2]["pose"][:2]))
    assert {h["group"] for h in results.hunts} == {"500ms", "no-pressure"}


def test_an_ended_hunt_is_read_once_and_a_running_one_each_time(store):
    built = build_study(store, n=1, hunts=False)
    session = built.sessions[0]
    sink = store.episode_sink(session, 0)
    rows = hunt_rows("none", seed=2)
    for row in rows[:11]:
        sink.write(row)
    sink.flush()  # committed, as the sink does within a second
    cache = ResultsCache()
    assert study_results(store, built.study, cache).hunts[0]["end_reason"] is None
    assert cache.get(sink.episode_id) is None  # still running: not kept
    for row in rows[11:]:
        sink.write(row)
    sink.close()
    (hunt,) = study_results(store, built.study, cache).hunts
    assert cache.get(sink.episode_id) is not None  # ended: kept
    assert hunt["end_reason"] == "time_up" and hunt["time_s"] == pytest.approx(rows[-2]["t_s"])
    store.exclude_participant(built.participants[0], by="t", reason="r")
    assert study_results(store, built.study, cache).hunts == []  # who counts is read every time


def test_an_unknown_study_is_refused_by_name(store):
    with pytest.raises(UnknownStudy, match="nope"):
        study_results(store, "nope")


def test_conditions_and_intervals():
    assert [
        condition_family({"fog": f, "money": m})
        for f, m in [(False, None), (False, 30), (True, None), (True, 5)]
    ] == [
        "none",
        "money",
        "fog",
        "fog+money",
    ]
    assert wilson(0, 0) == (None, None)
    low, high = wilson(5, 10)
    assert low == pytest.approx(0.2366, abs=1e-4) and high == pytest.approx(0.7634, abs=1e-4)
    assert wilson(10, 10)[1] == 1.0 and set(CONDITIONS) == {"none", "money", "fog"}
