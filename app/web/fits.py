"""A study's fits as jobs (app.results.jobs); every route needs the experimenter token.

| route | what |
|---|---|
| `POST /api/studies/{id}/fits` | queue a fit: `{analysis, participants?, include_pilot?}` → 202, the job |
| `GET /api/studies/{id}/fits` | the study's jobs, newest first (state, progress; no results) |
| `GET /api/fits/{job}` | one job: its state, progress per stage and per participant, and when |
|  | done, the summary (app.results.fit_summary) |
| `GET /api/fits/{job}/files/{name}` | a file the fit wrote (`fit.json`: the JSON `treasurehunt fit` |
|  | writes, byte for byte; fog writes `fit.forward-explore.json` and `fit.report.json` beside it) |
| `POST /api/fits/{job}/cancel` | a queued job is cancelled at once; a running one when its runner |
|  | has killed the fit |
| `POST /api/fits/{job}/resume` | queue a failed, cancelled or interrupted job again (it fits from |
|  | the start) |
"""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from fastapi import APIRouter, HTTPException, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response
from pydantic import BaseModel, ConfigDict, Field

from app.store import FitJob, Store, UnknownFitJob, UnknownStudy
from app.web.auth import AdminDep
from app.web.deps import StoreDep
from app.web.downloads import download
from app.web.errors import ERROR_RESPONSES

router = APIRouter(responses=ERROR_RESPONSES)


class JsonFileResponse(Response):
    media_type = "application/json"


class FitIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    analysis: Literal["passive", "money", "lag", "fog", "robots"]  # robots: `treasurehunt compare`
    participants: list[str] | None = Field(None, min_length=1, max_length=10_000)
    include_pilot: bool = False


class FitJobOut(BaseModel):
    """A fit job (app.store.fit_jobs.FitJob); `progress.stages` as the fit reports them
    (app.commands.fit.progress); `summary` only from `GET /api/fits/{job}` of a done job."""

    id: str
    study_id: str
    analysis: str
    participants: list[str] | None
    include_pilot: bool
    state: Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
    attempts: int
    cancel_requested: bool
    progress: dict[str, Any] | None
    files: list[str]
    error: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    summary: dict[str, Any] | None = None


def _out(job: FitJob, summary: bool = False) -> dict[str, Any]:
    out = {
        "id": job.id,
        "study_id": job.study_id,
        "analysis": job.analysis,
        "participants": None if job.participants is None else list(job.participants),
        "include_pilot": job.include_pilot,
        "state": job.state,
        "attempts": job.attempts,
        "cancel_requested": job.cancel_requested,
        "progress": job.progress,
        "files": sorted(job.files or {}),
        "error": job.error,
        "created_at": job.created_at,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
    }
    if summary and job.state == "done" and job.files:
        from app.results.fit_summary import fit_summary

        try:
            out["summary"] = fit_summary(job.analysis, job.files)
        except ValueError as exc:
            out["summary"] = {"error": str(exc)}
    return out


def _job(store: Store, job_id: str) -> FitJob:
    try:
        return store.fit_job(job_id)
    except UnknownFitJob:
        raise HTTPException(404, f"no fit job {job_id!r}") from None


def _wake(request: Request) -> None:
    runner = getattr(request.app.state, "fit_jobs", None)
    if runner is not None:
        runner.wake()


@router.post("/api/studies/{study_id}/fits", status_code=202, response_model=FitJobOut)
async def start_fit(
    request: Request, _: AdminDep, store: StoreDep, study_id: str, body: FitIn
) -> dict[str, Any]:
    if getattr(request.app.state, "fit_jobs", None) is None:
        raise HTTPException(409, "fit jobs need a database a child process can open, not an in-memory one")

    def create() -> FitJob:
        try:
            job_id = store.create_fit_job(
                study_id, body.analysis, body.participants, include_pilot=body.include_pilot
            )
        except UnknownStudy:
            raise HTTPException(404, f"no study {study_id!r}") from None
        except ValueError as exc:
            raise HTTPException(422, str(exc)) from None
        return store.fit_job(job_id)

    job = await run_in_threadpool(create)
    _wake(request)
    return _out(job)


@router.get("/api/studies/{study_id}/fits", response_model=list[FitJobOut])
async def list_fits(_: AdminDep, store: StoreDep, study_id: str) -> list[dict[str, Any]]:
    def read() -> list[FitJob]:
        try:
            return store.list_fit_jobs(study_id)
        except UnknownStudy:
            raise HTTPException(404, f"no study {study_id!r}") from None

    return [_out(j) for j in await run_in_threadpool(read)]


@router.get("/api/fits/{job_id}", response_model=FitJobOut)
async def get_fit(_: AdminDep, store: StoreDep, job_id: str) -> dict[str, Any]:
    job = await run_in_threadpool(_job, store, job_id)
    return await run_in_threadpool(_out, job, True)


@router.get(
    "/api/fits/{job_id}/files/{name}",
    response_class=JsonFileResponse,
    responses=download(JsonFileResponse, "a file the fit wrote, exactly as `treasurehunt fit` writes it"),
)
async def fit_file(_: AdminDep, store: StoreDep, job_id: str, name: str) -> JsonFileResponse:
    job = await run_in_threadpool(_job, store, job_id)
    if job.state != "done":
        raise HTTPException(409, f"fit job {job_id} is {job.state}: it has no files")
    files = job.files or {}
    if name not in files:
        raise HTTPException(404, {"message": f"fit job {job_id} wrote no {name!r}", "known": sorted(files)})
    return JsonFileResponse(
        files[name].encode("utf-8"),
        headers={"Content-Disposition": f'attachment; filename="{job.analysis}-{job.id[:8]}-{name}"'},
    )


def _change(store: Store, job_id: str, how: str) -> FitJob:
    _job(store, job_id)
    try:
        return store.cancel_fit_job(job_id) if how == "cancel" else store.resume_fit_job(job_id)
    except ValueError as exc:
        raise HTTPException(409, str(exc)) from None


@router.post("/api/fits/{job_id}/cancel", status_code=202, response_model=FitJobOut)
async def cancel_fit(request: Request, _: AdminDep, store: StoreDep, job_id: str) -> dict[str, Any]:
    job = await run_in_threadpool(_change, store, job_id, "cancel")
    _wake(request)
    return _out(job)


@router.post("/api/fits/{job_id}/resume", status_code=202, response_model=FitJobOut)
async def resume_fit(request: Request, _: AdminDep, store: StoreDep, job_id: str) -> dict[str, Any]:
    job = await run_in_threadpool(_change, store, job_id, "resume")
    _wake(request)
    return _out(job)
