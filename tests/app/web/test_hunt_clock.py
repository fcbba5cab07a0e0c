"""The hunt's clock starts when the participant's view has drawn its first frame (app/live/participants.py,
"The clock"), through the real server: a page that reports its first frame late starts the clock then,
with the full time left; one that never reports starts after the grace; a participant who holds keys,
reveals or reports before any view is drawn gains nothing; the first step row records the cause."""

from __future__ import annotations

import json
import time

import pytest
import websockets.sync.client as wsc

from app.live.participants import VIEW_GRACE_S
from testkit.study_flow import cookie_header, participant_client, send, walk_to_active
from testkit.viser_probe.client import open_probe

HORIZON_S = 3
PROTOCOL = {
    "format": "treasurehunt-protocol/1",
    "id": "clock",
    "name": "clock",
    "groups": [{"name": "only", "passive_test_deadline_ms": 750}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "active", "name": "hunt", "conditions": [{"condition": "none", "horizon_s": HORIZON_S}]},
    ],
}


def _study(server, admin_headers) -> str:
    with participant_client(server.url) as admin:
        r = admin.post(
            "/api/studies",
            headers=admin_headers,
            data={"study_id": "clock"},
            files={"file": ("clock.json", json.dumps(PROTOCOL).encode())},
        )
        assert r.status_code == 201, r.text
    return "clock"


def _huds_until(ws, predicate, timeout_s: float) -> list[dict]:
    """HUDs read until one satisfies `predicate` (that one last); fails after `timeout_s`."""
    huds, deadline = [], time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        assert left > 0, f"no such HUD within {timeout_s} s: last {huds[-1:]}"
        try:
            message = json.loads(ws.recv(timeout=left))
        except TimeoutError:
            continue
        if message.get("type") == "hud":
            huds.append(message)
            if predicate(message):
                return huds


def _log(server, study):
    participant = server.app.state.store.list_participants(study)[0]
    session_id = server.app.state.store.get_participant(participant.id).progress["session_id"]
    (log,) = server.app.state.store.episode_logs(session_id)
    return log


@pytest.mark.parametrize("report_after_s", [0.0, 2.0])
def test_a_page_that_reports_its_first_frame_late_gets_its_full_time_from_then(
    local_server, admin_headers, report_after_s
):
    """The participant's software WebGL takes `report_after_s` to draw: keys and a reveal pressed before
    do nothing, the clock starts at the report with the whole horizon left."""
    study = _study(local_server, admin_headers)
    with participant_client(local_server.url) as client:
        walk_to_active(client, study)
        started = client.post(f"/api/study/{study}/active/start").json()
        hunt = local_server.app.state.hunts.local_hub.hunt(
            local_server.app.state.store.list_participants(study)[0].id
        )
        headers = {"Cookie": cookie_header(client)}
        with wsc.connect(
            f"{local_server.ws_url}/ws/study/{study}", additional_headers=headers, origin=local_server.url
        ) as ws:
            assert not _huds_until(ws, lambda h: True, timeout_s=10)[-1]["view_attached"]
            send(ws, type="view_ready")  # before any view is drawn: nothing can have been seen
            time.sleep(0.3)
            assert not hunt.started
            with open_probe(
                local_server.ws_url + started["viser_path"], extra_headers=headers, origin=local_server.url
            ) as view:
                view.wait_for(lambda s: "/floor" in s.nodes, timeout_s=30)  # the scene is there
                attached = time.monotonic()
                # the page learns that the scene was sent: its next drawn frame shows it
                _huds_until(ws, lambda h: h["view_attached"] and not h["started"], timeout_s=10)
                send(ws, type="keys", forward=1, turn=0)  # a participant eager to go: nothing moves
                send(ws, type="reveal", target="A")
                time.sleep(report_after_s)
                assert not hunt.started and hunt.t_s == 0.0 and hunt.keyboard.held == (0, 0)
                assert time.monotonic() - attached < VIEW_GRACE_S
                send(ws, type="view_ready")
                reported = time.monotonic()
                first = _huds_until(ws, lambda h: h["started"], timeout_s=10)[-1]
                assert time.monotonic() - reported < 1.0, "the clock did not start at the report"
                assert first["time_left_s"] >= HORIZON_S - 0.3, first  # full time at the first frame
                send(ws, type="view_ready")  # again (a reconnect): the clock does not restart
                ended = _huds_until(ws, lambda h: h["ended"], timeout_s=HORIZON_S + 10)[-1]
                assert ended["ended"] == "time_up"
                assert time.monotonic() - reported >= HORIZON_S - 0.3
    log = _log(local_server, study)
    clock = log.steps[0]["clock"]
    assert clock["started_by"] == "view_ready"
    assert report_after_s <= clock["after_view_s"] < report_after_s + 1.0, clock
    assert all("clock" not in s for s in log.steps[1:])
    assert len(log.steps) == round(HORIZON_S / log.header["dt_s"])
    # every step says how long after its due time it ran (the export flags a hunt that fell behind)
    lags = [s["lag_s"] for s in log.steps]
    assert all(isinstance(lag, float) and 0 <= lag < HORIZON_S for lag in lags), lags[:5]
    assert log.steps[0]["action"]["v_mps"] == 0 and log.steps[0]["test"] is None  # the early keys/reveal


def test_a_page_that_never_reports_starts_after_the_grace(local_server, admin_headers):
    """A participant whose page never says it drew (to look at the start view for free): the clock
    starts `VIEW_GRACE_S` after the view attached, and the log says so."""
    study = _study(local_server, admin_headers)
    with participant_client(local_server.url) as client:
        walk_to_active(client, study)
        started = client.post(f"/api/study/{study}/active/start").json()
        headers = {"Cookie": cookie_header(client)}
        with (
            wsc.connect(
                f"{local_server.ws_url}/ws/study/{study}", additional_headers=headers, origin=local_server.url
            ) as ws,
            open_probe(
                local_server.ws_url + started["viser_path"], extra_headers=headers, origin=local_server.url
            ) as view,
        ):
            view.wait_for(lambda s: "/floor" in s.nodes, timeout_s=30)
            attached = time.monotonic()
            first = _huds_until(ws, lambda h: h["started"], timeout_s=VIEW_GRACE_S + 10)[-1]
            waited_s = time.monotonic() - attached
            assert VIEW_GRACE_S - 0.5 <= waited_s < VIEW_GRACE_S + 1.5, waited_s
            assert first["time_left_s"] >= HORIZON_S - 0.3, first
            _huds_until(ws, lambda h: h["ended"], timeout_s=HORIZON_S + 10)
    clock = _log(local_server, study).steps[0]["clock"]
    assert clock["started_by"] == "grace"
    assert VIEW_GRACE_S <= clock["after_view_s"] < VIEW_GRACE_S + 0.5, clock


def test_the_report_reaches_a_hunt_in_a_worker_process(live_server, admin_headers):
    """The same report through the worker's pipe (the default deployment)."""
    study = _study(live_server, admin_headers)
    with participant_client(live_server.url) as client:
        walk_to_active(client, study)
        started = client.post(f"/api/study/{study}/active/start").json()
        headers = {"Cookie": cookie_header(client)}
        with (
            wsc.connect(
                f"{live_server.ws_url}/ws/study/{study}", additional_headers=headers, origin=live_server.url
            ) as ws,
            open_probe(
                live_server.ws_url + started["viser_path"], extra_headers=headers, origin=live_server.url
            ) as view,
        ):
            view.wait_for(lambda s: "/floor" in s.nodes, timeout_s=30)
            send(ws, type="view_ready")
            reported = time.monotonic()
            _huds_until(ws, lambda h: h["started"], timeout_s=10)
            assert time.monotonic() - reported < 1.5
            _huds_until(ws, lambda h: h["ended"], timeout_s=HORIZON_S + 10)
    assert _log(live_server, study).steps[0]["clock"]["started_by"] == "view_ready"
