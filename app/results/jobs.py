"""Fit jobs: a study's fits, started from /admin, run in child processes through the very code of the CLI.

| step | where |
|---|---|
| a job is queued, claimed, ended, cancelled, resumed, interrupted (the states) | `app.store.fit_jobs` |
| a claimed job runs `treasurehunt fit ANALYSIS study:ID` as a child process | `FitJobRunner._launch` |
| while it runs: its progress file read into the job, a cancel request kills it | `FitJobRunner._watch` |
| it ends: every file it wrote kept in the job (the CLI's JSON, byte for byte) | `FitJobRunner._finish` |
| what a finished job found, per participant and pooled, for the page | `app.results.fit_summary` |

Why a child process per job: a fit is CPU-bound for seconds to minutes, and one Python process is one core
(the GIL): run in the server, it would stall every participant's hunt. The child is the CLI itself
(`python -m app.cli fit … --out DIR/fit.json --progress DIR/progress.jsonl`), so a job's JSON equals the
command's, by construction. It reads the server's database (the URL goes in its environment, not its
argv: `ps` shows argv to every user of the machine).

A runner is one per server process (`runner` = the worker id, `main` without one). At its start it marks
the jobs it had left `running` interrupted: it was killed or crashed, and with it its children (each child
is killed when the thread that started it dies: Linux's parent-death signal). Another process's jobs are
left alone. A queued job is taken by whichever runner claims it first (`Store.claim_fit_job`). No Dask
here: a fit is one process; `treasurehunt batch --dask` is where the simulations meet a cluster.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.commands.fit.progress import read_progress
from app.store import Store
from app.store.engine import ENV_URL
from app.store.fit_jobs import FitJob

log = logging.getLogger("treasurehunt.fits")

OUT_NAME = "fit.json"  # the --out of the child: the fit's main document (fog writes two more beside it)
PROGRESS_NAME = "progress.jsonl"
ERROR_LINES = 20  # the end of a failed fit's stderr kept as its error
PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def fit_command(job: FitJob, out: Path, progress: Path) -> list[str]:
    """The child's argv: the CLI's `fit` (for `robots`, its `compare`), as a researcher would type it."""
    command = ["compare"] if job.analysis == "robots" else ["fit", job.analysis]
    argv = [sys.executable, "-m", "app.cli", *command, f"study:{job.study_id}"]
    argv += ["--out", str(out), "--progress", str(progress)]
    if job.participants is not None:
        argv += ["--participants", ",".join(job.participants)]
    if job.include_pilot:
        argv.append("--include-pilot")
    return argv


@dataclass
class _Running:
    job: FitJob
    process: subprocess.Popen
    folder: Path
    stderr: Any
    progress_seen: float = 0.0  # mtime of the progress file last stored


class FitJobRunner:
    """Runs the queued fit jobs of the store, `workers` at a time, in a thread of its own (`start`/`stop`)."""

    def __init__(
        self, store: Store, database_url: str, runner: str, workers: int = 1, poll_s: float = 0.3
    ) -> None:
        self.store, self.database_url, self.runner = store, database_url, runner
        self.workers, self.poll_s = workers, poll_s
        self._running: dict[str, _Running] = {}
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
            for job_id in list(self._running):
                self._kill(job_id)
            self.store.interrupt_fit_jobs(self.runner)

    def _tick(self) -> None:
        for job_id in list(self._running):
            self._watch(job_id)
        while len(self._running) < self.workers and not self._stop.is_set():
            job = self.store.claim_fit_job(self.runner)
            if job is None:
                return
            self._launch(job)

    def _launch(self, job: FitJob) -> None:
        folder = Path(tempfile.mkdtemp(prefix=f"fit-{job.id[:8]}-"))
        env = {**os.environ, ENV_URL: self.database_url, "PYTHONUNBUFFERED": "1"}
        stderr = open(folder / "stderr.txt", "w+b")  # noqa: SIM115 - closed in _finish
        try:
            process = subprocess.Popen(
                fit_command(job, folder / OUT_NAME, folder / PROGRESS_NAME),
                cwd=folder,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=stderr,
                preexec_fn=_die_with_parent,
            )
        except OSError as exc:
            stderr.close()
            shutil.rmtree(folder, ignore_errors=True)
            self.store.finish_fit_job(job.id, "failed", error=f"could not start the fit: {exc}")
            return
        log.info("fit job %s: %s of %s started (pid %d)", job.id, job.analysis, job.study_id, process.pid)
        self._running[job.id] = _Running(job, process, folder, stderr)
        self.store.set_fit_job_progress(job.id, {"stages": [], "pid": process.pid, "at": time.time()})

    def _watch(self, job_id: str) -> None:
        run = self._running[job_id]
        self._store_progress(run)
        if run.process.poll() is not None:
            self._finish(job_id)
            return
        if self.store.fit_job(job_id).cancel_requested:
            self._kill(job_id)
            self.store.finish_fit_job(job_id, "cancelled", progress=_progress(run))
            log.info("fit job %s cancelled", job_id)

    def _store_progress(self, run: _Running) -> None:
        path = run.folder / PROGRESS_NAME
        with contextlib.suppress(FileNotFoundError):
            mtime = path.stat().st_mtime
            if mtime != run.progress_seen:
                run.progress_seen = mtime
                self.store.set_fit_job_progress(run.job.id, _progress(run))

    def _finish(self, job_id: str) -> None:
        run = self._running.pop(job_id)
        try:
            code = run.process.returncode
            progress = _progress(run)
            if code == 0:
                files = {
                    p.name: p.read_text(encoding="utf-8")
                    for p in sorted(run.folder.glob("*.json"))
                    if p.is_file()
                }
                self.store.finish_fit_job(job_id, "done", files=files, progress=progress)
                log.info("fit job %s done: %s", job_id, ", ".join(files))
            else:
                self.store.finish_fit_job(job_id, "failed", error=_error(run, code), progress=progress)
                log.warning("fit job %s failed (exit %s)", job_id, code)
        finally:
            run.stderr.close()
            shutil.rmtree(run.folder, ignore_errors=True)

    def _kill(self, job_id: str) -> None:
        run = self._running.pop(job_id)
        with contextlib.suppress(ProcessLookupError):
            run.process.kill()
        run.process.wait(timeout=30)
        run.stderr.close()
        shutil.rmtree(run.folder, ignore_errors=True)


def _progress(run: _Running) -> dict[str, Any]:
    return {"stages": read_progress(run.folder / PROGRESS_NAME), "pid": run.process.pid, "at": time.time()}


def _error(run: _Running, code: int | None) -> str:
    """What the fit said before it failed: its last stderr lines (the CLI's one-line error, a traceback)."""
    run.stderr.flush()
    run.stderr.seek(0)
    text = run.stderr.read().decode("utf-8", "replace")
    lines = [line for line in text.replace("\r", "\n").splitlines() if line.strip()]
    said = "\n".join(lines[-ERROR_LINES:]) or "(it said nothing)"
    how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit {code}"
    return f"the fit failed ({how}):\n{said}"
