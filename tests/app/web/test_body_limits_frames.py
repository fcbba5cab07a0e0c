"""A hunting participant's frames never gap beyond 200 ms while someone posts the largest bodies the app
takes without credentials: a JSON body at its route's limit (64 KiB) and an upload at max_upload_bytes. What
found it: an 8 MB JSON array to `POST /api/runs`, parsed on the event loop, stopped every participant's
frames for 3.35 s. The frames are the participant's viser frames through the app's relay (the event loop),
timed where they arrive, with the participant turning on the spot (the camera moves every tick)."""

from __future__ import annotations

import contextlib
import itertools
import json
import subprocess
import sys
import textwrap
import time

import pytest
import websockets.sync.client as wsc

from app.web.bodies import JSON_BODY_BYTES
from testkit.study_flow import cookie_header, participant_client, send, view_drawn, walk_to_active
from testkit.viser_probe.client import open_probe

MAX_GAP_S = 0.2
POSTING_S = 4.0
PROTOCOL = {
    "format": "treasurehunt-protocol/1",
    "id": "frames",
    "name": "frames",
    "groups": [{"name": "only", "passive_test_deadline_ms": 750}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "active", "name": "hunt", "conditions": [{"condition": "none", "horizon_s": 60}]},
    ],
}


def _largest_json() -> bytes:
    """A JSON array of exactly the JSON routes' limit: parsed in full, then refused (422) by the model."""
    k = (JSON_BODY_BYTES - 3) // 2
    body = b"[" + b"0," * k + b"0" + b" " * (JSON_BODY_BYTES - 3 - 2 * k) + b"]"
    assert len(body) == JSON_BODY_BYTES and isinstance(json.loads(body), list)
    return body


# someone else, in a process of their own: posts the largest bodies back to back until killed
POSTER = textwrap.dedent(
    """
    import sys, httpx
    url, json_path, upload_path = sys.argv[1:]
    json_body, upload = open(json_path, "rb").read(), open(upload_path, "rb").read()
    as_json = {"content-type": "application/json"}
    with httpx.Client(base_url=url, timeout=30) as client:
        while True:
            for path in ("/api/runs", "/api/study/frames/enter"):
                print(client.post(path, content=json_body, headers=as_json).status_code, flush=True)
            files = {"file": ("p.json", upload)}
            r = client.post("/api/uploads/params", data={"strategy": "frontier"}, files=files)
            print(r.status_code, flush=True)
    """
)


def _start_poster(url: str, tmp_path, max_upload_bytes: int) -> subprocess.Popen:
    json_path, upload_path = tmp_path / "largest.json", tmp_path / "upload.json"
    json_path.write_bytes(_largest_json())
    upload = b"[" + b"1," * ((max_upload_bytes - 2) // 2 - 1) + b"1]"  # a params file of max_upload_bytes
    assert max_upload_bytes - 2 <= len(upload) <= max_upload_bytes
    upload_path.write_bytes(upload)
    args = [sys.executable, "-c", POSTER, url, str(json_path), str(upload_path)]
    return subprocess.Popen(args, stdout=subprocess.PIPE, text=True)


def hold_turn(ws, duration_s: float) -> None:
    """Hold the turn key for `duration_s`, repeating it as the page does (keys expire unless repeated)."""
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        send(ws, type="keys", forward=0, turn=1)
        time.sleep(0.1)


def _max_gap_s(times: list[float]) -> float:
    return max((b - a for a, b in itertools.pairwise(times)), default=float("inf"))


@pytest.mark.alone  # a 200 ms bound: a CPU-heavy test on the other core gapped it 214 ms and 887 ms in CI
def test_frames_keep_flowing_while_the_largest_bodies_are_posted(
    local_server, admin_headers, settings, tmp_path
):
    with participant_client(local_server.url) as admin:
        files = {"file": ("p.json", json.dumps(PROTOCOL).encode())}
        r = admin.post("/api/studies", headers=admin_headers, data={"study_id": "frames"}, files=files)
        assert r.status_code == 201, r.text
    client = participant_client(local_server.url)
    walk_to_active(client, "frames")
    path = client.post("/api/study/frames/active/start").json()["viser_path"]
    headers = {"Cookie": cookie_header(client)}
    with (
        contextlib.closing(client),
        open_probe(local_server.ws_url + path, extra_headers=headers, origin=local_server.url) as probe,
        wsc.connect(
            f"{local_server.ws_url}/ws/study/frames", additional_headers=headers, origin=local_server.url
        ) as ws,
    ):
        view_drawn(probe, ws)
        hold_turn(ws, 1.0)  # the camera turns every tick
        poster = _start_poster(local_server.url, tmp_path, settings.max_upload_bytes)
        try:
            assert poster.stdout is not None and poster.stdout.readline().strip() == "422"  # it posts
            t0 = time.perf_counter()
            hold_turn(ws, POSTING_S)
            t1 = time.perf_counter()
        finally:
            poster.kill()
        statuses = [int(line) for line in poster.communicate(timeout=30)[0].split()]
        frames = [f.t for f in probe.frames if t0 <= f.t <= t1]
        send(ws, type="keys", forward=0, turn=0)
    assert len(statuses) >= 6, statuses  # each body was posted, and more than once
    assert set(statuses) <= {422, 201}, statuses  # every one taken in full and judged: none over its limit
    assert len(frames) >= POSTING_S * 5, f"only {len(frames)} frames in {POSTING_S} s"
    assert _max_gap_s([t0, *frames, t1]) <= MAX_GAP_S, f"frames gapped {_max_gap_s([t0, *frames, t1]):.3f} s"
