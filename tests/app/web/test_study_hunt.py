"""The first-person hunt through the real server: a scripted participant plays a fogged trial while a probe
decodes every frame it receives (viser's and the app's) and every HTTP response, and fails on any hidden
value: class labels, unrevealed feature values, target ids, the scenario id or seed, and the positions of
targets and walls the participant never had in view."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
import shapely
import websockets.sync.client as wsc

from sim.episode import Episode
from strategies.base import ReplayStrategy
from testkit.study_flow import (
    Recorder,
    cookie_header,
    participant_client,
    send,
    steer_keys,
    view_drawn,
    walk_to_active,
)
from testkit.viser_probe.client import open_probe

PROTOCOL = {
    "format": "treasurehunt-protocol/1",
    "id": "fog-probe",
    "name": "probe",
    "groups": [{"name": "moderate", "passive_test_deadline_ms": 750}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "passive", "name": "p", "phase": "test", "trials": 2, "deadline_ms": "group"},
        # the scripted walk heads for the target nearest the scenario's start: start there
        {
            "kind": "active",
            "name": "hunt",
            "conditions": [{"condition": "fog", "horizon_s": 9}],
            "start_region": "fixed",
        },
    ],
}


@pytest.fixture
def study(local_server, admin_headers):
    with participant_client(local_server.url) as admin:
        r = admin.post(
            "/api/studies",
            headers=admin_headers,
            data={"study_id": "probe"},
            files={"file": ("fog.json", json.dumps(PROTOCOL).encode())},
        )
        assert r.status_code == 201, r.text
    return "probe"


def visible_region(pose, depth_angles_rad, depth_m) -> shapely.Polygon:
    """What the depth rays sweep from a pose: the apex and each ray's end (hit, or full range)."""
    x, y, theta = pose
    angles = theta + np.asarray(depth_angles_rad)
    ends = np.stack([x + depth_m * np.cos(angles), y + depth_m * np.sin(angles)], 1)
    return shapely.make_valid(shapely.Polygon([(x, y), *map(tuple, ends)]))


def test_a_fogged_trial_sends_nothing_hidden(local_server, study, admin_headers):
    recorder = Recorder()
    app_messages: list[str] = []
    with participant_client(local_server.url, recorder) as client:
        view = walk_to_active(client, study)
        assert view["condition"] == "fog" and "human-study" not in json.dumps(view)
        started = client.post(f"/api/study/{study}/active/start").json()
        participant = local_server.app.state.store.list_participants(study)[0]
        hunt = local_server.app.state.hunts.local_hub.hunt(participant.id)
        scenario = hunt.episode.scenario
        frame = hunt.builder.frame
        goal = min(scenario.targets, key=lambda t: math.hypot(t.x_m - 1.0, t.y_m - 1.0))
        headers = {"Cookie": cookie_header(client)}
        with (
            open_probe(
                local_server.ws_url + started["viser_path"], extra_headers=headers, origin=local_server.url
            ) as probe,
            wsc.connect(
                f"{local_server.ws_url}/ws/study/{study}", additional_headers=headers, origin=local_server.url
            ) as ws,
        ):
            view_drawn(probe, ws)
            revealed = classified = False
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                try:
                    text = ws.recv(timeout=0.1)
                except TimeoutError:
                    text = None
                if text is not None:
                    app_messages.append(text)
                    hud = json.loads(text)
                    if hud.get("ended"):
                        break
                    if hud.get("target") and not revealed:
                        send(ws, type="reveal", target=hud["target"]["label"])
                        revealed = True
                    elif hud.get("target") and hud["target"]["features"][0]["value"] and not classified:
                        send(ws, type="classify", target=hud["target"]["label"], label="treasure")
                        classified = True
                forward, turn = steer_keys(hunt.pose, (goal.x_m, goal.y_m))
                send(ws, type="keys", forward=forward, turn=turn)
            assert revealed and classified, "the scripted participant never reached a target"
            probe.wait_for(lambda s: True, timeout_s=1)
            state = probe.snapshot()
        view = client.get(f"/api/study/{study}/view").json()
        assert view["kind"] == "done"

    # the log: one episode, in the robots' schema, with the reveal and the classification
    store = local_server.app.state.store
    session_id = participant.progress["session_id"]
    (log,) = store.episode_logs(session_id)
    assert log.header["agent"]["name"] == "keyboard" and log.end["reason"] == "time_up"
    decisions = [s["test"]["kind"] for s in log.steps if s["outcome"] and s["outcome"]["accepted"]]
    assert decisions == ["observe", "classify"]
    assert len(log.steps) == 90  # 9 s at 10 Hz: real time

    # review: the finished human episode replays in the observer view beside a robot, same world and seed
    with participant_client(local_server.url) as admin:
        body = {
            "replay_session": session_id,
            "replay_episode": 0,
            "strategies": [{"name": "adaptive-switch"}],
        }
        assert admin.post("/api/runs", json=body).status_code == 401
        r = admin.post("/api/runs", json=body, headers=admin_headers)
        assert r.status_code == 201, r.text
        run = local_server.app.state.runs.get(r.json()["run_id"])
        assert [lane.strategy for lane in run.spec.lanes] == ["replay", "adaptive-switch"]
        assert run.spec.seed == log.header["seed"] and run.spec.condition == "fog"

    # replay the episode to know, step by step, what the participant had in view
    episode = Episode(scenario, log.header["condition"]["name"], log.header["seed"])
    replay = ReplayStrategy(log)
    obs = episode.reset()
    replay.reset(task=episode.task, seed=0)
    seen_targets = set()
    window = shapely.Polygon()
    radius = episode.task.passive.radius_m
    for _ in log.steps:
        result = episode.step(replay.act(obs))
        obs = result.observation
        seen_targets |= {v.id for v in obs.visible}
        region = visible_region(result.pose, episode.task.depth_angles_rad, np.asarray(obs.depth_m))
        window = window.union(region.buffer(0.02).intersection(shapely.Point(result.pose[:2]).buffer(radius)))
    truth = {t["id"]: t for t in log.header["targets"]}
    read = {s["test"]["target"] for s in log.steps if s["outcome"] and s["test"]["kind"] == "observe"}

    everything = "\n".join(recorder.bodies + app_messages + [json.dumps(list(state.messages), default=str)])
    # ids, scenario id, seed
    for tid in truth:
        assert f'"{tid}"' not in everything, f"target id {tid} was sent"
    assert "human-study" not in everything and str(log.header["seed"]) not in everything
    secret = store.get_participant(participant.id).progress["secret"]  # every hidden draw's key
    assert secret not in everything and f"{log.header['seed']:x}" not in everything
    # class labels: only the response options (the view's class_values) and the participant's own answer
    assert not state.find_strings(["treasure"]), "a class label reached the viser scene"
    for text in app_messages:
        hud = json.loads(text)
        assert "treasure" not in json.dumps({k: v for k, v in hud.items() if k not in ("message", "target")})
        if hud.get("target"):
            assert hud["target"]["classified"] in (None, "treasure")
            target_id = next(iter(read))
            for i, f in enumerate(hud["target"]["features"]):
                # a feature value is shown only once read (the scripted participant reads one)
                if f["value"] is not None:
                    assert i == 0 and f["value"] == truth[target_id]["features"][f["name"]]
    # unrevealed feature values never reach the scene as words either
    for t in truth.values():
        for name, value in t["features"].items():
            if name != "shape" or t["id"] not in read:
                assert not state.find_strings([value]) or value in ("plain",), (
                    f"{value} of {t['id']} was sent"
                )
    # positions: targets never in view, wall corners never in view
    for tid, t in truth.items():
        if tid not in seen_targets:
            hits = state.find_points_near(frame.point(*t["position_m"]), 0.05, include_unknown=False)
            assert not hits, f"target {tid} (never in view) was sent: {hits[:1]}"
    corners = [c for ob in scenario.workspace.obstacles for c in ob.vertices_m]
    unseen = [c for c in corners if window.distance(shapely.Point(c)) > 0.3]
    assert unseen, "the scripted walk saw every wall: the check would be empty"
    for c in unseen:
        assert not state.find_points_near(frame.point(*c), 0.1, include_unknown=True), (
            f"wall corner {c} was sent"
        )


def test_a_viser_connection_without_a_participant_gets_nothing(local_server, study):
    with participant_client(local_server.url) as client:
        walk_to_active(client, study)
        started = client.post(f"/api/study/{study}/active/start").json()
        url = local_server.ws_url + started["viser_path"]
        # no cookie: refused by the relay
        with open_probe(url, origin=local_server.url) as stranger:
            stranger.wait_closed(timeout_s=5)
        # another participant, without a hunt, on the same shared viser server: only broadcast content
        with participant_client(local_server.url) as other:
            other.post(f"/api/study/{study}/enter", json={"pid": "X", "consent": True})
            headers = {"Cookie": cookie_header(client)}
            with open_probe(url, extra_headers=headers, origin=local_server.url) as owner:
                owner.wait_for(lambda s: "/floor" in s.nodes, timeout_s=10)
                with open_probe(
                    url, extra_headers={"Cookie": cookie_header(other)}, origin=local_server.url
                ) as b:
                    time.sleep(1.0)
                    assert not any(n.startswith(("/t", "/walls", "/baseboard", "/floor")) for n in b.nodes), (
                        sorted(b.nodes)
                    )
                    owned = {name for name, node in owner.nodes.items() if node["owner"]}  # the owner's alone
                    assert owned and not owned & set(b.nodes), sorted(b.nodes)
                    # nor the owner's sky and fog (they go to the owner's client alone)
                    assert not [m for m in b.of_type("FogMessage") if m["enabled"]]
                    assert not [m for m in b.of_type("BackgroundImageMessage") if m["rgb_data"]]
