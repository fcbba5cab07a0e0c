"""Hundreds of never-reading websockets from one client, beside a hunting participant: the participant's
frames, with the per-client socket limit off and at its default, side by side in one run.

    python benchmarks/bench_sockets.py [--sockets 200] [--seconds 15] [--json FILE]

For each setting (`websockets_per_client` 100000, i.e. off, then the default 64), the app in this process
(uvicorn on a loopback port, an SQLite store), a watch run (lab-1, wall-follow) and one study with a fogged
hunt. The participant hunts from 127.0.0.1: a headless viser client on the study's socket through the relay
(its camera report first, as the browser sends), turning all the time (keys on the hunt's socket), counting
the frames of their view. A second process then
opens --sockets websockets to the run's view `/ws/viser/<run>` from the same address, each reading nothing
once its client's queue is full (websockets' sync client stops reading at 16 queued messages: the kernel's
buffers fill behind it, as with a client that never reads). Two windows of --seconds: quiet, then with the
sockets open. Per window: the participant's frames per second, longest gap and p99 gap between frames; the
sockets admitted and refused; the load average before and after.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import itertools
import json
import multiprocessing
import os
import statistics
import tempfile
import threading
import time
from pathlib import Path

import httpx
import websockets.sync.client as wsc

from app.web import relay
from app.web.settings import Settings
from testkit.server import LiveServer
from testkit.study_flow import cookie_header, participant_client, send, view_drawn, walk_to_active
from testkit.viser_probe.client import open_probe

TOKEN = "bench-token-" + "x" * 20
PROTOCOL = {
    "format": "treasurehunt-protocol/1",
    "id": "flood",
    "name": "flood",
    "groups": [{"name": "only", "passive_test_deadline_ms": 1000}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "active", "name": "hunt", "conditions": [{"condition": "fog", "horizon_s": 300}]},
    ],
}
_OPEN: list = []  # the opener process's sockets, kept open until it is told to close them


def open_sockets(url: str, origin: str, n: int) -> dict:
    """In the opener process: n websockets to `url`, none read by us (module docstring)."""
    admitted = refused = 0
    for _ in range(n):
        try:
            ws = wsc.connect(
                url, subprotocols=[relay.SUBPROTOCOL], origin=origin, open_timeout=10, max_queue=16
            )
        except Exception:  # refused at the handshake (HTTP 403), or timed out
            refused += 1
            continue
        _OPEN.append(ws)
        admitted += 1
    return {"admitted": admitted, "refused": refused}


def close_sockets() -> int:
    n = len(_OPEN)
    for ws in _OPEN:
        with contextlib.suppress(Exception):
            ws.close(timeout=1)
    _OPEN.clear()
    return n


def turn(hunt, done: threading.Event) -> None:
    """The participant keeps turning (the key repeated every 100 ms, as the page does): every frame of
    their view moves. The HUD messages are read and dropped."""
    while not done.is_set():
        send(hunt, type="keys", forward=0, turn=1)
        until = time.monotonic() + 0.1
        with contextlib.suppress(TimeoutError):
            while (left := until - time.monotonic()) > 0:
                hunt.recv(timeout=left)


def window(frames: list[float], t0: float, t1: float) -> dict:
    ts = [t for t in frames if t0 <= t < t1]
    gaps = sorted(b - a for a, b in itertools.pairwise(ts))
    p99 = statistics.quantiles(gaps, n=100)[98] if len(gaps) >= 2 else float("nan")
    return {
        "frames_per_s": len(ts) / (t1 - t0),
        "longest_gap_ms": (gaps[-1] if gaps else float("nan")) * 1e3,
        "p99_gap_ms": p99 * 1e3,
    }


def one_setting(per_client: int, n_sockets: int, seconds: float, opener) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        server = LiveServer(
            Settings(data_dir=Path(tmp), admin_token=TOKEN, websockets_per_client=per_client)
        ).start()
        try:
            admin = {"Authorization": f"Bearer {TOKEN}"}
            files = {"file": ("flood.json", json.dumps(PROTOCOL).encode())}
            httpx.post(
                server.url + "/api/studies",
                headers=admin,
                data={"study_id": "flood"},
                files=files,
                timeout=30,
            ).raise_for_status()
            run = httpx.post(
                server.url + "/api/runs",
                json={"scenario": "lab-1", "strategies": [{"name": "wall-follow"}]},
                headers=admin,
                timeout=30,
            )
            run.raise_for_status()
            run_url = f"{server.ws_url}/ws/viser/{run.json()['run_id']}"
            with participant_client(server.url) as person:
                walk_to_active(person, "flood")
                started = person.post("/api/study/flood/active/start")
                started.raise_for_status()
                url = server.ws_url + started.json()["viser_path"]
                cookie = {"Cookie": cookie_header(person)}
                hunt_url = f"{server.ws_url}/ws/study/flood"
                with (
                    open_probe(url, extra_headers=cookie, origin=server.url) as view,
                    wsc.connect(hunt_url, additional_headers=cookie, origin=server.url) as hunt,
                ):
                    view_drawn(view, hunt)
                    turning = threading.Event()
                    keys = threading.Thread(target=turn, args=(hunt, turning), daemon=True)
                    keys.start()
                    time.sleep(1.0)
                    load0 = os.getloadavg()
                    t0 = time.perf_counter()
                    time.sleep(seconds)
                    t1 = time.perf_counter()
                    opened = opener.submit(open_sockets, run_url, server.url, n_sockets).result()
                    t2 = time.perf_counter()
                    time.sleep(seconds)
                    t3 = time.perf_counter()
                    load1 = os.getloadavg()
                    turning.set()
                    keys.join()
                    frames = [f.t for f in view.state.frames]
                    closed = opener.submit(close_sockets).result()
            return {
                "websockets_per_client": per_client,
                "quiet": window(frames, t0, t1),
                "opening": window(frames, t1, t2) | {"s": t2 - t1},
                "open": window(frames, t2, t3),
                **opened,
                "closed": closed,
                "load_before": load0,
                "load_after": load1,
            }
        finally:
            server.stop()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sockets", type=int, default=200, help="never-reading sockets from the one client")
    ap.add_argument("--seconds", type=float, default=15.0, help="length of each window")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args()
    opener = concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    opener.submit(time.sleep, 0).result()
    try:
        results = [one_setting(limit, args.sockets, args.seconds, opener) for limit in (100_000, 64)]
    finally:
        opener.shutdown()
    for r in results:
        name = "off" if r["websockets_per_client"] >= 100_000 else str(r["websockets_per_client"])
        print(
            f"limit {name:>4}: {r['admitted']} sockets admitted, {r['refused']} refused "
            f"(opening took {r['opening']['s']:.1f} s); "
            f"load {r['load_before'][0]:.2f} → {r['load_after'][0]:.2f}"
        )
        for w in ("quiet", "opening", "open"):
            v = r[w]
            print(
                f"  {w:<8} participant's view: {v['frames_per_s']:5.1f} frames/s, longest gap "
                f"{v['longest_gap_ms']:7.0f} ms, p99 gap {v['p99_gap_ms']:6.0f} ms"
            )
    if args.json:
        args.json.write_text(json.dumps({"sockets": args.sockets, "results": results}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
