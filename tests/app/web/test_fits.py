"""A study's fits over HTTP (app/web/fits.py): the experimenter's token, a job run to its end with its
summary and files, bad input named, and a real `kill -9` of `treasurehunt serve` mid-fit: the restarted
server marks the job interrupted, the fit child died with its server, and the resumed job gives the JSON
`treasurehunt fit` writes."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import httpx
import pytest

from app.cli import main
from app.store import Store, database_url_for
from testkit.served import Served
from tests.app.results.helpers import build_study


@pytest.fixture
def study(client):
    return build_study(client.app.state.store, n=2)


def poll(get, job_id: str, states: tuple[str, ...], timeout_s: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        job = get(f"/api/fits/{job_id}").json()
        if job["state"] in states:
            return job
        assert time.monotonic() < deadline, job
        time.sleep(0.1)


def test_fits_need_the_experimenter_token(client, study):
    assert client.post(f"/api/studies/{study.study}/fits", json={"analysis": "lag"}).status_code == 401
    assert client.get(f"/api/studies/{study.study}/fits").status_code == 401
    assert client.get("/api/fits/x").status_code == 401


def test_a_fit_job_from_start_to_summary_and_files(client, study, admin_headers):
    def get(path):
        return client.get(path, headers=admin_headers)

    chosen = study.participants[:1]
    r = client.post(
        f"/api/studies/{study.study}/fits",
        headers=admin_headers,
        json={"analysis": "lag", "participants": chosen},
    )
    assert r.status_code == 202, r.text
    job = r.json()
    assert (job["state"], job["participants"], job["files"]) == ("queued", chosen, [])
    assert [j["id"] for j in get(f"/api/studies/{study.study}/fits").json()] == [job["id"]]
    if get(f"/api/fits/{job['id']}").json()["state"] != "done":
        assert get(f"/api/fits/{job['id']}/files/fit.json").status_code == 409  # no files yet
    done = poll(get, job["id"], ("done", "failed"))
    assert done["state"] == "done", done["error"]
    assert done["files"] == ["fit.json"]
    titles = [t["title"] for t in done["summary"]["tables"]]
    assert titles[0] == "pooled, per condition" and titles[-1] == "per participant"
    assert [row[0] for row in done["summary"]["tables"][-1]["rows"]] == chosen
    f = get(f"/api/fits/{job['id']}/files/fit.json")
    assert f.headers["content-type"].startswith("application/json")
    assert "attachment" in f.headers["content-disposition"]
    document = json.loads(f.content)
    assert document["schema"] == "treasurehunt.fit.lag/1"
    assert document["sources"][0]["left_out_participants"]["not_selected"] == 1
    missing = get(f"/api/fits/{job['id']}/files/nope.json")
    assert missing.status_code == 404 and missing.json()["detail"]["known"] == ["fit.json"]
    assert client.post(f"/api/fits/{job['id']}/cancel", headers=admin_headers).status_code == 409
    refused = client.post(f"/api/fits/{job['id']}/resume", headers=admin_headers)
    assert refused.status_code == 409 and "is done" in refused.json()["detail"]


def test_bad_fits_are_refused_by_name(client, study, admin_headers):
    def post(body, study_id=study.study):
        return client.post(f"/api/studies/{study_id}/fits", headers=admin_headers, json=body)

    assert post({"analysis": "nope"}).status_code == 422
    assert post({"analysis": "lag", "participants": []}).status_code == 422
    assert post({"analysis": "lag", "extra": 1}).status_code == 422
    r = post({"analysis": "lag", "participants": ["someone"]})
    assert r.status_code == 422 and "someone" in r.json()["detail"]
    r = post({"analysis": "lag"}, study_id="no-such-study")
    assert r.status_code == 404 and "no-such-study" in r.json()["detail"]
    assert client.get("/api/fits/nope", headers=admin_headers).status_code == 404
    assert client.post("/api/fits/nope/cancel", headers=admin_headers).status_code == 404
    # an excluded participant is named by the fit itself (the CLI's check): the job fails, saying why
    r = post({"analysis": "lag", "participants": [study.excluded]})
    assert r.status_code == 202
    failed = poll(lambda p: client.get(p, headers=admin_headers), r.json()["id"], ("done", "failed"))
    assert failed["state"] == "failed" and study.excluded in failed["error"]
    assert "not among its included participants" in failed["error"]


def _gone(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True
    return "\nState:\tZ" in status  # killed, not yet reaped by whoever inherited it


TOKEN = "fits-kill-experimenter-token-012345"


def test_a_kill_9_mid_fit_leaves_the_job_interrupted_and_its_resume_gives_the_clis_json(tmp_path):
    data = tmp_path / "data"
    url = database_url_for(data)
    with Store(url) as store:
        built = build_study(store, n=4)
    served = Served(data, TOKEN).start()
    headers = {"Authorization": f"Bearer {TOKEN}"}

    def get(path):
        return httpx.get(served.url + path, headers=headers, timeout=30)

    try:
        r = httpx.post(
            f"{served.url}/api/studies/{built.study}/fits",
            headers=headers,
            json={"analysis": "fog"},
            timeout=30,
        )
        assert r.status_code == 202, r.text
        job_id = r.json()["id"]
        running = poll(get, job_id, ("running", "done", "failed"), timeout_s=60)
        while running["state"] == "running" and running["progress"] is None:  # its pid comes next
            running = get(f"/api/fits/{job_id}").json()
        assert running["state"] == "running", running
        pid = running["progress"]["pid"]
        assert not _gone(pid)
        served.kill()
        deadline = time.monotonic() + 10
        while not _gone(pid):  # the fit dies with its server (the parent-death signal)
            assert time.monotonic() < deadline, f"fit child {pid} outlived its killed server"
            time.sleep(0.05)
        served.start()
        interrupted = get(f"/api/fits/{job_id}").json()
        assert interrupted["state"] == "interrupted" and "resume it" in interrupted["error"]
        assert (
            httpx.post(f"{served.url}/api/fits/{job_id}/resume", headers=headers, timeout=30).status_code
            == 202
        )
        done = poll(get, job_id, ("done", "failed"))
        assert (done["state"], done["attempts"]) == ("done", 2), done["error"]
        params = get(f"/api/fits/{job_id}/files/fit.json").content
    finally:
        served.stop()
    out = tmp_path / "cli" / "fit.json"
    assert main(["fit", "fog", f"study:{built.study}", "--database-url", url, "--out", str(out)]) == 0
    assert params == out.read_bytes()
    assert os.path.exists(out.with_name("fit.report.json"))


def test_a_participants_fitted_robot_runs_beside_their_own_hunt(client, admin_headers):
    def get(path):
        return client.get(path, headers=admin_headers)

    study = build_study(client.app.state.store, n=4)  # with 2, no money hunt has a decision to fit

    me = study.participants[1]
    fog = client.post(
        f"/api/studies/{study.study}/fits",
        headers=admin_headers,
        json={"analysis": "fog", "participants": [me]},
    ).json()["id"]
    money = client.post(
        f"/api/studies/{study.study}/fits", headers=admin_headers, json={"analysis": "money"}
    ).json()["id"]
    for job in (poll(get, fog, ("done", "failed")), poll(get, money, ("done", "failed"))):
        assert job["state"] == "done", job["error"]
    hunt = next(
        h
        for h in get(f"/api/studies/{study.study}/results").json()["hunts"]
        if h["participant_id"] == me and h["condition"] == "fog"
    )
    body = {
        "replay_session": hunt["session_id"],
        "replay_episode": hunt["episode"],
        "strategies": [
            {"name": "adaptive-switch", "params_fit": f"{fog}/fit.json"},
            {"name": "forward-explore", "params_fit": f"{fog}/fit.forward-explore.json"},
            {"name": "adaptive-switch"},
        ],
    }
    r = client.post("/api/runs", headers=admin_headers, json=body)
    assert r.status_code == 201, r.text
    run = r.json()
    labels = [lane["label"] for lane in run["lanes"]]
    assert labels[1:] == [
        f"adaptive-switch (fitted to PROLIFIC-RESULTS-001, job {fog[:8]})",
        f"forward-explore (fitted to PROLIFIC-RESULTS-001, job {fog[:8]})",
        "adaptive-switch",
    ]
    assert (
        run["lanes"][0]["strategy"] == "replay" and run["seed_text"] == hunt["seed"]
    )  # their world and seed
    client.delete(f"/api/runs/{run['run_id']}", headers=admin_headers)

    def refused(lane, headers=admin_headers):
        return client.post("/api/runs", headers=headers, json={"scenario": "lab-1", "strategies": [lane]})

    r = refused({"name": "adaptive-switch", "params_fit": f"{fog}/fit.json"}, headers={})
    assert r.status_code == 401 and "experimenter token" in r.json()["detail"]
    r = refused({"name": "frontier", "params_fit": f"{fog}/fit.json"})
    assert r.status_code == 422 and "for 'adaptive-switch', not 'frontier'" in r.json()["detail"]
    r = refused({"name": "softmax-money", "params_fit": f"{money}/fit.json"})  # too few decisions to fit
    assert r.status_code == 422 and "holds no parameters" in r.json()["detail"]
    r = refused({"name": "adaptive-switch", "params_fit": f"{fog}/nope.json"})
    assert r.status_code == 404 and r.json()["detail"]["known"] == [
        "fit.forward-explore.json",
        "fit.json",
        "fit.report.json",
    ]
    assert refused({"name": "adaptive-switch", "params_fit": f"{'0' * 32}/fit.json"}).status_code == 404
    assert refused({"name": "adaptive-switch", "params_fit": "../../etc/passwd"}).status_code == 422
