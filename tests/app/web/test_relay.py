"""The viser relay under hostile client frames, through the real server: the frame bomb (15 MiB of msgpack
that decodes to ~1 GB and holds the event loop for seconds), the allow-list and size cap between two
participants of two studies (viser re-broadcasts some client messages and replays them to later clients),
and garbage closing the sender with one log line (no traceback per frame)."""

from __future__ import annotations

import json
import logging
import time

import httpx
import msgpack
import pytest
import websockets
import websockets.sync.client as wsc

from app.live import viser_internals
from app.web import relay
from testkit.study_flow import cookie_header, participant_client, view_drawn, walk_to_active
from testkit.viser_probe.camera import camera_message
from testkit.viser_probe.client import open_probe
from testkit.viser_probe.wire import decode_frame

PROTOCOL = {
    "format": "treasurehunt-protocol/1",
    "id": "relay-probe",
    "name": "relay probe",
    "groups": [{"name": "only", "passive_test_deadline_ms": 1000}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "active", "name": "hunt", "conditions": [{"condition": "fog", "horizon_s": 120}]},
    ],
}
BOMB = msgpack.packb([{}] * (15 * 2**20 - 8))  # 15 MiB: one byte per empty map, 15.7 million dicts decoded
CAMERA = camera_message((0.0, -5.0, 5.0), (0.0, 0.0, 0.0))


class _FeedSpy:
    def __init__(self, unpacker, fed: list[int]) -> None:
        self._unpacker, self._fed = unpacker, fed

    def feed(self, data) -> None:
        self._fed.append(len(data))
        self._unpacker.feed(data)

    def __getattr__(self, name):
        return getattr(self._unpacker, name)


class MsgpackSpy:
    """The relay's msgpack, recording the size of every buffer it is asked to decode."""

    def __init__(self) -> None:
        self.fed: list[int] = []

    def __getattr__(self, name):
        return getattr(msgpack, name)

    def unpackb(self, data, **kw):
        self.fed.append(len(data))
        return msgpack.unpackb(data, **kw)

    def Unpacker(self, *args, **kw):
        return _FeedSpy(msgpack.Unpacker(*args, **kw), self.fed)


def make_study(server, admin_headers, study_id: str) -> str:
    r = httpx.post(
        server.url + "/api/studies",
        headers=admin_headers,
        data={"study_id": study_id},
        files={"file": ("p.json", json.dumps({**PROTOCOL, "id": study_id}).encode())},
        timeout=30,
    )
    assert r.status_code == 201, r.text
    return study_id


def hunting(server, client, study_id: str, pid: str) -> tuple[str, dict[str, str]]:
    """Walk a participant to their hunt and start it: the study's viser URL and the participant's headers.
    Each participant needs a recruitment id of their own (a second entry with one resumes the first)."""
    walk_to_active(client, study_id, pid)
    started = client.post(f"/api/study/{study_id}/active/start")
    assert started.status_code == 200, started.text
    return server.ws_url + started.json()["viser_path"], {"Cookie": cookie_header(client)}


def start_run(server) -> str:
    body = {"scenario": "lab-1", "condition": "fog", "seed": 1, "strategies": [{"name": "wall-follow"}]}
    r = httpx.post(server.url + "/api/runs", json=body, timeout=30)
    assert r.status_code == 201, r.text
    return r.json()["run_id"]


def send_and_wait_close(url: str, frames: list[bytes | str], headers=None, origin=None):
    """Send `frames` on a raw viser socket; the close frame the server answered with."""
    with wsc.connect(
        url, subprotocols=[relay.SUBPROTOCOL], additional_headers=headers, origin=origin, max_size=None
    ) as ws:
        for frame in frames:
            try:
                ws.send(frame)
            except websockets_closed():
                break
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                ws.recv(timeout=deadline - time.monotonic())
            except websockets_closed():
                return ws.close_code, ws.close_reason
            except TimeoutError:
                break
        return None, "still open"


def websockets_closed():
    import websockets

    return websockets.exceptions.ConnectionClosed


def test_a_frame_bomb_is_refused_before_decoding_and_everyone_else_is_still_served(
    live_server, admin_headers, monkeypatch
):
    spy = MsgpackSpy()
    monkeypatch.setattr(relay, "msgpack", spy)
    study = make_study(live_server, admin_headers, "bombed")
    run_id = start_run(live_server)
    with participant_client(live_server.url) as victim, participant_client(live_server.url) as attacker:
        url, headers = hunting(live_server, victim, study, "P1")
        _, attacker_headers = hunting(live_server, attacker, study, "P2")
        with (
            open_probe(url, extra_headers=headers, origin=live_server.url) as view,
            wsc.connect(
                f"{live_server.ws_url}/ws/study/{study}", additional_headers=headers, origin=live_server.url
            ) as app_socket,
        ):
            view_drawn(view, app_socket, timeout_s=20)
            # the victim turns on the spot: the view gets a frame with a new camera each 1/30 s (a view
            # whose camera and scene do not change is sent nothing)
            app_socket.send(json.dumps({"type": "keys", "forward": 0, "turn": 1}))
            targets = {
                f"{live_server.ws_url}/ws/viser/{run_id}": None,  # anyone: run ids are public
                url: attacker_headers,  # a participant of the same study (their viser socket, the same relay)
            }
            for target, target_headers in targets.items():
                frames_before = len(view.state.frames)
                code, reason = send_and_wait_close(target, [BOMB], target_headers, live_server.url)
                assert code == relay.POLICY_VIOLATION, (code, reason)
                assert f"a frame of {len(BOMB)} bytes" in reason
                # still served (measured, not timed here: benchmarks/bench_relay.py has the figures)
                t0 = time.perf_counter()
                assert httpx.get(live_server.url + "/api/catalog", timeout=30).status_code == 200
                get_ms = (time.perf_counter() - t0) * 1e3
                app_socket.send(json.dumps({"type": "keys", "forward": 0, "turn": 1}))  # held: repeated
                view.wait_for(lambda s, n=frames_before: len(s.frames) > n + 5, timeout_s=20)
                print(f"after the bomb to {target}: GET {get_ms:.1f} ms, the view still drawing")
            assert not view.state.closed
    assert spy.fed, "the relay decoded nothing (the camera reports must pass)"
    assert max(spy.fed) <= relay.FIRST_PERSON_VIEW.frame_cap_bytes, sorted(spy.fed)[-3:]


def replay_buffer_size(server) -> int:
    return viser_internals.replayed_message_count(server.app.state.hunts.local_hub.server)


def test_what_one_participant_sends_never_reaches_another_nor_the_replay_buffer(local_server, admin_headers):
    """Both on one viser server (the hunts in the app's process: the case where it could)."""
    first, second = (
        make_study(local_server, admin_headers, "one"),
        make_study(local_server, admin_headers, "two"),
    )
    with participant_client(local_server.url) as a, participant_client(local_server.url) as b:
        url_a, headers_a = hunting(local_server, a, first, "P3")
        url_b, headers_b = hunting(local_server, b, second, "P4")
        with (
            open_probe(url_b, extra_headers=headers_b, origin=local_server.url) as view_b,
            open_probe(url_a, extra_headers=headers_a, origin=local_server.url) as view_a,
        ):
            for view in (view_a, view_b):
                view.wait_for(lambda s: "/floor" in s.nodes, timeout_s=20)  # camera reports passed
            buffered = replay_buffer_size(local_server)
            # viser messages the first-person view does not take: dropped, the sender carries on
            view_a.send({"type": "GuiFormDirtyMessage", "uuid": "small"})
            view_a.send({"type": "GuiUpdateMessage", "uuid": "x", "updates": {"value": 1}})
            view_a.send({"type": "ShareUrlRequest"})
            view_a.send(CAMERA)
            time.sleep(0.5)
            assert not view_a.state.closed
            # big ones: over the cap, the sender is closed before its frame is decoded
            view_a.send({"type": "GuiFormDirtyMessage", "uuid": "big" + "x" * 300_000})
            state_a = view_a.wait_closed(10)
            assert state_a.close_code == relay.POLICY_VIOLATION
            assert "bytes" in state_a.close_reason
            time.sleep(1.0)
            frames_b = view_b.state
            assert not frames_b.of_type("GuiFormDirtyMessage"), "a participant's message reached another"
            assert frames_b.raw_bytes < 1_000_000, frames_b.raw_bytes
            assert replay_buffer_size(local_server) == buffered
            assert not frames_b.closed
        # a participant arriving later downloads no one's messages either
        with participant_client(local_server.url) as c:
            url_c, headers_c = hunting(local_server, c, second, "P5")
            with open_probe(url_c, extra_headers=headers_c, origin=local_server.url) as view_c:
                view_c.wait_for(lambda s: "/floor" in s.nodes, timeout_s=20)
                assert not view_c.state.of_type("GuiFormDirtyMessage")
                assert view_c.state.raw_bytes < 1_000_000


DEAD_PROXY = "http://127.0.0.1:9"  # the discard port: nothing listens there


def test_the_relay_reaches_viser_directly_whatever_proxy_the_environment_names(
    local_server, admin_headers, monkeypatch
):
    """websockets >= 15 sends a client through the environment's proxy by default, loopback included: the
    relay's own connection to viser must not, or a lab machine with HTTP(S)_PROXY set serves no hunt."""
    study = make_study(local_server, admin_headers, "proxied")
    with participant_client(local_server.url) as client:
        url, headers = hunting(local_server, client, study, "P8")
    for name in ("http_proxy", "https_proxy", "all_proxy", "ws_proxy"):
        for spelled in (name, name.upper()):
            monkeypatch.setenv(spelled, DEAD_PROXY)
    for spelled in ("no_proxy", "NO_PROXY"):
        monkeypatch.delenv(spelled, raising=False)
    # this client goes to the app directly; only the relay's upstream connection is under test
    try:
        ws = wsc.connect(
            url,
            subprotocols=[relay.SUBPROTOCOL],
            additional_headers=headers,
            origin=local_server.url,
            max_size=None,
            proxy=None,
            open_timeout=20,
        )
    except websockets.exceptions.InvalidStatus as exc:  # the relay refuses when it cannot reach viser
        pytest.fail(f"the relay did not reach viser with {DEAD_PROXY} in the environment: {exc}")
    with ws:
        first = ws.recv(timeout=20)  # viser's first frame: the relay is connected upstream
    assert decode_frame(first).messages


GARBAGE = {
    "not msgpack": b"\xc1\xc1\xc1",
    "a text frame": "hello",
    "a msgpack array": msgpack.packb([1, 2, 3]),
    "an unknown type": msgpack.packb({"type": "EvilMessage", "x": 1}),
    "a type that is not a string": msgpack.packb({"type": [1, 2]}),
    "a camera with a NaN": msgpack.packb({**CAMERA, "fov": float("nan")}),
    "a camera with an extra field": msgpack.packb({**CAMERA, "extra": 1}),
    "a camera with a short vector": msgpack.packb({**CAMERA, "position": [0.0, 1.0]}),
    "bytes after a message": msgpack.packb(CAMERA) + b"\x00",
    "a deep nest": b"\x91" * 200 + b"\xc0",
    "a huge map": msgpack.packb({str(i): i for i in range(40)}),
}


@pytest.mark.parametrize("kind", list(GARBAGE))
def test_garbage_closes_the_sender_with_one_log_line(live_server, caplog, capfd, kind):
    run_id = start_run(live_server)
    url = f"{live_server.ws_url}/ws/viser/{run_id}"
    caplog.set_level(logging.INFO)
    code, reason = send_and_wait_close(url, [GARBAGE[kind]] * 50)  # fifty of them: closed at the first
    assert code == relay.POLICY_VIOLATION, (code, reason)
    time.sleep(0.3)
    lines = [r for r in caplog.records if r.name == "treasurehunt.relay"]
    assert len(lines) == 1, [r.getMessage() for r in lines]
    assert not [r for r in caplog.records if r.exc_info or r.levelno >= logging.ERROR]
    out, err = capfd.readouterr()
    assert "Traceback" not in out + err
    # the run and its other observers carry on
    with open_probe(url) as observer:
        observer.wait_for(lambda s: "/lane0/robot" in s.nodes, timeout_s=20)


def test_camera_reports_faster_than_a_browser_sends_them_are_dropped(
    local_server, admin_headers, monkeypatch
):
    """A client flooding camera reports (to load the viser loop other participants' frames run on): the
    relay passes at most one per `min_interval_s`, and the client stays connected."""
    sent: list[float] = []
    real_connect = relay.connect

    async def counting_connect(*args, **kwargs):
        upstream = await real_connect(*args, **kwargs)
        real_send = upstream.send

        async def send(message, *a, **kw):
            sent.append(time.monotonic())
            return await real_send(message, *a, **kw)

        upstream.send = send
        return upstream

    monkeypatch.setattr(relay, "connect", counting_connect)
    study = make_study(local_server, admin_headers, "flood")
    with participant_client(local_server.url) as client:
        url, headers = hunting(local_server, client, study, "P9")
        with wsc.connect(
            url, subprotocols=[relay.SUBPROTOCOL], additional_headers=headers, origin=local_server.url
        ) as ws:
            frame = msgpack.packb(CAMERA)
            t0 = time.monotonic()
            for _ in range(1000):
                ws.send(frame)
            elapsed_s = time.monotonic() - t0
            time.sleep(0.3)
            ws.send(frame)  # still served
            deadline = time.monotonic() + 5
            while not sent or sent[-1] < t0 + elapsed_s + 0.25:
                assert time.monotonic() < deadline, len(sent)
                time.sleep(0.02)
    span_s = sent[-1] - sent[0]
    assert len(sent) <= span_s / relay.FIRST_PERSON_VIEW.min_interval_s + 2, (len(sent), span_s)
    assert len(sent) < 1000 / 4
