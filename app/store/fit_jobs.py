"""The store's fit jobs: a study's fits run by the web app (`app.results.jobs` runs them).

A job goes `queued` → `running` (claimed by one server process: its `runner`) → `done`, `failed` or
`cancelled`; a server that stops while running one leaves it `running`, and that server, started again,
marks it `interrupted` (`interrupt_fit_jobs`). `resume_fit_job` queues a failed, cancelled or interrupted job
again: the fit runs from its start (the fits keep no partial state; their bootstraps are seeded, so the
result is an uninterrupted run's). A claim is one conditional UPDATE, so two processes never run one job.
"""

from __future__ import annotations

import secrets
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from app.store.base import StoreBase, json_value
from app.store.models import FIT_ANALYSES, FitJobRow, ParticipantRow, StudyRow, utcnow
from app.store.records import UnknownRecord, UnknownStudy

FINISHED = ("done", "failed", "cancelled", "interrupted")
RESUMABLE = ("failed", "cancelled", "interrupted")


class UnknownFitJob(UnknownRecord):
    what = "fit job"


@dataclass(frozen=True)
class FitJob:
    id: str
    study_id: str
    analysis: str
    participants: tuple[str, ...] | None  # None: every included participant
    include_pilot: bool
    state: str
    runner: str | None
    attempts: int
    cancel_requested: bool
    progress: Any
    files: dict[str, str] | None
    error: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


def _job(r: FitJobRow) -> FitJob:
    return FitJob(
        r.id,
        r.study_id,
        r.analysis,
        None if r.participants is None else tuple(r.participants),
        bool(r.include_pilot),
        r.state,
        r.runner,
        int(r.attempts),
        bool(r.cancel_requested),
        r.progress,
        r.files,
        r.error,
        r.created_at,
        r.started_at,
        r.finished_at,
    )


class FitJobs(StoreBase):
    def create_fit_job(
        self,
        study_id: str,
        analysis: str,
        participants: Sequence[str] | None = None,
        *,
        include_pilot: bool = False,
    ) -> str:
        """A queued job's id. `participants`: ids of the study's participants (None: every included one)."""
        if analysis not in FIT_ANALYSES:
            raise ValueError(f"unknown analysis {analysis!r}; known: {', '.join(FIT_ANALYSES)}")
        chosen = None if participants is None else list(dict.fromkeys(participants))
        if chosen is not None and not chosen:
            raise ValueError(
                "participants: an empty list selects nobody; leave it out to fit everyone included"
            )
        job_id = secrets.token_hex(16)
        with self._tx(write=True) as s:
            if s.get(StudyRow, study_id) is None:
                raise UnknownStudy(study_id)
            if chosen is not None:
                _check_participants(s, study_id, chosen)
            s.add(
                FitJobRow(
                    id=job_id,
                    study_id=study_id,
                    analysis=analysis,
                    participants=chosen,
                    include_pilot=bool(include_pilot),
                    state="queued",
                )
            )
        return job_id

    def fit_job(self, job_id: str) -> FitJob:
        with self._tx() as s:
            return _job(self._fit_job_row(s, job_id))

    def list_fit_jobs(self, study_id: str) -> list[FitJob]:
        """The study's jobs, newest first."""
        with self._tx() as s:
            if s.get(StudyRow, study_id) is None:
                raise UnknownStudy(study_id)
            stmt = (
                select(FitJobRow)
                .where(FitJobRow.study_id == study_id)
                .order_by(FitJobRow.created_at.desc(), FitJobRow.id)
            )
            return [_job(r) for r in s.scalars(stmt)]

    def latest_done_fit_job(self, study_id: str, analysis: str) -> FitJob | None:
        """The study's most recently finished `done` job of `analysis`, or None."""
        with self._tx() as s:
            stmt = (
                select(FitJobRow)
                .where(
                    FitJobRow.study_id == study_id, FitJobRow.analysis == analysis, FitJobRow.state == "done"
                )
                .order_by(FitJobRow.finished_at.desc(), FitJobRow.id)
                .limit(1)
            )
            row = s.scalars(stmt).first()
            return None if row is None else _job(row)

    def latest_done_fit_job_id(self, study_id: str, analysis: str) -> str | None:
        """The id of `latest_done_fit_job`, without reading its files."""
        with self._tx() as s:
            stmt = (
                select(FitJobRow.id)
                .where(
                    FitJobRow.study_id == study_id, FitJobRow.analysis == analysis, FitJobRow.state == "done"
                )
                .order_by(FitJobRow.finished_at.desc(), FitJobRow.id)
                .limit(1)
            )
            return s.scalars(stmt).first()

    def claim_fit_job(self, runner: str) -> FitJob | None:
        """The oldest queued job, now `running` under `runner`; None when none is queued (or another process
        claimed it first)."""
        with self._tx() as s:
            stmt = select(FitJobRow.id).where(FitJobRow.state == "queued").order_by(FitJobRow.created_at)
            candidates = list(s.scalars(stmt.limit(5)))
        for job_id in candidates:
            with self._tx(write=True) as s:
                claimed = s.execute(
                    update(FitJobRow)
                    .where(FitJobRow.id == job_id, FitJobRow.state == "queued")
                    .values(
                        state="running",
                        runner=runner,
                        attempts=FitJobRow.attempts + 1,
                        started_at=utcnow(),
                        finished_at=None,
                        progress=None,
                        error=None,
                    )
                ).rowcount
                if claimed == 1:
                    return _job(self._fit_job_row(s, job_id))
        return None

    def set_fit_job_progress(self, job_id: str, progress: Mapping[str, Any]) -> None:
        with self._tx(write=True) as s:
            self._fit_job_row(s, job_id).progress = json_value(dict(progress), "progress")

    def finish_fit_job(
        self,
        job_id: str,
        state: str,
        *,
        files: Mapping[str, str] | None = None,
        error: str | None = None,
        progress: Mapping[str, Any] | None = None,
    ) -> None:
        """A running job ended: `done` with the files the fit wrote, `failed` with why, `cancelled`."""
        if state not in ("done", "failed", "cancelled"):
            raise ValueError(f"a job ends done, failed or cancelled, not {state!r}")
        with self._tx(write=True) as s:
            r = self._fit_job_row(s, job_id)
            if r.state != "running":
                raise ValueError(f"fit job {job_id!r} is {r.state}, not running")
            r.state, r.finished_at, r.error = state, utcnow(), error
            r.files = None if files is None else json_value(dict(files), "files")
            if progress is not None:
                r.progress = json_value(dict(progress), "progress")

    def cancel_fit_job(self, job_id: str) -> FitJob:
        """A queued job is cancelled at once; a running one is asked to stop (its runner kills the fit and
        marks it cancelled). A finished job is refused (ValueError)."""
        with self._tx(write=True) as s:
            r = self._fit_job_row(s, job_id)
            if r.state == "queued":
                r.state, r.finished_at = "cancelled", utcnow()
            elif r.state == "running":
                r.cancel_requested = True
            else:
                raise ValueError(f"fit job {job_id!r} is {r.state}: nothing to cancel")
            return _job(r)

    def resume_fit_job(self, job_id: str) -> FitJob:
        """Queue a failed, cancelled or interrupted job again (it fits from its start)."""
        with self._tx(write=True) as s:
            r = self._fit_job_row(s, job_id)
            if r.state not in RESUMABLE:
                raise ValueError(
                    f"fit job {job_id!r} is {r.state}; only a {', '.join(RESUMABLE)} job resumes"
                )
            r.state, r.cancel_requested, r.runner = "queued", False, None
            r.finished_at, r.error = None, None
            return _job(r)

    def interrupt_fit_jobs(self, runner: str) -> list[str]:
        """Mark the jobs `runner` left running (it stopped: a crash, a kill, a restart) interrupted; their
        ids. Jobs other processes run are left alone."""
        with self._tx(write=True) as s:
            rows = list(
                s.scalars(select(FitJobRow).where(FitJobRow.state == "running", FitJobRow.runner == runner))
            )
            for r in rows:
                r.state, r.finished_at = "interrupted", utcnow()
                r.error = "the server stopped while the fit ran; resume it to fit again from the start"
            return [r.id for r in rows]

    def _fit_job_row(self, s: Session, job_id: str) -> FitJobRow:
        r = s.get(FitJobRow, job_id) if isinstance(job_id, str) else None
        if r is None:
            raise UnknownFitJob(job_id)
        return r


def _check_participants(s: Session, study_id: str, chosen: list[str]) -> None:
    rows = s.scalars(select(ParticipantRow).where(ParticipantRow.id.in_(chosen)))
    found = {r.id: r for r in rows}
    unknown = [p for p in chosen if p not in found or found[p].study_id != study_id]
    if unknown:
        raise ValueError(f"participants not in study {study_id!r}: {', '.join(unknown)}")
    gone = [p for p in chosen if found[p].deleted_at is not None]
    if gone:
        raise ValueError(f"participants withdrawn (their data deleted): {', '.join(gone)}")
