"""bench_participants.py's setup: its study protocol, its summaries, and one tiny round of headless
participants through the real server (no timing asserted)."""

from __future__ import annotations

import numpy as np

from app.study.protocol import parse_protocol
from benchmarks.bench_participants import drive_round, moving_spans, percentiles_ms, protocol


def test_the_study_is_a_valid_protocol_with_one_fogged_hunt_of_the_horizon():
    parsed = parse_protocol(protocol(42.0))
    kinds = [step.kind for step in parsed.steps]
    assert kinds == ["consent", "passive", "active"]
    (trial,) = parsed.steps[2].conditions
    assert trial.condition == "fog" and trial.horizon_s == 42.0
    assert parsed.steps[1].trials == 1


def test_percentiles_are_in_ms_and_empty_is_nan():
    p = percentiles_ms([0.001] * 99 + [0.100])
    assert p["p50_ms"] == 1.0 and p["max_ms"] == 100.0
    assert np.isnan(percentiles_ms([])["p99_ms"])


def test_moving_spans_are_the_times_a_key_was_held():
    changes = [(1.0, True), (2.0, False), (3.0, True), (3.5, True), (4.0, False), (6.0, True)]
    assert moving_spans(changes, 7.0) == [(1.0, 2.0), (3.0, 4.0), (6.0, 7.0)]
    assert moving_spans([(0.0, False)], 5.0) == []


def test_a_tiny_round_drives_two_hunts_on_two_workers_to_the_end_and_stores_every_trial():
    r = drive_round(2, 6.0, seed=3, workers=2, warmup_s=0.0)
    assert r["participants"] == 2 and r["window_s"] > 1.0
    assert len(r["per_worker"]) == 2 and sorted(w["hunts"] for w in r["per_worker"].values()) == [1, 1]
    assert all(w["rate_hz"] > 0 and w["cpu_percent_of_a_core"] > 0 for w in r["per_worker"].values())
    assert r["ended"] == ["time_up", "time_up"] and r["closed_early"] == 0 and not r["errors"]
    assert [s["passive_trials"] for s in r["stored"]] == [1, 1]
    assert all(s["steps"] == [60] and s["end"] == ["time_up"] for s in r["stored"]), r["stored"]
    assert r["all_stored"]
    assert r["frame"]["count"] > 0 and all(f > 0 for f in r["frames_per_s"])
    assert all(h > 0 for h in r["hud_per_s"]) and all(k > 0 for k in r["keys_sent"])
