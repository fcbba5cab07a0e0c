"""The participant's routes (the experimenter's study management: app.web.studies).

A participant is known by their session cookie `treasurehunt_p_<study>` (HttpOnly, SameSite=Strict, set at
entry; only its SHA-256 is stored); it reaches that participant's session only: 401 without it, 403 for
another study's (app.web.deps, `ParticipantDep`).

| route | what |
|---|---|
| `GET /study/{id}` | the study page (`?pid=` as recruitment services pass it), with the kinds' page modules |
| `GET /api/study/{id}` | name, open or closed, the consent text; `entered` if this browser holds a session |
| `POST /api/study/{id}/enter` | `{pid, consent: true, recruitment, pilot}`: enrol (nothing is stored |
|   | before), set the cookie; `pilot` (the experimenter's preview) needs the token |
| `POST /api/study/{id}/resume` | `{previous, takeover}`: the page (re)loaded: it becomes the live page |
|   | (below) or is refused; interrupted trials are kept and repeated/skipped |
| `GET /api/study/{id}/page` | `{live}`: whether the page asking is the live one |
| `POST /api/study/{id}/page/release` | `{page}`: the page closes (a keepalive fetch at `pagehide`) |
| `GET /api/study/{id}/view` | what to show now (runner.view): the current step kind's view |
| `POST /api/study/{id}/advance` | `{step, trial}`: done with a step (instructions) or an item (training) |
| `POST /api/study/{id}/<action>` | what the page sends at a step: one route per action of a step kind |
|   | (`registry.ACTIONS`: `passive/next`, `passive/answer`, `device`, `attention`, `debrief`), its request |
|   | and response models the kind's (app/study/steps/<kind>.py) |
| `POST /api/study/{id}/fullscreen` | `{state: enter|exit|refused}`: stored with the server's time |
| `POST /api/study/{id}/active/start` | start (or rejoin) the current hunt |
| `WS /ws/study/{id}` | keys, test decisions, `view_ready` (the view drew: the clock starts) in; HUD out |
| `WS /ws/study/{id}/viser` | the first-person view (the viser relay, bound to this participant) |

One live page per participant (app.study.runner, Pages): the page sends its id (`X-Study-Page`; the
websockets `?page=`) with every request, and every route below `/resume` answers only the live page: 409
with `X-Study-Page: elsewhere` otherwise, and the page offers to continue there. An entry from another
browser by the recruitment id takes over (the old browser's session ends with it); one from this browser
while another of its tabs runs is refused like a second tab.

An entry by someone already enrolled — this browser holds their cookie (whatever pid it brings), or their
recruitment id (`PROLIFIC_PID`, else `pid`; normalised) is the study's — resumes them or is refused, never
enrols a second time, and is stored as their `reentry` event (app.study.runner: Participation).

Refusals a participant sees (app.web.errors): 409 for a recruitment id that has taken part (`Refused`, a
sentence the page shows) or a step that is not the current one, 425 (`Retry-After`) for an
active-training item passed before its time, naming the wait, 503 while no hunt worker can take a hunt.
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import math
from collections.abc import Awaitable, Callable
from typing import Annotated, Any, Literal
from urllib.parse import quote

import anyio
from fastapi import APIRouter, HTTPException, Request, Response, WebSocket
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, JSONResponse
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, create_model
from starlette.websockets import WebSocketDisconnect

from app.live.hunts import HuntsUnavailable
from app.study.errors import OpenElsewhere
from app.study.steps.base import Action, AdvanceIn, In
from app.study.steps.consent import ConsentStep
from app.study.steps.registry import ACTIONS, PAGE_MODULES, View
from app.web.auth import is_admin
from app.web.deps import (
    HuntsDep,
    LiveParticipantDep,
    ParticipantDep,
    RunnerDep,
    SettingsDep,
    StoreDep,
    cookie_name,
    get_hunts,
    get_runner,
    live_participant_of,
    page_of,
)
from app.web.errors import ERROR_RESPONSES, refusal
from app.web.origin import refuse_cross_origin

router = APIRouter(responses=ERROR_RESPONSES)
MAX_WS_MESSAGE_BYTES = 1000
KEYS_MIN_INTERVAL_S = 0.02  # a hunt socket passes at most 50 key states a second (the page sends ~10)
# A passive answer waits in the browser's queue until stored, and the next page of the browser to load (a
# reload, another tab) delivers it: it is taken from any page, and counts only for the trial issued to the
# live page if that trial is still current (a takeover interrupts it first: app.study.steps.passive)
ANY_PAGE_ACTIONS = frozenset({"passive/answer"})
STEP_MODULES_MARK = "<!--STEP MODULES-->"  # in static/study.html: the step kinds' page modules go here


class EnterIn(In):
    pid: str | None = Field(default=None, max_length=200, pattern=r"^[^\x00-\x1f\x7f]*$")  # no control chars
    consent: bool
    pilot: bool = False  # the experimenter's preview: needs the experimenter token
    recruitment: dict[Literal["PROLIFIC_PID", "STUDY_ID", "SESSION_ID"], str] | None = Field(
        default=None, max_length=3
    )


class ResumeIn(In):
    previous: str | None = Field(default=None, max_length=40)  # the page this tab showed before: a reload
    takeover: bool = False  # the person chose to continue here, where another page held the study


class ReleaseIn(In):
    page: str = Field(max_length=40)


class PageOut(BaseModel):
    live: bool  # the page asking is the one the server serves


class FullscreenIn(In):
    state: Literal["enter", "exit", "refused"]


class ConsentOut(BaseModel):
    title: str
    text: str


class StudyInfoOut(BaseModel):
    name: str
    open: bool
    entered: bool  # this browser holds a session of the study
    experimenter: bool  # may preview it in pilot mode (?pilot=1)
    consent: ConsentOut


class HudTargetFeature(BaseModel):
    name: str
    value: str | None  # None: not revealed yet


class HudTarget(BaseModel):
    label: str
    features: list[HudTargetFeature]
    classified: str | None
    bearing_deg: int  # its direction from the view's centre, positive to the left (5° steps)


class Hud(BaseModel):
    """The hunt's head-up display (app.live.participants, `Hunt.hud`): only what the participant may know."""

    model_config = ConfigDict(extra="allow")
    type: Literal["hud"]
    started: bool
    view_attached: bool  # the hunt's scene was sent to the page's view: its next drawn frame shows it
    time_left_s: float
    budget_left: int | None
    spent: int
    classified: int
    target: HudTarget | None
    heading_deg: int
    contact: bool
    message: str | None
    ended: str | None


class HuntStartOut(BaseModel):
    viser_path: str  # the first-person view's websocket (the viser relay)
    hud: Hud


class Keys(In):
    type: Literal["keys"]
    forward: Literal[-1, 0, 1]
    turn: Literal[-1, 0, 1]


class Reveal(In):
    type: Literal["reveal"]
    target: str = Field(max_length=8)


class ClassifyIn(In):
    type: Literal["classify"]
    target: str = Field(max_length=8)
    label: str = Field(max_length=64)


class ViewReady(In):
    """The page's view drew its first frame: the hunt's clock starts (app.live.participants, The clock)."""

    type: Literal["view_ready"]


HUNT_MESSAGE = TypeAdapter(Annotated[Keys | Reveal | ClassifyIn | ViewReady, Field(discriminator="type")])


# -- participant pages and API --------------------------------------------------------------------------


@router.get("/study/{study_id}", include_in_schema=False)
def study_page(settings: SettingsDep) -> HTMLResponse:
    html = (settings.static_dir / "study.html").read_text(encoding="utf-8")
    scripts = "\n".join(f'<script src="/static/js/steps/{name}.js"></script>' for name in PAGE_MODULES)
    return HTMLResponse(html.replace(STEP_MODULES_MARK, scripts))


@router.get("/api/study/{study_id}", response_model=StudyInfoOut)
async def study_info(request: Request, store: StoreDep, runner: RunnerDep, study_id: str) -> dict[str, Any]:
    from app.store import UnknownStudy

    try:
        study = await run_in_threadpool(store.get_study, study_id)
        protocol = await run_in_threadpool(runner.protocol, study_id)
    except UnknownStudy:
        raise HTTPException(404, f"there is no study {study_id!r}") from None
    entered = False
    token = request.cookies.get(cookie_name(study_id))
    if token:
        p = await run_in_threadpool(runner.participant_for_token, token)
        entered = p is not None and p.study_id == study_id
    consent = protocol.steps[0]
    assert isinstance(consent, ConsentStep)  # the protocol's first step, always
    return {
        "name": study.name,  # the study's display name: never the protocol's, which may state the hypothesis
        "open": study.is_open,
        "entered": entered,
        "experimenter": is_admin(request),  # may preview it in pilot mode (?pilot=1)
        "consent": {"title": consent.title, "text": consent.text},
    }


@router.post("/api/study/{study_id}/enter", response_model=View)
async def enter(
    request: Request, response: Response, runner: RunnerDep, hunts: HuntsDep, study_id: str, body: EnterIn
) -> Any:
    if body.pilot and not is_admin(request):
        raise HTTPException(403, "pilot mode is the experimenter's: log in at /admin first")
    held = request.cookies.get(cookie_name(study_id))  # this browser's session: it resumes, whatever pid
    held_by = await run_in_threadpool(runner.participant_for_token, held)
    participant, token = await run_in_threadpool(
        lambda: runner.enter(
            study_id, body.pid, body.consent, pilot=body.pilot, recruitment=body.recruitment, token=held
        )
    )
    # another browser's entry (by the recruitment id) takes over: that browser's session has just ended;
    # this browser's, while another of its tabs runs the study, is a second tab
    takeover = held_by is None or held_by.id != participant.id
    try:
        await run_in_threadpool(lambda: runner.claim_page(participant, page_of(request), takeover=takeover))
    except OpenElsewhere as exc:
        response = await refusal(request, exc)  # the cookie below still goes: it is this browser's
    else:
        # someone enrolled entering again resumes: what a reload interrupts, their other browser interrupted
        await run_in_threadpool(lambda: runner.resume(participant, stop_active=hunts.stop))
        response = JSONResponse(await run_in_threadpool(runner.view, participant))
    response.set_cookie(
        cookie_name(study_id),
        token,
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
        max_age=60 * 60 * 24 * 30,
    )
    return response


@router.post("/api/study/{study_id}/resume", response_model=View)
async def resume(
    request: Request,
    participant: ParticipantDep,
    runner: RunnerDep,
    hunts: HuntsDep,
    body: ResumeIn | None = None,
) -> dict[str, Any]:
    body = body or ResumeIn()
    page = page_of(request)
    await run_in_threadpool(
        lambda: runner.claim_page(participant, page, previous=body.previous, takeover=body.takeover)
    )
    await run_in_threadpool(lambda: runner.resume(participant, stop_active=hunts.stop))
    return await run_in_threadpool(runner.view, participant)


@router.get("/api/study/{study_id}/page", response_model=PageOut)
async def page_state(request: Request, participant: ParticipantDep) -> dict[str, Any]:
    return {"live": (page_of(request) or None) == participant.live_page}


@router.post("/api/study/{study_id}/page/release", status_code=204, response_class=Response)
async def page_release(participant: ParticipantDep, runner: RunnerDep, body: ReleaseIn) -> Response:
    await run_in_threadpool(runner.release_page, participant, body.page)
    return Response(status_code=204)


@router.get("/api/study/{study_id}/view", response_model=View)
async def view(participant: LiveParticipantDep, runner: RunnerDep) -> dict[str, Any]:
    return await run_in_threadpool(runner.view, participant)


@router.post("/api/study/{study_id}/advance", response_model=View)
async def advance(participant: LiveParticipantDep, runner: RunnerDep, body: AdvanceIn) -> dict[str, Any]:
    await run_in_threadpool(runner.advance, participant, body.step, body.trial)
    return await run_in_threadpool(runner.view, participant)


def _action_route(action: Action[Any]) -> Callable[..., Awaitable[dict[str, Any]]]:
    """The route of a step kind's action: its request model as the body, the kind's handler behind it."""

    async def endpoint(
        participant: LiveParticipantDep, runner: RunnerDep, body: In | None = None
    ) -> dict[str, Any]:
        return await run_in_threadpool(runner.act, participant, action, body)

    signature = inspect.signature(endpoint)
    # FastAPI reads the dependencies from the signature too: an action any page may send drops the check
    who = ParticipantDep if action.path in ANY_PAGE_ACTIONS else LiveParticipantDep
    parameters = [
        p.replace(annotation=who) if p.name == "participant" else p
        for p in signature.parameters.values()
        if p.name != "body"
    ]
    if action.body is not None:  # FastAPI reads the body's model from the signature
        parameters.append(inspect.Parameter("body", inspect.Parameter.KEYWORD_ONLY, annotation=action.body))
    endpoint.__signature__ = signature.replace(parameters=parameters)  # type: ignore[attr-defined]
    return endpoint


def _response_model(action: Action[Any]) -> Any:
    if action.response is None:
        return View
    if not action.with_view:
        return action.response
    return create_model(f"{action.response.__name__}AndView", __base__=action.response, view=(View, ...))


for _action in ACTIONS.values():
    router.add_api_route(
        f"/api/study/{{study_id}}/{_action.path}",
        _action_route(_action),
        methods=["POST"],
        name=_action.path.replace("/", "_"),
        summary=_action.summary or None,
        response_model=_response_model(_action),
    )


@router.post("/api/study/{study_id}/fullscreen", status_code=204, response_class=Response)
async def fullscreen(
    participant: LiveParticipantDep, runner: RunnerDep, hunts: HuntsDep, body: FullscreenIn
) -> Response:
    """A fullscreen change the page saw; stored with the server's time (and the hunt's, if one runs)."""
    hunt_t_s = await run_in_threadpool(hunts.t_s, participant.id)
    await run_in_threadpool(runner.fullscreen, participant, body.state, hunt_t_s)
    return Response(status_code=204)


@router.post("/api/study/{study_id}/active/start", response_model=HuntStartOut)
async def active_start(
    request: Request, participant: LiveParticipantDep, runner: RunnerDep, hunts: HuntsDep, study_id: str
) -> dict[str, Any]:
    spec = await run_in_threadpool(runner.active_trial, participant)
    hud = await run_in_threadpool(hunts.start, spec)  # no worker to take it: 503 (app.web.errors)
    page = page_of(request)
    viser_path = f"/ws/study/{study_id}/viser" + (f"?page={quote(page)}" if page else "")
    return {"viser_path": viser_path, "hud": hud}


@router.websocket("/ws/study/{study_id}")
async def hunt_socket(
    websocket: WebSocket, study_id: str, settings: SettingsDep, runner: RunnerDep, hunts: HuntsDep
) -> None:
    if await refuse_cross_origin(websocket, settings.allowed_origins):
        return
    try:
        participant = await run_in_threadpool(live_participant_of, websocket, study_id, runner)
    except HTTPException as exc:
        await websocket.accept()
        await websocket.close(code=4000 + exc.status_code, reason=exc.detail[:120])
        return
    except OpenElsewhere as exc:
        await websocket.accept()
        await websocket.close(code=4409, reason=str(exc)[:120])
        return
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
                elif isinstance(command, ViewReady):
                    await run_in_threadpool(hunts.view_ready, participant.id)
                elif isinstance(command, Reveal):
                    await run_in_threadpool(hunts.reveal, participant.id, command.target)
                else:
                    await run_in_threadpool(hunts.classify, participant.id, command.target, command.label)
            except HuntsUnavailable as exc:
                await websocket.send_json({"type": "error", "detail": str(exc)[:300]})
            except ValueError as exc:
                await websocket.send_json({"type": "error", "detail": str(exc)[:300]})

    async def until_done(part: Callable[[], Awaitable[None]]) -> None:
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

    def __init__(self, send: Callable[[int, int], None], loop: asyncio.AbstractEventLoop) -> None:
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
        participant = await run_in_threadpool(live_participant_of, websocket, study_id, get_runner(websocket))
    except (HTTPException, OpenElsewhere):
        return None
    try:
        port, nonce = await run_in_threadpool(get_hunts(websocket).view_target, participant.id)
    except HuntsUnavailable:
        return None
    return port, {BIND_HEADER: nonce}
