"""The child process of a fit job, as `LocalFit` (app.results.jobs) and a Dask task (app.results.dask_jobs)
both start it: `treasurehunt fit …` (or `compare`) writing into a folder of its own, dying with the thread
that started it, and what it leaves behind when it ends (`outcome_of`)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.store.engine import ENV_URL
from app.store.fit_jobs import FitJob

OUT_NAME = "fit.json"  # the --out of the child: the fit's main document (fog writes two more beside it)
PROGRESS_NAME = "progress.jsonl"
ERROR_LINES = 20  # the end of a failed fit's stderr kept as its error
PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def fit_args(job: FitJob) -> list[str]:
    """The job as the CLI's arguments: `fit ANALYSIS study:ID …` (for `robots`, `compare study:ID …`)."""
    command = ["compare"] if job.analysis == "robots" else ["fit", job.analysis]
    args = [*command, f"study:{job.study_id}"]
    if job.participants is not None:
        args += ["--participants", ",".join(job.participants)]
    if job.include_pilot:
        args.append("--include-pilot")
    return args


def fit_command(args: list[str], folder: Path) -> list[str]:
    """The child's argv, as a researcher would type it, writing into `folder`."""
    return [sys.executable, "-m", "app.cli", *args, "--out", str(folder / OUT_NAME), "--progress",
            str(folder / PROGRESS_NAME)]  # fmt: skip


def start_fit(args: list[str], database_url: str, folder: Path, stderr: Any) -> subprocess.Popen:
    """The fit as a child process writing into `folder`, its stderr into the open file `stderr`; it dies with
    the thread that started it."""
    return subprocess.Popen(
        fit_command(args, folder),
        cwd=folder,
        env={**os.environ, ENV_URL: database_url, "PYTHONUNBUFFERED": "1"},
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=stderr,
        preexec_fn=_die_with_parent,
    )


@dataclass(frozen=True)
class Outcome:
    state: str  # done, failed or cancelled
    files: dict[str, str] | None = None
    error: str | None = None


def outcome_of(folder: Path, code: int | None, stderr: Any) -> Outcome:
    """What an ended fit gives: every JSON file it wrote (done), or what it said before it failed."""
    if code == 0:
        files = {p.name: p.read_text(encoding="utf-8") for p in sorted(folder.glob("*.json")) if p.is_file()}
        return Outcome("done", files=files)
    stderr.flush()
    stderr.seek(0)
    text = stderr.read().decode("utf-8", "replace")
    lines = [line for line in text.replace("\r", "\n").splitlines() if line.strip()]
    said = "\n".join(lines[-ERROR_LINES:]) or "(it said nothing)"
    how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit {code}"
    return Outcome("failed", error=f"the fit failed ({how}):\n{said}")
