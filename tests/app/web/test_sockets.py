"""One client opening websockets by the hundred (each a buffer the server fills and a peer its frames
go to): past `websockets_per_client` the next handshake is refused, before any route sees it; a socket
that closes frees its slot; another address is not counted with it."""

from __future__ import annotations

import contextlib

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.web.factory import create_app
from app.web.sockets import SocketLimit
from tests.app.web.test_api import start


@pytest.fixture
def small_client(settings):
    with TestClient(create_app(settings.model_copy(update={"websockets_per_client": 3}))) as c:
        yield c


def _limit(client) -> SocketLimit:
    app = client.app.middleware_stack
    while not isinstance(app, SocketLimit):
        app = app.app
    return app


def test_past_the_limit_a_handshake_is_refused_and_a_closed_socket_frees_its_slot(small_client):
    client = small_client
    run_id = start(client, speed="4x")["run_id"]
    with contextlib.ExitStack() as held:
        sockets = [held.enter_context(client.websocket_connect(f"/ws/runs/{run_id}")) for _ in range(3)]
        for ws in sockets:
            assert ws.receive_json()["type"] == "status"
        assert _limit(client).open_sockets("testclient") == 3
        with pytest.raises(WebSocketDisconnect) as refused, client.websocket_connect(f"/ws/runs/{run_id}"):
            pass
        assert refused.value.code == 1008
        # any websocket route: the limit is the client's, over the app
        with pytest.raises(WebSocketDisconnect), client.websocket_connect("/ws/study/demo"):
            pass
        # another address is counted apart
        other = TestClient(client.app, client=("203.0.113.9", 5000))
        with other.websocket_connect(f"/ws/runs/{run_id}") as ws:
            assert ws.receive_json()["type"] == "status"
        sockets[0].close()
    assert _limit(client).open_sockets("testclient") == 0
    with client.websocket_connect(f"/ws/runs/{run_id}") as ws:  # the slots are free again
        assert ws.receive_json()["type"] == "status"
