"""A session's passive log (app/store/passive.py, `Store.passive_log`): the header from the session's meta,
the trials as stored, and a clear refusal for a session whose trials make no passive log."""

from __future__ import annotations

import pytest

from app.store import NoPassiveLog, PassiveTrialRecord, UnknownSession
from sim.passive_log import PASSIVE_SCHEMA, passive_header, read_passive_log, write_passive_log

CUES = [
    {"name": "colour", "values": ["blue", "orange"], "validity": 0.8},
    {"name": "shape", "values": ["cube", "sphere"], "validity": 0.65},
]


def trial(i: int, *, block: int = 1, cues: tuple[int, ...] = (1, 0)) -> PassiveTrialRecord:
    return PassiveTrialRecord(
        id=f"t{block}-{i}",
        phase="test",
        block=block,
        trial=i,
        left_cues=cues,
        right_cues=(0, 1, *cues[2:]),
        correct_side="left",
        response="right",
        rt_ms=300.0 + i,
        deadline_ms=750,
        timed_out=False,
        feedback=False,
        draw=f"{i:032x}",
    )


def participant_session(store, *, meta: dict, group: str | None = "g-participant") -> tuple[str, str, str]:
    study = store.create_study("s")
    participant = store.create_participant(study, group=group)
    session = store.create_session("participant", "visit", meta=meta, participant_id=participant)
    return study, participant, session


def test_the_log_is_the_sessions_cue_table_and_its_trials_in_stored_order(store, tmp_path):
    study, participant, session = participant_session(
        store, meta={"group": "750ms", "passive_cues": CUES, "prior": 0.4}
    )
    for t in (trial(1, block=2), trial(0, block=2), trial(3, block=1)):
        store.add_passive_trial(session, t)
    log = store.passive_log(session)
    assert log.trials == tuple(store.passive_trials(session))
    assert [t.id for t in log.trials] == ["t1-3", "t2-0", "t2-1"]
    expected = passive_header(
        CUES, prior=0.4, session=session, participant=participant, study=study, group="750ms"
    )
    assert log.header == expected and log.header["schema"] == PASSIVE_SCHEMA
    write_passive_log(tmp_path / "p.jsonl", log.header, log.trials)
    back = read_passive_log(tmp_path / "p.jsonl")
    assert back.header == log.header and back.trials == log.trials


def test_without_a_group_in_its_meta_the_participants_group_is_the_logs(store):
    _, _, session = participant_session(store, meta={"passive_cues": CUES, "prior": 0.5}, group="no-pressure")
    assert store.passive_log(session).header["group"] == "no-pressure"
    _, _, none = participant_session(store, meta={"passive_cues": CUES, "prior": 0.5}, group=None)
    assert store.passive_log(none).header["group"] is None
    lab = store.create_session("participant", "no participant", meta={"passive_cues": CUES, "prior": 0.5})
    log = store.passive_log(lab)
    assert log.header["participant"] is None and log.header["study"] is None and log.trials == ()


@pytest.mark.parametrize(
    ("meta", "reason"),
    [
        ({}, "its meta lacks 'passive_cues' or 'prior'"),
        ({"passive_cues": CUES}, "its meta lacks 'passive_cues' or 'prior'"),
        ({"passive_cues": "colour", "prior": 0.5}, "its meta lacks 'passive_cues' or 'prior'"),
        ({"passive_cues": CUES, "prior": 1.5}, "header: prior must be in (0, 1), got 1.5"),
        ({"passive_cues": [{"name": "colour"}], "prior": 0.5}, "'values'"),
    ],
)
def test_a_session_whose_meta_makes_no_header_is_refused_naming_it_and_why(store, meta, reason):
    _, _, session = participant_session(store, meta=meta)
    store.add_passive_trial(session, trial(0))
    with pytest.raises(NoPassiveLog) as caught:
        store.passive_log(session)
    assert isinstance(caught.value, ValueError)
    assert caught.value.session_id == session and caught.value.reason == reason
    assert str(caught.value) == f"session {session} has no passive log: {reason}"
    assert len(store.passive_trials(session)) == 1  # the trial stays


def test_a_trial_whose_cues_are_not_the_tables_is_refused(store):
    _, _, session = participant_session(store, meta={"passive_cues": CUES, "prior": 0.5})
    store.add_passive_trial(session, trial(0))
    store.add_passive_trial(session, trial(1, cues=(1, 0, 1)))
    with pytest.raises(NoPassiveLog, match=r"trial 't1-1' has 3 cues, the header names 2"):
        store.passive_log(session)


def test_an_unknown_session_is_named(store):
    with pytest.raises(UnknownSession, match="abc"):
        store.passive_log("abc")
