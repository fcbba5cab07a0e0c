"""bench_participants.py's setup: its study protocol, the key walk, the latency matching, the camera-move
detection, and one tiny round of headless participants through the real server (no timing asserted)."""

from __future__ import annotations

import itertools

import msgpack
import numpy as np
import zstandard

from app.study.protocol import parse_protocol
from benchmarks.bench_participants import (
    camera_changes,
    drive_round,
    key_walk,
    latencies_ms,
    moving_spans,
    percentiles_ms,
    protocol,
)


def _frame(messages: list[dict]) -> bytes:
    """A server -> client viser frame (tests/app/viser_probe.py: the wire layout), no binary buffers."""
    inner = msgpack.packb({"messages": messages, "timestampSec": 0.0, "binaryBufferLengths": []})
    packed = zstandard.ZstdCompressor(level=1).compress(inner)
    return len(inner).to_bytes(8, "little") + len(packed).to_bytes(8, "little") + packed


def test_the_study_is_a_valid_protocol_with_one_fogged_hunt_of_the_horizon():
    parsed = parse_protocol(protocol(42.0))
    kinds = [step.kind for step in parsed.steps]
    assert kinds == ["consent", "passive", "active"]
    (trial,) = parsed.steps[2].conditions
    assert trial.condition == "fog" and trial.horizon_s == 42.0
    assert parsed.steps[1].trials == 1


def test_key_walk_is_seeded_within_the_key_range_and_changes_sometimes():
    a = key_walk(np.random.default_rng([1, 0]), 2000)
    assert a == key_walk(np.random.default_rng([1, 0]), 2000)
    assert a != key_walk(np.random.default_rng([1, 1]), 2000)
    assert {f for f, _ in a} <= {-1, 0, 1} and {t for _, t in a} <= {-1, 0, 1}
    changes = sum(x != y for x, y in itertools.pairwise(a))
    assert 120 < changes < 240  # p_change 0.1, and a redraw repeats the state 1 time in 9: ~178


def test_latency_is_to_the_first_move_after_each_key_down():
    moves_s = [10.000, 10.020, 11.030, 11.050]
    assert latencies_ms([9_990.0, 11_000.0, 12_000.0], moves_s) == [
        (10.000 * 1e3) - 9_990.0,
        (11.030 * 1e3) - 11_000.0,
    ]


def test_a_camera_move_is_a_value_unlike_the_last_one():
    last: dict = {}
    look = {"type": "SetCameraLookAtMessage", "look_at": [1.0, 0.0, 1.6], "initial": False}
    pos = {"type": "SetCameraPositionMessage", "position": [0.0, 0.0, 1.6], "initial": False}
    assert not camera_changes(_frame([pos, look]), last)  # the first values: nothing to compare with
    assert not camera_changes(_frame([pos, look]), last)  # re-asserted: no move
    assert not camera_changes(
        _frame([{"type": "SetPositionMessage", "name": "/x", "position": [5, 5, 5]}]), last
    )
    assert camera_changes(_frame([pos, {**look, "look_at": [0.9, 0.1, 1.6]}]), last)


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
