"""Walking a scripted participant through a study over HTTP (for the participant tests and benchmarks)."""

from __future__ import annotations

import json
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
