"""The viser relay under frame bombs: a participant's frame rate and a GET's latency, quiet and while bombed.

    python benchmarks/bench_relay.py [--seconds 10] [--bombs 10] [--json FILE]

The app in this process (uvicorn on a loopback port, an SQLite store), one study with one fogged hunt and a
watch run (lab-1, wall-follow). A participant hunts: a headless viser client on the study's socket through
the relay (its camera report first, as the browser sends), counting the frames of their view. Beside it a
thread GETs `/api/catalog` every 50 ms. Two windows of --seconds each: quiet, then bombed — --bombs
frames of 15 MiB (a msgpack array of empty maps), alternately to `/ws/viser/<run>`
(anonymous) and to the study's viser socket (a second participant's cookie), each on a fresh socket,
spread over the window. Per window: the participant's frames per second and longest gap between frames,
the GET's p50/p95/max; per bomb, the time from the end of sending to the close frame (and its code);
the process's RSS before and after. For scale, the decoding the relay used to do per bomb, on the event
loop: `msgpack.unpackb` of the same frame, timed here once, with the RSS it took.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import itertools
import json
import multiprocessing
import resource
import statistics
import tempfile
import threading
import time
from pathlib import Path

import httpx
import msgpack
import websockets
import websockets.sync.client as wsc

from app.commands.serve import WS_MAX_CLIENT_FRAME_BYTES
from app.web import relay
from app.web.settings import Settings
from testkit.server import LiveServer
from testkit.study_flow import cookie_header, participant_client, walk_to_active
from testkit.viser_probe.client import open_probe

TOKEN = "bench-token-" + "x" * 20
PROTOCOL = {
    "format": "treasurehunt-protocol/1",
    "id": "bomb",
    "name": "bomb",
    "groups": [{"name": "only", "passive_test_deadline_ms": 1000}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "active", "name": "hunt", "conditions": [{"condition": "fog", "horizon_s": 300}]},
    ],
}


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def hunting(server: LiveServer, client: httpx.Client) -> tuple[str, dict[str, str]]:
    walk_to_active(client, "bomb")
    started = client.post("/api/study/bomb/active/start")
    started.raise_for_status()
    return server.ws_url + started.json()["viser_path"], {"Cookie": cookie_header(client)}


class Getter(threading.Thread):
    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.url, self.samples, self.stop = url, [], threading.Event()

    def run(self) -> None:
        with httpx.Client(timeout=60) as c:
            while not self.stop.is_set():
                t0 = time.perf_counter()
                c.get(self.url).raise_for_status()
                self.samples.append((t0, (time.perf_counter() - t0) * 1e3))
                self.stop.wait(0.05)


_FRAME: list[bytes] = []  # the bomber process's frame, built once by its initializer


def _build_frame() -> None:
    _FRAME.append(msgpack.packb([{}] * (15 * 2**20 - 8)))


def bomb(url: str, headers: dict[str, str] | None, origin: str) -> dict:
    """In the bomber process (so that building, masking and sending 15 MiB does not share this process's
    GIL with the server): one bomb on a fresh socket, and the time to the close frame."""
    with wsc.connect(url, subprotocols=[relay.SUBPROTOCOL], additional_headers=headers, origin=origin) as ws:
        with contextlib.suppress(websockets.exceptions.ConnectionClosed):  # refused from its header
            ws.send(_FRAME[0])
        sent = time.perf_counter()
        try:
            while True:
                ws.recv(timeout=30)
        except Exception:  # the close frame (ConnectionClosed), or a timeout
            pass
        return {"close_ms": (time.perf_counter() - sent) * 1e3, "code": ws.close_code}


def window(frames: list[float], gets: list[tuple[float, float]], t0: float, t1: float) -> dict:
    ts = [t for t in frames if t0 <= t < t1]
    gaps = [b - a for a, b in itertools.pairwise(ts)]
    lat = sorted(ms for t, ms in gets if t0 <= t < t1)
    q = statistics.quantiles(lat, n=20) if len(lat) >= 2 else [float("nan")] * 19
    return {
        "frames_per_s": len(ts) / (t1 - t0),
        "longest_gap_ms": max(gaps, default=float("nan")) * 1e3,
        "get_p50_ms": statistics.median(lat) if lat else float("nan"),
        "get_p95_ms": q[18],
        "get_max_ms": max(lat, default=float("nan")),
        "gets": len(lat),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each window")
    ap.add_argument("--bombs", type=int, default=10, help="bombs in the bombed window")
    ap.add_argument(
        "--serve-frame-cap",
        action="store_true",
        help="uvicorn's ws_max_size as `treasurehunt serve` sets it (else 16 MiB: the relay's cap alone)",
    )
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args()
    frame = msgpack.packb([{}] * (15 * 2**20 - 8))
    out: dict = {
        "bomb_bytes": len(frame),
        "ws_max_size": WS_MAX_CLIENT_FRAME_BYTES if args.serve_frame_cap else None,
    }

    bomber = concurrent.futures.ProcessPoolExecutor(
        1, mp_context=multiprocessing.get_context("spawn"), initializer=_build_frame
    )
    bomber.submit(time.sleep, 0).result()  # started, its frame built
    with tempfile.TemporaryDirectory() as tmp:
        server = LiveServer(Settings(data_dir=Path(tmp), admin_token=TOKEN))
        if args.serve_frame_cap:
            server.server.config.ws_max_size = WS_MAX_CLIENT_FRAME_BYTES
        server.start()
        try:
            admin = {"Authorization": f"Bearer {TOKEN}"}
            files = {"file": ("bomb.json", json.dumps(PROTOCOL).encode())}
            httpx.post(
                server.url + "/api/studies", headers=admin, data={"study_id": "bomb"}, files=files, timeout=30
            ).raise_for_status()
            run = httpx.post(
                server.url + "/api/runs",
                json={"scenario": "lab-1", "strategies": [{"name": "wall-follow"}]},
                timeout=30,
            )
            run.raise_for_status()
            run_url = f"{server.ws_url}/ws/viser/{run.json()['run_id']}"
            with participant_client(server.url) as victim, participant_client(server.url) as attacker:
                url, headers = hunting(server, victim)
                _, attacker_headers = hunting(server, attacker)
                with open_probe(url, extra_headers=headers, origin=server.url) as view:
                    view.wait_for(lambda s: "/floor" in s.nodes, timeout_s=30)
                    getter = Getter(server.url + "/api/catalog")
                    getter.start()
                    time.sleep(1.0)
                    rss0 = rss_mb()
                    t0 = time.perf_counter()
                    time.sleep(args.seconds)
                    t1 = time.perf_counter()
                    bombs = []
                    for i in range(args.bombs):
                        target = (run_url, None) if i % 2 == 0 else (url, attacker_headers)
                        result = bomber.submit(bomb, *target, server.url).result()
                        bombs.append({"to": "watch" if i % 2 == 0 else "study", **result})
                        time.sleep(max(0.0, t1 + (i + 1) * args.seconds / args.bombs - time.perf_counter()))
                    t2 = time.perf_counter()
                    rss1 = rss_mb()
                    getter.stop.set()
                    getter.join()
                    frames = [f.t for f in view.state.frames]
                    out["quiet"] = window(frames, getter.samples, t0, t1)
                    out["bombed"] = window(frames, getter.samples, t1, t2)
                    out["bombs"] = bombs
                    out["rss_mb"] = {"before": rss0, "after": rss1}
        finally:
            server.stop()
            bomber.shutdown()

    # what the relay used to do with each bomb, on the event loop
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t = time.perf_counter()
    decoded = msgpack.unpackb(frame, raw=False, strict_map_key=False)
    out["old_decode"] = {
        "s": time.perf_counter() - t,
        "peak_rss_growth_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 - before,
        "objects": len(decoded),
    }
    del decoded

    for name in ("quiet", "bombed"):
        w = out[name]
        print(
            f"{name:6}: participant {w['frames_per_s']:.1f} frames/s, "
            f"longest gap {w['longest_gap_ms']:.0f} ms; "
            f"GET /api/catalog p50 {w['get_p50_ms']:.1f} ms, p95 {w['get_p95_ms']:.1f} ms, "
            f"max {w['get_max_ms']:.1f} ms ({w['gets']} GETs)"
        )
    closes = [b["close_ms"] for b in out["bombs"]]
    print(
        f"bombs : {len(closes)} of {len(frame) / 2**20:.0f} MiB, "
        f"closed with {sorted({b['code'] for b in out['bombs']})} "
        f"after p50 {statistics.median(closes):.0f} ms, max {max(closes):.0f} ms (end of send to close frame)"
    )
    print(f"RSS   : {out['rss_mb']['before']:.0f} MB before, {out['rss_mb']['after']:.0f} MB after the bombs")
    od = out["old_decode"]
    print(
        f"old   : msgpack.unpackb of one bomb (what the relay did on the event loop): {od['s']:.2f} s, "
        f"peak RSS +{od['peak_rss_growth_mb']:.0f} MB, {od['objects']} objects"
    )
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
