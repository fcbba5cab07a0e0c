"""After a crash (a real `kill -9` of `treasurehunt serve`) the app closes what the crash left open when it
starts again: the participant can start their hunt again (it was a 500, `session …
already has an episode 0`), the episode the crash cut ends `crashed`, the watch session is finished, and
the study export lists the crashed episode."""

from __future__ import annotations

import io
import json
import time
import zipfile

import httpx

from app.store import Store, database_url_for
from testkit.served import Served
from testkit.study_flow import participant_client, walk_to_active

TOKEN = "crash-test-experimenter-token-0123"
BEARER = {"Authorization": f"Bearer {TOKEN}"}


def _committed(served: Served, what, timeout_s: float = 120):  # a cold start compiles the sensing kernels
    deadline = time.monotonic() + timeout_s
    while True:
        with Store(database_url_for(served.data_dir)) as store:
            value = what(store)
        if value or time.monotonic() > deadline:
            return value
        time.sleep(0.2)


def test_a_kill_9_leaves_nothing_open_and_the_participant_carries_on(tmp_path):
    served = Served(tmp_path / "data", TOKEN).start()
    try:
        with participant_client(served.url) as client:
            walk_to_active(client)
            r = client.post("/api/study/demo/active/start", json={})
            assert r.status_code == 200, r.text
            run = httpx.post(
                served.url + "/api/runs",
                json={
                    "scenario": "lab-1",
                    "condition": "fog",
                    "strategies": [{"name": "frontier"}],
                    "speed": "1x",
                },
                timeout=30,
            ).json()
            assert client.get("/api/study/demo/view").json()["running"] is True
            # the hunt's header and the run's first rows are committed (the sink flushes within 1 s)
            assert _committed(
                served, lambda s: [x for x in s.list_sessions(kind="participant") if x.n_episodes]
            )
            assert _committed(served, lambda s: [x for x in s.list_sessions(kind="watch") if x.n_steps > 5])
            served.kill()
            served.start()
            view = client.get("/api/study/demo/view").json()
            assert view["kind"] == "active" and view["running"] is False and view["trial"] == 0  # repeated
            # the start page says why the hunt starts again (it was None), and still does after a reload
            assert "server restarted" in view["notice"] and "starts again" in view["notice"]
            assert client.post("/api/study/demo/resume").json()["notice"] == view["notice"]
            r = client.post("/api/study/demo/active/start", json={})
            assert r.status_code == 200, r.text  # was 500: "session … already has an episode 0"
        # the watch run was anonymous: listed apart from the lab's sessions (source=all shows both)
        sessions = httpx.get(served.url + "/api/sessions?source=all", headers=BEARER, timeout=30).json()
        [watch] = [s for s in sessions if s["kind"] == "watch"]
        assert watch["finished_at"] is not None
        detail = httpx.get(f"{served.url}/api/sessions/{watch['id']}", headers=BEARER, timeout=30).json()
        assert {e["end_reason"] for e in detail["episodes"]} == {"crashed"}
        assert run["run_id"] not in [r["run_id"] for r in httpx.get(served.url + "/api/runs").json()]
        [mine] = [s for s in sessions if s["kind"] == "participant"]
        detail = httpx.get(f"{served.url}/api/sessions/{mine['id']}", headers=BEARER, timeout=30).json()
        assert [(e["index"], e["end_reason"]) for e in detail["episodes"]][:1] == [(0, "crashed")]
        zipped = httpx.get(served.url + "/api/studies/demo/export.zip", headers=BEARER, timeout=60)
        with zipfile.ZipFile(io.BytesIO(zipped.content)) as zf:
            manifest = json.loads(zf.read("study-demo/manifest.json"))
        [crashed] = manifest["ended_by_crash"]
        assert (crashed["session"], crashed["index"], crashed["end_reason"]) == (mine["id"], 0, "crashed")
        assert any("crash" in note for note in manifest["notes"])
    finally:
        served.stop()
    log = served.log.read_text()
    assert "was cut by a crash" in log
