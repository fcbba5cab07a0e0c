"""Every fit on a study's data, from the store (`study:ID`) and from its export folder: the demo protocol
(its hunt cut to a few seconds, from a drawn start) played through the real server by scripted
participants, one of whom reloads mid-trial (an episode stopped before its first step) and one excluded;
then `fit fog|money|lag|passive` run on it, label what they fit by participant and group, and count what
they skip."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import app.study
from app.cli import main
from app.exports.study import export_study
from app.store import Store, database_url_for
from app.web.settings import Settings
from testkit.server import LiveServer
from testkit.study_flow import participant_client, play_hunt, walk_to_active

TOKEN = "fit-study-experimenter-token-0123456"
STUDY = "fitdemo"
HUNT_S = 6  # the demo's 30 s hunt, shortened: the hunts run in real time


def _protocol() -> dict:
    demo = json.loads((Path(app.study.__file__).parent / "protocols" / "demo.json").read_text("utf-8"))
    demo["id"] = STUDY
    (active,) = [s for s in demo["steps"] if s["kind"] == "active"]
    assert "start_region" not in active  # the default: a start pose drawn from the hunt's key
    active["conditions"] = [{"condition": "fog", "horizon_s": HUNT_S}]
    return demo


@pytest.fixture(scope="module")
def played(tmp_path_factory):
    """The study played: P1 reloads during the hunt's start then plays it again, P2 plays, P3 is
    excluded after the passive task. Returns the data folder and the study's export folder."""
    root = tmp_path_factory.mktemp("study")
    data = root / "data"
    server = LiveServer(Settings(data_dir=data, admin_token=TOKEN, hunt_workers=0)).start()
    try:
        with participant_client(server.url) as admin:
            r = admin.post(
                "/api/studies",
                headers={"Authorization": f"Bearer {TOKEN}"},
                data={"study_id": STUDY},
                files={"file": ("demo.json", json.dumps(_protocol()).encode())},
            )
            assert r.status_code == 201, r.text
        store = server.app.state.store
        outcomes = []
        for pid in ("P1", "P2"):
            with participant_client(server.url) as client:
                walk_to_active(client, STUDY, pid)
                participant_id = store.participant_by_pid(STUDY, pid).id
                if pid == "P1":  # the page reloads before the first step: that hunt is stopped, repeated
                    client.post(f"/api/study/{STUDY}/active/start").raise_for_status()
                    view = client.post(f"/api/study/{STUDY}/resume").raise_for_status().json()
                    assert view["kind"] == "active"
                outcomes.append(play_hunt(server, client, STUDY, participant_id))
                assert client.get(f"/api/study/{STUDY}/view").json()["kind"] != "active"
        assert any(o["classified"] for o in outcomes), "no scripted participant classified a target"
        with participant_client(server.url) as client:
            view = client.post(f"/api/study/{STUDY}/enter", json={"pid": "P3", "consent": True}).json()
            assert view["kind"] != "done"
        store.exclude_participant(store.participant_by_pid(STUDY, "P3").id, by="test", reason="a test")
        export = root / "export"
        export_study(store, STUDY, export)
    finally:
        server.stop()
    return data, export


def fit(capsys, analysis: str, source, out: Path, *extra) -> tuple[dict, str]:
    capsys.readouterr()
    assert main(["fit", analysis, str(source), "--out", str(out), *map(str, extra)]) == 0
    return json.loads(out.read_text()), capsys.readouterr().out


def _labels(data: Path) -> dict[str, tuple[str, str | None]]:
    """participant id -> (external pid, group), read from the store as the fits' labels name them."""
    with Store(database_url_for(str(data), None)) as store:
        return {p.id: (p.external_pid, p.group) for p in store.list_participants(STUDY)}


def test_the_study_logs_hold_the_stopped_hunt_and_a_drawn_start(played):
    from app.exports.study_logs import export_logs, study_logs

    data, export = played
    with Store(database_url_for(str(data), None)) as store:
        logs = study_logs(store, STUDY)
    assert logs.participants == 2 and logs.left_out["excluded"] == 1
    reasons = sorted((e.n_steps > 0, e.end_reason) for e in logs.episodes)
    assert reasons == [(False, "stopped"), (True, "time_up"), (True, "time_up")]
    people = _labels(data)
    assert {people[e.label.participant][0] for e in logs.episodes} == {"P1", "P2"}
    assert all(e.label.group == people[e.label.participant][1] for e in logs.episodes)
    assert all(e.label.condition == "fog" for e in logs.episodes)
    header = json.loads(logs.episodes[-1].lines[0])
    assert header["start_pose"] != [1.0, 1.0, header["start_pose"][2]]  # not human-study's fixed start
    exported = export_logs(export)
    assert [f.label for f in exported.episodes] == [e.label for e in logs.episodes]
    assert [f.label for f in exported.passive] == [p.label for p in logs.passive]


@pytest.mark.parametrize("where", ["store", "export"])
def test_fit_fog_replays_the_study_hunts_from_their_drawn_starts_and_counts_the_skipped(
    played, where, tmp_path, capsys
):
    data, export = played
    source = [f"study:{STUDY}", "--data-dir", data] if where == "store" else [export]
    doc, out = fit(capsys, "fog", source[0], tmp_path / "p.json", *source[1:], "--k-grid", "20,40")
    report = json.loads((tmp_path / "p.report.json").read_text())
    assert doc["strategy"] == "adaptive-switch"
    assert report["n_episodes"] == 2 and report["skipped"]["n_skipped"] == 1
    (reason,) = report["skipped"]["by_reason"]
    assert reason.startswith("no steps")
    people = _labels(data)
    assert {people[r["participant"]][0] for r in report["episodes"]} == {"P1", "P2"}
    assert {people[r["participant"]][0] for r in report["participants"]} == {"P1", "P2"}
    assert all(r["group"] == people[r["participant"]][1] for r in report["participants"])
    assert "skipped 1 of 3 episodes: 1 no steps" in out
    assert report["sources"][0]["left_out_participants"]["excluded"] == 1


@pytest.mark.parametrize("where", ["store", "export"])
def test_fit_money_and_lag_run_on_the_study_and_count_the_skipped(played, where, tmp_path, capsys):
    data, export = played
    source = [f"study:{STUDY}", "--data-dir", data] if where == "store" else [export]
    doc, out = fit(capsys, "money", source[0], tmp_path / "m.json", *source[1:], "--bootstrap", "5")
    assert doc["skipped"]["n_skipped"] == 1 and "skipped 1 of 3 episodes" in out
    assert sum(r["n_episodes"] for r in doc["participants"]) == 2
    assert sum(r["n_decisions"] for r in doc["participants"]) == doc["conditions"]["fog"]["n_decisions"]
    doc, out = fit(capsys, "lag", source[0], tmp_path / "l.json", *source[1:])
    assert doc["skipped"]["n_skipped"] == 1 and "skipped 1 of 3 episodes" in out
    assert doc["conditions"]["fog"]["episodes"] == 2
    groups = {g for pid, g in _labels(data).values() if pid in ("P1", "P2")}
    assert {r["group"] for r in doc["participants"]} == groups


@pytest.mark.parametrize("where", ["store", "export"])
def test_fit_passive_runs_on_the_included_participants(played, where, tmp_path, capsys):
    data, export = played
    source = [f"study:{STUDY}", "--data-dir", data] if where == "store" else [export]
    doc, _ = fit(capsys, "passive", source[0], tmp_path / "p.json", *source[1:], "--no-rt")
    people = _labels(data)
    fitted = {people[p["participant"]][0] for p in doc["participants"]}
    assert fitted == {"P1", "P2"}  # P3, excluded, is not fitted
    assert all(s.startswith(f"study {STUDY}: participant ") for s in doc["sources"])


def _error(capsys, argv) -> str:
    capsys.readouterr()
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("treasurehunt: error:"), err
    return err


def test_an_unknown_study_a_study_without_hunts_and_a_plain_folder_are_one_line_errors(
    played, tmp_path, capsys
):
    data, _ = played
    out = tmp_path / "x.json"
    err = _error(capsys, ["fit", "fog", "study:nope", "--out", out, "--data-dir", data])
    assert "unknown study 'nope'" in err and STUDY in err
    # the shipped demo study exists in every store the app opened, and nobody played it here
    err = _error(capsys, ["fit", "lag", "study:demo", "--out", out, "--data-dir", data])
    assert "study:demo: the study has no hunts" in err
    err = _error(capsys, ["fit", "passive", "study:demo", "--out", out, "--data-dir", data])
    assert "has no passive trials" in err
    err = _error(capsys, ["fit", "money", tmp_path, "--out", out])
    assert "without a manifest.json" in err


def test_a_participant_session_is_labelled_too(played, tmp_path, capsys):
    data, _ = played
    with Store(database_url_for(str(data), None)) as store:
        p1 = store.participant_by_pid(STUDY, "P1")
        (session,) = [s for s in store.list_sessions(study_id=STUDY) if s.participant_id == p1.id]
    doc, _ = fit(capsys, "lag", f"session:{session.id}", tmp_path / "l.json", "--data-dir", data)
    assert [(r["participant"], r["group"], r["n_episodes"]) for r in doc["participants"]] == [
        (p1.id, p1.group, 1)
    ]
    (skipped,) = doc["skipped"]["episodes"]
    assert (skipped["participant"], skipped["session"], skipped["episode"]) == (p1.id, session.id, 0)
    assert skipped["source"] == f"study {STUDY}: participant {p1.id}, group {p1.group}, episode 0 (fog)"


def test_every_fit_as_a_job_of_the_server_gives_the_clis_json(played, tmp_path, capsys):
    """The scripted participants' study fitted from the web app's fit jobs, each analysis with its
    defaults: each job's fit.json is the CLI's, byte for byte (fog's report differs only in its fit_s)."""
    import time

    import httpx

    from testkit.server import LiveServer

    data, _ = played
    server = LiveServer(Settings(data_dir=data, admin_token=TOKEN, hunt_workers=0)).start()
    headers = {"Authorization": f"Bearer {TOKEN}"}
    try:
        with httpx.Client(base_url=server.url, headers=headers, timeout=30) as c:
            jobs = {}
            for analysis in ("passive", "money", "lag", "fog"):
                r = c.post(f"/api/studies/{STUDY}/fits", json={"analysis": analysis})
                assert r.status_code == 202, r.text
                jobs[analysis] = r.json()["id"]
            deadline = time.monotonic() + 300
            while any(
                c.get(f"/api/fits/{j}").json()["state"] in ("queued", "running") for j in jobs.values()
            ):
                assert time.monotonic() < deadline
                time.sleep(0.2)
            got = {}
            for analysis, job_id in jobs.items():
                job = c.get(f"/api/fits/{job_id}").json()
                assert job["state"] == "done", (analysis, job["error"])
                assert job["summary"]["tables"], analysis
                got[analysis] = c.get(f"/api/fits/{job_id}/files/fit.json").content
    finally:
        server.stop()
    for analysis, content in got.items():
        out = tmp_path / analysis / "fit.json"
        fit(capsys, analysis, f"study:{STUDY}", out, "--data-dir", data)
        assert content == out.read_bytes(), analysis
