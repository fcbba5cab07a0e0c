"""The experimenter token: pages and data endpoints, and what a logged watch run leaves in the store."""

from __future__ import annotations

import io
import json
import time
import zipfile

import pytest

from app.web.factory import create_app
from app.web.settings import Settings
from sim.log import parse_rows
from sim.metrics import metrics_from_log

DATA_PATHS = (
    "/api/sessions",
    "/api/sessions/abc",
    "/api/sessions/abc/log.jsonl",
    "/api/sessions/abc/csv.zip",
)


@pytest.mark.parametrize("path", DATA_PATHS)
def test_data_endpoints_need_the_token(client, path):
    r = client.get(path)
    assert r.status_code == 401 and "experimenter token" in r.text
    r = client.get(path, headers={"Authorization": "Bearer wrong"})
    assert r.status_code == 403 and "Traceback" not in r.text
    client.cookies.set("treasurehunt_admin", "wrong")
    assert client.get(path).status_code == 403
    client.cookies.clear()


def test_import_needs_the_token(client):
    r = client.post("/api/sessions/import", files={"file": ("a.jsonl", b"{}\n")})
    assert r.status_code == 401


def test_the_admin_page_asks_for_the_token_and_the_login_sets_a_cookie(client, admin_token):
    r = client.get("/admin")
    assert r.status_code == 401 and 'action="/admin/login"' in r.text
    r = client.post("/admin/login", data={"token": "nope"}, follow_redirects=False)
    assert r.status_code == 403 and "not the experimenter token" in r.text
    r = client.post("/admin/login", data={"token": admin_token}, follow_redirects=False)
    assert r.status_code == 303
    cookie = r.headers["set-cookie"]
    assert "httponly" in cookie.lower() and "samesite=strict" in cookie.lower()
    assert client.get("/admin").status_code == 200  # the client keeps the cookie
    assert client.get("/api/sessions").status_code == 200


def test_a_generated_token_is_kept_only_as_a_hash(tmp_path):
    settings = Settings(data_dir=tmp_path / "d")
    from fastapi.testclient import TestClient

    with TestClient(create_app(settings)) as c:
        token = c.app.state.new_admin_token
        assert token and len(token) >= 22
        assert c.get("/api/sessions", headers={"Authorization": f"Bearer {token}"}).status_code == 200
        db = (tmp_path / "d" / "treasurehunt.sqlite3").read_bytes()
        assert token.encode() not in db
    with TestClient(create_app(settings)) as c:  # a restart keeps the same token and prints none
        assert c.app.state.new_admin_token is None
        assert c.get("/api/sessions", headers={"Authorization": f"Bearer {token}"}).status_code == 200


def run_to_the_end(client, body, headers=None):
    r = client.post("/api/runs", json=body, headers=headers)
    assert r.status_code == 201, r.text
    run_id = r.json()["run_id"]
    deadline = time.monotonic() + 120
    while (status := client.get(f"/api/runs/{run_id}", headers=headers).json())["state"] != "finished":
        assert time.monotonic() < deadline, status
        time.sleep(0.1)
    return status


def test_a_watch_run_is_stored_exported_and_replayed(any_db_client, admin_headers):
    client = any_db_client
    body = {
        "scenario": "lab-1",
        "condition": "fog+time=20",
        "seed": 4,
        "speed": "max",
        "strategies": [{"name": "adaptive-switch"}, {"name": "forward-explore"}],
    }
    live = run_to_the_end(client, body)
    sid = live["session_id"]
    listed = client.get("/api/sessions", params={"kind": "watch"}, headers=admin_headers).json()
    assert sid not in [s["id"] for s in listed]  # an anonymous run: apart from the lab's sessions
    params = {"kind": "watch", "source": "anonymous"}
    listed = client.get("/api/sessions", params=params, headers=admin_headers).json()
    assert sid in [s["id"] for s in listed]
    detail = client.get(f"/api/sessions/{sid}", headers=admin_headers).json()
    assert [e["agent_name"] for e in detail["episodes"]] == ["adaptive-switch", "forward-explore"]

    text = client.get(f"/api/sessions/{sid}/log.jsonl", headers=admin_headers).text
    rows = [json.loads(line) for line in text.splitlines()]
    starts = [i for i, row in enumerate(rows) if row["type"] == "header"]
    assert len(starts) == 2
    logs = [parse_rows(rows[a:b]) for a, b in zip(starts, [*starts[1:], len(rows)], strict=True)]
    for log, lane in zip(logs, live["lanes"], strict=True):
        m = metrics_from_log(log)
        assert log.end["reason"] == lane["end_reason"] and lane["end_reason"] in ("time_up", "all_classified")
        assert (m.N_v, m.J, m.correct) == (lane["N_v"], lane["J"], lane["correct"])
        assert m.D_m == pytest.approx(lane["D_m"])

    zipped = client.get(f"/api/sessions/{sid}/csv.zip", headers=admin_headers)
    names = zipfile.ZipFile(io.BytesIO(zipped.content)).namelist()
    assert "steps.csv" in names and "episodes.csv" in names

    # the stored session replays into the same view, with a robot strategy beside it
    replay = run_to_the_end(
        client,
        {"replay_session": sid, "speed": "max", "strategies": [{"name": "wall-follow"}]},
        admin_headers,
    )
    assert replay["seed"] == 4 and replay["seed_text"] == "4" and replay["condition"] == live["condition"]
    assert [lane["label"] for lane in replay["lanes"]][:2] == [
        "adaptive-switch (replay)",
        "forward-explore (replay)",
    ]
    for original, again in zip(live["lanes"], replay["lanes"], strict=False):
        assert (again["N_v"], again["J"], again["D_m"]) == (original["N_v"], original["J"], original["D_m"])
    assert client.get("/api/runs").json() == [] or all(
        r["run_id"] != replay["run_id"] for r in client.get("/api/runs").json()
    )


def test_replay_of_an_unknown_session_is_404(client, admin_headers):
    r = client.post("/api/runs", json={"replay_session": "f" * 32}, headers=admin_headers)
    assert r.status_code == 404 and "f" * 32 in r.text


def test_an_unexpected_error_shows_no_trace_or_path(settings, monkeypatch):
    from fastapi.testclient import TestClient

    def boom(*_a, **_k):
        raise RuntimeError("/secret/path/in/a/trace")

    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        monkeypatch.setattr(c.app.state.runs, "create", boom)
        r = c.post("/api/runs", json={"scenario": "lab-1", "strategies": [{"name": "wall-follow"}]})
    assert r.status_code == 500 and r.json() == {"detail": "internal error"}
