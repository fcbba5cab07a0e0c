"""What a route is given, as FastAPI dependencies: typed aliases over what the app factory keeps on
`app.state` (this module is the only reader of `app.state`; app.web.factory the only writer).

| alias | what | set up |
|---|---|---|
| `StoreDep` | the store (`app.store.Store`) | at start, from the settings' database URL |
| `RunnerDep` | the study runner (`app.study.runner.StudyRunner`) | at start |
| `HuntsDep` | the participants' hunts (`app.live.hunts.Hunts`): worker processes, or this one | at start |
| `RunsDep` | the live watch runs (`app.live.manager.RunManager`) | at start |
| `UploadsDep` | uploaded scenarios and parameter files (`app.web.uploads.Uploads`) | at start |
| `SettingsDep` | the settings the app was created with (app.web.settings) | at creation |
| `ParticipantDep` | the participant whose session cookie the request carries (the path's study) | request |
| `LiveParticipantDep` | idem, from their live page only (`X-Study-Page`; a websocket's `?page=`) | request |

Each takes the `HTTPConnection`, so that websocket routes can use them too. `participant_of` is the
participant check itself: a websocket route calls it after its Origin check, to close with 4000 + the
status instead of failing the handshake.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException
from starlette.requests import HTTPConnection

from app.live.hunts import Hunts
from app.live.manager import RunManager
from app.store import Participant, Store
from app.study.runner import StudyRunner
from app.web.errors import PAGE_HEADER
from app.web.settings import Settings
from app.web.uploads import Uploads

COOKIE_PREFIX = "treasurehunt_p_"  # a participant's session cookie: one per study


def cookie_name(study_id: str) -> str:
    return COOKIE_PREFIX + study_id


def get_store(conn: HTTPConnection) -> Store:
    return conn.app.state.store


def get_runner(conn: HTTPConnection) -> StudyRunner:
    return conn.app.state.study_runner


def get_hunts(conn: HTTPConnection) -> Hunts:
    return conn.app.state.hunts


def get_runs(conn: HTTPConnection) -> RunManager:
    return conn.app.state.runs


def get_uploads(conn: HTTPConnection) -> Uploads:
    return conn.app.state.uploads


def get_settings(conn: HTTPConnection) -> Settings:
    """The settings the app was created with (routes never read the environment)."""
    return conn.app.state.settings


def admin_token_hash(conn: HTTPConnection) -> str:
    """The SHA-256 of the experimenter token (app.web.auth)."""
    return conn.app.state.admin_token_hash


def participant_of(conn: HTTPConnection, study_id: str, runner: StudyRunner) -> Participant:
    """The participant whose cookie this request carries, for this study; 401 without one, 403 when it is
    another study's (a cookie of study A never opens study B)."""
    token = conn.cookies.get(cookie_name(study_id))
    if not token:
        raise HTTPException(401, "no participant session: enter the study first")
    participant = runner.participant_for_token(token)
    if participant is None:
        raise HTTPException(401, "this participant session is not known (it may have been removed)")
    if participant.study_id != study_id:
        raise HTTPException(403, "this session belongs to another study")
    return participant


def current_participant(conn: HTTPConnection, study_id: str) -> Participant:
    return participant_of(conn, study_id, get_runner(conn))


def page_of(conn: HTTPConnection) -> str | None:
    """The participant page's id a request carries: its `X-Study-Page` header (a websocket, which a
    browser cannot give headers: its `page` query parameter); None when it carries none."""
    return conn.headers.get(PAGE_HEADER) or conn.query_params.get("page") or None


def live_participant_of(conn: HTTPConnection, study_id: str, runner: StudyRunner) -> Participant:
    """`participant_of`, refused (409, `OpenElsewhere`) unless the request comes from their live page."""
    participant = participant_of(conn, study_id, runner)
    runner.check_page(participant, page_of(conn))
    return participant


def current_live_participant(conn: HTTPConnection, study_id: str) -> Participant:
    return live_participant_of(conn, study_id, get_runner(conn))


StoreDep = Annotated[Store, Depends(get_store)]
RunnerDep = Annotated[StudyRunner, Depends(get_runner)]
HuntsDep = Annotated[Hunts, Depends(get_hunts)]
RunsDep = Annotated[RunManager, Depends(get_runs)]
UploadsDep = Annotated[Uploads, Depends(get_uploads)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
ParticipantDep = Annotated[Participant, Depends(current_participant)]
LiveParticipantDep = Annotated[Participant, Depends(current_live_participant)]
