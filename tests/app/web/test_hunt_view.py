"""What the participant's view shows besides the privacy rule (app/live/first_person.py), through the real
server: fog that is drawn under fog only, meeting a fog-coloured sky at the fog radius; the contact and the
heading in the HUD; the objects' labels counting the features read."""

from __future__ import annotations

import contextlib
import json
import math
import time

import pytest
import websockets.sync.client as wsc

from app.live.first_person import FOG_LOOK_DOWN_RAD, FOG_RGB, LOOK_DOWN_RAD, _linear_rgb, fog_depths
from testkit.study_flow import cookie_header, participant_client, send, view_drawn, walk_to_active
from testkit.viser_probe.client import open_probe


def protocol(condition: str) -> dict:
    return {
        "format": "treasurehunt-protocol/1",
        "id": f"view-{condition}",
        "name": "view",
        "groups": [{"name": "only", "passive_test_deadline_ms": 750}],
        "steps": [
            {"kind": "consent", "text": "ok"},
            {"kind": "active", "name": "hunt", "conditions": [{"condition": condition, "horizon_s": 20}]},
        ],
    }


def start(local_server, admin_headers, condition: str):
    """A participant with a running hunt: (client, hunt, viser_path, cookie headers)."""
    study = f"view-{condition}"
    with participant_client(local_server.url) as admin:
        r = admin.post(
            "/api/studies",
            headers=admin_headers,
            data={"study_id": study},
            files={"file": ("p.json", json.dumps(protocol(condition)).encode())},
        )
        assert r.status_code == 201, r.text
    client = participant_client(local_server.url)
    walk_to_active(client, study)
    started = client.post(f"/api/study/{study}/active/start").json()
    participant = local_server.app.state.store.list_participants(study)[0]
    hunt = local_server.app.state.hunts.local_hub.hunt(participant.id)
    return client, study, hunt, started["viser_path"], {"Cookie": cookie_header(client)}


@pytest.mark.parametrize("condition", ["fog", "none"])
def test_fog_is_drawn_under_fog_only_and_meets_the_sky(local_server, admin_headers, condition):
    client, _, hunt, path, headers = start(local_server, admin_headers, condition)
    with (
        contextlib.closing(client),
        open_probe(local_server.ws_url + path, extra_headers=headers, origin=local_server.url) as probe,
    ):
        probe.wait_for(lambda s: "/floor" in s.nodes and s.of_type("FogMessage"), timeout_s=10)
        state = probe.snapshot()
    (fog,) = state.of_type("FogMessage")
    skies = [m for m in state.of_type("BackgroundImageMessage") if m["rgb_data"]]  # viser's default: none
    assert len(skies) == 1, "no sky was drawn"
    # the gaze: lowered under fog, so that the ground near the feet is in view
    camera = state.camera
    drop = camera["position"][2] - camera["look_at"][2]
    ahead = math.hypot(
        camera["look_at"][0] - camera["position"][0], camera["look_at"][1] - camera["position"][1]
    )
    grid = state.nodes["/floor"]["props"]
    if condition == "fog":
        radius = hunt.episode.resolved.fog_radius_m
        near, far = fog_depths(radius, hunt.eye_height_m, FOG_LOOK_DOWN_RAD)
        assert fog["enabled"] and math.isclose(fog["near"], near) and math.isclose(fog["far"], far)
        assert radius < near < far  # clear beyond the radius' own depth: nothing within it is fogged
        # three.js shows the fog colour converted to sRGB, the background image as it is: they must match
        assert tuple(fog["color"]) == _linear_rgb(FOG_RGB) != FOG_RGB
        assert math.isclose(math.atan2(drop, ahead), FOG_LOOK_DOWN_RAD, abs_tol=1e-3)
        assert grid["cell_size"] == 0.25  # finer tiles: the few metres in view flow past
    else:
        assert not fog["enabled"]
        assert math.isclose(math.atan2(drop, ahead), LOOK_DOWN_RAD, abs_tol=1e-3)
        assert grid["cell_size"] == 0.5


def test_touching_a_wall_and_the_heading_reach_the_hud(local_server, admin_headers):
    client, study, hunt, path, headers = start(local_server, admin_headers, "none")
    huds = []
    with (
        contextlib.closing(client),
        open_probe(local_server.ws_url + path, extra_headers=headers, origin=local_server.url) as probe,
        wsc.connect(
            f"{local_server.ws_url}/ws/study/{study}", additional_headers=headers, origin=local_server.url
        ) as ws,
    ):
        view_drawn(probe, ws)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:  # face the wall at x = 0 (test-side truth), walk into it
            try:
                hud = json.loads(ws.recv(timeout=0.1))
            except TimeoutError:
                hud = None
            if hud is not None:
                huds.append(hud)
                if hud.get("contact"):
                    break
            error = math.atan2(math.sin(math.pi - hunt.pose[2]), math.cos(math.pi - hunt.pose[2]))
            send(ws, type="keys", forward=int(abs(error) < 0.2), turn=0 if abs(error) < 0.2 else 1)
        send(ws, type="keys", forward=0, turn=0)
    assert huds and huds[-1]["contact"], "walking into a wall never showed contact"
    assert not huds[0]["contact"], "contact before touching anything"
    # the heading is the display frame's (what the camera shows), never the world's
    display = math.degrees(hunt.builder.frame.heading(hunt.pose[2])) % 360
    assert abs((huds[-1]["heading_deg"] - display + 180) % 360 - 180) <= 10


def test_a_label_counts_the_features_read(local_server, admin_headers):
    client, study, hunt, path, headers = start(local_server, admin_headers, "none")
    with (
        contextlib.closing(client),
        open_probe(local_server.ws_url + path, extra_headers=headers, origin=local_server.url) as probe,
        wsc.connect(
            f"{local_server.ws_url}/ws/study/{study}", additional_headers=headers, origin=local_server.url
        ) as ws,
    ):
        view_drawn(probe, ws)
        x, y, _ = hunt.pose
        goal = min(hunt.episode.scenario.targets, key=lambda t: math.hypot(t.x_m - x, t.y_m - y))
        label = None
        deadline = time.monotonic() + 20
        while (
            label is None and time.monotonic() < deadline
        ):  # walk up to the nearest object, read one feature
            try:
                hud = json.loads(ws.recv(timeout=0.1))
            except TimeoutError:
                hud = {}
            if hud.get("target"):
                label = hud["target"]["label"]
                send(ws, type="keys", forward=0, turn=0)
                send(ws, type="reveal", target=label)
                break
            px, py, theta = hunt.pose
            error = math.atan2(goal.y_m - py, goal.x_m - px) - theta
            error = math.atan2(math.sin(error), math.cos(error))
            send(
                ws,
                type="keys",
                forward=int(abs(error) < 0.2),
                turn=0 if abs(error) < 0.2 else (1 if error > 0 else -1),
            )
        assert label is not None, "never reached an object"
        probe.wait_for(
            lambda s: s.nodes.get(f"/t/{label}/label", {}).get("props", {}).get("text") == f"{label} ●○○",
            timeout_s=10,
        )
        state = probe.snapshot()
    others = [n for name, n in state.nodes.items() if name.endswith("/label") and name != f"/t/{label}/label"]
    assert all(n["props"]["text"].endswith(" ○○○") for n in others), [n["props"]["text"] for n in others]
