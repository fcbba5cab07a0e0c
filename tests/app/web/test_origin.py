"""The Origin check is one rule (`same_origin`) that every websocket and every cookie-borne write asks."""

from __future__ import annotations

import httpx
import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect as ws_connect

from app.web import origin
from app.web.auth import ADMIN_COOKIE
from app.web.factory import create_app
from app.web.origin import same_origin
from testkit.server import LiveServer
from tests.app.web.conftest import ADMIN_TOKEN

HOST = "testserver"  # TestClient's Host


@pytest.mark.parametrize(
    ("candidate", "ours"),
    [
        ("http://testserver", True),
        ("http://TestServer:80", True),  # the scheme's default port, the host in any case
        ("https://testserver", False),  # another scheme: another origin, on a server that speaks http
        ("https://testserver:80", False),
        ("https://lab.example", True),  # listed (a proxy's public origin)
        ("http://testserver:8081", False),  # another port of the host
        ("http://a.testserver", False),  # a sibling subdomain
        ("http://evil.example", False),
        ("ftp://testserver", False),  # no web origin
        ("http://testserver:x", False),  # no port
        ("http://user@testserver", False),
        ("null", False),  # a sandboxed page, or a Referer without a host
    ],
)
def test_the_rule(candidate, ours):
    assert same_origin(candidate, HOST, ["https://lab.example"]) is ours
    assert same_origin(candidate, HOST, ["https://lab.example"], "ws") is ours  # a socket: the same
    # without a Host, only a listed origin is ours
    assert same_origin(candidate, None, [candidate]) and not same_origin(candidate, None, [])


@pytest.mark.parametrize(
    ("candidate", "host", "scheme", "ours"),
    [
        # behind TLS (the request's scheme is https: the connection's, or a trusted proxy's word)
        ("https://lab.example", "lab.example", "https", True),
        ("https://lab.example:443", "lab.example", "wss", True),
        ("http://lab.example", "lab.example", "https", False),
        ("https://lab.example", "lab.example", "http", False),
        ("https://lab.example:8443", "lab.example:8443", "https", True),
        ("https://lab.example", "lab.example:8443", "https", False),
        ("http://127.0.0.1:8000", "127.0.0.1:8000", "http", True),
        ("https://127.0.0.1:8000", "127.0.0.1:8000", "http", False),
        ("https://127.0.0.1:8000", "127.0.0.1:8000", "ws", False),
        ("http://[::1]:8000", "[::1]:8000", "ws", True),
        ("http://127.0.0.1:8000", "127.0.0.1:99999", "http", False),  # a Host that is no address
    ],
)
def test_the_scheme_host_and_port_are_compared(candidate, host, scheme, ours):
    assert same_origin(candidate, host, [], scheme) is ours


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


WEBSOCKETS = ["/ws/runs/none", "/ws/study/demo", "/ws/study/demo/viser", "/ws/viser/none"]


def test_every_websocket_refuses_another_scheme_of_this_host(client):
    for path in WEBSOCKETS:
        with (
            pytest.raises(WebSocketDisconnect) as info,
            client.websocket_connect(path, headers={"origin": "https://testserver"}) as ws,
        ):
            ws.receive_text()
        assert info.value.code == origin.CROSS_ORIGIN_CLOSE, path


def _live_refusals(server: LiveServer, headers: dict[str, str]) -> tuple[bool, bool]:
    """(the cookie write refused, the websocket refused) on a real uvicorn, whose scope's scheme comes
    from the connection or a trusted proxy's X-Forwarded-Proto."""
    r = httpx.post(
        server.url + "/api/studies/demo/close",
        headers=headers,
        cookies={ADMIN_COOKIE: ADMIN_TOKEN},
        timeout=30,
    )
    assert r.status_code in (200, 403), r.text
    try:
        # refused: closed before it is accepted (HTTP 403); let through: accepted, then closed 4401
        with ws_connect(server.ws_url + "/ws/study/demo", additional_headers=headers, open_timeout=30) as ws:
            ws.recv(timeout=30)
    except InvalidStatus as exc:
        assert exc.response.status_code == 403
        return r.status_code == 403, True
    except ConnectionClosed as exc:
        assert exc.rcvd is not None and exc.rcvd.code == 4401, exc
    return r.status_code == 403, False


@pytest.mark.parametrize(("trusted", "ours"), [("127.0.0.1", True), ("10.9.9.9", False)])
def test_behind_tls_the_forwarded_scheme_counts_only_from_a_trusted_proxy(settings, trusted, ours):
    server = LiveServer(settings, forwarded_allow_ips=trusted).start()
    try:
        here = f"127.0.0.1:{server.port}"
        # the page's origin is https: nginx (tools/nginx.py) ends TLS and says so in X-Forwarded-Proto
        behind_tls = {"origin": f"https://{here}", "x-forwarded-proto": "https"}
        assert _live_refusals(server, behind_tls) == (not ours, not ours)
        # straight to the http server, an https page of this host is another origin: refused
        assert _live_refusals(server, {"origin": f"https://{here}"}) == (True, True)
        assert _live_refusals(server, {"origin": f"http://{here}"}) == (False, False)
    finally:
        server.stop()
