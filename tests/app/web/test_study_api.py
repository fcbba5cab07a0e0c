"""The participant's API through the app: entering, the passive task, resuming, isolation, admin."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.web.factory import create_app
from app.web.study import cookie_name

GOOD_DEVICE = {"renderer": "ANGLE (test GPU)", "width_px": 1280, "height_px": 800, "fps": 60.0, "key": " "}


def enter(client, study="demo", pid="PROLIFIC-1"):
    """Enter and pass the device check (steps.1): the view of the next step."""
    r = client.post(f"/api/study/{study}/enter", json={"pid": pid, "consent": True})
    assert r.status_code == 200, r.text
    assert r.json()["kind"] == "device"
    r = client.post(f"/api/study/{study}/device", json={"step": 1, **GOOD_DEVICE})
    assert r.status_code == 200 and r.json()["verdict"] == "pass", r.text
    return r.json()["view"]


def test_the_demo_study_is_open_on_a_fresh_server_and_nothing_is_stored_before_consent(client, admin_headers):
    info = client.get("/api/study/demo").json()
    assert info["open"] and not info["entered"] and info["consent"]["text"]
    assert client.get("/study/demo").status_code == 200
    r = client.post("/api/study/demo/enter", json={"pid": "x", "consent": False})
    assert r.status_code == 422 and "consent" in r.text
    assert client.get("/api/studies/demo/participants", headers=admin_headers).json() == []
    assert cookie_name("demo") not in client.cookies


def test_the_session_cookie_is_httponly_strict_and_the_token_is_not_stored(client):
    r = client.post("/api/study/demo/enter", json={"pid": "p", "consent": True})
    header = r.headers["set-cookie"]
    assert "HttpOnly" in header and "SameSite=strict" in header
    token = client.cookies[cookie_name("demo")]
    assert len(token) >= 43  # 256 bits, urlsafe base64
    participant = client.app.state.store.list_participants("demo")[0]
    assert participant.progress and token not in str(participant.progress)


def run_passive_trial(client, study="demo", response="left", rt_ms=420.0, timed_out=False):
    trial = client.post(f"/api/study/{study}/passive/next").json()
    assert set(trial) == {"id", "trial", "n_trials", "left", "right", "deadline_ms", "feedback"}
    answer = {
        "id": trial["id"],
        "response": None if timed_out else response,
        "rt_ms": rt_ms,
        "timed_out": timed_out,
    }
    ack = client.post(f"/api/study/{study}/passive/answer", json=answer)
    assert ack.status_code == 200, ack.text
    return trial, answer, ack.json()


def test_the_passive_task_stores_each_trial_once_and_resumes_after_a_reload(client):
    view = enter(client)
    assert view["kind"] == "instructions"
    view = client.post("/api/study/demo/advance", json={"step": view["step"]}).json()
    assert view["kind"] == "passive" and view["phase"] == "training" and view["feedback"]
    trial, answer, ack = run_passive_trial(client)
    assert ack["stored"] and ack["correct"] in (True, False)
    again = client.post("/api/study/demo/passive/answer", json=answer).json()
    assert again["duplicate"] and not again["stored"] and again["correct"] == ack["correct"]
    run_passive_trial(client, timed_out=True, rt_ms=None)
    shown = client.post("/api/study/demo/passive/next").json()  # shown, then the page reloads
    assert client.post("/api/study/demo/passive/next").json() == shown  # asking again: the same trial
    view = client.post("/api/study/demo/resume").json()
    assert view["trial"] == 2  # the demo repeats an interrupted trial
    repeat = client.post("/api/study/demo/passive/next").json()
    # repeated with the very pair shown before (a reload adds no evidence), and no more time than was left
    assert (repeat["left"], repeat["right"]) == (shown["left"], shown["right"]) and repeat["id"] != shown[
        "id"
    ]
    assert repeat["deadline_ms"] <= shown["deadline_ms"]
    store = client.app.state.store
    session_id = store.list_participants("demo")[0].progress["session_id"]
    trials = store.passive_trials(session_id)
    assert [t.id for t in trials] == [trial["id"], trials[1].id, shown["id"]]
    assert trials[0].rt_ms == 420.0 and trials[0].response == "left" and not trials[0].interrupted
    assert trials[1].timed_out and trials[1].response is None
    assert trials[2].interrupted and trials[2].response is None
    assert (list(trials[2].left_cues), list(trials[2].right_cues)) == (shown["left"], shown["right"])
    client.post(
        "/api/study/demo/passive/answer",
        json={"id": repeat["id"], "response": "left", "rt_ms": 1.0, "timed_out": False},
    ).raise_for_status()
    answered = store.passive_trials(session_id)[-1]
    assert answered.id == repeat["id"] and (answered.block, answered.trial) == (
        trials[2].block,
        trials[2].trial,
    )
    assert answered.correct_side == trials[2].correct_side and answered.draw == trials[2].draw


def test_a_test_block_gives_no_feedback_and_never_the_correct_side(client):
    enter(client)
    client.post("/api/study/demo/advance", json={"step": 2})
    for _ in range(6):
        run_passive_trial(client)
    view = client.get("/api/study/demo/view").json()
    assert view["phase"] == "test" and not view["feedback"] and view["deadline_ms"] in (500, 750)
    trial, _, ack = run_passive_trial(client)
    assert ack["correct"] is None
    assert "correct" not in str(trial) and "side" not in str(trial)


def test_one_participants_cookie_cannot_reach_another_or_another_study(settings, admin_headers):
    with TestClient(create_app(settings)) as a:
        enter(a)
        a.post("/api/studies", headers=admin_headers, data={"protocol": "demo", "study_id": "other"})
        token_a = a.cookies[cookie_name("demo")]
        with TestClient(a.app) as b:
            assert b.get("/api/study/demo/view").status_code == 401
            enter(b, pid="P2")
            b_trial = b.post("/api/study/demo/advance", json={"step": 2}).json()
            assert b_trial["kind"] == "passive"
            # a's token presented as the cookie of another study opens nothing there
            b.cookies.set(cookie_name("other"), token_a)
            assert b.get("/api/study/other/view").status_code == 403
            # b cannot answer a's trial: a's ids are not b's current trial
            a.post("/api/study/demo/advance", json={"step": 2})
            a_trial = a.post("/api/study/demo/passive/next").json()
            r = b.post(
                "/api/study/demo/passive/answer",
                json={"id": a_trial["id"], "response": "left", "rt_ms": 1, "timed_out": False},
            )
            assert r.status_code == 409
            assert b.post("/api/study/demo/enter", json={"pid": "x", "consent": True}).status_code == 200


def test_a_closed_study_says_so_and_admin_routes_need_the_token(client, admin_headers):
    assert client.get("/api/studies").status_code == 401
    assert client.post("/api/studies/demo/close", headers=admin_headers).json()["open"] is False
    r = client.post("/api/study/demo/enter", json={"pid": None, "consent": True})
    assert r.status_code == 403 and "closed" in r.text
    assert client.get("/api/study/nope").status_code == 404


@pytest.mark.parametrize(
    ("document", "names"),
    [
        ('{"format": "treasurehunt-protocol/1"}', "id"),
        ('{"format": "nope"}', "format must be"),
        ("- not\n- an object", "JSON object"),
        ("{broken", "neither JSON nor YAML"),
    ],
)
def test_a_bad_protocol_upload_is_refused_naming_the_field(client, admin_headers, document, names):
    r = client.post("/api/studies", headers=admin_headers, files={"file": ("p.json", document.encode())})
    assert r.status_code == 422 and names in r.json()["detail"]


def test_the_study_export_needs_the_token_and_holds_the_passive_log(client, admin_headers):
    import io
    import zipfile

    from sim.passive_log import read_passive_log

    enter(client)
    client.post("/api/study/demo/advance", json={"step": 2})
    run_passive_trial(client)
    assert client.get("/api/studies/demo/export.zip").status_code == 401
    r = client.get("/api/studies/demo/export.zip", headers=admin_headers)
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    names = zipfile.ZipFile(io.BytesIO(r.content)).namelist()
    assert "study-demo/psychds/dataset_description.json" in names
    (passive,) = [n for n in names if n.startswith("study-demo/passive/")]
    path = client.app.state.settings.data_dir / "p.jsonl"
    path.write_bytes(zipfile.ZipFile(io.BytesIO(r.content)).read(passive))
    log = read_passive_log(path)
    assert len(log.trials) == 1 and log.header["group"] == "moderate"
    assert "PROLIFIC-1" not in r.content.decode("latin-1")


def test_the_experimenter_sees_each_participants_progress(client, admin_headers):
    enter(client, pid="R-77")
    client.post("/api/study/demo/advance", json={"step": 2})
    run_passive_trial(client)
    (row,) = client.get("/api/studies/demo/participants", headers=admin_headers).json()
    assert row["pid"] == "R-77" and row["step_name"] == "passive-training" and row["trial"] == 1
    assert row["group"] == "moderate" and row["finished_at"] is None
    (study,) = [s for s in client.get("/api/studies", headers=admin_headers).json() if s["id"] == "demo"]
    assert study["participants"] == 1 and study["open"] and study["protocol"] == "demo"


def test_treasurehunt_fit_reads_a_participants_session_from_the_store_and_from_the_export(
    client, admin_headers, tmp_path
):
    import io
    import json
    import zipfile

    from app.cli import main

    enter(client)
    client.post("/api/study/demo/advance", json={"step": 2})
    for i in range(12):  # the demo's training and test blocks, some answers wrong
        run_passive_trial(client, response="left" if i % 3 else "right", rt_ms=300.0 + i)
    store = client.app.state.store
    session_id = store.list_participants("demo")[0].progress["session_id"]
    data_dir = client.app.state.settings.data_dir
    out = tmp_path / "from-store.json"
    assert (
        main(["fit", "passive", f"session:{session_id}", "--data-dir", str(data_dir), "--out", str(out)]) == 0
    )
    archive = zipfile.ZipFile(
        io.BytesIO(client.get("/api/studies/demo/export.zip", headers=admin_headers).content)
    )
    (name,) = [n for n in archive.namelist() if "/passive/" in n]
    exported = tmp_path / "exported.jsonl"
    exported.write_bytes(archive.read(name))
    out2 = tmp_path / "from-export.json"
    assert main(["fit", "passive", str(exported), "--out", str(out2)]) == 0
    a, b = json.loads(out.read_text()), json.loads(out2.read_text())
    assert a["schema"] == "treasurehunt.fit.passive/1" and a["levels"] == b["levels"]  # the same fit
    assert a["levels"], "the demo's test block was not fitted"
    assert (
        main(["fit", "passive", "session:" + "0" * 32, "--data-dir", str(data_dir), "--out", str(out)]) == 2
    )


def test_the_participant_reads_the_study_s_display_name_never_the_protocol_s_name(client, admin_headers):
    """The protocol's own name states the hypothesis: no answer a participant's page gets holds it."""
    from app.study.protocol import load_protocol

    paper = load_protocol("paper")
    assert "satisficing" in paper.name  # what must not reach a participant
    r = client.post("/api/studies", headers=admin_headers, data={"protocol": "paper", "study_id": "p1"})
    assert r.status_code == 201 and r.json()["name"] == paper.display_name == "Treasure hunt games"
    bodies = [client.get("/api/study/p1")]
    assert bodies[0].json()["name"] == "Treasure hunt games"
    bodies.append(client.post("/api/study/p1/enter", json={"pid": "P-NAME", "consent": True}))
    bodies.append(client.get("/api/study/p1/view"))
    assert bodies[-1].json()["study"] == "Treasure hunt games"
    for body in bodies:
        assert body.status_code == 200 and paper.name not in body.text and "satisficing" not in body.text
    # a study the experimenter names is read by that name
    client.post(
        "/api/studies", headers=admin_headers, data={"protocol": "paper", "study_id": "p2", "name": "Games"}
    )
    assert client.get("/api/study/p2").json()["name"] == "Games"
    # the demo a fresh server opens, likewise
    demo = load_protocol("demo")
    assert client.get("/api/study/demo").json()["name"] == demo.display_name != demo.name


def test_the_paper_s_instructions_say_the_practice_is_timed_too():
    from app.study.protocol import load_protocol

    for name in ("paper", "demo"):
        protocol = load_protocol(name)
        (first, *_) = [s for s in protocol.steps if s.kind == "instructions"]
        (practice, *_) = [s for s in protocol.steps if s.kind == "passive" and s.phase == "training"]
        assert "the practice too" in first.text and f"{practice.deadline_ms // 1000} seconds" in first.text
