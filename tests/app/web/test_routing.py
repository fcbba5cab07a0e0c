"""Sticky routing by cookie: each app instance pins the client to itself with
`th_instance=<worker_id>` unless the request already carries exactly that value, so a participant pinned to
a dead instance is pinned again by the one nginx sends them to. One instance (no worker id): no cookie."""

from __future__ import annotations

from http.cookies import SimpleCookie

import pytest
from fastapi.testclient import TestClient

from app.web.factory import create_app
from app.web.routing import INSTANCE_COOKIE, INSTANCE_COOKIE_MAX_AGE_S


@pytest.fixture
def instance_b(settings):
    with TestClient(create_app(settings.model_copy(update={"worker_id": "b", "hunt_workers": 0}))) as c:
        yield c


def _pins(response) -> list[SimpleCookie]:
    """The th_instance cookies a response sets (parsed)."""
    found = []
    for header in response.headers.get_list("set-cookie"):
        cookie: SimpleCookie = SimpleCookie()
        cookie.load(header)
        if INSTANCE_COOKIE in cookie:
            found.append(cookie)
    return found


def test_a_request_without_the_cookie_is_pinned_with_its_attributes(instance_b):
    r = instance_b.get("/api/catalog")
    assert r.status_code == 200
    [cookie] = _pins(r)
    morsel = cookie[INSTANCE_COOKIE]
    assert morsel.value == "b"
    assert morsel["path"] == "/" and morsel["samesite"] == "Lax" and morsel["httponly"]
    assert int(morsel["max-age"]) == INSTANCE_COOKIE_MAX_AGE_S
    assert not morsel["secure"]  # plain http: a Secure cookie would never come back


def test_the_pinned_client_is_not_told_again(instance_b):
    assert _pins(instance_b.get("/api/catalog"))  # the client keeps the cookie
    assert instance_b.cookies.get(INSTANCE_COOKIE) == "b"
    for path in ("/api/catalog", "/", "/study/demo", "/api/study/demo"):
        r = instance_b.get(path)
        assert r.status_code == 200, path
        assert _pins(r) == [], path


def test_a_client_pinned_to_a_dead_instance_is_pinned_again(instance_b):
    # nginx sent a participant pinned to `a` (dead) to this instance, the backup of a's upstream
    r = instance_b.post(
        "/api/study/demo/enter", json={"pid": "P1", "consent": True}, headers={"cookie": "th_instance=a"}
    )
    assert r.status_code == 200, r.text
    [cookie] = _pins(r)
    assert cookie[INSTANCE_COOKIE].value == "b"
    # the study's own cookie is still set beside it
    assert any(name.startswith("treasurehunt_") for name in r.cookies)
    assert instance_b.cookies.get(INSTANCE_COOKIE) == "b"
    assert _pins(instance_b.get("/api/study/demo/view")) == []


def test_errors_and_refusals_pin_too(instance_b):
    # a 404, a 422, and a cross-origin write refused by SameOriginWrites (the outer middleware answers)
    assert _pins(instance_b.get("/api/sessions/nope", headers={"Authorization": "Bearer x"}))
    instance_b.cookies.clear()
    r = instance_b.post("/api/study/demo/enter", json={"pid": "P1"})
    assert r.status_code == 422 and _pins(r)
    instance_b.cookies.clear()
    r = instance_b.post(
        "/api/study/demo/enter",
        json={"pid": "P1", "consent": True},
        headers={"origin": "http://evil.example"},
    )
    assert r.status_code == 403 and _pins(r)


def test_https_behind_the_proxy_gets_a_secure_cookie(settings):
    app = create_app(settings.model_copy(update={"worker_id": "a", "hunt_workers": 0}))
    with TestClient(app, base_url="https://testserver") as c:
        [cookie] = _pins(c.get("/api/catalog"))
    assert cookie[INSTANCE_COOKIE].value == "a" and cookie[INSTANCE_COOKIE]["secure"]


def test_one_instance_sets_no_cookie(settings):
    with TestClient(create_app(settings.model_copy(update={"hunt_workers": 0}))) as c:
        left = {"cookie": "th_instance=a"}  # left from a deployment with several
        entered = c.post("/api/study/demo/enter", json={"pid": "P1", "consent": True}, headers=left)
        for r in (c.get("/api/catalog"), c.get("/api/catalog", headers=left), entered):
            assert r.status_code == 200
            assert _pins(r) == []
