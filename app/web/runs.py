"""Watch runs over HTTP and websockets: what can be run, uploads, starting runs, controlling them.

| route | what |
|---|---|
| `GET /api/catalog` | shipped scenarios, registered strategies, presets, conditions, speeds |
| `POST /api/uploads/scenario` | a scenario file (multipart `file`): 201 with an upload id, or 422 |
|  | with the loader's message (file, field, value) |
| `POST /api/uploads/params` | a parameter file for strategy `strategy` (form field): 201 or 422 |
| `POST /api/runs` | start a run (`RunIn`): 201 with its id, the viser URL and its `control_token`; 404 |
|  | names an unknown scenario, strategy, preset or session and lists what exists; 429 (with |
|  | `Retry-After` when waiting helps) when too many runs are live or were started (app.live.manager) |
| `GET /api/runs`, `GET /api/runs/{id}` | live runs (not replays of stored sessions) / one run's status |
| `POST /api/runs/{id}/commands` | a `Command` (also accepted over the websocket); needs control |
| `DELETE /api/runs/{id}` | stop a run (its episodes end with reason `stopped`); needs control |
| `WS /ws/runs/{id}` | status pushes (≤ 10 a second, only on change) and commands; a bad message gets |
|  | `{"type": "error", "detail": …}` and the socket and run carry on |

Control: whoever started a run holds its control token (header `X-Run-Token` over HTTP; on the websocket
the message `{"type": "control", "token": …}`, answered `{"type": "control", "granted": …}`); the
experimenter's token (or cookie) controls every run. Anyone else who knows a run id only watches: their
commands get 403 (on the websocket an error message). Runs started without the experimenter token are
anonymous: limited per client (the address the server sees) and stored apart (session source `anonymous`).

Replaying a stored session (`replay_session`) reads stored data, so it needs the experimenter token;
robot strategies may run beside the replayed episodes, on the same world and seed. A replay shows a
participant's hunt, so watching it needs the token too, not just its run id: `GET /api/runs/{id}` (401
without the token, 403 with a wrong one), `WS /ws/runs/{id}` (closed 4401) and its view's
`WS /ws/viser/{id}` (closed 4404, as for a run that does not exist) (`may_watch`).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Awaitable, Callable
from typing import Annotated, Any, Literal

import anyio
from fastapi import APIRouter, File, Form, Header, HTTPException, Request, UploadFile, WebSocket
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError
from starlette.requests import HTTPConnection
from starlette.websockets import WebSocketDisconnect

from app.live.manager import RunManager, TooManyRuns
from app.live.watch import SPEEDS, WatchRun
from app.web.auth import is_admin, require_admin
from app.web.deps import RunsDep, SettingsDep, StoreDep, UploadsDep
from app.web.errors import ERROR_RESPONSES
from app.web.origin import refuse_cross_origin
from app.web.run_spec import RunIn, build_spec, not_found

MAX_WS_MESSAGE_BYTES = 4096
PUSH_INTERVAL_S = 0.1
CONDITIONS = ("none", "time", "money", "fog", "fog+money", "time+money", "time+fog", "time+money+fog")

router = APIRouter(responses=ERROR_RESPONSES)


# ---------------------------------------------------------------------------------------------- schemas
class _Simple(BaseModel):
    model_config = ConfigDict(extra="forbid")
    type: Literal["pause", "resume", "step", "restart", "new_seed"]


class _Speed(BaseModel):
    model_config = ConfigDict(extra="forbid")
    type: Literal["speed"]
    value: Literal["1x", "4x", "16x", "max"]


class _Follow(BaseModel):
    model_config = ConfigDict(extra="forbid")
    type: Literal["follow"]
    lane: int | None = Field(None, ge=0, le=63)


class _DepthRays(BaseModel):
    model_config = ConfigDict(extra="forbid")
    type: Literal["depth_rays"]
    on: bool


class _Control(BaseModel):
    """On the run's websocket: take control of the run with the token its start returned."""

    model_config = ConfigDict(extra="forbid")
    type: Literal["control"]
    token: str | None = Field(None, max_length=64)


Command = Annotated[_Simple | _Speed | _Follow | _DepthRays, Field(discriminator="type")]
COMMAND = TypeAdapter(Command)
SOCKET_MESSAGE = TypeAdapter(
    Annotated[_Simple | _Speed | _Follow | _DepthRays | _Control, Field(discriminator="type")]
)
CONTROL_HEADER = "X-Run-Token"
RunTokenHeader = Annotated[
    str | None,
    Header(
        max_length=64, description="the control_token of the run's start (the experimenter's token also does)"
    ),
]


class _Out(BaseModel):
    # what the run manager reports (app.live.watch): a field it adds later passes through
    model_config = ConfigDict(extra="allow")


class ScenarioInfo(_Out):
    id: str
    aliases: list[str]
    description: str
    n_targets: int


class StrategyInfo(_Out):
    name: str
    description: str
    takes_params: bool


class PresetInfo(_Out):
    name: str
    description: str
    scenarios: list[str]
    strategies: list[str]
    conditions: list[str]


class CatalogOut(_Out):
    scenarios: list[ScenarioInfo]
    strategies: list[StrategyInfo]
    presets: list[PresetInfo]
    conditions: list[str]
    speeds: list[str]


class ScenarioUploadOut(_Out):
    upload_id: str
    scenario: str  # what a run names it by: upload:<id>
    id: str
    n_targets: int
    label: str


class ParamsUploadOut(_Out):
    upload_id: str
    strategy: str
    label: str


class LaneOut(_Out):
    """One lane of a run: a strategy (or a replayed agent) and its live metrics."""

    strategy: str
    label: str
    t_s: float
    D_m: float
    N_v: int
    N: int
    correct: int
    J: int
    B_bits: float
    eta_v: float | None
    mode: str | None
    collisions: int
    contact_s: float
    short_path: bool  # η_v over so short a path is flagged on the page
    done: bool
    end_reason: str | None
    error: str | None
    colour: str


class RunOut(_Out):
    version: int
    run_id: str
    session_id: str | None
    state: Literal["running", "paused", "finished", "error"]
    error: str | None
    speed: str
    follow: int | None
    depth_rays: bool
    scenario: str
    condition: str
    seed: int
    seed_text: str  # the seed as decimal text: a browser's JSON numbers keep only 53 bits
    t_s: float
    horizon_s: float | None
    lanes: list[LaneOut]
    viser_path: str  # the run's view (the viser relay)


class RunStartedOut(RunOut):
    control_token: str  # X-Run-Token: controls this run


class AcceptedOut(BaseModel):
    accepted: Command


class StoppedOut(BaseModel):
    stopped: str  # the run's id


# ---------------------------------------------------------------------------------------------- helpers
async def _read_upload(file: UploadFile, limit: int) -> bytes:
    data = await file.read(limit + 1)
    if len(data) > limit:
        raise HTTPException(413, f"{file.filename}: the file is larger than {limit} bytes")
    return data


def _json_upload(data: bytes, name: str) -> Any:
    try:
        return json.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise HTTPException(422, f"{name}: not a UTF-8 text file") from None
    except json.JSONDecodeError as exc:
        raise HTTPException(422, f"{name}: line {exc.lineno}: invalid JSON: {exc.msg}") from None
    except RecursionError:
        raise HTTPException(422, f"{name}: nested too deeply to be a scenario or parameter file") from None


def _run_or_404(runs: RunManager, run_id: str) -> WatchRun:
    run = runs.get(run_id)
    if run is None:
        raise HTTPException(404, f"no live run {run_id!r}")
    return run


def _client(request: Request) -> str | None:
    """Who starts a run: None for the experimenter, else the client's address (behind a proxy, the one
    uvicorn's `--proxy-headers` takes from it)."""
    if is_admin(request):
        return None
    return request.client.host if request.client else "unknown"


def _may_control(conn: HTTPConnection, runs: RunManager, run_id: str, token: str | None) -> bool:
    return is_admin(conn) or runs.may_control(run_id, token)


def _require_control(request: Request, runs: RunManager, run_id: str, token: str | None) -> None:
    if not _may_control(request, runs, run_id, token):
        raise HTTPException(
            403,
            f"run {run_id!r} is controlled by whoever started it (the {CONTROL_HEADER} header with the "
            "control_token its start returned) or the experimenter; anyone else can only watch it",
        )


def is_replay(run: WatchRun) -> bool:
    """A replay of a stored session: a participant's hunt, which only the experimenter may watch."""
    return "replay_of" in run.spec.meta


def may_watch(conn: HTTPConnection, run: WatchRun) -> bool:
    """Anyone with a run's id may watch it, except a replay of a stored session: the experimenter only."""
    return not is_replay(run) or is_admin(conn)


def _run_info(run: WatchRun) -> dict[str, Any]:
    status = dict(run.snapshot())
    status.pop("series", None)
    return {**status, "viser_path": f"/ws/viser/{run.run_id}"}


# ---------------------------------------------------------------------------------------------- routes
@router.get("/api/catalog", response_model=CatalogOut)
def catalog() -> dict[str, Any]:
    from app.presets import PRESETS
    from sim.scenario import shipped_scenarios
    from strategies.registry import REGISTRY

    return {
        "scenarios": [
            {"id": sid, "aliases": i["aliases"], "description": i["description"], "n_targets": i["targets"]}
            for sid, i in shipped_scenarios().items()
        ],
        "strategies": [
            {"name": s.name, "description": s.description, "takes_params": s.params_cls is not None}
            for s in sorted(REGISTRY.values(), key=lambda s: s.name)
            if s.name != "replay"
        ],
        "presets": [
            {
                "name": p.name,
                "description": p.description,
                "scenarios": list(p.scenarios),
                "strategies": list(p.strategies),
                "conditions": list(p.conditions),
            }
            for p in PRESETS.values()
        ],
        "conditions": list(CONDITIONS),
        "speeds": list(SPEEDS),
    }


@router.post("/api/uploads/scenario", status_code=201, response_model=ScenarioUploadOut)
async def upload_scenario(
    settings: SettingsDep, uploads: UploadsDep, file: Annotated[UploadFile, File()]
) -> dict[str, Any]:
    from sim.scenario import ScenarioError, parse_scenario, scenario_json

    name = file.filename or "upload.json"
    # up to max_upload_bytes of JSON: parsed off the event loop, which relays the participants' frames
    data = await run_in_threadpool(_json_upload, await _read_upload(file, settings.max_upload_bytes), name)
    try:
        scenario = await run_in_threadpool(parse_scenario, data, name)
    except (ScenarioError, ValueError) as exc:
        raise HTTPException(422, str(exc)) from None
    except RecursionError:
        raise HTTPException(422, f"{name}: nested too deeply to be a scenario") from None
    upload_id = uploads.add(
        {"kind": "scenario", "scenario": scenario, "label": name, "json": scenario_json(scenario)}
    )
    return {
        "upload_id": upload_id,
        "scenario": f"upload:{upload_id}",
        "id": scenario.id,
        "n_targets": scenario.n_targets,
        "label": name,
    }


@router.post("/api/uploads/params", status_code=201, response_model=ParamsUploadOut)
async def upload_params(
    settings: SettingsDep,
    uploads: UploadsDep,
    strategy: Annotated[str, Form()],
    file: Annotated[UploadFile, File()],
) -> dict[str, Any]:
    from strategies.registry import REGISTRY, parse_params, strategy_names

    name = file.filename or "params.json"
    if strategy not in REGISTRY or strategy == "replay":
        raise not_found("strategy", strategy, [n for n in strategy_names() if n != "replay"])
    document = await run_in_threadpool(
        _json_upload, await _read_upload(file, settings.max_upload_bytes), name
    )  # off the event loop, as a scenario's
    try:
        params = parse_params(strategy, document, name)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    except RecursionError:
        raise HTTPException(422, f"{name}: nested too deeply to be a parameter file") from None
    upload_id = uploads.add({"kind": "params", "strategy": strategy, "params": params, "label": name})
    return {"upload_id": upload_id, "strategy": strategy, "label": name}


@router.post("/api/runs", status_code=201, response_model=RunStartedOut)
async def start_run(
    request: Request, body: RunIn, settings: SettingsDep, runs: RunsDep, uploads: UploadsDep, store: StoreDep
) -> dict[str, Any]:
    experimenter = is_admin(request)
    spec = await run_in_threadpool(
        lambda: build_spec(
            body, max_lanes=settings.max_lanes, uploads=uploads, store=store, experimenter=experimenter
        )
    )
    try:
        run, token = await run_in_threadpool(runs.create, spec, client=_client(request))
    except TooManyRuns as exc:
        wait = {"Retry-After": str(max(1, round(exc.retry_after_s)))} if exc.retry_after_s else None
        raise HTTPException(429, str(exc), headers=wait) from None
    if body.speed != "1x":
        run.command({"type": "speed", "value": body.speed})
    return {"run_id": run.run_id, **_run_info(run), "control_token": token}


@router.get("/api/runs", response_model=list[RunOut])
def list_runs(runs: RunsDep) -> list[dict[str, Any]]:
    return [_run_info(r) for r in runs.runs() if not is_replay(r)]


@router.get("/api/runs/{run_id}", response_model=RunOut)
def get_run(request: Request, runs: RunsDep, run_id: str) -> dict[str, Any]:
    run = _run_or_404(runs, run_id)
    if is_replay(run):
        require_admin(request)  # a participant's hunt: its run id alone is not enough
    return _run_info(run)


@router.post("/api/runs/{run_id}/commands", status_code=202, response_model=AcceptedOut)
def post_command(
    request: Request, runs: RunsDep, run_id: str, command: Command, x_run_token: RunTokenHeader = None
) -> dict[str, Any]:
    run = _run_or_404(runs, run_id)
    _require_control(request, runs, run_id, x_run_token)
    _check_command(run, command)
    run.command(command.model_dump())
    return {"accepted": command.model_dump()}


@router.delete("/api/runs/{run_id}", response_model=StoppedOut)
async def stop_run(
    request: Request, runs: RunsDep, run_id: str, x_run_token: RunTokenHeader = None
) -> dict[str, Any]:
    _run_or_404(runs, run_id)
    _require_control(request, runs, run_id, x_run_token)
    await run_in_threadpool(runs.close_run, run_id)
    return {"stopped": run_id}


def _check_command(run: WatchRun, command: _Simple | _Speed | _Follow | _DepthRays) -> None:
    """Refuse what the run's state makes meaningless (the loop would ignore it silently)."""
    if isinstance(command, _Follow) and command.lane is not None and command.lane >= len(run.lanes):
        raise HTTPException(
            422, f"follow: lane {command.lane} does not exist; lanes are 0..{len(run.lanes) - 1}"
        )
    if isinstance(command, _Simple) and command.type in ("pause", "resume", "step") and run.finished:
        raise HTTPException(409, f"{command.type}: the run has finished; restart it or draw a new seed")


@router.websocket("/ws/runs/{run_id}")
async def run_socket(websocket: WebSocket, run_id: str, settings: SettingsDep, runs: RunsDep) -> None:
    if await refuse_cross_origin(websocket, settings.allowed_origins):
        return
    run = runs.get(run_id)
    if run is None:
        await websocket.close(code=4404, reason=f"no live run {run_id!r}")
        return
    if not may_watch(websocket, run):
        await websocket.close(code=4401, reason="a replay of a stored session needs the experimenter token")
        return
    await websocket.accept()
    controls = is_admin(websocket)  # the experimenter's cookie; else a control message with the token

    async def push() -> None:
        sent_version = -1
        sent_points: list[int] = []
        while True:
            snap = run.snapshot()
            if snap.get("version") != sent_version:
                series = snap["series"]
                if len(sent_points) != len(series) or any(
                    n > len(s) for n, s in zip(sent_points, series, strict=True)
                ):
                    sent_points = [0] * len(series)  # a restart: start the plot again
                    reset = True
                else:
                    reset = False
                tails = [s[n:] for n, s in zip(sent_points, series, strict=True)]
                sent_points = [len(s) for s in series]
                status = {k: v for k, v in snap.items() if k != "series"}
                await websocket.send_json(
                    {"type": "status", **status, "series_tail": tails, "series_reset": reset}
                )
                sent_version = snap.get("version")
            if runs.get(run_id) is None:
                await websocket.send_json({"type": "closed", "detail": "the run was stopped"})
                await websocket.close(code=1000)
                return
            await asyncio.sleep(PUSH_INTERVAL_S)

    async def receive() -> None:
        nonlocal controls
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            raw = message.get("text")
            if raw is None:
                raw = (message.get("bytes") or b"").decode("utf-8", "replace")
            if len(raw) > MAX_WS_MESSAGE_BYTES:
                await websocket.send_json(
                    {
                        "type": "error",
                        "detail": f"message of {len(raw)} bytes; the limit is {MAX_WS_MESSAGE_BYTES}",
                    }
                )
                continue
            try:
                command = SOCKET_MESSAGE.validate_json(raw)
                if isinstance(command, _Control):
                    controls = controls or _may_control(websocket, runs, run_id, command.token)
                    await websocket.send_json({"type": "control", "granted": controls})
                    continue
                if not controls:
                    raise HTTPException(
                        403,
                        "you are watching this run: only whoever started it or the experimenter controls it",
                    )
                _check_command(run, command)
            except ValidationError as exc:
                errors = [f"{'.'.join(map(str, e['loc'])) or 'message'}: {e['msg']}" for e in exc.errors()]
                await websocket.send_json({"type": "error", "detail": "; ".join(errors)[:500]})
                continue
            except HTTPException as exc:
                await websocket.send_json({"type": "error", "detail": exc.detail})
                continue
            run.command(command.model_dump())
            await websocket.send_json({"type": "ack", "command": command.model_dump()})

    async def until_done(part: Callable[[], Awaitable[None]]) -> None:
        try:
            await part()
        except (WebSocketDisconnect, RuntimeError):
            pass  # the browser went away mid-send
        finally:
            group.cancel_scope.cancel()  # one side ended: end the other

    async with anyio.create_task_group() as group:
        group.start_soon(until_done, push)
        group.start_soon(until_done, receive)
