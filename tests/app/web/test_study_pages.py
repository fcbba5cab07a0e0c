"""One live page per participant: a participant who opens the study in a second tab (or a second browser)
to run trials in both, or to let one tab's trials time out unseen while answering in the other. The second
page is refused until the person chooses it; then the first is refused; a reload is the same tab; a page
that closes gives the study up. And per-participant completion codes, which a re-rolled or shared entry
cannot reuse."""

from __future__ import annotations

import csv
import io
import json
import re
import secrets
import zipfile

import pytest
import websockets.sync.client as wsc
from fastapi.testclient import TestClient
from websockets.exceptions import ConnectionClosed

from testkit.study_flow import cookie_header, participant_client, pass_device_check
from testkit.viser_probe.client import open_probe


def new_page() -> str:
    return secrets.token_hex(16)


def at(page: str | None) -> dict[str, str]:
    return {"X-Study-Page": page} if page else {}


def elsewhere(r) -> bool:
    return r.status_code == 409 and r.headers.get("X-Study-Page") == "elsewhere"


def enter_to_passive(client, page: str, pid: str = "TABS-1") -> dict:
    r = client.post("/api/study/demo/enter", json={"pid": pid, "consent": True}, headers=at(page))
    assert r.status_code == 200, r.text
    r = pass_device_check_at(client, r.json(), page)
    view = client.post("/api/study/demo/advance", json={"step": r["step"]}, headers=at(page)).json()
    assert view["kind"] == "passive", view
    return view


def pass_device_check_at(client, view, page):
    client.headers.update(at(page))
    try:
        r = pass_device_check(client, view)
    finally:
        client.headers.pop("X-Study-Page", None)
    assert r.status_code == 200, r.text
    return r.json()["view"]


def events(client, outcome=None):
    (p,) = client.app.state.store.list_participants("demo")
    found = client.app.state.store.participant_events(participant_id=p.id, kind="page")
    return [e.data["outcome"] for e in found if outcome is None or e.data["outcome"] == outcome]


def test_a_second_tab_runs_no_trial_until_the_person_chooses_it_and_then_the_first_runs_none(client):
    a, b = new_page(), new_page()
    enter_to_passive(client, a)
    trial = client.post("/api/study/demo/passive/next", headers=at(a)).json()
    # the second tab of the same browser (its cookie): refused, whatever it asks for
    r = client.post("/api/study/demo/resume", json={}, headers=at(b))
    assert elsewhere(r) and "another tab" in r.json()["detail"]
    for method, path in (("GET", "view"), ("POST", "passive/next"), ("POST", "active/start")):
        r = client.request(method, f"/api/study/demo/{path}", headers=at(b))
        assert elsewhere(r), (path, r.status_code, r.text)
    assert client.get("/api/study/demo/page", headers=at(b)).json() == {"live": False}
    assert client.get("/api/study/demo/page", headers=at(a)).json() == {"live": True}
    # the first tab goes on as if nothing happened: its trial is still current
    body = {"id": trial["id"], "response": "left", "rt_ms": 400.0, "timed_out": False}
    assert client.post("/api/study/demo/passive/answer", json=body, headers=at(a)).status_code == 200
    shown = client.post("/api/study/demo/passive/next", headers=at(a)).json()
    # the person clicks "Continue here" in the second tab: it runs the study; the trial the first showed
    # was cut by it (kept, marked interrupted), and the first tab is refused from now on
    r = client.post("/api/study/demo/resume", json={"takeover": True}, headers=at(b))
    assert r.status_code == 200, r.text
    assert elsewhere(client.post("/api/study/demo/passive/next", headers=at(a)))
    assert elsewhere(client.get("/api/study/demo/view", headers=at(a)))
    late = {"id": shown["id"], "response": "left", "rt_ms": 300.0, "timed_out": False}
    client.post("/api/study/demo/passive/answer", json=late, headers=at(a))  # from the page that lost it
    again = client.post("/api/study/demo/passive/next", headers=at(b)).json()
    assert again["trial"] == shown["trial"]  # the cut trial comes again in the live tab
    (p,) = client.app.state.store.list_participants("demo")
    rows = client.app.state.store.passive_trials(p.progress["session_id"])
    answered = [
        r for r in rows if r.response is not None and r.trial == shown["trial"] and r.phase == "training"
    ]
    assert answered == []  # the answer from the page that had lost the study counted for nothing
    assert [r.interrupted for r in rows if r.trial == shown["trial"]] == [True]
    assert events(client) == ["refused", "took over"]  # the second load refused, then its click
    # a client that never sends a page id (a script) is one more page: refused too while a page runs
    assert elsewhere(client.get("/api/study/demo/view"))


def test_a_reload_is_the_same_tab_and_a_closed_tab_gives_the_study_up(any_db_client):
    client = any_db_client  # SQLite, and PostgreSQL when TREASUREHUNT_TEST_POSTGRES_URL is set
    a = new_page()
    enter_to_passive(client, a)
    # a reload: a new page id naming the one it replaces (sessionStorage), no click needed
    a2 = new_page()
    r = client.post("/api/study/demo/resume", json={"previous": a}, headers=at(a2))
    assert r.status_code == 200, r.text
    assert elsewhere(client.get("/api/study/demo/view", headers=at(a)))  # the old load is gone
    # naming a page that is not the live one is no way in
    c = new_page()
    assert elsewhere(client.post("/api/study/demo/resume", json={"previous": a}, headers=at(c)))
    # the live tab closes (its keepalive release at pagehide): the next page runs at once
    assert client.post("/api/study/demo/page/release", json={"page": c}).status_code == 204  # not live: no-op
    assert elsewhere(client.post("/api/study/demo/resume", json={}, headers=at(c)))
    assert client.post("/api/study/demo/page/release", json={"page": a2}).status_code == 204
    assert client.post("/api/study/demo/resume", json={}, headers=at(c)).status_code == 200
    assert events(client, "took over") == []


def test_page_ids_are_checked_and_named(client):
    a = new_page()
    enter_to_passive(client, a)
    for bad in ("x" * 32, "ABCDEF" * 6, "0" * 31):
        r = client.post("/api/study/demo/resume", json={"previous": bad}, headers=at(a))
        assert r.status_code == 422 and "previous must be 32 hexadecimal digits" in r.text, r.text
        r = client.post("/api/study/demo/resume", json={}, headers=at(bad))
        assert r.status_code == 422 and "page must be 32 hexadecimal digits" in r.text, r.text
    assert client.get("/api/study/demo/view", headers=at(a)).status_code == 200  # nothing changed


def test_another_browser_entering_by_the_recruitment_id_takes_over(client):
    a = new_page()
    r = client.post("/api/study/demo/enter", json={"pid": "MOVED-1", "consent": True}, headers=at(a))
    assert r.status_code == 200
    laptop = TestClient(client.app)  # the person moves to another computer and enters with their id
    b = new_page()
    r = laptop.post("/api/study/demo/enter", json={"pid": "MOVED-1", "consent": True}, headers=at(b))
    assert r.status_code == 200, r.text
    assert laptop.get("/api/study/demo/view", headers=at(b)).status_code == 200
    assert events(client) == ["took over"]
    assert client.get("/api/study/demo/view", headers=at(a)).status_code == 401  # that session ended


def test_agreeing_again_in_a_tab_of_the_same_browser_is_a_second_tab(client):
    a, b = new_page(), new_page()
    enter_to_passive(client, a)
    r = client.post("/api/study/demo/enter", json={"pid": "TABS-1", "consent": True}, headers=at(b))
    assert elsewhere(r)
    assert "treasurehunt_p_demo" in r.headers.get("set-cookie", "")  # the browser keeps its session
    assert client.post("/api/study/demo/passive/next", headers=at(a)).status_code == 200
    assert len(client.app.state.store.list_participants("demo")) == 1


HUNT_ONLY = {
    "format": "treasurehunt-protocol/1",
    "id": "hunt-pages",
    "name": "a hunt",
    "groups": [{"name": "only", "passive_test_deadline_ms": 1000}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "active", "name": "hunt", "conditions": [{"condition": "none", "horizon_s": 30}]},
    ],
}


def test_the_hunt_and_its_view_take_only_the_live_page(local_server, admin_headers):
    with participant_client(local_server.url) as client:
        files = {"file": ("hunt.json", json.dumps(HUNT_ONLY).encode())}
        r = client.post("/api/studies", headers=admin_headers, data={"study_id": "hp"}, files=files)
        assert r.status_code == 201, r.text
        a, b = new_page(), new_page()
        r = client.post("/api/study/hp/enter", json={"pid": "H-1", "consent": True}, headers=at(a))
        assert r.json()["kind"] == "active"
        assert elsewhere(client.post("/api/study/hp/active/start", headers=at(b)))
        started = client.post("/api/study/hp/active/start", headers=at(a))
        assert started.status_code == 200, started.text
        assert started.json()["viser_path"] == f"/ws/study/hp/viser?page={a}"
        headers = {"Cookie": cookie_header(client)}
        for page, served in ((b, False), (None, False), (a, True)):
            url = f"{local_server.ws_url}/ws/study/hp" + (f"?page={page}" if page else "")
            with wsc.connect(url, additional_headers=headers, origin=local_server.url) as ws:
                if served:
                    assert json.loads(ws.recv(timeout=10))["type"] == "hud"
                else:
                    with pytest.raises(ConnectionClosed) as closed:
                        ws.recv(timeout=10)
                    assert closed.value.rcvd.code == 4409, page
        # the first-person view's relay: the other page's view gets nothing, the live page's gets the scene
        view_url = local_server.ws_url + "/ws/study/hp/viser"
        with open_probe(f"{view_url}?page={b}", extra_headers=headers, origin=local_server.url) as other:
            other.wait_closed(timeout_s=10)
            assert not any(n.startswith("/floor") for n in other.nodes)
        with open_probe(
            local_server.ws_url + started.json()["viser_path"], extra_headers=headers, origin=local_server.url
        ) as live:
            live.wait_for(lambda s: "/floor" in s.nodes, timeout_s=20)


PER_PARTICIPANT = {
    "format": "treasurehunt-protocol/1",
    "id": "codes",
    "name": "per-participant codes",
    "groups": [{"name": "only", "passive_test_deadline_ms": 1000}],
    "steps": [
        {"kind": "consent", "title": "Consent", "text": "Agree?"},
        {"kind": "instructions", "title": "Read", "text": "That is all."},
    ],
    "completion": {"code": "LAB7", "per_participant": True, "redirect_url": "/thanks?cc={code}"},
}


def test_each_participant_gets_a_completion_code_of_their_own_kept_at_reloads_and_exported(
    client, admin_headers
):
    files = {"file": ("codes.json", json.dumps(PER_PARTICIPANT).encode())}
    r = client.post("/api/studies", files=files, data={"study_id": "codes"}, headers=admin_headers)
    assert r.status_code == 201, r.text
    codes = []
    for pid in ("C-1", "C-2", "C-3"):
        person = TestClient(client.app)
        view = person.post("/api/study/codes/enter", json={"pid": pid, "consent": True}).json()
        done = person.post("/api/study/codes/advance", json={"step": view["step"]}).json()
        assert done["kind"] == "done"
        code = done["completion_code"]
        assert re.fullmatch(r"LAB7-[A-HJ-NP-Z2-9]{10}", code), code
        assert done["redirect_url"] == f"/thanks?cc={code}"
        assert person.get("/api/study/codes/view").json()["completion_code"] == code  # the same at a reload
        codes.append(code)
    assert len(set(codes)) == 3
    r = client.get("/api/studies/codes/export.zip", headers=admin_headers)
    zipped = zipfile.ZipFile(io.BytesIO(r.content))
    name = next(n for n in zipped.namelist() if n.endswith("participants.csv"))
    rows = list(csv.DictReader(io.StringIO(zipped.read(name).decode())))
    assert sorted(row["completion_code"] for row in rows) == sorted(codes)
    # a protocol without per_participant shows its one code, and stores none
    demo = TestClient(client.app)
    demo.post("/api/study/demo/enter", json={"pid": "D-1", "consent": True})
    (p,) = client.app.state.store.list_participants("demo")
    assert p.completion_code is None


def test_the_export_counts_second_pages_and_takeovers(client, admin_headers):
    a, b = new_page(), new_page()
    enter_to_passive(client, a)
    assert elsewhere(client.post("/api/study/demo/resume", json={}, headers=at(b)))
    assert client.post("/api/study/demo/resume", json={"takeover": True}, headers=at(b)).status_code == 200
    r = client.get("/api/studies/demo/export.zip", headers=admin_headers)
    zipped = zipfile.ZipFile(io.BytesIO(r.content))
    name = next(n for n in zipped.namelist() if n.endswith("participants.csv"))
    (row,) = csv.DictReader(io.StringIO(zipped.read(name).decode()))
    assert (row["second_pages"], row["page_takeovers"]) == ("1", "1")
