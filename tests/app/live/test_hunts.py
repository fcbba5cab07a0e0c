"""The participants' hunts in worker processes (app/live/hunts.py), through the real server: participants
are spread over the workers, their keys reach their worker's hunt and move their camera, and a worker
killed mid-hunt (SIGKILL) ends its hunts `stopped` with their rows committed, is started again, and its
participants go on by the protocol's `on_interrupt` while the other worker's hunts run on."""

from __future__ import annotations

import json
import os
import signal
import time

import pytest
import websockets.sync.client as wsc
from websockets.exceptions import ConnectionClosed

from app.web.settings import Settings
from testkit.server import LiveServer
from testkit.study_flow import cookie_header, participant_client, view_drawn, walk_to_active
from testkit.viser_probe.client import open_probe

TOKEN = "hunt-workers-experimenter-token-0123"
PROTOCOL = {
    "format": "treasurehunt-protocol/1",
    "id": "workers",
    "name": "workers",
    "on_interrupt": "repeat",
    "groups": [{"name": "only", "passive_test_deadline_ms": 750}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "active", "name": "hunt", "conditions": [{"condition": "fog", "horizon_s": 12}]},
    ],
}


@pytest.fixture
def server(tmp_path):
    s = LiveServer(Settings(data_dir=tmp_path / "data", admin_token=TOKEN, hunt_workers=2)).start()
    with participant_client(s.url) as admin:
        r = admin.post(
            "/api/studies",
            headers={"Authorization": f"Bearer {TOKEN}"},
            data={"study_id": "workers"},
            files={"file": ("w.json", json.dumps(PROTOCOL).encode())},
        )
        assert r.status_code == 201, r.text
    yield s
    s.stop()


def _wait(predicate, timeout_s: float = 30.0, what: str = "condition"):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _participant_id(server, pid: str) -> str:
    [p] = [p for p in server.app.state.store.list_participants("workers") if p.external_pid == pid]
    return p.id


def _huds(socket) -> list[dict]:
    """The HUD messages waiting on a hunt socket (the server closes it after the ended one)."""
    out = []
    while True:
        try:
            out.append(json.loads(socket.recv(timeout=0.05)))
        except (TimeoutError, ConnectionClosed):
            return out


def test_a_killed_worker_ends_its_hunts_stopped_restarts_and_its_participants_go_on(server):
    hunts = server.app.state.hunts
    clients = {pid: participant_client(server.url) for pid in ("W1", "W2")}
    try:
        started = {}
        for pid, client in clients.items():
            walk_to_active(client, "workers", pid)
            r = client.post("/api/study/workers/active/start")
            assert r.status_code == 200, r.text
            started[pid] = r.json()
        ids = {pid: _participant_id(server, pid) for pid in clients}
        # two participants, two workers: each in a process of its own
        assert len(hunts.worker_pids()) == 2
        ports = {pid: hunts.view_target(ids[pid])[0] for pid in clients}
        assert ports["W1"] != ports["W2"]
        headers = {pid: {"Cookie": cookie_header(c)} for pid, c in clients.items()}
        views = {
            pid: open_probe(
                server.ws_url + started[pid]["viser_path"], extra_headers=headers[pid], origin=server.url
            )
            for pid in clients
        }
        sockets = {
            pid: wsc.connect(
                f"{server.ws_url}/ws/study/workers", additional_headers=headers[pid], origin=server.url
            )
            for pid in clients
        }
        try:
            for pid, view in views.items():
                view_drawn(view, sockets[pid])
            # keys reach the participant's worker: the camera turns, the HUD's heading follows
            for pid in clients:
                before = views[pid].snapshot().camera.get("look_at")
                sockets[pid].send(json.dumps({"type": "keys", "forward": 0, "turn": 1}))
                views[pid].wait_for(
                    lambda s, b=before: s.camera.get("look_at") not in (None, b), timeout_s=10
                )
                sockets[pid].send(json.dumps({"type": "keys", "forward": 0, "turn": 0}))
            assert all(_huds(s) for s in sockets.values())
            # the hunt's header and first steps are committed (the sink flushes within 1 s)
            time.sleep(1.5)
            stats = {s["pid"]: s for s in hunts.stats()}
            assert set(stats) == set(hunts.worker_pids()) and all(s["hunts"] == 1 for s in stats.values())
            name, victim = hunts.worker_of(ids["W1"])
            assert stats[victim]["worker"] == name
            os.kill(victim, signal.SIGKILL)

            # W1 is told at once; its episode ends `stopped` after its committed steps; on_interrupt:
            # repeat — the next view is the same trial, not running, with the notice
            ended = _wait(lambda: [h for h in _huds(sockets["W1"]) if h.get("ended")], what="W1's ended HUD")
            assert ended[-1]["ended"] == "stopped"
            session = server.app.state.store.get_participant(ids["W1"]).progress["session_id"]
            [log] = server.app.state.store.episode_logs(session)
            assert log.end["reason"] == "stopped" and len(log.steps) >= 5
            assert [s["k"] for s in log.steps] == list(range(len(log.steps)))
            view = clients["W1"].get("/api/study/workers/view").json()
            assert view["kind"] == "active" and view["running"] is False and view["trial"] == 0
            # W2's hunt, on the other worker, runs on
            w2 = _huds(sockets["W2"])
            assert w2 and not any(h.get("ended") for h in w2)
            # the worker comes back (a new process), and W1 hunts again there
            _wait(lambda: hunts.restarts == 1 and len(hunts.worker_pids()) == 2, what="the restart")
            assert victim not in hunts.worker_pids()
            r = clients["W1"].post("/api/study/workers/active/start")
            assert r.status_code == 200, r.text
            # the page opens the viser socket again; no hunt socket reports the view drawn (W1's closed at
            # the end of the first hunt), so the clock starts after the grace
            views["W1"].close()
            views["W1"] = open_probe(
                server.ws_url + r.json()["viser_path"], extra_headers=headers["W1"], origin=server.url
            )
            views["W1"].wait_for(lambda s: "/floor" in s.nodes, timeout_s=30)
            _wait(lambda: (hunts.hud(ids["W1"]) or {}).get("started"), what="W1's second hunt started")
            _wait(
                lambda: all(
                    c.get("/api/study/workers/view").json()["kind"] == "done" for c in clients.values()
                ),
                timeout_s=60,
                what="both participants at the end",
            )
        finally:
            for s in sockets.values():
                s.close()
            for v in views.values():
                v.close()
        # both hunts end by time; each episode index is stored once, nothing is left open
        _wait(
            lambda: all(c.get("/api/study/workers/view").json()["kind"] == "done" for c in clients.values()),
            timeout_s=60,
            what="both participants at the end",
        )
        store = server.app.state.store
        ends = {
            pid: store.episode_end_reasons(store.get_participant(ids[pid]).progress["session_id"])
            for pid in clients
        }
        assert ends == {"W1": {0: "stopped", 1: "time_up"}, "W2": {0: "time_up"}}
    finally:
        for c in clients.values():
            c.close()
