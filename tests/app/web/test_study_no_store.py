"""A participant who agreed, then pressed Back and Forward: the browser must not answer the study page's
`GET /api/study/{id}` from its cache (it said `entered: false` and showed consent again). Every API answer,
a participant's and the experimenter's, errors too, says `Cache-Control: no-store`."""

from __future__ import annotations

from fastapi.testclient import TestClient

from app.web.study import cookie_name
from testkit.study_flow import pass_device_check


def test_every_participant_api_answer_is_no_store(client):
    answers = [client.get("/api/study/demo")]
    assert answers[0].json()["entered"] is False
    answers.append(client.post("/api/study/demo/enter", json={"pid": "BACK-FORWARD", "consent": True}))
    answers.append(pass_device_check(client, answers[-1].json()))
    answers.append(client.get("/api/study/demo"))  # what Forward must fetch again: now entered
    assert answers[-1].json()["entered"] is True
    answers.append(client.get("/api/study/demo/view"))
    answers.append(client.post("/api/study/demo/resume"))
    answers.append(client.post("/api/study/demo/advance", json={"step": answers[-1].json()["step"]}))
    answers.append(client.post("/api/study/demo/passive/next"))
    # refusals too: a stale error must not stand in for the next answer either
    answers.append(client.post("/api/study/demo/advance", json={"step": 99}))
    answers.append(client.get("/api/study/no-such-study"))
    stranger = TestClient(client.app)
    stranger.cookies.set(cookie_name("demo"), "a-guessed-token")
    answers.append(stranger.get("/api/study/demo/view"))
    assert all(r.status_code >= 400 for r in answers[-3:]), [r.status_code for r in answers[-3:]]
    for r in answers:
        assert r.headers.get("cache-control") == "no-store", (r.request.url, r.status_code)


def test_the_experimenter_s_api_answers_are_no_store_and_pages_are_left_alone(client, admin_headers):
    for path in ("/api/studies", "/api/studies/demo/participants", "/api/catalog", "/api/nothing-here"):
        assert client.get(path, headers=admin_headers).headers.get("cache-control") == "no-store", path
    assert client.get("/api/studies").headers.get("cache-control") == "no-store"  # 401 too
    assert client.get("/static/css/app.css").headers.get("cache-control") != "no-store"
