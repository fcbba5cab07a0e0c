"""Someone who learnt the run id of a participant's replay (a shared link, a screen seen over a shoulder)
tries to watch it without the experimenter token: its status, its status socket and its view are all
refused; the experimenter (token or cookie) watches it. A robot run stays watchable by its id alone."""

from __future__ import annotations

import pytest
from starlette.websockets import WebSocketDisconnect

from tests.app.web.test_replay_horizon import _stored_hunt


@pytest.fixture
def replay_id(client, admin_headers) -> str:
    session = _stored_hunt(client.app.state.store, max_steps=50, stopped=True)
    r = client.post("/api/runs", json={"replay_session": session, "speed": "1x"}, headers=admin_headers)
    assert r.status_code == 201, r.text
    return r.json()["run_id"]


def refused_socket(client, path: str, **kw) -> int:
    with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect(path, **kw) as ws:
        ws.receive_text()
    return info.value.code


def test_a_participant_s_replay_is_not_watched_by_its_run_id_alone(client, replay_id, admin_headers):
    r = client.get(f"/api/runs/{replay_id}")
    assert r.status_code == 401 and "experimenter token" in r.json()["detail"]
    r = client.get(f"/api/runs/{replay_id}", headers={"Authorization": "Bearer not-the-token"})
    assert r.status_code == 403
    assert refused_socket(client, f"/ws/runs/{replay_id}") == 4401
    assert refused_socket(client, f"/ws/viser/{replay_id}") == 4404  # as if there were none
    assert replay_id not in client.get("/api/runs").text  # and it is not listed


def test_the_experimenter_watches_a_replay(client, replay_id, admin_headers, admin_token):
    r = client.get(f"/api/runs/{replay_id}", headers=admin_headers)
    assert r.status_code == 200 and r.json()["lanes"][0]["strategy"] == "replay"
    with client.websocket_connect(f"/ws/runs/{replay_id}", headers=admin_headers) as ws:
        assert ws.receive_json()["type"] == "status"


def test_a_robot_run_is_watched_by_its_id(client):
    r = client.post(
        "/api/runs", json={"scenario": "lab-1", "condition": "fog", "strategies": [{"name": "wall-follow"}]}
    )
    run_id = r.json()["run_id"]
    assert client.get(f"/api/runs/{run_id}").status_code == 200
    with client.websocket_connect(f"/ws/runs/{run_id}") as ws:
        assert ws.receive_json()["type"] == "status"
