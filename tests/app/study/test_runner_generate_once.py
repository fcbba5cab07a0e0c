"""A passive step's trials are not regenerated on every request (a 20 blocks × 2,000
trials step once regenerated its 40,000 trials for each next and answer, 0.8 s each). Each trial is drawn
on its own from its 128-bit key, so a request draws the current trial only, whatever the step's size."""

from __future__ import annotations

import pytest

import strategies.stimuli
from app.store import Store
from app.study.protocol import parse_protocol
from app.study.runner import StudyRunner

BIG = {
    "format": "treasurehunt-protocol/1",
    "id": "big",
    "name": "big",
    "groups": [{"name": "g", "passive_test_deadline_ms": 500}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "passive", "name": "p", "phase": "test", "blocks": 20, "trials": 2000},
    ],
}


@pytest.fixture
def counted(monkeypatch):
    calls = {"draw_trial": 0, "generate_trials": 0}
    for name in calls:
        real = getattr(strategies.stimuli, name)

        def counting(*args, _real=real, _name=name, **kwargs):
            calls[_name] += 1
            return _real(*args, **kwargs)

        monkeypatch.setattr(strategies.stimuli, name, counting)
    return calls


def test_a_request_of_the_big_step_draws_only_the_current_trial(tmp_path, counted):
    with Store(f"sqlite:///{tmp_path / 's.sqlite3'}") as store:
        store.create_study("big", parse_protocol(BIG).to_document(), study_id="big")
        runner = StudyRunner(store)
        a, _ = runner.enter("big", "a", True)
        b, _ = runner.enter("big", "b", True)
        seen = {}
        for p in (a, b, a, b):
            for _ in range(3):
                before = counted["draw_trial"]
                trial = runner.next_passive(p)
                runner.view(p)
                ack = runner.answer_passive(
                    p, {"id": trial["id"], "response": "left", "rt_ms": 200.0, "timed_out": False}
                )
                assert ack["stored"]
                # next, view and answer each draw the one current trial (not 40,000 of them)
                assert counted["draw_trial"] - before <= 3
                seen.setdefault(p.id, []).append(
                    (trial["trial"], tuple(trial["left"]), tuple(trial["right"]))
                )
        assert counted["generate_trials"] == 0
        assert [t for t, _, _ in seen[a.id]] == list(range(6))
        # the trials are the participant's own: a fresh runner (a restarted server) draws the same ones
        stored = store.passive_trials(store.get_participant(a.id).progress["session_id"])
        assert [(tuple(t.left_cues), tuple(t.right_cues)) for t in stored] == [
            (left, right) for _, left, right in seen[a.id]
        ]
        fresh = StudyRunner(store)
        again = fresh.next_passive(store.get_participant(a.id))
        assert again["trial"] == 6
