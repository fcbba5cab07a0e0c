"""Sessions, their listing and detail, passive trials, studies and participants, settings."""

from __future__ import annotations

import threading
from datetime import UTC, datetime, timedelta

import pytest

from app.exports.tables import export_csv
from app.store import PassiveTrialRecord, UnknownParticipant, UnknownSession, UnknownStudy


def trial(trial_id: str = "trial-1", **changes) -> PassiveTrialRecord:
    fields = {
        "id": trial_id,
        "phase": "main",
        "block": 1,
        "trial": 3,
        "left_cues": [1, 0, 1],
        "right_cues": [0, 0, 1],
        "correct_side": "left",
        "response": "right",
        "rt_ms": 812.5,
        "deadline_ms": 1500.0,
        "timed_out": False,
        "feedback": True,
    }
    return PassiveTrialRecord(**(fields | changes))


def test_a_session_id_is_32_hex_digits_and_lists_newest_first(store):
    first = store.create_session("watch", "First", {"scenario": "lab-1", "strategies": ["a", "b"]})
    second = store.create_session("run", "second")
    assert len(first) == 32 and int(first, 16) >= 0
    listed = store.list_sessions()
    assert [s.id for s in listed] == [second, first]
    assert listed[1].meta == {"scenario": "lab-1", "strategies": ["a", "b"]}
    assert listed[1].created_at.tzinfo is not None and listed[1].finished_at is None
    assert (listed[1].n_episodes, listed[1].n_steps, listed[1].agents) == (0, 0, ())


def test_list_sessions_filters_and_pages(store, episode_file):
    watch = store.create_session("watch", "Pilot 50%_done")
    run = store.create_session("run", "pilot batch")
    [imported] = store.import_jsonl(episode_file)

    def ids(**filters) -> list[str]:
        return [s.id for s in store.list_sessions(**filters)]

    assert ids(kind="watch") == [watch]
    assert ids(kind="import") == [imported]
    assert ids(label_contains="PILOT") == [run, watch]
    assert ids(label_contains="50%_") == [watch]  # % and _ are text, not patterns
    assert ids(label_contains="0%") == [watch]
    assert ids(limit=2) == [imported, run] and ids(limit=2, offset=2) == [watch]
    created = store.list_sessions(kind="run")[0].created_at
    assert ids(since=created) == [imported, run]
    assert ids(until=created) == [watch]
    assert ids(since=created + timedelta(days=1)) == []
    assert ids(since=created.replace(tzinfo=None)) == [imported, run]  # naive means UTC
    summary = store.list_sessions(kind="import")[0]
    assert (summary.n_episodes, summary.n_steps, summary.agents, summary.scenario_ids) == (
        1,
        300,
        ("adaptive-switch",),
        ("lab-1",),
    )
    with pytest.raises(ValueError, match="kind"):
        store.list_sessions(kind="party")


def test_unknown_sessions_are_named(store, tmp_path):
    for call in (
        lambda: store.session_detail("abc123"),
        lambda: store.finish_session("abc123"),
        lambda: store.export_jsonl("abc123", tmp_path / "x.jsonl"),
        lambda: store.episode_logs("abc123"),
        lambda: store.passive_trials("abc123"),
        lambda: store.add_passive_trial("abc123", trial()),
        lambda: export_csv(store, tmp_path / "csv", ["abc123"]),
        lambda: store.passive_log("abc123"),
    ):
        with pytest.raises(UnknownSession, match="abc123") as info:
            call()
        assert isinstance(info.value, KeyError) and str(info.value) == "unknown session 'abc123'"
    assert not (tmp_path / "x.jsonl").exists()


def test_create_session_checks_its_kind_and_meta(store):
    with pytest.raises(ValueError, match="kind"):
        store.create_session("party", "x")
    with pytest.raises(ValueError, match="meta must be JSON"):
        store.create_session("run", "x", {"when": datetime.now(UTC)})
    assert store.list_sessions() == []


def test_finish_session_keeps_the_first_finish_time(store):
    session_id = store.create_session("run", "x")
    store.finish_session(session_id)
    finished = store.session_detail(session_id).summary.finished_at
    store.finish_session(session_id)
    assert store.session_detail(session_id).summary.finished_at == finished


def test_a_passive_trial_sent_twice_is_stored_once(store):
    session_id = store.create_session("participant", "p1")
    assert store.add_passive_trial(session_id, trial()) is True
    assert store.add_passive_trial(session_id, trial()) is False
    assert store.add_passive_trial(session_id, trial(response="left")) is False  # the first one stays
    assert store.add_passive_trial(session_id, trial("trial-0", trial=2, response=None, rt_ms=None)) is True
    stored = store.passive_trials(session_id)
    assert [(t.id, t.response) for t in stored] == [("trial-0", None), ("trial-1", "right")]
    assert stored[1].left_cues == (1, 0, 1)
    assert stored[1] == trial()


def test_the_same_trial_id_from_two_threads_is_stored_once(store):
    session_id = store.create_session("participant", "p1")
    results: list[bool] = []
    threads = [
        threading.Thread(target=lambda: results.append(store.add_passive_trial(session_id, trial())))
        for _ in range(4)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(results) == [False, False, False, True]
    assert len(store.passive_trials(session_id)) == 1


def test_a_trial_id_of_another_session_is_refused(store):
    one = store.create_session("participant", "p1")
    two = store.create_session("participant", "p2")
    store.add_passive_trial(one, trial())
    with pytest.raises(ValueError, match="already stored for session"):
        store.add_passive_trial(two, trial())
    assert store.passive_trials(two) == []


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"id": ""}, "trial id"),
        ({"correct_side": "up"}, "correct_side"),
        ({"response": "both"}, "response"),
        ({"left_cues": [0, 2]}, "left_cues"),
        ({"right_cues": "0101"}, "right_cues"),
        ({"block": -1}, "block"),
        ({"rt_ms": float("nan")}, "rt_ms"),
        ({"timed_out": 0}, "timed_out"),
    ],
)
def test_a_bad_passive_trial_is_refused_when_made(changes, field):
    with pytest.raises(ValueError, match=field):
        trial(**changes)


def test_studies_participants_and_their_sessions(store):
    study = store.create_study("Pilot", {"blocks": 4, "conditions": ["fog", "time"]}, is_open=False)
    [listed] = store.list_studies()
    assert (listed.id, listed.name, listed.protocol, listed.is_open) == (
        study,
        "Pilot",
        {"blocks": 4, "conditions": ["fog", "time"]},
        False,
    )
    consented = datetime(2025, 3, 1, 12, 0, tzinfo=UTC)
    p1 = store.create_participant(study, external_pid="PROLIFIC-1", group="A", consented_at=consented)
    p2 = store.create_participant(study)
    assert [(p.id, p.external_pid, p.group, p.consented_at) for p in store.list_participants(study)] == [
        (p1, "PROLIFIC-1", "A", consented),
        (p2, None, None, None),
    ]
    session_id = store.create_session("participant", "visit", participant_id=p1)
    summary = store.list_sessions(study_id=study)[0]
    assert (summary.id, summary.study_id, summary.participant_id) == (session_id, study, p1)
    with pytest.raises(UnknownStudy, match="nope"):
        store.create_participant("nope")
    with pytest.raises(UnknownStudy, match="nope"):
        store.create_session("participant", "x", study_id="nope")
    with pytest.raises(UnknownParticipant, match="nobody"):
        store.create_session("participant", "x", participant_id="nobody")
    other = store.create_study("Other")
    with pytest.raises(ValueError, match="is in study"):
        store.create_session("participant", "x", study_id=other, participant_id=p1)
    with pytest.raises(ValueError, match="exists"):
        store.create_study("Again", study_id=study)


def test_config_values_are_set_and_replaced(store):
    assert store.get_config("experimenter_token_hash") is None
    store.set_config("experimenter_token_hash", "sha256:aaa")
    store.set_config("experimenter_token_hash", "sha256:bbb")
    assert store.get_config("experimenter_token_hash") == "sha256:bbb"
