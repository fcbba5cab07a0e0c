"""Who controls a watch run: whoever started it (the control token its start returned) or the
experimenter; anyone else with the run id only watches. Anonymous starts are limited per client, never
refuse the experimenter, and are stored apart from the lab's sessions. A paused run pushes nothing new."""

from __future__ import annotations

import json
import time

import pytest
from fastapi.testclient import TestClient

from app.live.manager import AnonymousLimits, RunManager, TooManyRuns
from app.live.watch import LaneSpec, RunSpec
from app.web.factory import create_app
from app.web.settings import Settings
from sim.scenario import load_scenario
from tests.app.web.conftest import ADMIN_TOKEN

RUN = {"scenario": "lab-1", "condition": "fog", "seed": 3, "strategies": [{"name": "wall-follow"}]}
ADMIN = {"Authorization": f"Bearer {ADMIN_TOKEN}"}


@pytest.fixture
def app(tmp_path):
    settings = Settings(
        data_dir=tmp_path / "data",
        admin_token=ADMIN_TOKEN,
        max_runs=3,
        anonymous_runs_per_client=2,
        anonymous_starts_per_window=3,
        anonymous_start_window_s=3600,  # the window's expiry is tested on the manager with a fake clock
    )
    return create_app(settings)


@pytest.fixture
def alice(app):
    with TestClient(app, client=("198.51.100.1", 40000)) as c:  # runs the app's lifespan
        yield c


@pytest.fixture
def bob(app, alice):
    return TestClient(app, client=("198.51.100.2", 40000))  # the same app, another address


def start(client, headers=None):
    r = client.post("/api/runs", json=RUN, headers=headers)
    assert r.status_code == 201, r.text
    body = r.json()
    return body["run_id"], body["control_token"]


def token(value: str) -> dict[str, str]:
    return {"X-Run-Token": value}


def until(client, run_id, predicate, timeout_s=30.0):
    deadline = time.monotonic() + timeout_s
    while not predicate(status := client.get(f"/api/runs/{run_id}").json()):
        assert time.monotonic() < deadline, status
        time.sleep(0.05)
    return status


# ------------------------------------------------------------------------------------------ capability
def test_only_the_starter_and_the_experimenter_control_a_run(alice, bob):
    run_id, alices = start(alice)
    other_id, others = start(bob)
    pause = {"type": "pause"}
    refused = [
        {},  # anyone who knows the run id (GET /api/runs lists them)
        token("x" * 32),  # a guessed token
        token(others),  # the token of another run
        {"Authorization": "Bearer wrong-token"},  # a wrong experimenter token
    ]
    for headers in refused:
        for client in (alice, bob):
            r = client.post(f"/api/runs/{run_id}/commands", json=pause, headers=headers)
            assert r.status_code == 403 and "only watch" in r.json()["detail"], (headers, r.text)
            assert client.delete(f"/api/runs/{run_id}", headers=headers).status_code == 403
            assert client.get(f"/api/runs/{run_id}").status_code == 200  # watching is open
    assert alice.get(f"/api/runs/{run_id}").json()["state"] == "running"
    # the token is a capability, not an address: whoever holds it controls the run
    assert bob.post(f"/api/runs/{run_id}/commands", json=pause, headers=token(alices)).status_code == 202
    until(alice, run_id, lambda s: s["state"] == "paused")
    assert (
        alice.post(f"/api/runs/{other_id}/commands", json={"type": "resume"}, headers=ADMIN).status_code
        == 202
    )
    # the token is never shown to watchers
    for path in ("/api/runs", f"/api/runs/{run_id}"):
        text = bob.get(path).text
        assert alices not in text and others not in text and "control_token" not in text
    assert bob.delete(f"/api/runs/{run_id}", headers=ADMIN).status_code == 200
    assert alice.delete(f"/api/runs/{other_id}", headers=token(others)).status_code == 200
    assert alice.get(f"/api/runs/{other_id}").status_code == 404


def next_of(ws, kind: str) -> dict:
    while (msg := ws.receive_json())["type"] != kind:
        pass
    return msg


def test_on_the_run_socket_a_watcher_gets_status_but_no_control(alice, bob):
    run_id, alices = start(alice)
    with bob.websocket_connect(f"/ws/runs/{run_id}") as ws:
        assert ws.receive_json()["type"] == "status"
        ws.send_text(json.dumps({"type": "pause"}))
        assert "watching" in next_of(ws, "error")["detail"]
        ws.send_text(json.dumps({"type": "control", "token": "not-the-token"}))
        assert next_of(ws, "control") == {"type": "control", "granted": False}
        ws.send_text(json.dumps({"type": "new_seed"}))
        assert "watching" in next_of(ws, "error")["detail"]
        ws.send_text(json.dumps({"type": "control", "token": alices}))
        assert next_of(ws, "control")["granted"] is True
        ws.send_text(json.dumps({"type": "pause"}))
        assert next_of(ws, "ack")["command"] == {"type": "pause"}
    with bob.websocket_connect(f"/ws/runs/{run_id}", headers=ADMIN) as ws:  # the experimenter
        ws.send_text(json.dumps({"type": "control"}))
        assert next_of(ws, "control")["granted"] is True
        ws.send_text(json.dumps({"type": "resume"}))
        assert next_of(ws, "ack")["command"] == {"type": "resume"}
    assert alice.get(f"/api/runs/{run_id}").json()["seed"] == 3  # the watcher's new_seed never ran


# ------------------------------------------------------------------------------------------ rate limit
def test_anonymous_starts_are_limited_per_client(alice, bob):
    first, t1 = start(alice)
    second, t2 = start(alice)
    r = alice.post("/api/runs", json=RUN)
    assert r.status_code == 429 and "limit without the experimenter token is 2" in r.json()["detail"]
    bob_run, _ = start(bob)  # another client is not refused because of alice
    assert alice.delete(f"/api/runs/{first}", headers=token(t1)).status_code == 200
    third, _ = start(alice)  # a third start in the window
    assert alice.delete(f"/api/runs/{second}", headers=token(t2)).status_code == 200
    r = alice.post("/api/runs", json=RUN)
    assert r.status_code == 429 and "3 runs were started from 198.51.100.1" in r.json()["detail"]
    assert 1 <= int(r.headers["Retry-After"]) <= 3600
    # the experimenter from the same address is never limited
    admin_run, _ = start(alice, headers=ADMIN)
    assert {third, bob_run, admin_run} <= {r["run_id"] for r in alice.get("/api/runs").json()}


def test_the_experimenter_is_never_refused_because_of_anonymous_runs(alice, bob):
    anonymous = [start(alice)[0], start(alice)[0], start(bob)[0]]  # the process is full (max_runs 3)
    r = bob.post("/api/runs", json=RUN)
    assert r.status_code == 429 and "none can be closed" in r.json()["detail"]
    mine = [start(alice, headers=ADMIN)[0] for _ in range(3)]  # each closes the oldest anonymous run
    live = {r["run_id"] for r in alice.get("/api/runs").json()}
    assert live == set(mine) and not live & set(anonymous)
    r = alice.post("/api/runs", json=RUN)  # anonymous runs never close the experimenter's
    assert r.status_code == 429
    assert {r["run_id"] for r in alice.get("/api/runs").json()} == set(mine)


def test_a_replay_of_a_stored_session_is_not_refused_because_of_anonymous_runs(alice, bob):
    done, t = start(alice, headers=ADMIN)
    alice.post(f"/api/runs/{done}/commands", json={"type": "speed", "value": "max"}, headers=token(t))
    session = alice.get(f"/api/runs/{done}").json()["session_id"]
    alice.delete(f"/api/runs/{done}", headers=ADMIN)
    for client in (alice, alice, bob):
        start(client)
    r = alice.post("/api/runs", json={"replay_session": session}, headers=ADMIN)
    assert r.status_code == 201, r.text


def spec() -> RunSpec:
    return RunSpec(load_scenario("lab-1"), "lab-1", "none", 0, (LaneSpec("wall-follow"),))


def test_the_start_window_slides(tmp_path):
    now = [1000.0]
    manager = RunManager(
        None, max_runs=4, limits=AnonymousLimits(4, 2, 60.0), clock=lambda: now[0]
    )  # no store: the limits only
    try:
        for _ in range(2):
            run, _ = manager.create(spec(), client="a")
            manager.close_run(run.run_id)
        with pytest.raises(TooManyRuns) as info:
            manager.create(spec(), client="a")
        assert info.value.retry_after_s == pytest.approx(60.0)
        now[0] += 30.0
        with pytest.raises(TooManyRuns):
            manager.create(spec(), client="a")
        manager.create(spec(), client="b")  # another client
        now[0] += 30.0  # the first starts left the window
        run, token_a = manager.create(spec(), client="a")
        assert manager.may_control(run.run_id, token_a) and not manager.may_control(run.run_id, "x")
        assert not manager.may_control(run.run_id, None)
    finally:
        manager.close()


# ------------------------------------------------------------------------------------------ the store
def test_anonymous_runs_are_stored_apart_from_the_lab_sessions(alice):
    anonymous, _ = start(alice)
    lab, _ = start(alice, headers=ADMIN)
    session = {r: alice.get(f"/api/runs/{r}").json()["session_id"] for r in (anonymous, lab)}
    listed = {
        source: [s["id"] for s in alice.get("/api/sessions", params=params, headers=ADMIN).json()]
        for source, params in (
            ("default", {}),
            ("anonymous", {"source": "anonymous"}),
            ("all", {"source": "all"}),
        )
    }
    assert listed["default"] == [session[lab]]
    assert listed["anonymous"] == [session[anonymous]]
    assert set(listed["all"]) == set(session.values())
    rows = {s["id"]: s for s in alice.get("/api/sessions?source=all", headers=ADMIN).json()}
    assert rows[session[anonymous]]["source"] == "anonymous" and rows[session[lab]]["source"] == "lab"
    r = alice.get("/api/sessions?source=everyone", headers=ADMIN)
    assert r.status_code == 422 and "source" in r.text
    # a restart is a new session of the same source
    alice.post(f"/api/runs/{anonymous}/commands", json={"type": "restart"}, headers=ADMIN)
    until(alice, anonymous, lambda s: s["session_id"] not in (None, session[anonymous]))
    anon_sessions = alice.get("/api/sessions?source=anonymous", headers=ADMIN).json()
    assert len(anon_sessions) == 2 and all(s["source"] == "anonymous" for s in anon_sessions)


# ------------------------------------------------------------------------------------------ status push
def test_a_paused_run_pushes_its_status_only_on_change(app, alice):
    run_id, t = start(alice)
    assert (
        alice.post(f"/api/runs/{run_id}/commands", json={"type": "pause"}, headers=token(t)).status_code
        == 202
    )
    until(alice, run_id, lambda s: s["state"] == "paused")
    run = app.state.runs.get(run_id)
    version = run.snapshot()["version"]
    with alice.websocket_connect(f"/ws/runs/{run_id}") as ws:
        assert ws.receive_json()["state"] == "paused"
        ticks = run.ticks_done
        while run.ticks_done < ticks + 20:  # a second of the loop's ticks (20 Hz), paused
            time.sleep(0.05)
        ws.send_text("not json")  # the answer to this marks the end of what was pushed meanwhile
        pushed = []
        while (msg := ws.receive_json())["type"] != "error":
            pushed.append(msg)
    assert pushed == [] and run.snapshot()["version"] == version
    # a change is pushed
    alice.post(f"/api/runs/{run_id}/commands", json={"type": "step"}, headers=token(t))
    assert until(alice, run_id, lambda s: s["t_s"] > 0)["version"] > version
