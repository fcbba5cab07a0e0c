"""Fit jobs run by `FitJobRunner`: the child is `treasurehunt fit` itself, so a job's JSON is the CLI's byte
for byte; progress per stage and per participant; a failed fit keeps the CLI's error; a cancel kills the
fit; a runner stopped while a fit runs leaves it interrupted, and a resumed job gives the same JSON."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from app.cli import main
from app.results.fit_summary import fit_summary
from app.results.jobs import FitJobRunner
from app.store import Store
from tests.app.results.helpers import build_study


@pytest.fixture
def built(db_url):
    with Store(db_url) as store:
        yield store, build_study(store, n=4)


def wait_for(store: Store, job_id: str, states: tuple[str, ...], timeout_s: float = 120.0):
    deadline = time.monotonic() + timeout_s
    while (job := store.fit_job(job_id)).state not in states:
        assert time.monotonic() < deadline, f"job still {job.state}"
        time.sleep(0.05)
    return job


def cli_json(db_url: str, analysis: str, study: str, out, *extra: str) -> dict[str, str]:
    """What `treasurehunt fit` writes, run here in the test's process."""
    argv = [
        "fit",
        analysis,
        f"study:{study}",
        "--database-url",
        db_url,
        "--out",
        str(out / "fit.json"),
        *extra,
    ]
    assert main(argv) == 0
    return {p.name: p.read_text(encoding="utf-8") for p in sorted(out.glob("*.json"))}


def test_a_job_writes_what_the_cli_writes_and_reports_progress_per_participant(built, db_url, tmp_path):
    store, study = built
    runner = FitJobRunner(store, db_url, "main")
    runner.start()
    try:
        money = store.create_fit_job(study.study, "money")
        fog = store.create_fit_job(study.study, "fog", study.participants[:2])
        runner.wake()
        done_money = wait_for(store, money, ("done", "failed"))
        done_fog = wait_for(store, fog, ("done", "failed"))
    finally:
        runner.stop()
    assert (done_money.state, done_money.error) == ("done", None)
    assert done_money.files == cli_json(db_url, "money", study.study, tmp_path / "money")
    cli_fog = cli_json(
        db_url, "fog", study.study, tmp_path / "fog", "--participants", ",".join(study.participants[:2])
    )
    assert (
        sorted(done_fog.files)
        == sorted(cli_fog)
        == ["fit.forward-explore.json", "fit.json", "fit.report.json"]
    )
    for name in ("fit.json", "fit.forward-explore.json"):  # the parameter files: byte for byte
        assert done_fog.files[name] == cli_fog[name]

    def untimed(text: str) -> dict:  # the report says how long the fit took (fit_s): all else is equal
        return {k: v for k, v in json.loads(text).items() if k != "fit_s"}

    assert untimed(done_fog.files["fit.report.json"]) == untimed(cli_fog["fit.report.json"])
    stages = {s["stage"]: s for s in done_money.progress["stages"]}
    assert list(stages) == ["reading logs", "decision points", "fit + bootstrap"]
    assert all(s["done"] == s["total"] for s in stages.values())
    included = set(study.participants[:4]) - {study.excluded}
    assert set(stages["reading logs"]["items"]) == included  # a bar per participant can be drawn
    fog_people = {s["stage"]: s for s in done_fog.progress["stages"]}["replaying episodes"]["items"]
    assert set(fog_people) == set(study.participants[:2])
    summary = fit_summary("fog", done_fog.files)
    per_participant = summary["tables"][-1]
    assert {r[0] for r in per_participant["rows"]} == set(study.participants[:2])
    assert summary["flags"] and all(f["reason"] for f in summary["flags"])


def test_a_failed_fit_keeps_the_clis_error(built, db_url):
    store, study = built
    runner = FitJobRunner(store, db_url, "main")
    runner.start()
    try:
        # the helper's passive trials have no passive log header: the CLI refuses, in one line
        job = wait_for(store, store.create_fit_job(study.study, "passive"), ("done", "failed"))
    finally:
        runner.stop()
    assert job.state == "failed" and job.files is None
    assert "exit 2" in job.error and "no passive trials of its included participants" in job.error


def test_a_cancel_kills_the_fit_and_a_stopped_runner_leaves_its_job_interrupted(built, db_url, tmp_path):
    store, study = built
    runner = FitJobRunner(store, db_url, "main")
    runner.start()
    try:
        job_id = store.create_fit_job(study.study, "lag")
        runner.wake()
        running = wait_for(store, job_id, ("running",))
        store.cancel_fit_job(job_id)
        runner.wake()
        cancelled = wait_for(store, job_id, ("cancelled", "done"))
        assert cancelled.state == "cancelled" and cancelled.files is None  # the child needs > 1 s to import
        assert running.runner == "main"
        store.resume_fit_job(job_id)
        runner.wake()
        wait_for(store, job_id, ("running",))
    finally:
        runner.stop()  # the server stops while the fit runs
    interrupted = store.fit_job(job_id)
    assert interrupted.state == "interrupted" and "resume it" in interrupted.error
    again = FitJobRunner(store, db_url, "main")
    again.start()
    try:
        store.resume_fit_job(job_id)
        again.wake()
        done = wait_for(store, job_id, ("done", "failed"))
    finally:
        again.stop()
    assert (done.state, done.attempts) == ("done", 3)
    assert done.files == cli_json(db_url, "lag", study.study, tmp_path / "lag")


def test_a_runner_marks_only_its_own_running_jobs_interrupted(built, db_url):
    store, study = built
    mine, theirs = (store.create_fit_job(study.study, "lag") for _ in range(2))
    assert store.claim_fit_job("a").id == mine
    assert store.claim_fit_job("b").id == theirs
    runner = FitJobRunner(store, db_url, "a", workers=0)  # an instance that runs no fits itself
    assert runner.start() == [mine]
    runner.stop()
    assert (store.fit_job(mine).state, store.fit_job(theirs).state) == ("interrupted", "running")


def test_a_fit_child_dies_with_the_thread_that_started_it(tmp_path):
    """The parent-death signal: a killed server takes its fits with it (a child that would live 60 s)."""
    script = (
        "import subprocess, sys, time\n"
        "from app.results.fit_child import _die_with_parent\n"
        "p = subprocess.Popen(['sleep', '60'], preexec_fn=_die_with_parent)\n"
        "print(p.pid, flush=True)\n"
        "time.sleep(60)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert alive(child)
        parent.kill()
        parent.wait(timeout=30)
        deadline = time.monotonic() + 10
        while alive(child):
            assert time.monotonic() < deadline, "the child outlived its killed parent"
            time.sleep(0.05)
    finally:
        parent.kill()


def alive(pid: int) -> bool:
    try:
        return "\nState:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False


@pytest.fixture(scope="module")
def scheduler():
    """A Dask LocalCluster of one worker process (the fits' child processes start from its task)."""
    import logging

    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.WARNING,
    )
    yield cluster.scheduler_address
    cluster.close()


def test_jobs_on_a_dask_cluster_write_what_the_cli_writes_and_cancel(built, db_url, tmp_path, scheduler):
    store, study = built
    runner = FitJobRunner(store, db_url, "main", workers=2, dask_address=scheduler)
    runner.start()
    try:
        lag = store.create_fit_job(study.study, "lag")
        doomed = store.create_fit_job(study.study, "fog")
        runner.wake()
        running = wait_for(store, doomed, ("running",))
        store.cancel_fit_job(doomed)
        runner.wake()
        assert wait_for(store, doomed, ("cancelled", "done")).state == "cancelled"
        done = wait_for(store, lag, ("done", "failed"))
    finally:
        runner.stop()
    assert done.state == "done", done.error
    assert done.files == cli_json(db_url, "lag", study.study, tmp_path / "lag")
    assert {s["stage"] for s in done.progress["stages"]} == {"reading logs", "lag tests"}
    assert done.progress["worker"].startswith("tcp://")  # it ran on the cluster's worker
    assert running.runner == "main"


def test_an_unreachable_scheduler_fails_the_job_saying_so(built, db_url):
    store, study = built
    pytest.importorskip("distributed")
    runner = FitJobRunner(store, db_url, "main", dask_address="tcp://127.0.0.1:9")  # nobody listens there
    runner.start()
    try:
        job = wait_for(store, store.create_fit_job(study.study, "lag"), ("done", "failed"), timeout_s=60)
    finally:
        runner.stop()
    assert job.state == "failed" and "no Dask scheduler at tcp://127.0.0.1:9" in job.error
