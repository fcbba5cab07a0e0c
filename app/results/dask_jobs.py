"""Fit jobs on a Dask cluster (`TREASUREHUNT_FIT_DASK_ADDRESS`): the same child process as
`app.results.jobs.LocalFit`, started by a task on a Dask worker instead of by the server.

| piece | how |
|---|---|
| the task (`run_fit_task`, on a worker) | starts `treasurehunt fit …` as a child (it dies with the worker) |
|  | in a folder of its own, publishes its progress in a `distributed.Variable` every `POLL_S`, kills it |
|  | when the job's `distributed.Event` is set (a cancel), returns what it wrote or what it said |
| the server's side (`DaskFit`) | submits the task, reads the Variable, sets the Event, takes the result |

The worker needs the project installed and the database reachable at the server's URL, which travels in the
task's arguments (pickled to the scheduler and the worker: a cluster of the lab's own). A server killed
while a task runs leaves it running to its end on the cluster; its result is lost, the restarted server
marks the job interrupted, and a resume runs it again. dask.distributed is the `dask` extra.
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from pathlib import Path
from typing import Any

from app.commands.fit.progress import read_progress
from app.results.fit_child import PROGRESS_NAME, Outcome, fit_args, outcome_of, start_fit
from app.store.fit_jobs import FitJob

POLL_S = 0.3


def _distributed() -> Any:
    """dask.distributed (the `dask` extra), or a ValueError saying how to get it."""
    try:
        import dask.distributed
    except ImportError:
        raise ValueError("fit jobs on Dask need dask.distributed: pip install 'treasurehunt[dask]'") from None
    return dask.distributed


def connect(address: str) -> Any:
    """A client of the scheduler at `address`; a ValueError naming it when there is none."""
    distributed = _distributed()
    try:
        return distributed.Client(address, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"no Dask scheduler at {address}: {exc}") from None


def _names(job_id: str, attempt: int) -> tuple[str, str]:
    return f"fit-progress-{job_id}-{attempt}", f"fit-cancel-{job_id}-{attempt}"


def run_fit_task(job_id: str, attempt: int, args: list[str], database_url: str) -> dict[str, Any]:
    """On a Dask worker: the fit, to its end or its cancel. Returns the outcome's fields."""
    distributed = _distributed()
    progress_name, cancel_name = _names(job_id, attempt)
    progress, cancel = distributed.Variable(progress_name), distributed.Event(cancel_name)
    where = distributed.get_worker().address
    with tempfile.TemporaryDirectory(prefix=f"fit-{job_id[:8]}-") as tmp:
        folder = Path(tmp)
        with open(folder / "stderr.txt", "w+b") as stderr:
            process = start_fit(args, database_url, folder, stderr)
            while process.poll() is None:
                progress.set(
                    {"stages": read_progress(folder / PROGRESS_NAME), "worker": where, "pid": process.pid}
                )
                if cancel.is_set():
                    process.kill()
                    process.wait(timeout=30)
                    return {"state": "cancelled"}
                time.sleep(POLL_S)
            progress.set(
                {"stages": read_progress(folder / PROGRESS_NAME), "worker": where, "pid": process.pid}
            )
            outcome = outcome_of(folder, process.returncode, stderr)
    return {"state": outcome.state, "files": outcome.files, "error": outcome.error}


class DaskFit:
    """A fit job's task on the cluster, seen from the server (the interface of `LocalFit`)."""

    def __init__(self, client: Any, job: FitJob, database_url: str) -> None:
        distributed = _distributed()
        progress_name, cancel_name = _names(job.id, job.attempts)
        self._progress = distributed.Variable(progress_name, client=client)
        self._cancel = distributed.Event(cancel_name, client=client)
        self.future = client.submit(
            run_fit_task,
            job.id,
            job.attempts,
            fit_args(job),
            database_url,
            pure=False,
            key=f"fit-{job.id}-{job.attempts}",
        )
        self.where = f"Dask task {self.future.key} at {client.scheduler.address}"
        self._last: Any = None

    def progress(self) -> dict[str, Any] | None:
        try:
            value = self._progress.get(timeout=0.05)
        except (TimeoutError, OSError):  # not set yet (the task has not started)
            return None
        if value == self._last:
            return None
        self._last = value
        return {**value, "at": time.time()}

    def poll(self) -> Outcome | None:
        if not self.future.done():
            return None
        if self.future.status == "cancelled":
            return Outcome("cancelled")
        if self.future.status == "error":
            return Outcome("failed", error=f"the fit's Dask task failed: {self.future.exception()!r}")
        result = self.future.result()
        return Outcome(result["state"], files=result.get("files"), error=result.get("error"))

    def cancel(self) -> None:
        self._cancel.set()  # a running task kills its fit
        self.future.cancel()  # a pending one never starts

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._progress.delete()
        with contextlib.suppress(Exception):
            self._cancel.clear()
