"""Fit jobs in the store: queued, claimed once, ended, cancelled, resumed, interrupted by their own runner
only; bad input named (both backends)."""

from __future__ import annotations

import threading

import pytest

from app.store import UnknownFitJob, UnknownStudy


@pytest.fixture
def study(store):
    study_id = store.create_study("fits")
    people = [store.create_participant(study_id, external_pid=f"P{i}") for i in range(2)]
    return study_id, people


def test_a_job_is_queued_claimed_and_ends_with_its_files(store, study):
    study_id, people = study
    job_id = store.create_fit_job(study_id, "money", [people[1]])
    job = store.fit_job(job_id)
    assert (job.state, job.participants, job.attempts, job.files) == ("queued", (people[1],), 0, None)
    claimed = store.claim_fit_job("main")
    assert (claimed.id, claimed.state, claimed.runner, claimed.attempts) == (job_id, "running", "main", 1)
    assert claimed.started_at is not None
    assert store.claim_fit_job("main") is None  # nothing else queued
    store.set_fit_job_progress(job_id, {"stages": [{"stage": "reading logs", "done": 1, "total": 2}]})
    assert store.fit_job(job_id).progress["stages"][0]["done"] == 1
    store.finish_fit_job(job_id, "done", files={"fit.json": '{"a": 1}\n'})
    done = store.fit_job(job_id)
    assert (done.state, done.files, done.finished_at is not None) == (
        "done",
        {"fit.json": '{"a": 1}\n'},
        True,
    )
    assert [j.id for j in store.list_fit_jobs(study_id)] == [job_id]


def test_two_runners_never_claim_one_job(store, study):
    study_id, _ = study
    jobs = {store.create_fit_job(study_id, "lag") for _ in range(6)}
    claimed: list[str] = []
    lock = threading.Lock()

    def claim(runner: str) -> None:
        while (job := store.claim_fit_job(runner)) is not None:
            with lock:
                claimed.append(job.id)

    threads = [threading.Thread(target=claim, args=(f"r{i}",)) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(claimed) == sorted(jobs)  # each once


def test_cancel_resume_and_interrupt(store, study):
    study_id, _ = study
    queued = store.create_fit_job(study_id, "fog")
    assert store.cancel_fit_job(queued).state == "cancelled"  # at once: nothing runs it
    with pytest.raises(ValueError, match="cancelled: nothing to cancel"):
        store.cancel_fit_job(queued)
    assert store.resume_fit_job(queued).state == "queued"
    running = store.claim_fit_job("a")
    job = store.cancel_fit_job(running.id)
    assert (job.state, job.cancel_requested) == ("running", True)  # its runner kills the fit
    store.finish_fit_job(running.id, "cancelled")
    store.resume_fit_job(running.id)
    again = store.claim_fit_job("a")
    assert (again.attempts, again.cancel_requested) == (2, False)
    other = store.create_fit_job(study_id, "fog")
    store.claim_fit_job("b")
    assert store.interrupt_fit_jobs("a") == [again.id]  # b's job runs on
    assert store.fit_job(again.id).state == "interrupted"
    assert "server stopped" in store.fit_job(again.id).error
    assert store.fit_job(other).state == "running"
    with pytest.raises(ValueError, match="only a failed, cancelled, interrupted job resumes"):
        store.resume_fit_job(other)
    with pytest.raises(ValueError, match="not running"):
        store.finish_fit_job(again.id, "done", files={})


def test_bad_input_is_named(store, study):
    study_id, people = study
    with pytest.raises(ValueError, match="unknown analysis 'nope'; known: passive, money, lag, fog, robots"):
        store.create_fit_job(study_id, "nope")
    with pytest.raises(UnknownStudy):
        store.create_fit_job("no-such-study", "money")
    with pytest.raises(ValueError, match=r"not in study .*: someone"):
        store.create_fit_job(study_id, "money", [people[0], "someone"])
    other = store.create_study("other")
    stranger = store.create_participant(other, external_pid="X")
    with pytest.raises(ValueError, match=rf"not in study .*: {stranger}"):
        store.create_fit_job(study_id, "money", [stranger])
    with pytest.raises(ValueError, match="selects nobody"):
        store.create_fit_job(study_id, "money", [])
    with pytest.raises(UnknownFitJob, match="unknown fit job 'nope'"):
        store.fit_job("nope")
    with pytest.raises(ValueError, match="ends done, failed or cancelled"):
        store.finish_fit_job(store.create_fit_job(study_id, "lag"), "interrupted")
