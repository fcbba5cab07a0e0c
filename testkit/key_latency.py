"""Key-to-frame latency in Chromium: a participant's key press to the viser frame that moves the camera.
The measurement of `benchmarks/bench_key_latency.py`, which `benchmarks/bench_participants.py` runs too,
after its drive rounds (`--presses`, 0 skips it), and reports beside them.

Chromium (Playwright) on the shipped `demo` study, walked to the hunt through the page's own API
calls, Space to start; ArrowLeft held 300 ms, then 700 ms released, --presses times; the time from the
page's key-down stamp (`performance.timeOrigin + event.timeStamp`) to the arrival, in Python, of the
first viser frame whose camera position or look-at differs from the previous one. Twice: with the 3D
view shown (software WebGL shares the page's main thread) and hidden (`display: none`), each split
into key-down to the page's handler (a capture listener's `performance.now()`) and handler to frame.
The demo hunt lasts 30 s, so each mode takes as many participants as it needs. The arrival time includes
Playwright's event delivery to Python; it is estimated from console messages (page clock at
`console.log` to Python's clock at the event) and reported beside the latency, not subtracted.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from testkit.server import BENCH_ADMIN_TOKEN
from testkit.viser_probe.camera import CAMERA_TYPES
from testkit.viser_probe.wire import decode_frame

KEYDOWN_STAMP_JS = """() => {
  window.__kd = [];
  window.addEventListener('keydown', (e) => {
    if (e.key !== 'ArrowLeft' || e.repeat) return;
    const handled = performance.timeOrigin + performance.now();
    window.__kd.push([performance.timeOrigin + e.timeStamp, handled]);
    console.log('bench-kd ' + handled);
  }, true);
}"""

WALK_JS = """async () => {
  const api = async (p, b) => {
    for (;;) {  // the server paces active training: a 425 says how long to wait
      const r = await fetch('/api/study/demo' + p, {method: b === undefined ? 'GET' : 'POST',
        headers: {'Content-Type': 'application/json'},
        body: b === undefined ? undefined : JSON.stringify(b)});
      if (r.status !== 425) return r.json();
      await new Promise((ok) => setTimeout(ok, Number(r.headers.get('Retry-After-Ms'))));
    }
  };
  let v = await api('/view');
  while (v.kind !== 'active') {
    if (v.kind === 'instructions') v = await api('/advance', {step: v.step});
    else if (v.kind === 'device') v = (await api('/device', {step: v.step, renderer: 'bench', width_px: 1280,
      height_px: 800, fps: 60, key: ' '})).view;
    else if (v.kind === 'attention') v = await api('/attention', {step: v.step, option: 0});
    else if (v.kind === 'passive') {
      const t = await api('/passive/next', {});
      await api('/passive/answer', {id: t.id, response: 'left', rt_ms: 300, timed_out: false});
      v = await api('/view');
    } else if (v.kind === 'active_training') v = await api('/advance', {step: v.step, trial: v.trial});
    else throw new Error('unexpected step ' + v.kind);
  }
  return v.horizon_s;
}"""


def camera_changes(payload: bytes, last: dict[str, Any]) -> bool:
    """True if this viser frame moves the camera (a position or look-at unlike the last one seen)."""
    moved = False
    for m in decode_frame(payload).messages:
        kind = m.get("type")
        if kind not in CAMERA_TYPES:
            continue
        value = tuple(np.round(np.asarray(m.get("position", m.get("look_at")), dtype=float).ravel(), 6))
        if kind in last and last[kind] != value:
            moved = True
        last[kind] = value
    return moved


def latencies_ms(keydown_ms: list[float], moves_s: list[float]) -> list[float]:
    """For each key-down (ms since the epoch), the delay to the first camera move after it (ms)."""
    out = []
    moves = sorted(moves_s)
    for kd in keydown_ms:
        after = [m * 1e3 - kd for m in moves if m * 1e3 > kd]
        if after:
            out.append(after[0])
    return out


def browser_latency(server: Any, presses: int, hide_view: bool, first_pid: int) -> dict[str, Any]:
    from playwright.sync_api import sync_playwright

    from testkit.chromium import CHROMIUM, CHROMIUM_ARGS

    lat: list[float] = []
    delivery_ms: list[float] = []
    queued: list[float] = []
    after_handler: list[float] = []
    hunts = 0
    unmatched = 0
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            while len(lat) < presses and hunts < 2 + presses // 10:
                hunts += 1
                context = browser.new_context(viewport={"width": 1280, "height": 800})
                page = context.new_page()
                moves: list[float] = []
                last: dict[str, Any] = {}

                def on_socket(ws, moves=moves, last=last):
                    if not ws.url.endswith("/viser"):
                        return

                    def on_frame(payload, moves=moves, last=last):
                        t = time.time()
                        if isinstance(payload, bytes) and camera_changes(payload, last):
                            moves.append(t)

                    ws.on("framereceived", on_frame)

                def on_console(msg, out=delivery_ms):
                    t = time.time()
                    if msg.text.startswith("bench-kd "):
                        out.append(t * 1e3 - float(msg.text.split()[1]))

                page.on("websocket", on_socket)
                page.on("console", on_console)
                page.goto(f"{server.url}/study/demo?pid=K{first_pid + hunts:02d}")
                page.wait_for_selector("#agree")
                page.click("#agree")
                page.wait_for_selector("#agree", state="detached")  # entered: the page shows the next step
                horizon_s = page.evaluate(WALK_JS)
                page.reload()
                page.wait_for_selector("#start-hunt", timeout=30_000)
                page.evaluate(KEYDOWN_STAMP_JS)
                page.keyboard.press("Space")
                t_start = time.monotonic()
                page.wait_for_function(
                    "() => document.querySelector('#view-hint').hidden", timeout=60_000, polling=100
                )
                if hide_view:
                    page.evaluate("document.getElementById('view').style.display = 'none'")
                page.wait_for_timeout(1000)
                while len(lat) < presses:
                    if time.monotonic() - t_start > horizon_s - 2.5:
                        break
                    page.keyboard.down("ArrowLeft")
                    page.wait_for_timeout(300)
                    page.keyboard.up("ArrowLeft")
                    page.wait_for_timeout(700)
                    stamps = page.evaluate("window.__kd.splice(0)")
                    got = latencies_ms([kd for kd, _ in stamps], moves)
                    unmatched += len(stamps) - len(got)
                    lat.extend(got)
                    # the part before the page's handlers ran (its main thread busy) and after
                    queued.extend(h - kd for kd, h in stamps)
                    after_handler.extend(latencies_ms([h for _, h in stamps], moves))
                context.close()
        finally:
            browser.close()
    return {
        "view": "hidden" if hide_view else "shown",
        "presses": len(lat),
        "hunts": hunts,
        "unmatched_presses": unmatched,
        "p50_ms": float(np.percentile(lat, 50)) if lat else float("nan"),
        "p95_ms": float(np.percentile(lat, 95)) if lat else float("nan"),
        "max_ms": max(lat) if lat else float("nan"),
        "latencies_ms": lat,
        "keydown_to_handler_p50_ms": statistics.median(queued) if queued else float("nan"),
        "keydown_to_handler_p95_ms": float(np.percentile(queued, 95)) if queued else float("nan"),
        "handler_to_frame_p50_ms": statistics.median(after_handler) if after_handler else float("nan"),
        "handler_to_frame_p95_ms": float(np.percentile(after_handler, 95)) if after_handler else float("nan"),
        "event_delivery_p50_ms": statistics.median(delivery_ms) if delivery_ms else float("nan"),
        "event_delivery_max_ms": max(delivery_ms) if delivery_ms else float("nan"),
        "loadavg_1min": os.getloadavg()[0],
    }


def browser_round(presses: int) -> list[dict[str, Any]]:
    from app.web.settings import Settings
    from testkit.server import LiveServer

    with tempfile.TemporaryDirectory() as tmp:
        server = LiveServer(Settings(data_dir=Path(tmp), admin_token=BENCH_ADMIN_TOKEN)).start()
        try:
            time.sleep(3)
            return [browser_latency(server, presses, hide, 10 * k) for k, hide in enumerate((False, True))]
        finally:
            server.stop()


def report_keys(keys: list[dict[str, Any]]) -> list[str]:
    """The report's lines for `browser_round`'s results (none when there are none)."""
    lines: list[str] = []
    if keys:
        lines.append(
            "keys: Chromium, demo study, ArrowLeft key-down (the page's event stamp) to the arrival in "
            "Python of the first viser frame with the moved camera"
        )
        for k in keys:
            lines.append(
                f"  view {k['view']:>6}: p50 {k['p50_ms']:.1f} ms, p95 {k['p95_ms']:.1f} ms, "
                f"max {k['max_ms']:.1f}, over {k['presses']} presses ({k['hunts']} hunts, "
                f"{k['unmatched_presses']} presses without a move); of which key-down to the page's "
                f"handler p50 {k['keydown_to_handler_p50_ms']:.1f} / p95 "
                f"{k['keydown_to_handler_p95_ms']:.1f} ms, handler to frame p50 "
                f"{k['handler_to_frame_p50_ms']:.1f} / p95 "
                f"{k['handler_to_frame_p95_ms']:.1f} ms; Playwright event delivery p50 "
                f"{k['event_delivery_p50_ms']:.1f} ms (max {k['event_delivery_max_ms']:.1f}), included; "
                f"load {k['loadavg_1min']:.1f}"
            )
    return lines
