"""Cross-site writes: a state-changing request authenticated by a cookie must come from
this app's origin. SameSite=Strict does not stop another port of the host or a sibling subdomain."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.web.auth import ADMIN_COOKIE
from app.web.factory import create_app
from sim.log import MemoryLog, dumps
from tests.app.store.helpers import run_lab1

SAME = "http://testserver"  # TestClient's host
EVIL = {
    "evil origin": {"origin": "http://evil.example"},
    "null origin": {"origin": "null"},
    "another port": {"origin": "http://testserver:8081"},
    "sibling subdomain": {"origin": "http://a.testserver"},
    "another scheme": {"origin": "https://testserver"},  # an https page of this host, on an http server
    "another scheme's referer": {"referer": "https://testserver/admin"},
    "evil referer, no origin": {"referer": "http://evil.example/page"},
}


@pytest.fixture(scope="module")
def log_bytes() -> bytes:
    memory = MemoryLog()
    run_lab1(memory, max_steps=3)
    return "".join(dumps(r) + "\n" for r in memory.rows).encode()


def _writes(log_bytes: bytes, n: int) -> list[tuple[str, str, dict, int]]:
    """(method, path, kwargs, status when allowed) of experimenter writes; `n` makes names unique."""
    return [
        ("post", "/api/studies", {"data": {"protocol": "demo", "study_id": f"s{n}"}}, 201),
        ("post", "/api/studies/demo/close", {}, 200),
        ("post", "/api/studies/demo/open", {}, 200),
        (
            "post",
            "/api/sessions/import",
            {"files": {"file": (f"l{n}.jsonl", log_bytes)}, "data": {"allow_duplicate": "true"}},
            201,
        ),
    ]


@pytest.fixture
def cookie_client(settings, admin_token):
    with TestClient(create_app(settings), follow_redirects=False) as c:
        c.cookies.set(ADMIN_COOKIE, admin_token)
        yield c


@pytest.mark.parametrize("headers", list(EVIL.values()), ids=list(EVIL))
def test_cookie_writes_from_another_origin_are_refused(cookie_client, admin_headers, log_bytes, headers):
    for method, path, kwargs, _ in _writes(log_bytes, 0):
        r = getattr(cookie_client, method)(path, headers=headers, **kwargs)
        assert r.status_code == 403, (path, r.text)
        assert "cross-origin request refused" in r.json()["detail"]
    # nothing happened: no study, the demo still open, no session
    studies = cookie_client.get("/api/studies", headers=admin_headers).json()
    assert [(s["id"], s["open"]) for s in studies] == [("demo", True)]
    assert cookie_client.get("/api/sessions", headers=admin_headers).json() == []


@pytest.mark.parametrize("headers", list(EVIL.values()), ids=list(EVIL))
def test_logins_and_enrolments_from_another_origin_are_refused(client, admin_token, headers):
    r = client.post("/admin/login", data={"token": admin_token}, headers=headers, follow_redirects=False)
    assert r.status_code == 403 and ADMIN_COOKIE not in r.cookies
    r = client.post("/api/study/demo/enter", json={"pid": "X", "consent": True}, headers=headers)
    assert r.status_code == 403 and not r.cookies


def test_the_same_origin_and_token_by_header_keep_working(
    cookie_client, admin_headers, admin_token, log_bytes
):
    for method, path, kwargs, status in _writes(log_bytes, 1):
        r = getattr(cookie_client, method)(path, headers={"origin": SAME}, **kwargs)
        assert r.status_code == status, (path, r.text)
    for method, path, kwargs, status in _writes(log_bytes, 2):  # Referer only
        r = getattr(cookie_client, method)(path, headers={"referer": SAME + "/admin"}, **kwargs)
        assert r.status_code == status, (path, r.text)
    cookie_client.cookies.clear()
    for method, path, kwargs, status in _writes(log_bytes, 3):  # a script with the token
        r = getattr(cookie_client, method)(
            path, headers={**admin_headers, "origin": "http://evil.example"}, **kwargs
        )
        assert r.status_code == status, (path, r.text)
    r = cookie_client.post("/admin/login", data={"token": admin_token}, headers={"origin": SAME})
    assert r.status_code == 303 and r.cookies.get(ADMIN_COOKIE) == admin_token
    r = cookie_client.post(
        "/api/study/demo/enter", json={"pid": "P", "consent": True}, headers={"origin": SAME}
    )
    assert r.status_code == 200


def test_a_configured_public_origin_is_this_sites(settings, admin_token):
    # behind a proxy that rewrites Host (docs/app.md): the public origin is listed in allowed_origins
    public = settings.model_copy(update={"allowed_origins": ["https://lab.example"]})
    with TestClient(create_app(public), follow_redirects=False) as c:
        c.cookies.set(ADMIN_COOKIE, admin_token)
        assert c.post("/api/studies/demo/close", headers={"origin": "https://lab.example"}).status_code == 200
        assert c.post("/api/studies/demo/open", headers={"origin": "https://evil.example"}).status_code == 403
    # a proxy that keeps Host (proxy_set_header Host $host) needs nothing: the Origin's host is the Host
    with TestClient(create_app(settings), base_url="https://lab.example", follow_redirects=False) as c:
        c.cookies.set(ADMIN_COOKIE, admin_token)
        assert c.post("/api/studies/demo/close", headers={"origin": "https://lab.example"}).status_code == 200


def test_reads_are_not_refused(cookie_client):
    r = cookie_client.get("/api/studies", headers={"origin": "http://evil.example"})
    assert r.status_code == 200  # a cross-origin page cannot read it (no CORS), and it changes nothing
