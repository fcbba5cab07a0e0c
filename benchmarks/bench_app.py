"""The observer view under load: six strategies side by side in webots-a-15 under fog.

    python benchmarks/bench_app.py [--seconds 30] [--max-seconds 10] [--browser-trials 3] [--json FILE]

What it measures, on the app as `treasurehunt serve` runs it (uvicorn in this process, viser behind the
relay, an SQLite store taking every row):

- 1×: a run of 6 strategies at speed 1×, with two observers connected (each a headless viser client
  through the relay plus the page's status websocket): tick rate [Hz], tick time p50/p95/p99/max [ms],
  simulated over wall time, robot pose updates per second each observer got, CPU of the process.
- max: the same run restarted at speed "max", still drawing: simulated over wall time, tick p99.
- start: Chromium (Playwright) on /watch clicks Start; the time until the browser's viser socket gets
  the frame that creates the robots, and until a screenshot of the view shows lane 0's robot colour
  (median over trials).

The tick time is the loop's whole work per tick: commands, stepping every lane, drawing, flushing viser.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

from app.web.settings import Settings
from testkit.server import LiveServer
from testkit.viser_probe.client import open_probe
from testkit.viser_probe.wire import decode_frame

STRATEGIES = ["adaptive-switch", "random-walk", "area-coverage", "wall-follow", "forward-explore", "frontier"]
RUN = {
    "scenario": "webots-a-15",
    "condition": "fog",
    "seed": 1,
    "strategies": [{"name": s} for s in STRATEGIES],
}
LANE0_RGB = np.array([230, 120, 30])  # app.live.scene.LANE_COLOURS[0]


def pct(values, q):
    return float(np.percentile(np.asarray(values) * 1e3, q)) if values else float("nan")


class StatusWatcher:
    """The page's status websocket, read in a thread (as a second kind of observer load)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.messages = 0
        self._stop = threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)
        self.thread.start()

    async def _run(self) -> None:
        from websockets.asyncio.client import connect

        async with connect(self.url, max_size=None) as ws:
            while not self._stop.is_set():
                try:
                    await asyncio.wait_for(ws.recv(), 0.5)
                    self.messages += 1
                except TimeoutError:
                    pass

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(5)


def pose_updates(probe, name: str) -> int:
    """Frames that moved the robot (viser sends a position or an orientation only when it changed)."""
    moved = {
        m["_frame"]
        for m in probe.messages
        if m.get("type") in ("SetPositionMessage", "SetOrientationMessage") and m.get("name") == name
    }
    return len(moved)


def measure_window(run, probes, seconds: float) -> dict:
    t_sim0 = max(lane.t_s for lane in run.lanes)
    ticks0 = run.ticks_done
    updates0 = [pose_updates(p, "/lane0/robot") for p in probes]
    frames0 = [len(p.frames) for p in probes]
    cpu0, wall0 = time.process_time(), time.perf_counter()
    time.sleep(seconds)
    cpu1, wall1 = time.process_time(), time.perf_counter()
    new = run.ticks_done - ticks0
    ticks = list(run.tick_times_s)[-new:] if new else []
    wall = wall1 - wall0
    updates = [(pose_updates(p, "/lane0/robot") - u0) / wall for p, u0 in zip(probes, updates0, strict=True)]
    return {
        "wall_s": wall,
        "ticks": len(ticks),
        "tick_rate_hz": len(ticks) / wall,
        "tick_p50_ms": pct(ticks, 50),
        "tick_p95_ms": pct(ticks, 95),
        "tick_p99_ms": pct(ticks, 99),
        "tick_max_ms": pct(ticks, 100),
        "sim_over_wall": (max(lane.t_s for lane in run.lanes) - t_sim0) / wall,
        "robot_updates_per_s": updates,
        "frames_per_s": [(len(p.frames) - f0) / wall for p, f0 in zip(probes, frames0, strict=True)],
        "cpu_percent_of_a_core": 100 * (cpu1 - cpu0) / wall,
    }


def browser_start_times(server: LiveServer, trials: int) -> list[dict]:
    from playwright.sync_api import sync_playwright

    from testkit.chromium import CHROMIUM, CHROMIUM_ARGS

    out = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        for _ in range(trials):
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(server.url + "/watch")
            page.wait_for_selector("#s-adaptive-switch")
            for s in STRATEGIES:
                if not page.is_checked(f"#s-{s}"):
                    page.check(f"#s-{s}")
            page.select_option("#scenario", "webots-a-15")
            page.fill("#condition", "fog")
            got: dict[str, float] = {}

            def on_socket(ws, got=got):
                if "/ws/viser/" not in ws.url:
                    return

                def on_frame(payload, got=got):
                    if "frame" in got or not isinstance(payload, bytes):
                        return
                    names = {m.get("name") for m in decode_frame(payload).messages}
                    if "/lane0/robot" in names:
                        got["frame"] = time.perf_counter()

                ws.on("framereceived", on_frame)

            page.on("websocket", on_socket)
            t0 = time.perf_counter()
            page.click("#start")
            box = page.locator("#viewer").bounding_box()
            deadline = t0 + 60
            drawn = None
            while time.perf_counter() < deadline:
                if "frame" in got:
                    png = page.screenshot(clip=box)
                    from io import BytesIO

                    from PIL import Image

                    pixels = np.asarray(Image.open(BytesIO(png)).convert("RGB")).reshape(-1, 3).astype(int)
                    if (np.abs(pixels - LANE0_RGB).max(axis=1) < 30).sum() >= 20:
                        drawn = time.perf_counter()
                        break
                page.wait_for_timeout(100)
            out.append(
                {
                    "frame_with_robots_s": got.get("frame", float("nan")) - t0,
                    "robots_on_screen_s": (drawn or float("nan")) - t0,
                }
            )
            page.evaluate(
                "(() => { const run = new URLSearchParams(location.search).get('run');"
                " return fetch('/api/runs/' + run, {method: 'DELETE',"
                " headers: {'X-Run-Token': sessionStorage.getItem('run-control:' + run) || ''}}); })()"
            )
            page.close()
        browser.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="length of the 1× window")
    ap.add_argument("--max-seconds", type=float, default=10.0, help="length of the max-speed window")
    ap.add_argument("--browser-trials", type=int, default=3, help="0 to skip the browser measurement")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        server = LiveServer(Settings(data_dir=Path(tmp), admin_token="bench-token-" + "x" * 20)).start()
        try:
            time.sleep(3)  # let the warm-up episode load the kernels, as a running server has
            r = httpx.post(server.url + "/api/runs", json=RUN, timeout=60)
            r.raise_for_status()
            run_id = r.json()["run_id"]
            run = server.app.state.runs.get(run_id)
            probes = [open_probe(f"{server.ws_url}/ws/viser/{run_id}") for _ in range(2)]
            watchers = [StatusWatcher(f"{server.ws_url}/ws/runs/{run_id}") for _ in range(2)]
            for p in probes:
                p.wait_for(lambda s: "/lane5/robot" in s.nodes, 30)
            time.sleep(2)
            one = measure_window(run, probes, args.seconds)
            # from the start again, so that the 600 s horizon is not reached inside the window
            run.command({"type": "restart"})
            run.command({"type": "speed", "value": "max"})
            time.sleep(0.5)
            fastest = measure_window(run, probes, args.max_seconds)
            fastest["finished_during_window"] = run.finished
            for w in watchers:
                w.stop()
            for p in probes:
                p.close()
            httpx.delete(
                f"{server.url}/api/runs/{run_id}", headers={"X-Run-Token": r.json()["control_token"]}
            )
            starts = browser_start_times(server, args.browser_trials) if args.browser_trials else []
        finally:
            server.stop()

    result = {"run": RUN, "speed_1x": one, "speed_max": fastest, "browser_start": starts}
    print("six strategies, webots-a-15, fog; two observers (viser client + status socket each)")
    print(
        f"1x   : {one['tick_rate_hz']:.1f} ticks/s; tick p50 {one['tick_p50_ms']:.2f} ms, "
        f"p95 {one['tick_p95_ms']:.2f}, p99 {one['tick_p99_ms']:.2f}, max {one['tick_max_ms']:.2f}; "
        f"sim/wall {one['sim_over_wall']:.2f}; frames/s per observer "
        f"{', '.join(f'{u:.1f}' for u in one['frames_per_s'])} (moving lane 0's robot: "
        f"{', '.join(f'{u:.1f}' for u in one['robot_updates_per_s'])}); "
        f"CPU {one['cpu_percent_of_a_core']:.0f} % "
        "of a core"
    )
    print(
        f"max  : sim/wall {fastest['sim_over_wall']:.1f}x; {fastest['tick_rate_hz']:.1f} ticks/s; "
        f"tick p50 {fastest['tick_p50_ms']:.1f} ms, p99 {fastest['tick_p99_ms']:.1f}; "
        f"frames/s per observer {', '.join(f'{u:.1f}' for u in fastest['frames_per_s'])}"
        + ("  (the run finished inside the window)" if fastest["finished_during_window"] else "")
    )
    if starts:
        f = statistics.median(s["frame_with_robots_s"] for s in starts)
        d = statistics.median(s["robots_on_screen_s"] for s in starts)
        print(
            f"start: click to the viser frame with the robots {f:.2f} s, to robots on screen {d:.2f} s "
            f"(median of {len(starts)}; trials {[round(s['robots_on_screen_s'], 2) for s in starts]})"
        )
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
