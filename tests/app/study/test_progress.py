"""The typed progress record reads every progress JSON the runner has stored, and writes what they read."""

from __future__ import annotations

import pytest

from app.study.progress import Progress

SECRET = "5a" * 16
# progress JSONs as the runner before the typed record stored them (captured from its writes, one of each
# shape): at entry; a passive trial issued; answered (issued_at_ms left as null); a hunt running (one
# process: worker ""); the hunt cut by a reload; a row entered before the secret draws (a 63-bit seed, no
# `at`, no `issued_at_ms`)
STORED = {
    "entered": {
        "secret": SECRET,
        "session_id": "s1",
        "step": 1,
        "trial": 0,
        "attempt": 0,
        "issued": None,
        "episode": 0,
        "running_episode": None,
        "at": [1, 0, 1800000000000.0],
    },
    "issued": {
        "secret": SECRET,
        "session_id": "s1",
        "step": 3,
        "trial": 1,
        "attempt": 1,
        "issued": "s1.3.1.1",
        "issued_at_ms": 1800000420000.0,
        "episode": 0,
        "running_episode": None,
        "at": [3, 1, 1800000300000.0],
    },
    "answered": {
        "secret": SECRET,
        "session_id": "s1",
        "step": 3,
        "trial": 2,
        "attempt": 0,
        "issued": None,
        "issued_at_ms": None,
        "episode": 0,
        "running_episode": None,
        "at": [3, 1, 1800000300000.0],
    },
    "hunt running": {
        "secret": SECRET,
        "session_id": "s1",
        "step": 8,
        "trial": 0,
        "attempt": 1,
        "issued": None,
        "issued_at_ms": None,
        "episode": 1,
        "running_episode": 1,
        "running_worker": "",
        "at": [8, 0, 1800002820000.0],
    },
    "hunt cut": {
        "secret": SECRET,
        "session_id": "s1",
        "step": 8,
        "trial": 0,
        "attempt": 1,
        "issued": None,
        "issued_at_ms": None,
        "episode": 1,
        "running_episode": None,
        "at": [8, 0, 1800002820000.0],
        "notice": "hunt_repeated",
    },
    "hunt cut by a restart": {
        "secret": SECRET,
        "session_id": "s1",
        "step": 8,
        "trial": 0,
        "attempt": 1,
        "issued": None,
        "issued_at_ms": None,
        "episode": 1,
        "running_episode": None,
        "at": [8, 0, 1800002820000.0],
        "notice": "hunt_repeated",
        "notice_cause": "restart",
    },
    "before secrets": {
        "seed": 1234567890123,
        "session_id": "s0",
        "step": 2,
        "trial": 3,
        "attempt": 0,
        "issued": None,
        "episode": 0,
        "running_episode": None,
    },
}


def _read_alike(document: dict) -> dict:
    """What the old runner read of a progress JSON: every key by `.get`, so null and absent are alike."""
    keys = ("secret", "session_id", "step", "trial", "attempt", "issued", "issued_at_ms", "episode")
    keys += ("running_episode", "running_worker", "at", "notice", "notice_cause")
    return {k: document.get(k) for k in keys}


@pytest.mark.parametrize("shape", list(STORED))
def test_every_stored_shape_is_read_and_written_back_as_the_old_runner_reads_it(shape):
    stored = STORED[shape]
    progress = Progress.from_json(stored)
    assert (progress.step, progress.trial, progress.session_id) == (
        stored["step"],
        stored["trial"],
        stored["session_id"],
    )
    written = progress.to_json()
    # nothing with a value is lost or changed; a null optional key is left out, which reads the same
    assert {k: v for k, v in stored.items() if v is not None and k != "seed"} == {
        k: v for k, v in written.items() if v is not None
    }
    assert _read_alike(written) == _read_alike({k: v for k, v in stored.items() if k != "seed"})
    assert Progress.from_json(written) == progress
    # the hunt's recovery tells its process by `.get("running_worker", "")`: one never written stays absent
    assert ("running_worker" in written) == ("running_worker" in stored)


def test_a_row_from_before_the_secret_draws_has_no_secret_until_the_runner_gives_one():
    progress = Progress.from_json(STORED["before secrets"])
    assert progress.secret is None and progress.at is None and progress.issued_at_ms is None
    assert "seed" not in progress.to_json() and "secret" not in progress.to_json()
    assert progress.replace(secret=SECRET).to_json()["secret"] == SECRET


def test_a_row_without_a_required_key_or_with_an_unknown_notice_is_refused_naming_it():
    broken = dict(STORED["entered"])
    del broken["episode"], broken["session_id"]
    with pytest.raises(ValueError, match="progress: missing session_id, episode"):
        Progress.from_json(broken)
    with pytest.raises(ValueError, match="notice must be one of"):
        Progress.from_json(STORED["entered"] | {"notice": "party"})
    with pytest.raises(ValueError, match="notice_cause must be one of"):
        Progress.from_json(STORED["hunt cut"] | {"notice_cause": "party"})


def test_moving_on_follows_the_protocol():
    issued = Progress.from_json(STORED["issued"])
    # the next trial: a fresh first attempt, nothing issued; past the step's last trial, the next step
    nxt = issued.next_trial(n_trials=6)
    assert (nxt.step, nxt.trial, nxt.attempt, nxt.issued, nxt.issued_at_ms) == (3, 2, 0, None, None)
    last = issued.replace(trial=5).next_trial(n_trials=6)
    assert (last.step, last.trial) == (4, 0)
    # an interrupted trial: repeated (a new attempt) or skipped
    repeated = issued.interrupted("repeat", n_trials=6)
    assert (repeated.trial, repeated.attempt, repeated.issued) == (1, 2, None)
    assert issued.interrupted("skip", n_trials=6) == nxt
    assert issued.trial_id() == "s1.3.1.1"


def test_the_pacing_clock_is_read_only_when_the_current_item_changes():
    reads = []

    def clock() -> float:
        reads.append(1)
        return 5.0

    issued = Progress.from_json(STORED["issued"])
    assert issued.stamped(clock) is issued and reads == []  # (3, 1) is current since its `at`
    assert issued.current_since_ms() == 1800000300000.0
    moved = issued.next_trial(6)
    assert moved.current_since_ms() is None
    assert moved.stamped(clock).at == (3, 2, 5.0) and reads == [1]
