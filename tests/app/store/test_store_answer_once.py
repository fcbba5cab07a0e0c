"""A passive answer is stored once, whatever crashes. The fault that found it: the server committed the
answered trial and then, in a transaction of its own, the participant's progress past it; killed between
the two, it left the answer stored and the trial current, so the page's resume issued a new attempt of the
same trial and the participant answered it twice (`.1.3.0` and `.1.3.1` both answered). Now the two are
one transaction: a process killed (SIGKILL) after the row is written and before the progress is leaves
neither, and the participant answers the trial once. On SQLite and PostgreSQL (`db_url`)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from collections import Counter

import pytest

from app.store import Store
from app.study.protocol import load_protocol
from app.study.runner import StudyRunner

# the child dies at the progress write, after the trial row was written (its INSERT ran)
DIE_BETWEEN_THE_WRITES = textwrap.dedent(
    """
    import os, signal, sys
    from app.store import Store, passive
    from app.store.models import PassiveTrialRow
    from app.study.runner import StudyRunner

    url, participant_id, trial_id = sys.argv[1:]

    def die_at_the_progress(s, *args, **kwargs):
        if s.get(PassiveTrialRow, trial_id) is not None:
            print("row written", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)

    passive.set_participant = die_at_the_progress
    store = Store(url)
    runner = StudyRunner(store)
    answer = {"id": trial_id, "response": "left", "rt_ms": 300.0, "timed_out": False}
    runner.answer_passive(store.get_participant(participant_id), answer)
    print("survived", flush=True)
    """
)


def _at_passive(store: Store):
    """A participant of the demo protocol at its first passive trial, issued (on screen)."""
    demo = load_protocol("demo")
    store.create_study(demo.name, demo.to_document(), study_id="demo")
    runner = StudyRunner(store)
    p, _ = runner.enter("demo", "PAS0", True)
    device = {"renderer": "ANGLE (test GPU)", "width_px": 1280, "height_px": 800, "fps": 60.0, "key": " "}
    while (view := runner.view(p))["kind"] != "passive":
        if view["kind"] == "device":
            runner.device(p, view["step"], device)
        else:
            assert view["kind"] == "instructions", view["kind"]
            runner.advance(p, view["step"])
    return runner, p, runner.next_passive(p)


def _answer(runner: StudyRunner, p, trial_id: str) -> dict:
    return runner.answer_passive(p, {"id": trial_id, "response": "left", "rt_ms": 300.0, "timed_out": False})


def _answered_per_trial(store: Store, session_id: str) -> Counter:
    return Counter((t.block, t.trial) for t in store.passive_trials(session_id) if not t.interrupted)


def test_a_kill_between_the_answer_and_the_progress_stores_neither_and_the_trial_is_answered_once(
    db_url, monkeypatch
):
    # the page is back within the trial's deadline (counted from its first showing), however long the
    # child takes to start and die here: this server's clock stands still (a reload after the deadline
    # stores the trial timed out instead: tests/app/web/test_study_reload.py)
    import time

    import app.study.runner as runner_module

    now_ms = time.time() * 1000.0
    monkeypatch.setattr(runner_module, "_now_ms", lambda: now_ms)
    with Store(db_url) as store:
        runner, p, trial = _at_passive(store)
        before = store.get_participant(p.id).progress
        session = before["session_id"]
        child = subprocess.run(
            [sys.executable, "-c", DIE_BETWEEN_THE_WRITES, db_url, p.id, trial["id"]],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert child.returncode == -9 and child.stdout.split() == ["row", "written"], child.stderr
        # the transaction died with the process: no answered row, the progress where it was
        assert store.passive_trials(session) == []
        assert store.get_participant(p.id).progress == before
        # the page comes back: its resume, then the trial again (a new attempt) and its answer
        runner.resume(p)
        again = runner.next_passive(p)
        assert again["trial"] == trial["trial"] and again["id"] != trial["id"]
        assert _answer(runner, p, again["id"])["stored"] is True
        assert _answer(runner, p, again["id"])["duplicate"] is True  # re-sent: acknowledged, not stored
        for _ in range(2):  # and the trials after it, once each
            nxt = runner.next_passive(p)
            _answer(runner, p, nxt["id"])
        answered = _answered_per_trial(store, session)
        assert sorted(answered.values()) == [1, 1, 1] and len(store.passive_trials(session)) == 4
        cut = [t for t in store.passive_trials(session) if t.interrupted]
        assert [t.id for t in cut] == [trial["id"]]  # the one the crash cut, kept as interrupted


def test_an_answer_left_current_by_a_server_that_wrote_them_apart_is_passed_on_resume(db_url):
    # the rows a server before this one could leave: the answer committed, the progress still at it
    with Store(db_url) as store:
        runner, p, trial = _at_passive(store)
        session = store.get_participant(p.id).progress["session_id"]
        real = store.add_passive_trial_with_progress
        store.add_passive_trial_with_progress = lambda sid, row, **kw: store.add_passive_trial(  # type: ignore[method-assign]
            sid, row, issued_at=kw["issued_at"], received_at=kw["received_at"]
        )
        _answer(runner, p, trial["id"])
        store.add_passive_trial_with_progress = real  # type: ignore[method-assign]
        assert store.get_participant(p.id).progress["issued"] == trial["id"]  # still current
        runner.resume(p)
        progress = store.get_participant(p.id).progress
        assert (progress["trial"], progress["attempt"], progress["issued"]) == (trial["trial"] + 1, 0, None)
        nxt = runner.next_passive(p)
        assert nxt["trial"] == trial["trial"] + 1
        _answer(runner, p, nxt["id"])
        assert sorted(_answered_per_trial(store, session).values()) == [1, 1]
        assert not any(t.interrupted for t in store.passive_trials(session))


def test_the_answer_and_its_progress_are_one_transaction_in_the_store(store, monkeypatch):
    from app.store import passive

    runner, p, trial = _at_passive(store)
    before = store.get_participant(p.id).progress

    def refuse(*args, **kwargs):
        raise RuntimeError("the progress write failed")

    monkeypatch.setattr(passive, "set_participant", refuse)
    with pytest.raises(RuntimeError, match="the progress write failed"):
        _answer(runner, p, trial["id"])
    assert store.passive_trials(before["session_id"]) == []  # the row went with the progress
    assert store.get_participant(p.id).progress == before
