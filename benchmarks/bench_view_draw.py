"""What drawing a participant's view costs, per call, on a real viser server with one headless client.

    python benchmarks/bench_view_draw.py [--repeats 300] [--json FILE]

`FirstPersonScene` (app/live/first_person.py) as the frame loop calls it: a target drawn (it comes into
view), a target removed (it leaves), the walls redrawn (the depth rays moved: 40 panels), the camera moved
and flushed, and a whole hunt step (`Hunt.step`: the episode's step, its log row to an SQLite sink, the
view's content and draw) of a fogged hunt on the shipped human-study world with keys changing at random.
Medians and 95th percentiles of `--repeats` calls each, in ms. The figures in docs/app.md ("Measured")
before the view's cuts were taken with the same calls on the code before them.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def _stats(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e3
    return {"p50_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)), "n": len(a)}


def measure(repeats: int) -> dict[str, Any]:
    import viser

    from app.live.first_person import FirstPersonScene, TargetLook, ViewContent
    from app.live.participants import Hunt
    from app.store import Store
    from app.study.runner import ActiveTrialSpec
    from testkit.viser_probe.client import open_probe

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    probe = open_probe(f"ws://127.0.0.1:{server.get_port()}")
    out: dict[str, Any] = {}
    try:
        deadline = time.monotonic() + 10
        while not server.get_clients():
            if time.monotonic() > deadline:
                raise RuntimeError("the probe never counted as connected")
            time.sleep(0.01)
        client = next(iter(server.get_clients().values()))
        view = FirstPersonScene(client, 1.6, (0.0, 0.0, 0.0))
        rng = np.random.default_rng(0)
        draw, remove = [], []
        for i in range(repeats):
            look = TargetLook(f"K{i % 9 + 1}", 1.0, 2.0, (i % 2, (i // 2) % 2, None), i % 3 == 0)
            t = time.perf_counter()
            view.draw(ViewContent(b"", (look,), (0.0, 0.0, 0.0), 1.0))
            draw.append(time.perf_counter() - t)
            t = time.perf_counter()
            view.draw(ViewContent(b"", (), (0.0, 0.0, 0.0), 1.0))
            remove.append(time.perf_counter() - t)
            view.flush()
        out["target drawn"], out["target removed"] = _stats(draw), _stats(remove)
        walls = []
        for _ in range(repeats):
            panels = rng.uniform(-5, 5, (40, 4)).astype(np.float32).tobytes()
            t = time.perf_counter()
            view.draw(ViewContent(panels, (), (0.0, 0.0, 0.0), 1.0))
            walls.append(time.perf_counter() - t)
            view.flush()
        out["walls redrawn (40 panels)"] = _stats(walls)
        camera = []
        for i in range(repeats):
            t = time.perf_counter()
            view.set_camera((0.01 * i, 0.0, 0.001 * i))
            view.flush()
            camera.append(time.perf_counter() - t)
        out["camera moved and flushed"] = _stats(camera)
        with tempfile.TemporaryDirectory() as tmp:
            store = Store(f"sqlite:///{tmp}/bench.db")
            try:
                session = store.create_session("watch", "bench_view_draw")
                spec = ActiveTrialSpec("p", session, 0, 0, 0, "human-study", "fog", 600.0, 12345, "hunt")
                hunt = Hunt(spec, store)
                hunt.attach(client)
                hunt.start_clock("view_ready")  # as the page's report of the first frame does
                keys, steps = (1, 1), []
                for i in range(repeats + 50):
                    if rng.random() < 0.1:
                        keys = (int(rng.integers(-1, 2)), int(rng.integers(-1, 2)))
                    hunt.press(*keys)
                    hunt.last_step_at = time.monotonic()
                    t = time.perf_counter()
                    hunt.step()
                    if i >= 50:  # past the first steps (kernels warm)
                        steps.append(time.perf_counter() - t)
                    for v in hunt.views.values():
                        v.flush()
                out["hunt step (episode, log row, content, draw)"] = _stats(steps)
                hunt.stop()
            finally:
                store.close()
    finally:
        probe.close()
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=300)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if args.repeats < 10:
        raise SystemExit(f"--repeats must be at least 10, got {args.repeats}")
    result = measure(args.repeats)
    print(f"command: python benchmarks/bench_view_draw.py {' '.join(sys.argv[1:] if argv is None else argv)}")
    for name, s in result.items():
        print(f"  {name:<46} p50 {s['p50_ms']:6.2f} ms  p95 {s['p95_ms']:6.2f} ms  ({s['n']} calls)")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
