"""Each refusal of the study runner and of the hunts answers its own status, with the one error body; anything
else is a 500 that says nothing of the server (the handlers the app factory registers: app.web.errors)."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.live.hunts import HuntsUnavailable
from app.study.errors import InvalidInput, NotCurrent, Refused, StudyClosed, TooEarly
from app.web.factory import create_app

RAISED = {
    "closed": (StudyClosed("the study 'x' is closed"), 403, {}),
    "not-current": (NotCurrent("step 3 is not the current step"), 409, {}),
    "refused": (Refused("This participant ID has already completed the study."), 409, {}),
    "too-early": (TooEarly("advance in 1500 ms", 1500), 425, {"retry-after": "2", "retry-after-ms": "1500"}),
    "invalid": (InvalidInput("option must be 0..2, got 5"), 422, {}),
    "no-worker": (HuntsUnavailable("no hunt worker is running"), 503, {"retry-after": "5"}),
}


@pytest.fixture
def app(settings):
    app = create_app(settings)

    def boom(name: str) -> None:
        if name in RAISED:
            raise RAISED[name][0]
        if name == "value":
            raise ValueError("/srv/secret/path: not what a client should read")
        raise RuntimeError("/srv/secret/path")

    app.add_api_route("/test/raise/{name}", boom)
    return app


@pytest.mark.parametrize("name", list(RAISED))
def test_a_refusal_answers_its_status_with_its_sentence(app, name):
    exc, status, headers = RAISED[name]
    with TestClient(app) as client:
        r = client.get(f"/test/raise/{name}")
    assert r.status_code == status and r.json() == {"detail": str(exc)}
    assert {k: r.headers[k] for k in headers} == headers


@pytest.mark.parametrize("name", ["value", "other"])
def test_anything_else_is_an_internal_error_naming_nothing(app, name):
    with TestClient(app, raise_server_exceptions=False) as client:
        r = client.get(f"/test/raise/{name}")
    assert r.status_code == 500 and r.json() == {"detail": "internal error"}
