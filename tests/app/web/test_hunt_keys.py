"""Held keys expire on the server (app/live/participants.py, "Keys expire"): through the real server, a
participant whose key-up never arrives stops within the bound, counted in the hunt's own steps; one whose
page repeats the keys keeps moving."""

from __future__ import annotations

import itertools
import json
import math
import time

import pytest
import websockets.sync.client as wsc

from app.live.participants import KEY_HOLD_S, KEY_REFRESH_MS
from testkit.study_flow import cookie_header, participant_client, send, view_drawn, walk_to_active
from testkit.viser_probe.client import open_probe

HORIZON_S = 4
PROTOCOL = {
    "format": "treasurehunt-protocol/1",
    "id": "keys",
    "name": "keys",
    "groups": [{"name": "only", "passive_test_deadline_ms": 750}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "active", "name": "hunt", "conditions": [{"condition": "none", "horizon_s": HORIZON_S}]},
    ],
}


@pytest.fixture
def study(live_server, admin_headers):
    with participant_client(live_server.url) as admin:
        r = admin.post(
            "/api/studies",
            headers=admin_headers,
            data={"study_id": "keys"},
            files={"file": ("keys.json", json.dumps(PROTOCOL).encode())},
        )
        assert r.status_code == 201, r.text
    return "keys"


def play(live_server, study, script):
    """Start the hunt with a bound view, wait for its clock, run `script(ws)`, keep the socket open until
    the hunt ends (closing it would release the keys), return the stored log."""
    with participant_client(live_server.url) as client:
        walk_to_active(client, study)
        started = client.post(f"/api/study/{study}/active/start").json()
        participant = live_server.app.state.store.list_participants(study)[0]
        headers = {"Cookie": cookie_header(client)}
        with (
            open_probe(
                live_server.ws_url + started["viser_path"], extra_headers=headers, origin=live_server.url
            ) as view,
            wsc.connect(
                f"{live_server.ws_url}/ws/study/{study}", additional_headers=headers, origin=live_server.url
            ) as ws,
        ):
            view_drawn(view, ws)
            deadline = time.monotonic() + 30
            while not json.loads(ws.recv(timeout=30)).get("started"):
                assert time.monotonic() < deadline, "the hunt's clock never started"
            script(ws)
            while not json.loads(ws.recv(timeout=30)).get("ended"):
                pass
    session_id = live_server.app.state.store.get_participant(participant.id).progress["session_id"]
    (log,) = live_server.app.state.store.episode_logs(session_id)
    return log


def moving_steps(log, field):
    return [s["k"] for s in log.steps if s["action"][field] != 0]


def test_a_dropped_key_up_stops_the_avatar_within_the_bound(live_server, study):
    log = play(live_server, study, lambda ws: send(ws, type="keys", forward=1, turn=0))  # and no key-up
    dt_s = log.header["dt_s"]
    assert len(log.steps) == round(HORIZON_S / dt_s), "the hunt did not run to its horizon"
    moved = moving_steps(log, "v_mps")
    bound = math.ceil(KEY_HOLD_S / dt_s) + 2  # the hold, the step in progress, one late step
    assert moved, "the key-down was never honoured"
    assert len(moved) <= bound, f"walked {len(moved)} steps after one key-down (bound {bound})"
    assert moved == list(range(moved[0], moved[0] + len(moved))), "movement resumed without a key"
    xy = [s["pose"][:2] for s in log.steps]
    walked_m = sum(math.dist(a, b) for a, b in itertools.pairwise(xy))
    speed = log.header["body"]["max_speed_mps"]
    assert walked_m <= bound * speed * dt_s + 1e-9, walked_m


def test_keys_the_page_repeats_keep_the_avatar_moving(live_server, study):
    def hold_then_release(ws):
        until = time.monotonic() + 2.0
        while time.monotonic() < until:  # what the page does while a key is held
            send(ws, type="keys", forward=0, turn=1)
            time.sleep(KEY_REFRESH_MS / 2000)
        send(ws, type="keys", forward=0, turn=0)

    log = play(live_server, study, hold_then_release)
    turned = moving_steps(log, "w_radps")
    assert len(turned) > math.ceil(KEY_HOLD_S / log.header["dt_s"]) + 2, turned
    assert turned[-1] < len(log.steps) - 1, "the key-up did not stop the turn"


def test_a_flood_of_keys_reaches_the_hunt_throttled_and_its_last_state_is_kept(local_server, admin_headers):
    """A participant sending keys as fast as a socket goes (to load the worker other participants share):
    at most one state per KEYS_MIN_INTERVAL_S is passed on, and the last one sent is the one held."""
    from app.web.study import KEYS_MIN_INTERVAL_S

    with participant_client(local_server.url) as admin:
        r = admin.post(
            "/api/studies",
            headers=admin_headers,
            data={"study_id": "keys"},
            files={"file": ("keys.json", json.dumps(PROTOCOL | {"steps": [
                PROTOCOL["steps"][0],
                {"kind": "active", "name": "hunt", "conditions": [{"condition": "none", "horizon_s": 30}]},
            ]}).encode())},
        )  # fmt: skip
        assert r.status_code == 201, r.text
    hunts = local_server.app.state.hunts
    passed: list[tuple[int, int]] = []
    forward_keys = hunts.keys

    def counting(participant_id, forward, turn):
        passed.append((forward, turn))
        forward_keys(participant_id, forward, turn)

    hunts.keys = counting
    with participant_client(local_server.url) as client:
        walk_to_active(client, "keys")
        client.post("/api/study/keys/active/start").raise_for_status()
        participant = local_server.app.state.store.list_participants("keys")[0]
        headers = {"Cookie": cookie_header(client)}
        with wsc.connect(
            f"{local_server.ws_url}/ws/study/keys", additional_headers=headers, origin=local_server.url
        ) as ws:
            ws.recv(timeout=30)
            # no view here to report drawn: its clock is started as the page's report would (keys before
            # the clock starts do nothing, and what counts here is what reaches a running hunt)
            hunts.local_hub.hunt(participant.id).start_clock("view_ready")
            states = [(1, 0), (0, 1), (-1, 0), (1, -1)]
            t0 = time.monotonic()
            for i in range(2000):
                ws.send(json.dumps({"type": "keys", "forward": states[i % 4][0], "turn": states[i % 4][1]}))
            ws.send(json.dumps({"type": "keys", "forward": -1, "turn": 1}))
            sent_s = time.monotonic() - t0
            deadline = time.monotonic() + 10
            while not passed or passed[-1] != (-1, 1):
                assert time.monotonic() < deadline, passed[-5:]
                time.sleep(0.02)
            elapsed_s = time.monotonic() - t0
            hunt = hunts.local_hub.hunt(participant.id)
            assert hunt.keyboard.held == (-1, 1)  # the last state sent is the one held
    assert len(passed) <= elapsed_s / KEYS_MIN_INTERVAL_S + 3, (len(passed), elapsed_s, sent_s)
    assert len(passed) < 2001 / 4  # throttled, not passed one for one
