"""The headless participants of `bench_participants.py`'s drive rounds, in a process of their own: one
asyncio loop, two sockets per participant (the viser relay, with a ViewerCameraMessage first as the
browser sends it, and the app's study socket), keys sent at `KEYS_HZ` from a seeded random walk
(`key_walk`), the HUD read until the hunt ends. What each saw is a `ClientRecord` (times: time.monotonic(),
the same clock as the server's process)."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from testkit.viser_probe.camera import CAMERA_TYPES, DEFAULT_CAMERA, camera_message
from testkit.viser_probe.wire import VISER_SUBPROTOCOL, decode_frame, encode_client_message

KEYS_HZ = 20.0


def key_walk(rng: np.random.Generator, n: int, p_change: float = 0.1) -> list[tuple[int, int]]:
    """`n` successive (forward, turn) key states: each tick keeps the last with probability 1 - p_change."""
    keys, state = [], (1, 0)
    for _ in range(n):
        if rng.random() < p_change:
            state = (int(rng.integers(-1, 2)), int(rng.integers(-1, 2)))
        keys.append(state)
    return keys


@dataclass(frozen=True)
class ClientSpec:
    ws_url: str
    origin: str
    study: str
    cookies: tuple[str, ...]
    viser_paths: tuple[str, ...]
    horizon_s: float
    seed: int


@dataclass
class ClientRecord:
    """What one headless participant saw (times: time.monotonic(), the same clock in both processes)."""

    frame_t: list[float] = field(default_factory=list)
    camera_frame_t: list[float] = field(default_factory=list)
    hud_t: list[float] = field(default_factory=list)
    moving: list[tuple[float, bool]] = field(default_factory=list)  # (time, a key held from then on)
    keys_sent: int = 0
    ended: str | None = None
    viser_closed_early: bool = False
    app_closed_early: bool = False
    errors: list[str] = field(default_factory=list)


async def _one_participant(spec: ClientSpec, i: int, deadline: float) -> ClientRecord:
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    rec = ClientRecord()
    headers = {"Cookie": spec.cookies[i]}
    cam = DEFAULT_CAMERA
    viser = await connect(
        spec.ws_url + spec.viser_paths[i],
        subprotocols=[VISER_SUBPROTOCOL],  # type: ignore[list-item]
        origin=spec.origin,  # type: ignore[arg-type]
        additional_headers=headers,
        max_size=None,
        compression=None,
    )
    first = camera_message(
        cam.position, cam.look_at, cam.up, cam.fov, cam.aspect, image_height=cam.image_height
    )
    await viser.send(encode_client_message(first))
    app = await connect(
        f"{spec.ws_url}/ws/study/{spec.study}",
        origin=spec.origin,  # type: ignore[arg-type]
        additional_headers=headers,
        compression=None,
    )
    done = asyncio.Event()

    async def read_viser() -> None:
        drawn = False
        try:
            async for frame in viser:
                t = time.monotonic()
                rec.frame_t.append(t)
                try:
                    messages = decode_frame(frame).messages
                    if not drawn and any(m.get("name") == "/floor" for m in messages):
                        drawn = True  # the hunt's scene is here: report it drawn, as the page does
                        with contextlib.suppress(ConnectionClosed):
                            await app.send(json.dumps({"type": "view_ready"}))
                    if any(m.get("type") in CAMERA_TYPES for m in messages):
                        rec.camera_frame_t.append(t)
                except ValueError as e:
                    rec.errors.append(f"viser frame: {e}")
        except ConnectionClosed:
            pass
        if not done.is_set():
            rec.viser_closed_early = True

    async def read_app() -> None:
        try:
            async for text in app:
                rec.hud_t.append(time.monotonic())
                message = json.loads(text)
                if message.get("type") == "error":
                    rec.errors.append(f"app: {message.get('detail')}")
                if message.get("ended"):
                    rec.ended = message["ended"]
                    done.set()
                    return
        except ConnectionClosed:
            pass
        if not done.is_set():
            rec.app_closed_early = True
            done.set()

    async def send_keys() -> None:
        rng = np.random.default_rng([spec.seed, i])
        period = 1.0 / KEYS_HZ
        walk = key_walk(rng, int((2 * spec.horizon_s + 30) * KEYS_HZ))
        t_next = time.monotonic()
        for forward, turn in walk:
            if done.is_set():
                return
            try:
                await app.send(json.dumps({"type": "keys", "forward": forward, "turn": turn}))
            except ConnectionClosed:
                return
            moving = (forward, turn) != (0, 0)
            if not rec.moving or rec.moving[-1][1] != moving:
                rec.moving.append((time.monotonic(), moving))
            rec.keys_sent += 1
            t_next += period
            await asyncio.sleep(max(t_next - time.monotonic(), 0.0))

    tasks = [asyncio.create_task(c()) for c in (read_viser, read_app, send_keys)]
    try:
        await asyncio.wait_for(done.wait(), max(deadline - time.monotonic(), 0.1))
    except TimeoutError:
        rec.errors.append("the hunt did not end before the client's deadline")
    done.set()
    await asyncio.sleep(0.2)
    await app.close()
    await viser.close()
    for t in tasks:
        t.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)
    return rec


async def _all_participants(spec: ClientSpec) -> list[ClientRecord]:
    deadline = time.monotonic() + 2 * spec.horizon_s + 30  # as drive_round's limit
    return list(
        await asyncio.gather(*(_one_participant(spec, i, deadline) for i in range(len(spec.cookies))))
    )


def run_clients(spec: ClientSpec) -> dict[str, Any]:
    """The client process's entry point: every participant's record and the process's CPU."""
    cpu0, wall0 = time.process_time(), time.monotonic()
    records = asyncio.run(_all_participants(spec))
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    # plain dicts: what the benchmark's JSON holds
    return {"records": [dataclasses.asdict(r) for r in records], "cpu_percent_of_a_core": 100 * cpu / wall}
