"""The viser relay and the observer scene, through a real uvicorn server and a headless viser client."""

from __future__ import annotations

import time

import httpx
import pytest
import websockets.sync.client

from testkit.server import listening_sockets
from testkit.viser_probe.client import open_probe

STRATEGIES = ["adaptive-switch", "frontier", "wall-follow"]


def start(server, **body):
    body = {
        "scenario": "webots-a-15",
        "condition": "fog",
        "seed": 2,
        "strategies": [{"name": s} for s in STRATEGIES],
        **body,
    }
    r = httpx.post(server.url + "/api/runs", json=body, timeout=30)
    assert r.status_code == 201, r.text
    return r.json()["run_id"]


def test_the_observer_scene_holds_one_world_per_strategy_and_the_robots_move(live_server):
    run_id = start(live_server)
    url = f"{live_server.ws_url}/ws/viser/{run_id}"
    with open_probe(url) as probe:
        robots = [f"/lane{i}/robot" for i in range(len(STRATEGIES))]
        probe.wait_for(lambda s: all(r in s.nodes for r in robots) and "/targets" in s.nodes, 60)
        nodes = probe.nodes
        assert f"/lane{len(STRATEGIES)}/robot" not in nodes
        labels = sorted(n["props"]["text"] for name, n in nodes.items() if name.endswith("/label"))
        assert labels == sorted(STRATEGIES)
        assert nodes["/targets"]["props"]["batched_positions"].shape == (3 * 15, 3)
        assert "/walls" in nodes and "/lane0/robot/fog" in nodes
        start_positions = {r: nodes[r]["position"] for r in robots}
        probe.wait_for(lambda s: all(s.nodes[r]["position"] != start_positions[r] for r in robots), 60)
    # every viser listener of the app is on loopback, and the app answers for it
    listeners = listening_sockets()
    for server in live_server.app.state.runs.viser_servers():
        assert listeners[server.get_port()] == "v4:0100007F"


def test_the_relay_passes_the_subprotocol_and_refuses_other_clients(live_server):
    run_id = start(live_server)
    url = f"{live_server.ws_url}/ws/viser/{run_id}"
    with (
        websockets.sync.client.connect(url, subprotocols=["viser-v0.0.1"]) as ws,
        pytest.raises(websockets.exceptions.ConnectionClosed) as info,
    ):
        ws.recv(timeout=5)
    assert info.value.rcvd.code == 4400
    with websockets.sync.client.connect(url, subprotocols=["viser-v1.1.1"], max_size=None) as ws:
        assert ws.subprotocol == "viser-v1.1.1"
        assert isinstance(ws.recv(timeout=10), bytes)
    with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
        websockets.sync.client.connect(url, subprotocols=["viser-v1.1.1"], origin="http://evil.example")
    assert refused.value.response.status_code == 403
    with (
        websockets.sync.client.connect(
            f"{live_server.ws_url}/ws/viser/{'0' * 32}", subprotocols=["viser-v1.1.1"]
        ) as ws,
        pytest.raises(websockets.exceptions.ConnectionClosed) as info,
    ):
        ws.recv(timeout=5)
    assert info.value.rcvd.code == 4404


def test_stopping_a_run_closes_its_viewers_and_frees_its_port(live_server, admin_headers):
    run_id = start(live_server)
    port = live_server.app.state.runs.viser_port(run_id)
    with open_probe(f"{live_server.ws_url}/ws/viser/{run_id}") as probe:
        probe.wait_for(lambda s: "/lane0/robot" in s.nodes, 60)
        assert httpx.delete(f"{live_server.url}/api/runs/{run_id}", headers=admin_headers).status_code == 200
        state = probe.wait_closed(10)
        assert state.close_code == 1001
    deadline = time.monotonic() + 5
    while port in listening_sockets():
        assert time.monotonic() < deadline, f"viser port {port} still listening"
        time.sleep(0.05)


def test_two_observers_see_the_same_run(live_server):
    run_id = start(live_server, speed="4x")
    url = f"{live_server.ws_url}/ws/viser/{run_id}"
    with open_probe(url) as a, open_probe(url) as b:
        for p in (a, b):
            p.wait_for(lambda s: "/lane2/robot" in s.nodes, 60)
        first = b.nodes["/lane0/robot"]["position"]
        b.wait_for(lambda s: s.nodes["/lane0/robot"]["position"] != first, 60)
        a.wait_for(lambda s: s.nodes["/lane0/robot"]["n_updates"] > 2, 60)


def test_the_relay_drops_share_tunnel_requests(live_server):
    run_id = start(live_server)
    server = next(iter(live_server.app.state.runs.viser_servers()))
    asked: list[bool] = []
    server.request_share_url = lambda *a, **k: asked.append(True)  # what viser calls for a ShareUrlRequest
    share = {"type": "ShareUrlRequest"}
    with open_probe(f"{live_server.ws_url}/ws/viser/{run_id}") as probe:
        probe.wait_for(lambda s: "/lane0/robot" in s.nodes, 60)
        probe.send(share)
        probe.send_camera((0.0, -5.0, 5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 1.0, 1.5)
        time.sleep(0.5)
    assert asked == []
    with open_probe(f"ws://127.0.0.1:{server.get_port()}") as direct:  # straight to viser: it would
        direct.send(share)
        deadline = time.monotonic() + 5
        while not asked:
            assert time.monotonic() < deadline, "viser never handled the direct ShareUrlRequest"
            time.sleep(0.02)


def test_following_while_paused_moves_the_camera_at_once_and_the_overview_brings_it_back(live_server):
    body = {"scenario": "webots-a-15", "condition": "fog", "seed": 2}
    started = httpx.post(
        live_server.url + "/api/runs",
        json=body | {"strategies": [{"name": s} for s in STRATEGIES]},
        timeout=30,
    ).json()
    run_id, token = started["run_id"], started["control_token"]
    base = f"{live_server.url}/api/runs/{run_id}"

    def command(body):
        r = httpx.post(f"{base}/commands", json=body, headers={"X-Run-Token": token}, timeout=10)
        assert r.status_code == 202, r.text

    command({"type": "pause"})
    deadline = time.monotonic() + 30
    while httpx.get(base, timeout=10).json()["state"] != "paused":
        assert time.monotonic() < deadline
        time.sleep(0.05)
    paused_at = httpx.get(base, timeout=10).json()["t_s"]
    with open_probe(f"{live_server.ws_url}/ws/viser/{run_id}") as probe:
        probe.wait_for(lambda s: "/lane1/robot" in s.nodes, 60)
        overview = tuple(live_server.app.state.runs.get(run_id).scene.server.initial_camera.position)
        command({"type": "follow", "lane": 1})
        # no step needed: the camera moves while the run stays paused
        probe.wait_for(lambda s: "position" in s.camera, 10, description="the follow camera")
        followed = tuple(probe.camera["position"])
        assert followed != pytest.approx(overview)
        command({"type": "follow", "lane": None})
        probe.wait_for(
            lambda s: tuple(s.camera["position"]) == pytest.approx(overview, abs=1e-6),
            10,
            description="the overview camera again",
        )
    status = httpx.get(base, timeout=10).json()
    assert status["state"] == "paused" and status["t_s"] == paused_at and status["follow"] is None


def test_each_of_twelve_lanes_has_its_own_colour_in_the_status_and_the_scene():
    from app.live.scene import LANE_COLOURS, RAY_COLOUR, lane_colour_hex

    assert len(set(LANE_COLOURS[:12])) == 12
    assert len({lane_colour_hex(i) for i in range(12)}) == 12

    def distance(a, b):
        return sum((x - y) ** 2 for x, y in zip(a, b, strict=True)) ** 0.5

    # clearly apart from each other and from the depth rays (the old rays were within 15 of lane 1's orange)
    assert min(distance(a, b) for i, a in enumerate(LANE_COLOURS) for b in LANE_COLOURS[i + 1 :]) > 40
    assert min(distance(RAY_COLOUR, c) for c in LANE_COLOURS) > 40
