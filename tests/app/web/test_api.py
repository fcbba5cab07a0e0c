"""The HTTP API through FastAPI's TestClient: catalog, uploads, runs and their commands, bad input."""

from __future__ import annotations

import json
import time

import pytest

from sim.scenario import load_scenario, scenario_json


def wait_for(client, run_id, predicate, timeout_s=30.0):
    deadline = time.monotonic() + timeout_s
    while True:
        status = client.get(f"/api/runs/{run_id}").json()
        if predicate(status):
            return status
        assert time.monotonic() < deadline, f"timed out; last status {status}"
        time.sleep(0.05)


def start(client, **body):
    body.setdefault("scenario", "lab-1")
    body.setdefault("condition", "fog")
    body.setdefault("seed", 3)
    body.setdefault("strategies", [{"name": "adaptive-switch"}, {"name": "wall-follow"}])
    r = client.post("/api/runs", json=body)
    assert r.status_code == 201, r.text
    client.headers["X-Run-Token"] = r.json()["control_token"]  # this client controls the run it started
    return r.json()


def take_control(ws, client) -> None:
    ws.send_text(json.dumps({"type": "control", "token": client.headers["X-Run-Token"]}))
    while (msg := ws.receive_json())["type"] != "control":
        pass
    assert msg["granted"] is True


def test_catalog_lists_what_exists(client):
    c = client.get("/api/catalog").json()
    assert "webots-a-15" in [s["id"] for s in c["scenarios"]]
    names = [s["name"] for s in c["strategies"]]
    assert "adaptive-switch" in names and "frontier" in names and "replay" not in names
    assert "fog-webots" in [p["name"] for p in c["presets"]]
    assert c["speeds"] == ["1x", "4x", "16x", "max"]


def test_pages_are_served(client):
    for path in ("/", "/watch"):
        r = client.get(path)
        assert r.status_code == 200 and "Treasure Hunt Lab" in r.text
    assert client.get("/static/js/watch.js").status_code == 200
    viser_page = client.get("/viser/")
    assert viser_page.status_code == 200 and "<html" in viser_page.text.lower()
    assert client.get("/docs").status_code == 200
    assert "/api/runs" in client.get("/openapi.json").json()["paths"]
    icon = client.get("/favicon.ico")
    assert icon.status_code == 200 and icon.headers["content-type"] == "image/x-icon"
    assert icon.content[:4] == b"\x00\x00\x01\x00"  # an ICO file's header


@pytest.mark.parametrize(
    ("body", "status", "needle"),
    [
        ({"scenario": "atlantis"}, 404, "atlantis"),
        ({"strategies": [{"name": "teleport"}]}, 404, "teleport"),
        ({"preset": "no-such-preset", "scenario": "lab-1"}, 404, "no-such-preset"),
        ({"condition": "rain"}, 422, "rain"),
        ({"condition": "fog=nan"}, 422, "fog"),
        ({"strategies": []}, 422, "strategy"),
        ({"seed": -1}, 422, "seed"),
        ({"seed": "one"}, 422, "seed"),
        ({"seed": 2**128}, 422, "seed"),
        ({"seed": "1.5"}, 422, "seed"),
        ({"colour": "red"}, 422, "colour"),
        ({"scenario": "/etc/passwd"}, 422, "upload"),
        ({"strategies": [{"name": "wall-follow"}] * 12}, 422, "at most"),
        ({"strategies": [{"name": "wall-follow", "params_upload": "nope"}]}, 404, "nope"),
        ({"replay_session": "abc"}, 401, "experimenter token"),
    ],
)
def test_bad_run_requests_name_what_was_wrong(client, body, status, needle):
    full = {"scenario": "lab-1", "condition": "fog", "strategies": [{"name": "wall-follow"}], **body}
    r = client.post("/api/runs", json=full)
    assert r.status_code == status, r.text
    assert needle in r.text
    assert "Traceback" not in r.text and "/work" not in r.text and "site-packages" not in r.text


def test_a_128_bit_seed_runs_whole_and_is_reported_as_decimal_text(client):
    """A participant's hunt has a 128-bit seed: /watch reruns it from the digits the page shows, which a
    browser sends as text (its JSON numbers keep 53 bits), and every status names it whole as text too."""
    seed = 2**127 + 987654321987654321
    run = start(client, seed=str(seed), condition="fog+time=1", speed="max")
    assert (run["seed"], run["seed_text"]) == (seed, str(seed))
    finished = wait_for(client, run["run_id"], lambda s: s["state"] == "finished")
    assert finished["seed_text"] == str(seed)
    with client.websocket_connect(f"/ws/runs/{run['run_id']}") as ws:
        while (msg := ws.receive_json())["type"] != "status":
            pass
        assert msg["seed_text"] == str(seed)


def test_unknown_names_list_what_exists(client):
    r = client.post("/api/runs", json={"scenario": "atlantis", "strategies": [{"name": "wall-follow"}]})
    assert "webots-a-15" in r.json()["detail"]["known"]
    r = client.post("/api/runs", json={"scenario": "lab-1", "strategies": [{"name": "teleport"}]})
    assert "adaptive-switch" in r.json()["detail"]["known"]


def test_a_run_steps_pauses_steps_once_and_stops(client):
    run = start(client, speed="max")
    run_id = run["run_id"]
    assert run["viser_path"] == f"/ws/viser/{run_id}" and len(run["lanes"]) == 2
    wait_for(client, run_id, lambda s: s["t_s"] > 1.0)
    assert client.post(f"/api/runs/{run_id}/commands", json={"type": "pause"}).status_code == 202
    paused = wait_for(client, run_id, lambda s: s["state"] == "paused")
    time.sleep(0.3)
    still = client.get(f"/api/runs/{run_id}").json()
    assert still["t_s"] == paused["t_s"]
    client.post(f"/api/runs/{run_id}/commands", json={"type": "step"})
    stepped = wait_for(client, run_id, lambda s: s["t_s"] > paused["t_s"])
    assert stepped["t_s"] == pytest.approx(paused["t_s"] + 0.1)
    lane = stepped["lanes"][0]
    assert set(lane) >= {"t_s", "D_m", "N_v", "N", "correct", "J", "B_bits", "eta_v", "mode"}
    assert client.delete(f"/api/runs/{run_id}").status_code == 200
    assert client.get(f"/api/runs/{run_id}").status_code == 404


def test_bad_commands_are_refused_and_the_run_carries_on(client):
    run_id = start(client)["run_id"]
    for cmd, needle in [
        ({"type": "warp"}, "type"),
        ({"type": "speed", "value": "1000x"}, "value"),
        ({"type": "follow", "lane": 7}, "lane 7"),
        ({"type": "depth_rays"}, "on"),
    ]:
        r = client.post(f"/api/runs/{run_id}/commands", json=cmd)
        assert r.status_code == 422 and needle in r.text, r.text
    assert (
        client.post(f"/api/runs/{run_id}/commands", json={"type": "speed", "value": "16x"}).status_code == 202
    )
    wait_for(client, run_id, lambda s: s["speed"] == "16x" and s["state"] == "running")


def test_the_run_websocket_pushes_status_and_survives_bad_messages(client):
    run_id = start(client, speed="4x")["run_id"]
    with client.websocket_connect(f"/ws/runs/{run_id}") as ws:
        first = ws.receive_json()
        assert first["type"] == "status" and first["run_id"] == run_id and len(first["series_tail"]) == 2
        take_control(ws, client)
        for bad, needle in [
            ("not json", "message"),
            (json.dumps({"type": "speed", "value": "9x"}), "value"),
            (json.dumps({"type": "follow", "lane": 5}), "lane 5"),
            ("x" * 10_000, "limit"),
        ]:
            ws.send_text(bad)
            while (msg := ws.receive_json())["type"] == "status":
                pass
            assert msg["type"] == "error" and needle in msg["detail"], msg
        ws.send_text(json.dumps({"type": "pause"}))
        while (msg := ws.receive_json())["type"] != "ack":
            pass
        assert msg["command"] == {"type": "pause"}
        while (msg := ws.receive_json())["state"] != "paused":
            pass


def test_websockets_from_another_origin_are_refused(client):
    from starlette.websockets import WebSocketDisconnect

    run_id = start(client)["run_id"]
    for path in (f"/ws/runs/{run_id}", f"/ws/viser/{run_id}"):
        with (
            pytest.raises(WebSocketDisconnect) as info,
            client.websocket_connect(path, headers={"Origin": "http://evil.example"}) as ws,
        ):
            ws.receive_text()
        assert info.value.code == 4403


def test_unknown_run_and_scene_are_404(client):
    from starlette.websockets import WebSocketDisconnect

    assert client.get("/api/runs/0123").status_code == 404
    assert client.post("/api/runs/0123/commands", json={"type": "pause"}).status_code == 404
    with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect("/ws/viser/0123") as ws:
        ws.receive_text()
    assert info.value.code == 4404


def test_an_uploaded_scenario_runs_and_a_bad_one_gets_the_loaders_message(client):
    doc = scenario_json(load_scenario("lab-2"))
    doc["id"] = "my-box"
    r = client.post(
        "/api/uploads/scenario", files={"file": ("my-box.json", json.dumps(doc), "application/json")}
    )
    assert r.status_code == 201, r.text
    run = start(client, scenario=r.json()["scenario"])
    assert run["scenario"] == "my-box.json"

    doc["workspace"]["width_m"] = -3
    r = client.post(
        "/api/uploads/scenario", files={"file": ("bad.json", json.dumps(doc), "application/json")}
    )
    assert r.status_code == 422 and "bad.json" in r.text and "width_m" in r.text, r.text
    r = client.post(
        "/api/uploads/scenario", files={"file": ("bin.json", b"\xff\xfe\x00", "application/json")}
    )
    assert r.status_code == 422 and "bin.json" in r.text
    r = client.post("/api/uploads/scenario", files={"file": ("t.json", "{", "application/json")})
    assert r.status_code == 422 and "line 1" in r.text


def test_parameter_uploads_are_checked_against_the_strategy(client):
    good = json.dumps({"strategy": "adaptive-switch", "params": {"K": 80}})
    r = client.post(
        "/api/uploads/params", data={"strategy": "adaptive-switch"}, files={"file": ("as.json", good)}
    )
    assert r.status_code == 201, r.text
    run = start(client, strategies=[{"name": "adaptive-switch", "params_upload": r.json()["upload_id"]}])
    assert run["lanes"][0]["label"] == "adaptive-switch (as.json)"
    r2 = client.post(
        "/api/runs",
        json={
            "scenario": "lab-1",
            "strategies": [{"name": "wall-follow", "params_upload": r.json()["upload_id"]}],
        },
    )
    assert r2.status_code == 422 and "adaptive-switch" in r2.text
    bad = json.dumps({"strategy": "adaptive-switch", "params": {"K": "many"}})
    r = client.post(
        "/api/uploads/params", data={"strategy": "adaptive-switch"}, files={"file": ("b.json", bad)}
    )
    assert r.status_code == 422 and "b.json" in r.text and "K" in r.text
    r = client.post("/api/uploads/params", data={"strategy": "nobody"}, files={"file": ("b.json", good)})
    assert r.status_code == 404 and "nobody" in r.text


def test_a_preset_fills_strategies_scenario_and_condition(client):
    r = client.post("/api/runs", json={"preset": "fog-matlab"})
    assert r.status_code == 201, r.text
    run = r.json()
    assert run["scenario"] == "matlab-1" and run["condition"] == "fog"
    assert [lane["strategy"] for lane in run["lanes"]] == ["adaptive-switch", "forward-explore"]


def test_too_many_live_runs_is_429(client):
    for _ in range(2):
        start(client)
    r = client.post("/api/runs", json={"scenario": "lab-1", "strategies": [{"name": "wall-follow"}]})
    assert r.status_code == 429 and "limit without the experimenter token is 2" in r.text


def test_a_worker_id_prefixes_run_ids_for_a_proxy_to_route_on(tmp_path):
    from fastapi.testclient import TestClient

    from app.web.factory import create_app
    from app.web.settings import Settings

    with TestClient(create_app(Settings(data_dir=tmp_path, admin_token="t" * 30, worker_id="w2"))) as c:
        run_id = start(c)["run_id"]
        assert run_id.startswith("w2-") and len(run_id) == 3 + 32
        assert c.get(f"/api/runs/{run_id}").status_code == 200
    with pytest.raises(ValueError, match="worker_id"):
        Settings(data_dir=tmp_path, worker_id="W 1")


def test_commands_out_of_order_for_a_finished_run_are_refused(client):
    run_id = start(client, condition="fog+time=2", speed="max")["run_id"]
    first = wait_for(client, run_id, lambda s: s["state"] == "finished")
    for kind in ("step", "resume", "pause"):
        r = client.post(f"/api/runs/{run_id}/commands", json={"type": kind})
        assert r.status_code == 409 and "finished" in r.text
    with client.websocket_connect(f"/ws/runs/{run_id}") as ws:
        take_control(ws, client)
        ws.send_text(json.dumps({"type": "step"}))
        while (msg := ws.receive_json())["type"] == "status":
            pass
        assert msg["type"] == "error" and "finished" in msg["detail"]
    assert client.post(f"/api/runs/{run_id}/commands", json={"type": "restart"}).status_code == 202
    restarted = wait_for(client, run_id, lambda s: s["session_id"] not in (None, first["session_id"]))
    assert restarted["seed"] == 3  # a restart keeps the seed and is a new session
