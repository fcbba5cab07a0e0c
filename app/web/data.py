"""The experimenter's data endpoints; every one needs the experimenter token (401 without, 403 wrong).

| route | what |
|---|---|
| `GET /api/sessions` | sessions, newest first; filters `kind`, `label` (contains), `since`, `until` |
|  | (ISO 8601), `limit` (≤ 1000), `offset`, `source`: `lab` (the default: not the anonymous /watch |
|  | runs), `anonymous` or `all` |
| `GET /api/sessions/{id}` | one session: its episodes with their metrics |
| `GET /api/sessions/{id}/log.jsonl` | the event log (JSON Lines, as `treasurehunt export` writes it) |
| `GET /api/sessions/{id}/csv.zip` | CSV per table (sessions, episodes, steps, decisions, passive trials) |
| `POST /api/sessions/import` | a JSON Lines log (multipart `file`): 201 with the new session id(s), |
|  | 422 on a bad file, 409 naming the session when the same bytes were imported before (form field |
|  | `allow_duplicate=true` stores them again) |
"""

from __future__ import annotations

import dataclasses
import io
import tempfile
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, File, Form, HTTPException, Query, UploadFile
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, computed_field

from app.exports.tables import export_csv
from app.store import DuplicateImport, SessionDetail, SessionSummary, Store
from app.web.auth import AdminDep
from app.web.deps import SettingsDep, StoreDep
from app.web.downloads import JsonLinesResponse, ZipResponse, attachment, download, zip_bytes
from app.web.errors import ERROR_RESPONSES

router = APIRouter(prefix="/api/sessions", responses=ERROR_RESPONSES)
MAX_OFFSET = 10**12  # far beyond any store; an offset past 2**63 would overflow the databases' integers
MAX_NAME_BYTES = 255  # a file name longer than this cannot be written on the usual file systems


class _Record(BaseModel):
    # a store record as JSON (app.store.records): a field the store adds later passes through
    model_config = ConfigDict(extra="allow")


class SessionOut(_Record):
    id: str
    kind: str  # watch, participant, batch, import, ... (app.store.models)
    source: str  # lab, or anonymous (a /watch run started without the experimenter token)
    label: str
    created_at: str  # ISO 8601
    finished_at: str | None
    meta: dict[str, Any]
    study_id: str | None
    participant_id: str | None
    n_episodes: int
    n_steps: int
    agents: list[str]  # distinct agent names, in episode order
    scenario_ids: list[str]


class MetricsOut(_Record):
    """An episode's metrics (sim.metrics.Metrics), computed from its event log."""

    n_targets: int
    D_m: float
    N_v: int
    correct: int
    features_correct: int
    B_bits: float
    J: int
    eta_P: float | None
    eta_B: float | None
    eta_J: float | None
    eta_v: float | None
    time_s: float
    collisions: int
    contact_s: float
    steps: int
    refused: int
    end_reason: str | None


class EpisodeOut(_Record):
    index: int
    scenario_id: str
    condition: str
    seed: int
    agent_name: str
    steps: int
    end_reason: str | None  # None while it runs, or when its log had no end row
    metrics: MetricsOut

    @computed_field  # type: ignore[prop-decorator]
    @property
    def seed_text(self) -> str:
        """The seed as decimal text: a browser's JSON numbers keep only 53 bits of a 128-bit seed."""
        return str(self.seed)


class SessionDetailOut(_Record):
    summary: SessionOut
    episodes: list[EpisodeOut]


class ImportedOut(BaseModel):
    sessions: list[str]  # the new session ids


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, datetime):
        return obj.isoformat()
    return obj


def _detail_or_404(store: Store, session_id: str) -> SessionDetail:
    try:
        return store.session_detail(session_id)
    except KeyError:
        raise HTTPException(404, f"no session {session_id!r}") from None


@router.get("", response_model=list[SessionOut])
async def list_sessions(
    _: AdminDep,
    store: StoreDep,
    kind: str | None = Query(None, max_length=32),
    label: str | None = Query(None, max_length=200, pattern=r"^[^\x00]*$"),  # PostgreSQL text has no NUL
    since: datetime | None = None,
    until: datetime | None = None,
    limit: int = Query(100, ge=1, le=1000),
    offset: int = Query(0, ge=0, le=MAX_OFFSET),
    source: Literal["lab", "anonymous", "all"] = "lab",
) -> list[dict[str, Any]]:
    def rows_or_422() -> list[SessionSummary]:
        try:
            return store.list_sessions(
                source=None if source == "all" else source,
                kind=kind,
                label_contains=label,
                since=since,
                until=until,
                limit=limit,
                offset=offset,
            )
        except ValueError as exc:  # the store names what was wrong (an unknown kind, ...)
            raise HTTPException(422, str(exc)) from None

    rows = await run_in_threadpool(rows_or_422)
    out = _plain(rows)
    for row in out:  # an uploaded scenario travels with its session; the list needs only its name
        (row.get("meta") or {}).pop("scenario_json", None)
    return out


@router.get("/{session_id}", response_model=SessionDetailOut)
async def session_detail(_: AdminDep, store: StoreDep, session_id: str) -> dict[str, Any]:
    return _plain(await run_in_threadpool(_detail_or_404, store, session_id))


@router.get(
    "/{session_id}/log.jsonl",
    response_class=JsonLinesResponse,
    responses=download(JsonLinesResponse, "the session's event log, as `treasurehunt export` writes it"),
)
async def session_log(_: AdminDep, store: StoreDep, session_id: str) -> JsonLinesResponse:
    await run_in_threadpool(_detail_or_404, store, session_id)
    out = io.StringIO()
    await run_in_threadpool(store.export_jsonl, session_id, out)
    return JsonLinesResponse(out.getvalue(), headers=attachment(f"session-{session_id}.jsonl"))


@router.get(
    "/{session_id}/csv.zip",
    response_class=ZipResponse,
    responses=download(ZipResponse, "CSV per table: sessions, episodes, steps, decisions, passive trials"),
)
async def session_csv(_: AdminDep, store: StoreDep, session_id: str) -> ZipResponse:
    await run_in_threadpool(_detail_or_404, store, session_id)

    def build() -> bytes:
        with tempfile.TemporaryDirectory() as tmp:
            paths = export_csv(store, Path(tmp), [session_id])
            return zip_bytes((Path(path), Path(path).name) for path in paths)

    return ZipResponse(await run_in_threadpool(build), headers=attachment(f"session-{session_id}-csv.zip"))


@router.post("/import", status_code=201, response_model=ImportedOut)
async def import_log(
    _: AdminDep,
    settings: SettingsDep,
    store: StoreDep,
    file: Annotated[UploadFile, File()],
    allow_duplicate: Annotated[bool, Form()] = False,
) -> dict[str, list[str]]:
    data = await file.read(settings.max_import_bytes + 1)
    if len(data) > settings.max_import_bytes:
        raise HTTPException(413, f"{file.filename}: larger than {settings.max_import_bytes} bytes")
    name = Path(file.filename or "upload.jsonl").name
    if name in ("", ".", "..") or "\x00" in name:
        raise HTTPException(422, f"file name {file.filename!r:.80}: not a file's name")
    if len(name.encode("utf-8")) > MAX_NAME_BYTES:
        raise HTTPException(422, f"file name of {len(name.encode('utf-8'))} bytes; at most {MAX_NAME_BYTES}")

    def load() -> list[str]:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / name
            path.write_bytes(data)
            try:
                return store.import_jsonl(path, allow_duplicate=allow_duplicate)
            except DuplicateImport as exc:  # refused: send allow_duplicate=true to store it again
                raise HTTPException(409, str(exc)) from None  # the message names the session
            except ValueError as exc:
                # the loader names the file by our temporary path: name it as the user did
                raise HTTPException(422, str(exc).replace(str(path), name)) from None

    return {"sessions": await run_in_threadpool(load)}
