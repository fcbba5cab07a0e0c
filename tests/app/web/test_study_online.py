"""The conventions of online studies, through the app: the device step and its policy, the recruitment
service's parameters and the completion redirect, attention checks scored on the server, a debrief, the
experimenter's pilot mode (left out of exports by default), fullscreen exits stamped by the server, and the
texts a participant reads (a hunt's duration, the class buttons, a hunt restarted after a reload)."""

from __future__ import annotations

import csv
import io
import json
import zipfile
from datetime import UTC, datetime

import pytest
from fastapi.testclient import TestClient

from app.study.protocol import ProtocolError, load_protocol, parse_protocol
from app.study.steps.active import duration_text, human_label
from app.web.factory import create_app
from app.web.study import cookie_name
from testkit.study_flow import walk_to_active

GPU = {"renderer": "ANGLE (NVIDIA GeForce RTX 3060 Direct3D11)", "width_px": 1280, "height_px": 800}
PROLIFIC = {"PROLIFIC_PID": "5f3a9c2b1d7e4a0012345678", "STUDY_ID": "study-abc", "SESSION_ID": "sess-9z8y7x"}


def upload(client, admin_headers, document: dict, study_id: str) -> None:
    files = {"file": ("p.json", json.dumps(document).encode())}
    r = client.post("/api/studies", headers=admin_headers, files=files, data={"study_id": study_id})
    assert r.status_code == 201, r.text


def demo_with(**changes) -> dict:
    document = load_protocol("demo").to_document()
    for index, update in changes.get("steps", {}).items():
        document["steps"][index].update(update)
    document.update({k: v for k, v in changes.items() if k != "steps"})
    return document


def enter(client, study="demo", **body):
    r = client.post(f"/api/study/{study}/enter", json={"consent": True, **body})
    assert r.status_code == 200, r.text
    return r.json()


def device(client, study="demo", **report):
    body = {"step": 1, **GPU, "fps": 60.0, "key": " "} | report
    return client.post(f"/api/study/{study}/device", json=body)


# -- the device step ----------------------------------------------------------------------------------


def test_the_device_step_judges_the_renderer_itself_and_stores_every_check_stamped(client):
    view = enter(client)
    assert view["kind"] == "device" and view["policy"] == "warn" and view["min_width_px"] == 800
    before = datetime.now(UTC)
    # a page claiming nothing: the server reads SwiftShader as software rendering (the demo: warn)
    r = device(
        client, renderer="ANGLE (Google, Vulkan 1.3.0 (SwiftShader Device (Subzero)), SwiftShader driver)"
    )
    assert r.status_code == 200
    answer = r.json()
    assert answer["verdict"] == "warn" and "without a graphics card" in answer["problems"][0]
    # in plain words: no renderer string on the participant's page (the stored report keeps it)
    assert "SwiftShader" not in answer["problems"][0] and "hardware acceleration" in answer["problems"][0]
    assert answer["view"]["kind"] == "instructions"  # warn: shown, then on
    store = client.app.state.store
    (p,) = store.list_participants("demo")
    (event,) = store.participant_events(participant_id=p.id)
    assert event.kind == "device" and event.step == 1 and event.data["software"] is True
    assert "SwiftShader" in event.data["renderer"]
    assert event.data["width_px"] == 1280 and event.data["fps"] == 60.0 and event.data["verdict"] == "warn"
    assert before <= event.created_at <= datetime.now(UTC)  # the server's clock
    assert device(client).status_code == 409  # the step is passed: a second report is not current


@pytest.mark.parametrize(
    ("report", "problem"),
    [
        ({"width_px": 640, "height_px": 480}, "the window is 640×480 px"),
        ({"fps": 6.5}, "draws 6 frames a second"),
        ({"key": None}, "no key press"),
        ({"renderer": None}, "cannot draw the 3D view"),
        ({"renderer": "llvmpipe (LLVM 15.0.6, 256 bits)"}, "without a graphics card"),
    ],
)
def test_a_refusing_device_step_keeps_the_participant_until_the_device_is_fit(
    client, admin_headers, report, problem
):
    upload(client, admin_headers, demo_with(steps={1: {"policy": "refuse"}}), "strict")
    enter(client, "strict")
    answer = device(client, "strict", **report).json()
    assert answer["verdict"] == "refuse" and any(problem in p for p in answer["problems"]), answer
    assert answer["view"]["kind"] == "device"  # still there: fix it and check again
    answer = device(client, "strict").json()
    assert (
        answer["verdict"] == "pass" and answer["problems"] == [] and answer["view"]["kind"] == "instructions"
    )
    events = client.app.state.store.participant_events(study_id="strict", kind="device")
    assert [e.data["verdict"] for e in events] == ["refuse", "pass"]


def test_an_allowing_device_step_records_the_problems_and_moves_on(client, admin_headers):
    upload(client, admin_headers, demo_with(steps={1: {"policy": "allow"}}), "lenient")
    enter(client, "lenient")
    answer = device(client, "lenient", width_px=500).json()
    assert answer["verdict"] == "allow" and answer["view"]["kind"] == "instructions"


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"width_px": -1}, "width_px"),
        ({"fps": "fast"}, "fps"),
        ({"renderer": "x" * 301}, "renderer"),
        ({"gpu_truth": 1}, "gpu_truth"),
    ],
)
def test_a_bad_device_report_is_refused_naming_the_field(client, body, field):
    enter(client)
    r = device(client, **body)
    assert r.status_code == 422 and field in r.text


# -- recruitment, completion, pilot ---------------------------------------------------------------------


def test_prolifics_parameters_are_kept_and_the_end_redirects_with_the_recruitment_id(client, admin_headers):
    document = demo_with(
        completion={
            "code": "C0DE42",
            "redirect_url": "https://app.prolific.com/submissions/complete?cc={code}&p={PROLIFIC_PID}&s={SESSION_ID}",
        }
    )
    document["steps"] = [document["steps"][0], {"kind": "debrief", "text": "That was it.", "comments": True}]
    upload(client, admin_headers, document, "prolific")
    view = enter(client, "prolific", recruitment=PROLIFIC)
    assert view["kind"] == "debrief" and view["comments"]
    store = client.app.state.store
    (p,) = store.list_participants("prolific")
    assert p.recruitment == PROLIFIC and p.external_pid == PROLIFIC["PROLIFIC_PID"]
    done = client.post("/api/study/prolific/debrief", json={"step": 1, "comment": "fine, thanks"}).json()
    assert done["kind"] == "done" and done["completion_code"] == "C0DE42"
    assert done["redirect_url"] == (
        "https://app.prolific.com/submissions/complete?cc=C0DE42&p=5f3a9c2b1d7e4a0012345678&s=sess-9z8y7x"
    )
    (comment,) = store.participant_events(participant_id=p.id, kind="debrief")
    assert comment.data == {"comment": "fine, thanks"}
    # the export keeps none of the recruitment service's ids
    r = client.get("/api/studies/prolific/export.zip", headers=admin_headers)
    text = r.content.decode("latin-1")
    assert PROLIFIC["PROLIFIC_PID"] not in text and PROLIFIC["SESSION_ID"] not in text


def test_placeholders_are_url_encoded_and_a_bad_redirect_is_refused(client, admin_headers):
    document = demo_with(completion={"redirect_url": "/?pid={pid}"})
    document["steps"] = [document["steps"][0], {"kind": "debrief", "text": "Bye."}]
    upload(client, admin_headers, document, "encoded")
    enter(client, "encoded", pid="a&b=c d")
    done = client.post("/api/study/encoded/debrief", json={"step": 1}).json()
    assert done["redirect_url"] == "/?pid=a%26b%3Dc%20d" and done["completion_code"] is None
    for url in ("javascript:alert(1)", "//evil.example/x", "ftp://x", "/?who={EMAIL}"):
        with pytest.raises(ProtocolError, match="redirect_url"):
            parse_protocol(demo_with(completion={"redirect_url": url}), "bad.json")


@pytest.mark.parametrize(
    ("recruitment", "status"),
    [({"EMAIL": "a@b.c"}, 422), ({"PROLIFIC_PID": "x" * 201}, 422), ({"STUDY_ID": 5}, 422)],
)
def test_unknown_or_bad_recruitment_parameters_are_refused(client, recruitment, status):
    r = client.post("/api/study/demo/enter", json={"consent": True, "recruitment": recruitment})
    assert r.status_code == status and client.app.state.store.list_participants("demo") == []


def test_pilot_mode_is_the_experimenters_and_its_data_is_left_out_of_exports_by_default(
    settings, admin_headers, admin_token
):
    with TestClient(create_app(settings)) as client:
        r = client.post("/api/study/demo/enter", json={"consent": True, "pilot": True})
        assert r.status_code == 403 and "experimenter" in r.text
        client.post("/api/studies/demo/close", headers=admin_headers)
        client.post("/admin/login", data={"token": admin_token})  # the admin cookie
        assert client.get("/api/study/demo").json()["experimenter"] is True
        view = enter(client, pilot=True)  # a closed study can be previewed
        assert view["pilot"] is True
        assert device(client).json()["view"]["pilot"] is True
        client.post("/api/studies/demo/open", headers=admin_headers)
        other = TestClient(client.app)  # another browser (no second lifespan: it would close the store)
        enter(other, pid="REAL-PERSON-1")
        device(other)
        people = client.app.state.store.list_participants("demo")
        assert [p.pilot for p in people] == [True, False]
        assert people[1].group == "moderate"  # the pilot counted for no group's balance

        def participants_csv(query: str) -> list[dict]:
            r = client.get(f"/api/studies/demo/export.zip{query}", headers=admin_headers)
            zf = zipfile.ZipFile(io.BytesIO(r.content))
            manifest = json.loads(zf.read("study-demo/manifest.json"))
            rows = list(csv.DictReader(io.StringIO(zf.read("study-demo/csv/participants.csv").decode())))
            return rows, manifest

        rows, manifest = participants_csv("")
        assert [r["id"] for r in rows] == [people[1].id] and manifest["counts"][
            "pilot_participants_left_out"
        ] == 1
        assert manifest["counts"]["sessions"] == 1  # the pilot's session is left out too
        rows, manifest = participants_csv("?include_pilot=true")
        assert [(r["id"], r["pilot"]) for r in rows] == [(people[0].id, "true"), (people[1].id, "false")]
        assert manifest["counts"]["pilot_participants_left_out"] == 0


# -- attention checks ---------------------------------------------------------------------------------


def test_an_attention_check_is_scored_on_the_server_and_never_shows_its_answer(client, admin_headers):
    view = walk_to_active(client)  # study_flow answers the demo's attention check with option 0 (wrong)
    assert view["kind"] == "active"
    store = client.app.state.store
    (p,) = store.list_participants("demo")
    (event,) = store.participant_events(participant_id=p.id, kind="attention")
    assert event.data == {"name": "attention-1", "option": 0, "answer": "The first answer", "correct": False}
    other = TestClient(client.app)  # another browser
    enter(other, pid="B")
    device(other)
    other.post("/api/study/demo/advance", json={"step": 2})
    for _ in range(12):
        trial = other.post("/api/study/demo/passive/next").json()
        answer = {"id": trial["id"], "response": "left", "rt_ms": 300.0, "timed_out": False}
        other.post("/api/study/demo/passive/answer", json=answer).raise_for_status()
    shown = other.get("/api/study/demo/view").json()
    assert shown["kind"] == "attention" and set(shown) >= {"question", "options"}
    assert "answer" not in shown and "correct" not in json.dumps(shown)
    bad = other.post("/api/study/demo/attention", json={"step": 5, "option": 7})
    assert bad.status_code == 422 and "option" in bad.text
    assert other.post("/api/study/demo/attention", json={"step": 4, "option": 2}).status_code == 409
    assert (
        other.post("/api/study/demo/attention", json={"step": 5, "option": 2}).json()["kind"]
        == "instructions"
    )
    r = client.get("/api/studies/demo/export.zip", headers=admin_headers)
    zf = zipfile.ZipFile(io.BytesIO(r.content))
    rows = {
        r["id"]: r for r in csv.DictReader(io.StringIO(zf.read("study-demo/csv/participants.csv").decode()))
    }
    assert rows[p.id]["attention_correct"] == "0" and rows[p.id]["attention_checks"] == "1"
    assert [r["attention_correct"] for r in rows.values()] == ["0", "1"]
    assert {r["device_verdict"] for r in rows.values()} == {"pass"}
    events = list(csv.DictReader(io.StringIO(zf.read("study-demo/csv/participant_events.csv").decode())))
    assert [e["kind"] for e in events].count("attention") == 2


# -- the hunt's start, fullscreen, a reload ------------------------------------------------------------


def test_the_hunts_texts_fullscreen_exits_and_a_restart_that_explains_itself(client):
    view = walk_to_active(client)
    assert view["duration_text"] == "30 seconds" and "minutes" not in view["duration_text"]
    assert view["class_labels"] == ["Treasure", "Not a treasure"] and view["fullscreen"] is True
    assert view["notice"] is None
    client.post("/api/study/demo/active/start").raise_for_status()
    before = datetime.now(UTC)
    for state in ("enter", "exit", "enter"):
        assert client.post("/api/study/demo/fullscreen", json={"state": state}).status_code == 204
    assert client.post("/api/study/demo/fullscreen", json={"state": "maybe"}).status_code == 422
    store = client.app.state.store
    events = store.participant_events(kind="fullscreen")
    assert [e.data["state"] for e in events] == ["enter", "exit", "enter"]
    assert all(before <= e.created_at <= datetime.now(UTC) and "hunt_t_s" in e.data for e in events)
    assert all(e.step == view["step"] for e in events)
    # the page reloads mid-hunt: the repeated hunt's start says why it starts again, once
    again = client.post("/api/study/demo/resume").json()
    assert again["kind"] == "active" and "starts again from the beginning" in again["notice"]
    client.post("/api/study/demo/active/start").raise_for_status()
    assert client.get("/api/study/demo/view").json()["notice"] is None
    client.cookies.delete(cookie_name("demo"))
    assert client.post("/api/study/demo/fullscreen", json={"state": "exit"}).status_code == 401


def test_durations_and_labels_read_as_a_participant_reads_them():
    assert [duration_text(s) for s in (30, 1, 59.6, 60, 90, 600, 61)] == [
        "30 seconds",
        "1 second",
        "1 minute",
        "1 minute",
        "1 minute 30 seconds",
        "10 minutes",
        "1 minute 1 second",
    ]
    assert [human_label(v) for v in ("treasure", "not-treasure", "red_herring")] == [
        "Treasure",
        "Not a treasure",
        "Red herring",
    ]
