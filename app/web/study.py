"""The participant's routes, and the experimenter's study management.

Participant (the session cookie `treasurehunt_p_<study>`, HttpOnly, SameSite=Strict, set at entry; only
its SHA-256 is stored; it reaches that participant's session only: 401 without it, 403 for another study):

| route | what |
|---|---|
| `GET /study/{id}` | the study page (`?pid=` as recruitment services pass it) |
| `GET /api/study/{id}` | name, open or closed, the consent text; `entered` if this browser holds a session |
| `POST /api/study/{id}/enter` | `{pid, consent: true, recruitment, pilot}`: enrol (nothing is stored |
|   | before), set the cookie; `pilot` (the experimenter's preview) needs the token |
| `POST /api/study/{id}/resume` | the page (re)loaded: interrupted trials are kept and repeated/skipped |
| `GET /api/study/{id}/view` | what to show now (runner.view) |
| `POST /api/study/{id}/passive/next`, `.../passive/answer` | the current passive trial; its answer |
| `POST /api/study/{id}/advance` | `{step, trial}`: done with instructions or an active-training item |
| `POST /api/study/{id}/device` | `{step, renderer, width_px, height_px, fps, key, ...}`: the device check |
| `POST /api/study/{id}/attention`, `.../debrief` | `{step, option}`; `{step, comment}` |
| `POST /api/study/{id}/fullscreen` | `{state: enter|exit|refused}`: stored with the server's time |
| `POST /api/study/{id}/active/start` | start (or rejoin) the current hunt |
| `WS /ws/study/{id}` | keys and test decisions in, the HUD out |
| `WS /ws/study/{id}/viser` | the first-person view (the viser relay, bound to this participant) |

Experimenter (the token): `GET/POST /api/studies`, `POST /api/studies/{id}/open|close`,
`GET /api/studies/{id}/participants` (each one's progress, exclusion, deletion),
`GET /api/studies/{id}/export.zip` (CSV per table, a Psych-DS dataset, JSON Lines per active episode and
per passive session: app.exports.study; pilot participants only with `?include_pilot=true`),
`POST /api/studies/{id}/participants/{participant}/exclude` and `.../delete` (`{by, reason}`: excluded
from analysis, data kept; or a withdrawal: their data deleted, the record kept).

Refusals a participant sees: 409 for a recruitment id that has taken part (`runner.Refused`, a sentence the
page shows), 425 (`Retry-After`) for an active-training item passed before its time, naming the wait.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from typing import Annotated, Any, Literal

import anyio
from fastapi import APIRouter, File, Form, HTTPException, Request, Response, UploadFile, WebSocket
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError
from starlette.requests import HTTPConnection
from starlette.websockets import WebSocketDisconnect

from app.live.hunts import HuntsUnavailable
from app.study.protocol import SHIPPED, ProtocolError, load_protocol, parse_protocol_text
from app.study.runner import NotCurrent, Refused, StudyClosed, TooEarly
from app.web.auth import AdminDep, is_admin, origin_allowed
from app.web.settings import SettingsDep

router = APIRouter()
COOKIE_PREFIX = "treasurehunt_p_"
MAX_WS_MESSAGE_BYTES = 1000
KEYS_MIN_INTERVAL_S = 0.02  # a hunt socket passes at most 50 key states a second (the page sends ~10)


def cookie_name(study_id: str) -> str:
    return COOKIE_PREFIX + study_id


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid")


class EnterIn(_In):
    pid: str | None = Field(default=None, max_length=200, pattern=r"^[^\x00-\x1f\x7f]*$")  # no control chars
    consent: bool
    pilot: bool = False  # the experimenter's preview: needs the experimenter token
    recruitment: dict[Literal["PROLIFIC_PID", "STUDY_ID", "SESSION_ID"], str] | None = Field(
        default=None, max_length=3
    )


class DeviceIn(_In):
    step: int = Field(ge=0)
    renderer: str | None = Field(default=None, max_length=300)
    vendor: str | None = Field(default=None, max_length=300)
    width_px: int = Field(ge=0, le=100_000)
    height_px: int = Field(ge=0, le=100_000)
    fps: float = Field(ge=0, le=1000)
    key: str | None = Field(default=None, max_length=32)
    touch: bool = False


class AttentionIn(_In):
    step: int = Field(ge=0)
    option: int = Field(ge=0, le=100)


class DebriefIn(_In):
    step: int = Field(ge=0)
    comment: str | None = Field(default=None, max_length=4000)


class FullscreenIn(_In):
    state: Literal["enter", "exit", "refused"]


class AnswerIn(_In):
    id: str = Field(min_length=1, max_length=128)
    response: Literal["left", "right"] | None = None
    rt_ms: float | None = Field(default=None, ge=0, le=600_000)
    timed_out: bool


class WhoWhyIn(_In):
    by: str = Field(min_length=1, max_length=200)  # the person acting: the experimenter token is shared
    reason: str = Field(min_length=1, max_length=500)


class AdvanceIn(_In):
    step: int = Field(ge=0)
    trial: int | None = Field(default=None, ge=0)


class Keys(_In):
    type: Literal["keys"]
    forward: Literal[-1, 0, 1]
    turn: Literal[-1, 0, 1]


class Reveal(_In):
    type: Literal["reveal"]
    target: str = Field(max_length=8)


class ClassifyIn(_In):
    type: Literal["classify"]
    target: str = Field(max_length=8)
    label: str = Field(max_length=64)


HUNT_MESSAGE = TypeAdapter(Annotated[Keys | Reveal | ClassifyIn, Field(discriminator="type")])


# -- who is this --------------------------------------------------------------------------------------


def _participant(conn: HTTPConnection, study_id: str) -> Any:
    """The participant whose cookie this request carries, for this study; 401 without one, 403 when it is
    another study's (a cookie of study A never opens study B)."""
    token = conn.cookies.get(cookie_name(study_id))
    if not token:
        raise HTTPException(401, "no participant session: enter the study first")
    participant = conn.app.state.study_runner.participant_for_token(token)
    if participant is None:
        raise HTTPException(401, "this participant session is not known (it may have been removed)")
    if participant.study_id != study_id:
        raise HTTPException(403, "this session belongs to another study")
    return participant


def _call(fn, *args) -> Any:
    try:
        return fn(*args)
    except NotCurrent as exc:
        raise HTTPException(409, str(exc)) from None
    except StudyClosed as exc:
        raise HTTPException(403, str(exc)) from None
    except Refused as exc:
        raise HTTPException(409, str(exc)) from None
    except TooEarly as exc:
        retry_s = str(max(1, -(-exc.wait_ms // 1000)))
        headers = {"Retry-After": retry_s, "Retry-After-Ms": str(exc.wait_ms)}
        raise HTTPException(425, str(exc), headers=headers) from None
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None


# -- participant pages and API --------------------------------------------------------------------------


@router.get("/study/{study_id}", include_in_schema=False)
def study_page(settings: SettingsDep) -> HTMLResponse:
    return HTMLResponse((settings.static_dir / "study.html").read_text(encoding="utf-8"))


@router.get("/api/study/{study_id}")
async def study_info(request: Request, study_id: str) -> dict[str, Any]:
    from app.store import UnknownStudy

    runner = request.app.state.study_runner
    try:
        study = await run_in_threadpool(request.app.state.store.get_study, study_id)
        protocol = await run_in_threadpool(runner.protocol, study_id)
    except UnknownStudy:
        raise HTTPException(404, f"there is no study {study_id!r}") from None
    entered = False
    token = request.cookies.get(cookie_name(study_id))
    if token:
        p = await run_in_threadpool(runner.participant_for_token, token)
        entered = p is not None and p.study_id == study_id
    consent = protocol.steps[0]
    return {
        "name": protocol.name,
        "open": study.is_open,
        "entered": entered,
        "experimenter": is_admin(request),  # may preview it in pilot mode (?pilot=1)
        "consent": {"title": consent.title, "text": consent.text},
    }


@router.post("/api/study/{study_id}/enter")
async def enter(request: Request, response: Response, study_id: str, body: EnterIn) -> dict[str, Any]:
    runner = request.app.state.study_runner
    if body.pilot and not is_admin(request):
        raise HTTPException(403, "pilot mode is the experimenter's: log in at /admin first")
    participant, token = await run_in_threadpool(
        _call,
        lambda: runner.enter(
            study_id, body.pid, body.consent, pilot=body.pilot, recruitment=body.recruitment
        ),
    )
    response.set_cookie(
        cookie_name(study_id),
        token,
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
        max_age=60 * 60 * 24 * 30,
    )
    # a recruitment id entering again resumes: what a reload interrupts, its other browser interrupted
    await run_in_threadpool(lambda: runner.resume(participant, stop_active=request.app.state.hunts.stop))
    return await run_in_threadpool(runner.view, participant)


@router.post("/api/study/{study_id}/resume")
async def resume(request: Request, study_id: str) -> dict[str, Any]:
    participant = await run_in_threadpool(_participant, request, study_id)
    runner, hunts = request.app.state.study_runner, request.app.state.hunts
    await run_in_threadpool(lambda: runner.resume(participant, stop_active=hunts.stop))
    return await run_in_threadpool(runner.view, participant)


@router.get("/api/study/{study_id}/view")
async def view(request: Request, study_id: str) -> dict[str, Any]:
    participant = await run_in_threadpool(_participant, request, study_id)
    return await run_in_threadpool(request.app.state.study_runner.view, participant)


@router.post("/api/study/{study_id}/passive/next")
async def passive_next(request: Request, study_id: str) -> dict[str, Any]:
    participant = await run_in_threadpool(_participant, request, study_id)
    return await run_in_threadpool(_call, request.app.state.study_runner.next_passive, participant)


@router.post("/api/study/{study_id}/passive/answer")
async def passive_answer(request: Request, study_id: str, body: AnswerIn) -> dict[str, Any]:
    participant = await run_in_threadpool(_participant, request, study_id)
    runner = request.app.state.study_runner
    return await run_in_threadpool(_call, runner.answer_passive, participant, body.model_dump())


@router.post("/api/study/{study_id}/advance")
async def advance(request: Request, study_id: str, body: AdvanceIn) -> dict[str, Any]:
    participant = await run_in_threadpool(_participant, request, study_id)
    runner = request.app.state.study_runner
    await run_in_threadpool(_call, runner.advance, participant, body.step, body.trial)
    return await run_in_threadpool(runner.view, participant)


@router.post("/api/study/{study_id}/device")
async def device(request: Request, study_id: str, body: DeviceIn) -> dict[str, Any]:
    participant = await run_in_threadpool(_participant, request, study_id)
    runner = request.app.state.study_runner
    report = body.model_dump(exclude={"step"})
    result = await run_in_threadpool(_call, runner.device, participant, body.step, report)
    return result | {"view": await run_in_threadpool(runner.view, participant)}


@router.post("/api/study/{study_id}/attention")
async def attention(request: Request, study_id: str, body: AttentionIn) -> dict[str, Any]:
    participant = await run_in_threadpool(_participant, request, study_id)
    runner = request.app.state.study_runner
    await run_in_threadpool(_call, runner.attention, participant, body.step, body.option)
    return await run_in_threadpool(runner.view, participant)


@router.post("/api/study/{study_id}/debrief")
async def debrief(request: Request, study_id: str, body: DebriefIn) -> dict[str, Any]:
    participant = await run_in_threadpool(_participant, request, study_id)
    runner = request.app.state.study_runner
    await run_in_threadpool(_call, runner.debrief, participant, body.step, body.comment)
    return await run_in_threadpool(runner.view, participant)


@router.post("/api/study/{study_id}/fullscreen", status_code=204)
async def fullscreen(request: Request, study_id: str, body: FullscreenIn) -> Response:
    """A fullscreen change the page saw; stored with the server's time (and the hunt's, if one runs)."""
    participant = await run_in_threadpool(_participant, request, study_id)
    hunt_t_s = await run_in_threadpool(request.app.state.hunts.t_s, participant.id)
    await run_in_threadpool(request.app.state.study_runner.fullscreen, participant, body.state, hunt_t_s)
    return Response(status_code=204)


@router.post("/api/study/{study_id}/active/start")
async def active_start(request: Request, study_id: str) -> dict[str, Any]:
    participant = await run_in_threadpool(_participant, request, study_id)
    runner, hunts = request.app.state.study_runner, request.app.state.hunts
    spec = await run_in_threadpool(_call, runner.active_trial, participant)
    try:
        hud = await run_in_threadpool(hunts.start, spec)
    except HuntsUnavailable as exc:
        raise HTTPException(503, str(exc), headers={"Retry-After": "5"}) from None
    return {"viser_path": f"/ws/study/{study_id}/viser", "hud": hud}


@router.websocket("/ws/study/{study_id}")
async def hunt_socket(websocket: WebSocket, study_id: str) -> None:
    settings = websocket.app.state.settings
    if not origin_allowed(websocket, settings.allowed_origins):
        await websocket.close(code=4403, reason="cross-origin websocket refused")
        return
    try:
        participant = await run_in_threadpool(_participant, websocket, study_id)
    except HTTPException as exc:
        await websocket.accept()
        await websocket.close(code=4000 + exc.status_code, reason=exc.detail[:120])
        return
    hunts = websocket.app.state.hunts
    first = hunts.hud(participant.id)
    if first is None:
        await websocket.accept()
        await websocket.close(code=4409, reason="no hunt is running: start it first")
        return
    await websocket.accept()
    loop = asyncio.get_running_loop()
    huds: asyncio.Queue[dict[str, Any]] = asyncio.Queue(maxsize=64)

    def listener(hud: dict[str, Any]) -> None:  # a hub's or a worker reader's thread: hand over
        def put() -> None:
            if huds.full():
                huds.get_nowait()  # keep the latest: a HUD replaces the one before
            huds.put_nowait(hud)

        loop.call_soon_threadsafe(put)

    keys = KeysThrottle(lambda forward, turn: hunts.keys(participant.id, forward, turn), loop)
    unsubscribe = hunts.subscribe(participant.id, listener)
    latest = hunts.hud(participant.id)  # a HUD between the first look and subscribing is not lost
    first = latest if latest is not None else first

    async def push() -> None:
        await websocket.send_json(first)
        while True:
            hud = await huds.get()
            await websocket.send_json(hud)
            if hud.get("ended"):
                return

    async def receive() -> None:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            raw = message.get("text") or (message.get("bytes") or b"").decode("utf-8", "replace")
            if len(raw) > MAX_WS_MESSAGE_BYTES:
                await websocket.send_json({"type": "error", "detail": "message too long"})
                continue
            try:
                command = HUNT_MESSAGE.validate_json(raw)
            except ValidationError as exc:
                errors = [f"{'.'.join(map(str, e['loc'])) or 'message'}: {e['msg']}" for e in exc.errors()]
                await websocket.send_json({"type": "error", "detail": "; ".join(errors)[:300]})
                continue
            # keys go down the worker's pipe (no reply awaited): a step must not stall this loop
            try:
                if isinstance(command, Keys):
                    keys(command.forward, command.turn)
                elif isinstance(command, Reveal):
                    await run_in_threadpool(hunts.reveal, participant.id, command.target)
                else:
                    await run_in_threadpool(hunts.classify, participant.id, command.target, command.label)
            except HuntsUnavailable as exc:
                await websocket.send_json({"type": "error", "detail": str(exc)[:300]})
            except ValueError as exc:
                await websocket.send_json({"type": "error", "detail": str(exc)[:300]})

    async def until_done(part) -> None:
        try:
            await part()
        except (WebSocketDisconnect, RuntimeError):
            pass
        finally:
            group.cancel_scope.cancel()

    try:
        async with anyio.create_task_group() as group:
            group.start_soon(until_done, push)
            group.start_soon(until_done, receive)
    finally:
        unsubscribe()
        keys.cancel()
        hunts.keys(participant.id, 0, 0)  # a dropped connection must not leave the avatar walking
        with contextlib.suppress(Exception):  # already closed by the browser
            await websocket.close(code=1000)


class KeysThrottle:
    """A hunt socket's keys on their way to the hunt (whose worker other participants share): at most one
    state each `KEYS_MIN_INTERVAL_S`, and the latest one when that time is up, so that a flood of keys
    messages reaches the worker as 50 a second and the last state sent is never lost."""

    def __init__(self, send: Any, loop: asyncio.AbstractEventLoop) -> None:
        self._send, self._loop = send, loop
        self._latest: tuple[int, int] | None = None
        self._sent_at = -math.inf
        self._timer: asyncio.TimerHandle | None = None

    def __call__(self, forward: int, turn: int) -> None:
        self._latest = (forward, turn)
        if self._timer is not None:
            return  # the pending send takes this state
        wait_s = self._sent_at + KEYS_MIN_INTERVAL_S - self._loop.time()
        if wait_s <= 0:
            self._flush()
        else:
            self._timer = self._loop.call_later(wait_s, self._flush)

    def _flush(self) -> None:
        self._timer = None
        self._sent_at = self._loop.time()
        if self._latest is not None:
            self._send(*self._latest)

    def cancel(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None


async def resolve_participant_view(study_id: str, websocket: WebSocket) -> tuple[int, dict[str, str]] | None:
    """For the viser relay: the port of the process holding the participant's hunt (a worker's viser
    server) and a one-time binding nonce for this participant."""
    from app.live.participants import BIND_HEADER

    try:
        participant = await run_in_threadpool(_participant, websocket, study_id)
    except HTTPException:
        return None
    try:
        port, nonce = await run_in_threadpool(websocket.app.state.hunts.view_target, participant.id)
    except HuntsUnavailable:
        return None
    return port, {BIND_HEADER: nonce}


# -- the experimenter's study management ---------------------------------------------------------------


def _study_row(store: Any, runner: Any, study: Any) -> dict[str, Any]:
    participants = [p for p in store.list_participants(study.id) if not p.deleted]
    protocol = runner.protocol(study.id)
    return {
        "id": study.id,
        "name": study.name,
        "protocol": protocol.id,
        "open": study.is_open,
        "created_at": study.created_at.isoformat(),
        "participants": len(participants),
        "finished": sum(1 for p in participants if p.finished_at is not None),
        "excluded": sum(1 for p in participants if p.excluded),
        "url": f"/study/{study.id}",
    }


@router.get("/api/studies")
async def list_studies(request: Request, _: AdminDep) -> list[dict[str, Any]]:
    store, runner = request.app.state.store, request.app.state.study_runner

    def rows() -> list[dict[str, Any]]:
        return [_study_row(store, runner, s) for s in store.list_studies()]

    return await run_in_threadpool(rows)


@router.post("/api/studies", status_code=201)
async def create_study(
    request: Request,
    _: AdminDep,
    settings: SettingsDep,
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
    name = name or parsed.name
    if "\x00" in name:  # PostgreSQL's text cannot hold NUL; SQLite would keep it: refuse on both
        raise HTTPException(422, "name: must not contain a NUL character")
    store, runner = request.app.state.store, request.app.state.study_runner

    def create() -> dict[str, Any]:
        try:
            sid = store.create_study(name, parsed.to_document(), study_id=study_id)
        except ValueError as exc:
            raise HTTPException(409, str(exc)) from None
        return _study_row(store, runner, store.get_study(sid))

    return await run_in_threadpool(create)


@router.post("/api/studies/{study_id}/{action}")
async def open_or_close(request: Request, _: AdminDep, study_id: str, action: Literal["open", "close"]):
    from app.store import UnknownStudy

    store, runner = request.app.state.store, request.app.state.study_runner

    def change() -> dict[str, Any]:
        try:
            store.set_study_open(study_id, action == "open")
            return _study_row(store, runner, store.get_study(study_id))
        except UnknownStudy:
            raise HTTPException(404, f"no study {study_id!r}") from None

    return await run_in_threadpool(change)


@router.get("/api/studies/{study_id}/participants")
async def participants(request: Request, _: AdminDep, study_id: str) -> list[dict[str, Any]]:
    from app.store import UnknownStudy

    store, runner = request.app.state.store, request.app.state.study_runner

    def rows() -> list[dict[str, Any]]:
        try:
            protocol = runner.protocol(study_id)
            people = store.list_participants(study_id)
        except UnknownStudy:
            raise HTTPException(404, f"no study {study_id!r}") from None
        out = []
        for p in people:
            progress = p.progress or {}
            i = progress.get("step", 0)
            step = protocol.steps[i] if i < len(protocol.steps) else None
            out.append(
                {
                    "id": p.id,
                    "pid": p.external_pid,
                    "pilot": p.pilot,
                    "group": p.group,
                    "entered_at": p.created_at.isoformat(),
                    "finished_at": p.finished_at.isoformat() if p.finished_at else None,
                    "step": i,
                    "n_steps": len(protocol.steps),
                    "step_name": getattr(step, "name", None) or (step.kind if step else "done"),
                    "trial": progress.get("trial"),
                    "session_id": progress.get("session_id"),
                    "last_seen_at": p.last_seen_at.isoformat() if p.last_seen_at else None,
                    "excluded": _who_when_why(p.excluded_at, p.excluded_by, p.excluded_reason),
                    "deleted": _who_when_why(p.deleted_at, p.deleted_by, p.deleted_reason),
                }
            )
        return out

    return await run_in_threadpool(rows)


def _who_when_why(at: Any, by: str | None, reason: str | None) -> dict[str, Any] | None:
    return None if at is None else {"at": at.isoformat(), "by": by, "reason": reason}


@router.post("/api/studies/{study_id}/participants/{participant_id}/{action}")
async def exclude_or_delete(
    request: Request,
    _: AdminDep,
    study_id: str,
    participant_id: str,
    action: Literal["exclude", "delete"],
    body: WhoWhyIn,
) -> dict[str, Any]:
    """`exclude`: out of the analysis (exports leave them out and list them), data kept. `delete`: a
    withdrawal; a running hunt is stopped, then their sessions and the replays of them are deleted."""
    from app.store import UnknownParticipant

    store, hunts = request.app.state.store, request.app.state.hunts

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


@router.get("/api/studies/{study_id}/export.zip")
async def export_zip(request: Request, _: AdminDep, study_id: str, include_pilot: bool = False) -> Response:
    """The study's export (app.exports.study); pilot participants only with `?include_pilot=true`."""
    import io
    import tempfile
    import zipfile
    from pathlib import Path

    from app.exports.study import export_study
    from app.store import UnknownStudy

    store = request.app.state.store

    def build() -> bytes:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / f"study-{study_id}"
            try:
                export_study(store, study_id, out, include_pilot=include_pilot)
            except UnknownStudy:
                raise HTTPException(404, f"no study {study_id!r}") from None
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
                for path in sorted(out.rglob("*")):
                    if path.is_file():
                        zf.write(path, path.relative_to(Path(tmp)).as_posix())
            return buf.getvalue()

    return Response(
        await run_in_threadpool(build),
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="study-{study_id}.zip"'},
    )


def ensure_demo_study(store: Any) -> None:
    """A fresh server has the demo study open at /study/demo."""
    from app.store import UnknownStudy

    try:
        store.get_study("demo")
    except UnknownStudy:
        protocol = load_protocol("demo")
        store.create_study(protocol.name, protocol.to_document(), study_id="demo")
