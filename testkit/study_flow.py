"""Walking a scripted participant through a study over HTTP (for the participant tests and benchmarks)."""

from __future__ import annotations

import json
import math
import time
from typing import Any

import httpx


class Recorder:
    """Keeps the body of every HTTP response (the privacy probe reads them all)."""

    def __init__(self) -> None:
        self.bodies: list[str] = []

    def __call__(self, response: httpx.Response) -> None:
        response.read()
        self.bodies.append(response.text)


def participant_client(base_url: str, recorder: Recorder | None = None) -> httpx.Client:
    hooks = {"response": [recorder]} if recorder is not None else {}
    return httpx.Client(base_url=base_url, event_hooks=hooks, timeout=30)


def cookie_header(client: httpx.Client) -> str:
    return "; ".join(f"{k}={v}" for k, v in client.cookies.items())


def pass_device_check(client: Any, view: dict[str, Any], study: str = "demo") -> Any:
    """Answer a device step as a laptop with a GPU would (an httpx or TestClient client); the response."""
    report = {"step": view["step"], "renderer": "ANGLE (test GPU)", "width_px": 1280, "height_px": 800}
    return client.post(f"/api/study/{study}/device", json=report | {"fps": 60.0, "key": " "})


def walk_to_active(client: httpx.Client, study: str = "demo", pid: str = "P1") -> dict[str, Any]:
    """Enter and answer everything up to the first active trial; returns its view."""
    view = client.post(f"/api/study/{study}/enter", json={"pid": pid, "consent": True}).json()
    while view["kind"] != "active":
        if view["kind"] == "instructions":
            view = client.post(f"/api/study/{study}/advance", json={"step": view["step"]}).json()
        elif view["kind"] == "passive":
            trial = client.post(f"/api/study/{study}/passive/next").json()
            answer = {"id": trial["id"], "response": "left", "rt_ms": 321.0, "timed_out": False}
            client.post(f"/api/study/{study}/passive/answer", json=answer).raise_for_status()
            view = client.get(f"/api/study/{study}/view").json()
        elif view["kind"] == "device":
            view = pass_device_check(client, view, study).raise_for_status().json()["view"]
        elif view["kind"] == "attention":
            answer = {"step": view["step"], "option": 0}
            view = client.post(f"/api/study/{study}/attention", json=answer).raise_for_status().json()
        elif view["kind"] == "active_training":
            r = client.post(
                f"/api/study/{study}/advance", json={"step": view["step"], "trial": view["trial"]}
            )
            if r.status_code == 425:  # the server paces the examples: wait as it says, then again
                time.sleep(int(r.headers["Retry-After-Ms"]) / 1000)
                continue
            view = r.json()
        else:
            raise AssertionError(f"unexpected step {view}")
    return view


def send(ws: Any, **message: Any) -> None:
    ws.send(json.dumps(message))


def view_drawn(view: Any, ws: Any, timeout_s: float = 30.0) -> None:
    """What the page does once its view has drawn its first frame: wait for the hunt's scene in the
    viser probe `view`, then report it on the hunt's socket `ws` (the hunt's clock starts)."""
    view.wait_for(lambda s: "/floor" in s.nodes, timeout_s=timeout_s)
    send(ws, type="view_ready")


def steer_keys(pose: tuple[float, float, float], goal_xy: tuple[float, float]) -> tuple[int, int]:
    """(forward, turn) keys that turn the avatar toward `goal_xy`, then walk up to it (test-side truth:
    the page has none)."""
    x, y, theta = pose
    error = math.atan2(goal_xy[1] - y, goal_xy[0] - x) - theta
    error = math.atan2(math.sin(error), math.cos(error))
    if abs(error) > 0.15:
        return 0, (1 if error > 0 else -1)
    return (1 if math.hypot(goal_xy[0] - x, goal_xy[1] - y) > 0.6 else 0), 0


def play_hunt(
    server: Any, client: httpx.Client, study: str, participant_id: str, timeout_s: float = 60.0
) -> dict[str, bool]:
    """Play the participant's current hunt to its end on `server` (a `LiveServer` running its hunts in its
    own process, `hunt_workers=0`, whose hunts the test may read): attach a first-person view and report
    it drawn (that starts the clock), walk to the target nearest the start, read its first feature and
    classify it as the treasure. Returns whether it revealed and classified."""
    import websockets.sync.client as wsc

    from testkit.viser_probe.client import open_probe

    started = client.post(f"/api/study/{study}/active/start").raise_for_status().json()
    hunt = server.app.state.hunts.local_hub.hunt(participant_id)
    x, y, _ = hunt.pose
    goal = min(hunt.episode.scenario.targets, key=lambda t: math.hypot(t.x_m - x, t.y_m - y))
    headers = {"Cookie": cookie_header(client)}
    revealed = classified = False
    with (
        open_probe(server.ws_url + started["viser_path"], extra_headers=headers, origin=server.url) as view,
        wsc.connect(f"{server.ws_url}/ws/study/{study}", additional_headers=headers, origin=server.url) as ws,
    ):
        view_drawn(view, ws)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                text = ws.recv(timeout=0.1)
            except TimeoutError:
                text = None
            if text is not None:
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
        else:
            raise AssertionError(f"the hunt did not end within {timeout_s} s")
    return {"revealed": revealed, "classified": classified}
