"""What a route is given (app.web.deps): the app's parts, and the participant of the session cookie."""

from __future__ import annotations

import pytest
from starlette.requests import HTTPConnection
from starlette.websockets import WebSocketDisconnect

from app.live.hunts import Hunts
from app.live.manager import RunManager
from app.store import Store
from app.study.runner import StudyRunner
from app.web import deps
from app.web.settings import Settings
from app.web.uploads import Uploads


def test_each_dependency_is_the_part_the_app_set_up(client):
    conn = HTTPConnection({"type": "http", "app": client.app, "headers": []})
    parts = {
        deps.get_store: Store,
        deps.get_runner: StudyRunner,
        deps.get_hunts: Hunts,
        deps.get_runs: RunManager,
        deps.get_uploads: Uploads,
        deps.get_settings: Settings,
    }
    for get, kind in parts.items():
        assert isinstance(get(conn), kind), get.__name__
    assert (
        deps.get_store(conn) is client.app.state.store
        and deps.get_settings(conn) is client.app.state.settings
    )


def test_the_participant_is_the_cookies_for_the_paths_study_only(client, admin_headers):
    assert client.get("/api/study/demo/view").json() == {
        "detail": "no participant session: enter the study first"
    }
    client.cookies.set(deps.cookie_name("demo"), "a-token-nobody-holds")
    r = client.get("/api/study/demo/view")
    assert r.status_code == 401 and "not known" in r.json()["detail"]
    client.cookies.clear()
    client.post("/api/study/demo/enter", json={"pid": "P", "consent": True}).raise_for_status()
    assert client.get("/api/study/demo/view").status_code == 200
    client.post("/api/studies", headers=admin_headers, data={"protocol": "demo", "study_id": "other"})
    client.cookies.set(deps.cookie_name("other"), client.cookies[deps.cookie_name("demo")])
    r = client.get("/api/study/other/view")
    assert r.status_code == 403 and r.json() == {"detail": "this session belongs to another study"}


def test_a_websocket_without_a_participant_is_closed_with_4000_and_the_status(client):
    for cookies, code in (({}, 4401), ({deps.cookie_name("demo"): "nobody"}, 4401)):
        client.cookies.clear()
        for name, value in cookies.items():
            client.cookies.set(name, value)
        with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect("/ws/study/demo") as ws:
            ws.receive_text()
        assert info.value.code == code


def test_a_websocket_of_a_participant_with_no_hunt_is_told_so(client):
    client.post("/api/study/demo/enter", json={"pid": "P", "consent": True}).raise_for_status()
    with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect("/ws/study/demo") as ws:
        ws.receive_text()
    assert info.value.code == 4409
