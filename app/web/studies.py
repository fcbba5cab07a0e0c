"""The experimenter's study management; every route needs the experimenter token (401 without, 403 wrong).

| route | what |
|---|---|
| `GET /api/studies` | the studies, each with its counts of participants |
| `POST /api/studies` | a study from a shipped protocol (`protocol=paper|demo`) or an uploaded protocol |
|  | file: 201; 422 names what was wrong with the file, 409 a study id that exists |
| `POST /api/studies/{id}/open`, `.../close` | open it to new participants, or close it |
| `GET /api/studies/{id}/participants` | each one's progress, exclusion, deletion |
| `POST /api/studies/{id}/participants/{participant}/exclude`, `.../delete` | `{by, reason}`: excluded from |
|  | analysis, data kept; or a withdrawal: their data deleted, the record kept |
| `GET /api/studies/{id}/export.zip` | CSV per table, a Psych-DS dataset, JSON Lines per active episode and |
|  | per passive session (app.exports.study); pilot participants only with `?include_pilot=true` |
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, File, Form, HTTPException, UploadFile
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, Field

from app.store import Participant, Store, Study
from app.study.progress import Progress
from app.study.protocol import SHIPPED, ProtocolError, load_protocol, parse_protocol_text
from app.study.runner import StudyRunner
from app.web.auth import AdminDep
from app.web.deps import HuntsDep, RunnerDep, SettingsDep, StoreDep
from app.web.downloads import ZipResponse, attachment, download, zip_bytes
from app.web.errors import ERROR_RESPONSES

router = APIRouter(prefix="/api/studies", responses=ERROR_RESPONSES)


class WhoWhyIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    by: str = Field(min_length=1, max_length=200)  # the person acting: the experimenter token is shared
    reason: str = Field(min_length=1, max_length=500)


class StudyOut(BaseModel):
    id: str
    name: str
    protocol: str  # the protocol's id
    open: bool
    created_at: str  # ISO 8601
    participants: int  # not deleted
    finished: int
    excluded: int
    url: str  # the participants' page


class WhoWhenWhyOut(BaseModel):
    at: str  # ISO 8601
    by: str | None
    reason: str | None


class ParticipantOut(BaseModel):
    id: str
    pid: str | None  # the recruitment id they entered with
    pilot: bool
    group: str | None
    entered_at: str
    finished_at: str | None
    step: int
    n_steps: int
    step_name: str  # the step's name, else its kind (`done` after the last)
    trial: int | None
    session_id: str | None
    last_seen_at: str | None
    excluded: WhoWhenWhyOut | None
    deleted: WhoWhenWhyOut | None


class ExclusionOut(BaseModel):
    id: str
    excluded: WhoWhenWhyOut | None
    deleted: WhoWhenWhyOut | None


def _study_row(store: Store, runner: StudyRunner, study: Study) -> dict[str, Any]:
    participants = [p for p in store.list_participants(study.id) if not p.deleted]
    try:
        protocol_id = runner.protocol(study.id).id
    except ProtocolError as exc:  # one unreadable study must not hide the others: listed, and why
        protocol_id = f"unreadable: {exc}"
    return {
        "id": study.id,
        "name": study.name,
        "protocol": protocol_id,
        "open": study.is_open,
        "created_at": study.created_at.isoformat(),
        "participants": len(participants),
        "finished": sum(1 for p in participants if p.finished_at is not None),
        "excluded": sum(1 for p in participants if p.excluded),
        "url": f"/study/{study.id}",
    }


def _who_when_why(at: datetime | None, by: str | None, reason: str | None) -> dict[str, Any] | None:
    return None if at is None else {"at": at.isoformat(), "by": by, "reason": reason}


@router.get("", response_model=list[StudyOut])
async def list_studies(_: AdminDep, store: StoreDep, runner: RunnerDep) -> list[dict[str, Any]]:
    def rows() -> list[dict[str, Any]]:
        return [_study_row(store, runner, s) for s in store.list_studies()]

    return await run_in_threadpool(rows)


@router.post("", status_code=201, response_model=StudyOut)
async def create_study(
    _: AdminDep,
    settings: SettingsDep,
    store: StoreDep,
    runner: RunnerDep,
    protocol: Annotated[str | None, Form(max_length=64)] = None,
    name: Annotated[str | None, Form(max_length=200)] = None,
    study_id: Annotated[str | None, Form(max_length=64, pattern=r"^[a-z0-9][a-z0-9-]{0,63}$")] = None,
    file: Annotated[UploadFile | None, File()] = None,
) -> dict[str, Any]:
    """A study from a shipped protocol (`protocol=paper|demo`) or an uploaded protocol file."""
    if (protocol is None) == (file is None):
        raise HTTPException(422, "give a shipped protocol name or upload a protocol file (one of the two)")
    if file is not None:
        data = await file.read(settings.max_upload_bytes + 1)
        if len(data) > settings.max_upload_bytes:
            raise HTTPException(413, f"{file.filename}: larger than {settings.max_upload_bytes} bytes")
        try:
            parsed = parse_protocol_text(data.decode("utf-8"), file.filename or "upload")
        except (UnicodeDecodeError, ProtocolError) as exc:
            raise HTTPException(422, str(exc)) from None
    else:
        if protocol not in SHIPPED:  # a name, never a server path: nothing is opened, nothing is said of it
            raise HTTPException(
                422, f"protocol: give a shipped protocol's name ({', '.join(SHIPPED)}) or upload a file"
            )
        parsed = load_protocol(protocol)
    name = name or parsed.display_name  # participants read it: never the protocol's own name
    if "\x00" in name:  # PostgreSQL's text cannot hold NUL; SQLite would keep it: refuse on both
        raise HTTPException(422, "name: must not contain a NUL character")

    def create() -> dict[str, Any]:
        try:
            sid = store.create_study(name, parsed.to_document(), study_id=study_id)
        except ValueError as exc:
            raise HTTPException(409, str(exc)) from None
        return _study_row(store, runner, store.get_study(sid))

    return await run_in_threadpool(create)


@router.post("/{study_id}/{action}", response_model=StudyOut)
async def open_or_close(
    _: AdminDep, store: StoreDep, runner: RunnerDep, study_id: str, action: Literal["open", "close"]
) -> dict[str, Any]:
    from app.store import UnknownStudy

    def change() -> dict[str, Any]:
        try:
            store.set_study_open(study_id, action == "open")
            return _study_row(store, runner, store.get_study(study_id))
        except UnknownStudy:
            raise HTTPException(404, f"no study {study_id!r}") from None

    return await run_in_threadpool(change)


def _participant_row(p: Participant, n_steps: int, step_name: str) -> dict[str, Any]:
    progress = Progress.from_json(p.progress) if p.progress else None  # None: their data were deleted
    return {
        "id": p.id,
        "pid": p.external_pid,
        "pilot": p.pilot,
        "group": p.group,
        "entered_at": p.created_at.isoformat(),
        "finished_at": p.finished_at.isoformat() if p.finished_at else None,
        "step": progress.step if progress else 0,
        "n_steps": n_steps,
        "step_name": step_name,
        "trial": progress.trial if progress else None,
        "session_id": progress.session_id if progress else None,
        "last_seen_at": p.last_seen_at.isoformat() if p.last_seen_at else None,
        "excluded": _who_when_why(p.excluded_at, p.excluded_by, p.excluded_reason),
        "deleted": _who_when_why(p.deleted_at, p.deleted_by, p.deleted_reason),
    }


@router.get("/{study_id}/participants", response_model=list[ParticipantOut])
async def participants(
    _: AdminDep, store: StoreDep, runner: RunnerDep, study_id: str
) -> list[dict[str, Any]]:
    from app.store import UnknownStudy

    def rows() -> list[dict[str, Any]]:
        try:
            protocol = runner.protocol(study_id)
            people = store.list_participants(study_id)
        except UnknownStudy:
            raise HTTPException(404, f"no study {study_id!r}") from None
        except ProtocolError as exc:
            raise HTTPException(409, f"the study's stored protocol cannot be read: {exc}") from None
        out = []
        for p in people:
            i = Progress.from_json(p.progress).step if p.progress else 0
            step = protocol.steps[i] if i < len(protocol.steps) else None
            step_name = getattr(step, "name", None) or (step.kind if step else "done")
            out.append(_participant_row(p, len(protocol.steps), step_name))
        return out

    return await run_in_threadpool(rows)


@router.post("/{study_id}/participants/{participant_id}/{action}", response_model=ExclusionOut)
async def exclude_or_delete(
    _: AdminDep,
    store: StoreDep,
    hunts: HuntsDep,
    study_id: str,
    participant_id: str,
    action: Literal["exclude", "delete"],
    body: WhoWhyIn,
) -> dict[str, Any]:
    """`exclude`: out of the analysis (exports leave them out and list them), data kept. `delete`: a
    withdrawal; a running hunt is stopped, then their sessions and the replays of them are deleted."""
    from app.store import UnknownParticipant

    def change() -> dict[str, Any]:
        try:
            p = store.get_participant(participant_id)
        except UnknownParticipant:
            raise HTTPException(404, f"no participant {participant_id!r}") from None
        if p.study_id != study_id:
            raise HTTPException(404, f"participant {participant_id!r} is not in study {study_id!r}")
        try:
            if action == "exclude":
                p = store.exclude_participant(p.id, by=body.by, reason=body.reason)
            else:
                hunts.stop(p.id)  # its sink must not write into a deleted session
                p = store.delete_participant_data(p.id, by=body.by, reason=body.reason)
        except ValueError as exc:
            raise HTTPException(422, str(exc)) from None
        return {
            "id": p.id,
            "excluded": _who_when_why(p.excluded_at, p.excluded_by, p.excluded_reason),
            "deleted": _who_when_why(p.deleted_at, p.deleted_by, p.deleted_reason),
        }

    return await run_in_threadpool(change)


@router.get(
    "/{study_id}/export.zip",
    response_class=ZipResponse,
    responses=download(ZipResponse, "the study's export: CSV per table, Psych-DS, JSON Lines"),
)
async def export_zip(_: AdminDep, store: StoreDep, study_id: str, include_pilot: bool = False) -> ZipResponse:
    """The study's export (app.exports.study); pilot participants only with `?include_pilot=true`."""
    import tempfile
    from pathlib import Path

    from app.exports.study import export_study
    from app.store import UnknownStudy

    def build() -> bytes:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / f"study-{study_id}"
            try:
                export_study(store, study_id, out, include_pilot=include_pilot)
            except UnknownStudy:
                raise HTTPException(404, f"no study {study_id!r}") from None
            files = sorted(p for p in out.rglob("*") if p.is_file())
            return zip_bytes((path, path.relative_to(Path(tmp)).as_posix()) for path in files)

    return ZipResponse(await run_in_threadpool(build), headers=attachment(f"study-{study_id}.zip"))


def ensure_demo_study(store: Store) -> None:
    """A fresh server has the demo study open at /study/demo."""
    from app.store import UnknownStudy

    try:
        store.get_study("demo")
    except UnknownStudy:
        protocol = load_protocol("demo")
        store.create_study(protocol.display_name, protocol.to_document(), study_id="demo")
