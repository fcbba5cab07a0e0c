"""Fit jobs: a study's fits, started from /admin, run in child processes through the very code of the CLI.

| step | where |
|---|---|
| a job is queued, claimed, ended, cancelled, resumed, interrupted (the states) | `app.store.fit_jobs` |
| a claimed job runs `treasurehunt fit ANALYSIS study:ID` as a child process | `FitJobRunner._launch`, |
|  | `LocalFit`; the child itself: `app.results.fit_child` (a Dask task's too: `app.results.dask_jobs`) |
| while it runs: its progress file read into the job, a cancel request kills it | `FitJobRunner._watch` |
| it ends: every file it wrote kept in the job (the CLI's JSON, byte for byte) | `fit_child.outcome_of` |
| what a finished job found, per participant and pooled, for the page | `app.results.fit_summary` |

Why a child process per job: a fit is CPU-bound for seconds to minutes, and one Python process is one core
(the GIL): run in the server, it would stall every participant's hunt. The child is the CLI itself
(`python -m app.cli fit … --out DIR/fit.json --progress DIR/progress.jsonl`), so a job's JSON equals the
command's, by construction. It reads the server's database (the URL goes in its environment, not its
argv: `ps` shows argv to every user of the machine).

A runner is one per server process (`runner` = the worker id, `main` without one). At its start it marks
the jobs it had left `running` interrupted: it was killed or crashed, and with it its children (each child
is killed when the thread that started it dies: Linux's parent-death signal). Another process's jobs are
left alone. A queued job is taken by whichever runner claims it first (`Store.claim_fit_job`). With a
scheduler's address the children are started by tasks on a Dask cluster instead (app.results.dask_jobs).
"""

from __future__ import annotations

import contextlib
import logging
import shutil
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from app.commands.fit.progress import read_progress
from app.results.fit_child import PROGRESS_NAME, Outcome, fit_args, outcome_of, start_fit
from app.store import Store
from app.store.fit_jobs import FitJob

log = logging.getLogger("treasurehunt.fits")


class LocalFit:
    """A fit in a child process of this server."""

    def __init__(self, job: FitJob, database_url: str) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix=f"fit-{job.id[:8]}-"))
        self.stderr = open(self.folder / "stderr.txt", "w+b")  # noqa: SIM115 - closed in close()
        try:
            self.process = start_fit(fit_args(job), database_url, self.folder, self.stderr)
        except OSError:
            self.close()
            raise
        self.where = f"pid {self.process.pid}"
        self._seen: float | None = None  # the progress file's mtime last reported

    def progress(self) -> dict[str, Any] | None:
        """The fit's progress when it changed since the last call, else None."""
        path = self.folder / PROGRESS_NAME
        try:
            mtime = path.stat().st_mtime
        except FileNotFoundError:
            mtime = 0.0
        if mtime == self._seen:
            return None
        self._seen = mtime
        return {"stages": read_progress(path), "pid": self.process.pid, "at": time.time()}

    def poll(self) -> Outcome | None:
        code = self.process.poll()
        return None if code is None else outcome_of(self.folder, code, self.stderr)

    def cancel(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            self.process.kill()
        self.process.wait(timeout=30)

    def close(self) -> None:
        self.stderr.close()
        shutil.rmtree(self.folder, ignore_errors=True)


class FitJobRunner:
    """Runs the queued fit jobs of the store, `workers` at a time, in a thread of its own (`start`/`stop`):
    in child processes, or on the Dask cluster at `dask_address` (app.results.dask_jobs)."""

    def __init__(
        self,
        store: Store,
        database_url: str,
        runner: str,
        workers: int = 1,
        poll_s: float = 0.3,
        dask_address: str | None = None,
    ) -> None:
        self.store, self.database_url, self.runner = store, database_url, runner
        self.workers, self.poll_s, self.dask_address = workers, poll_s, dask_address
        self._running: dict[str, Any] = {}  # job id -> LocalFit or DaskFit
        self._cluster: Any = None  # the Dask client, made at the first job
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> list[str]:
        """Mark what this runner left running interrupted (their ids), then take queued jobs."""
        interrupted = self.store.interrupt_fit_jobs(self.runner)
        for job_id in interrupted:
            log.warning("fit job %s was cut when the server stopped: marked interrupted", job_id)
        if self.workers > 0:
            self._thread = threading.Thread(target=self._loop, name="fit-jobs", daemon=True)
            self._thread.start()
        return interrupted

    def wake(self) -> None:
        """Look at the queue now (a job was queued or cancelled), not at the next poll."""
        self._wake.set()

    def stop(self) -> None:
        """Kill the running fits and mark them interrupted (a restarted server resumes nothing by itself)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=30)

    # -- the loop ----------------------------------------------------------------------------------------

    def _loop(self) -> None:
        try:
            while not self._stop.is_set():
                try:
                    self._tick()
                except Exception:  # a database blip must not end the runner; the next tick tries again
                    log.exception("fit jobs: tick failed")
                self._wake.wait(self.poll_s)
                self._wake.clear()
        finally:
            for run in self._running.values():
                with contextlib.suppress(Exception):
                    run.cancel()
                run.close()
            self._running.clear()
            self.store.interrupt_fit_jobs(self.runner)
            if self._cluster is not None:
                self._cluster.close()

    def _tick(self) -> None:
        for job_id in list(self._running):
            self._watch(job_id)
        while len(self._running) < self.workers and not self._stop.is_set():
            job = self.store.claim_fit_job(self.runner)
            if job is None:
                return
            self._launch(job)

    def _launch(self, job: FitJob) -> None:
        try:
            if self.dask_address is None:
                run = LocalFit(job, self.database_url)
            else:
                from app.results.dask_jobs import DaskFit, connect

                self._cluster = self._cluster or connect(self.dask_address)
                run = DaskFit(self._cluster, job, self.database_url)
        except (OSError, ValueError) as exc:
            self.store.finish_fit_job(job.id, "failed", error=f"could not start the fit: {exc}")
            return
        log.info("fit job %s: %s of %s started (%s)", job.id, job.analysis, job.study_id, run.where)
        self._running[job.id] = run
        self.store.set_fit_job_progress(job.id, run.progress() or {"stages": [], "at": time.time()})

    def _watch(self, job_id: str) -> None:
        run = self._running[job_id]
        progress = run.progress()
        if progress is not None:
            self.store.set_fit_job_progress(job_id, progress)
        outcome = run.poll()
        if outcome is None and self.store.fit_job(job_id).cancel_requested:
            run.cancel()
            outcome = Outcome("cancelled")
        if outcome is None:
            return
        del self._running[job_id]
        try:
            self.store.finish_fit_job(
                job_id, outcome.state, files=outcome.files, error=outcome.error, progress=run.progress()
            )
        finally:
            run.close()
        log.info("fit job %s %s", job_id, outcome.state)
