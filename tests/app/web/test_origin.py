"""The Origin check is one rule (`same_origin`) that every websocket and every cookie-borne write asks."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.web import origin
from app.web.auth import ADMIN_COOKIE
from app.web.factory import create_app
from app.web.origin import same_origin

HOST = "testserver"  # TestClient's Host


@pytest.mark.parametrize(
    ("candidate", "ours"),
    [
        ("http://testserver", True),
        ("https://testserver", True),  # the scheme is not compared
        ("https://lab.example", True),  # listed (a proxy's public origin)
        ("http://testserver:8081", False),  # another port of the host
        ("http://a.testserver", False),  # a sibling subdomain
        ("http://evil.example", False),
        ("null", False),  # a sandboxed page, or a Referer without a host
    ],
)
def test_the_rule(candidate, ours):
    assert same_origin(candidate, HOST, ["https://lab.example"]) is ours
    # without a Host, only a listed origin is ours
    assert same_origin(candidate, None, [candidate]) and not same_origin(candidate, None, [])


def _websocket_refused(client: TestClient, headers: dict[str, str]) -> bool:
    with (
        pytest.raises(WebSocketDisconnect) as info,
        client.websocket_connect("/ws/runs/none", headers=headers) as ws,
    ):
        ws.receive_text()
    assert info.value.code in (4403, 4404)  # refused, or let through to find no run
    return info.value.code == 4403


def _write_refused(client: TestClient, headers: dict[str, str]) -> bool:
    r = client.post("/api/studies/demo/open", headers=headers)
    assert r.status_code in (200, 403), r.text
    return r.status_code == 403


@pytest.mark.parametrize(
    "rule", [lambda *_: True, lambda *_: False, same_origin], ids=["all", "none", "real"]
)
def test_every_check_follows_the_one_rule(settings, admin_token, monkeypatch, rule):
    monkeypatch.setattr(origin, "same_origin", rule)
    with TestClient(create_app(settings)) as client:
        client.cookies.set(ADMIN_COOKIE, admin_token)
        for candidate in ("http://testserver", "http://evil.example"):
            expected = not rule(candidate, HOST, [])
            assert _websocket_refused(client, {"origin": candidate}) is expected
            assert _write_refused(client, {"origin": candidate}) is expected
            assert _write_refused(client, {"referer": candidate + "/admin"}) is expected
        # without an Origin (or a Referer) a request is not a browser's: never refused
        assert not _websocket_refused(client, {}) and not _write_refused(client, {})
