"""Participants under load: headless participants driving hunts at 20 Hz; key-to-frame latency in Chromium.

    python benchmarks/bench_participants.py [--participants 1,5,10,20] [--seconds 60] [--presses 40]
                                            [--json FILE] [--quick]

What it measures, on the app as `treasurehunt serve` runs it (uvicorn in this process, the shared viser
server of app/live/participants.py behind the relay, an SQLite store taking every row):

- drive: for each N in --participants (one fresh server each, side by side in one run), a study uploaded
  through the admin API (`protocol()`: consent, one passive test trial, one fogged active trial of
  --seconds); N participants enter and answer over HTTP, start the hunt, then a separate client process
  (`testkit/participant_clients.py`: one asyncio loop, 2N sockets, so that its decoding does not compete with
  the server for the GIL) opens for each the viser relay (a ViewerCameraMessage first, as the browser
  does) and the app socket, sends `keys` at 20 Hz (a seeded random walk) and reads the HUD until the
  hunt ends.
  Server: the 30 Hz frame loop's duration (`hub.frame_times_s`) p50/p95/p99/max over the steady window
  (all hunts running, from 2 s after the last one started to 1 s before the first one ends), the CPU of
  this process, each hunt's wall time from its start to its end (the first step is taken at the start,
  so horizon - dt when on time). Clients: viser frames and frames with a
  camera message per participant per second, HUD messages per second, the longest gap between frames
  (> 200 ms counts as a drop), sockets closed early, errors. Store: each participant's passive trial and
  episode (end "time_up", horizon/dt steps).
- keys: `bench_key_latency.py` (its docstring), after the drive rounds, --presses times per view mode
  (0 skips it).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import json
import multiprocessing
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from testkit.key_latency import browser_round, report_keys
from testkit.participant_clients import ClientRecord, ClientSpec, run_clients
from testkit.server import BENCH_ADMIN_TOKEN

STUDY = "bench"
DROP_GAP_S = 0.2


def protocol(horizon_s: float) -> dict[str, Any]:
    """Consent, one passive test trial, one fogged hunt of `horizon_s` (the benchmark's study)."""
    return {
        "format": "treasurehunt-protocol/1",
        "id": "bench-participants",
        "name": "benchmark",
        "groups": [{"name": "moderate", "passive_test_deadline_ms": 750}],
        "steps": [
            {"kind": "consent", "text": "ok"},
            {"kind": "passive", "name": "p", "phase": "test", "trials": 1, "deadline_ms": "group"},
            {"kind": "active", "name": "hunt", "conditions": [{"condition": "fog", "horizon_s": horizon_s}]},
        ],
    }


def percentiles_ms(values_s: list[float]) -> dict[str, float]:
    if not values_s:
        return {k: float("nan") for k in ("p50_ms", "p95_ms", "p99_ms", "max_ms")}
    a = np.asarray(values_s) * 1e3
    return {
        "p50_ms": float(np.percentile(a, 50)),
        "p95_ms": float(np.percentile(a, 95)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(a.max()),
    }


# --------------------------------------------------------------------------------------------------
# The server side: one round of N participants.


def proc_cpu_s(pids: list[int]) -> float:
    """CPU seconds (user + system) of the processes `pids` so far (Linux /proc)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in pids:
        with contextlib.suppress(OSError, IndexError, ValueError):
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


def setup_participants(url: str, n: int, horizon_s: float) -> tuple[list[Any], list[str], list[str]]:
    """Upload the study, walk `n` participants to the hunt and start it.

    Returns (http clients, cookie headers, viser relay paths)."""
    import httpx

    from testkit.study_flow import cookie_header, participant_client, walk_to_active

    r = httpx.post(
        url + "/api/studies",
        headers={"Authorization": f"Bearer {BENCH_ADMIN_TOKEN}"},
        data={"study_id": STUDY},
        files={"file": ("bench.json", json.dumps(protocol(horizon_s)).encode())},
        timeout=60,
    )
    if r.status_code != 201:
        raise RuntimeError(f"uploading the study failed: {r.status_code} {r.text}")
    clients, cookies, paths = [], [], []
    for i in range(n):
        client = participant_client(url)
        view = walk_to_active(client, STUDY, pid=f"P{i:02d}")
        if view["condition"] != "fog":
            raise RuntimeError(f"unexpected active view {view}")
        started = client.post(f"/api/study/{STUDY}/active/start")
        started.raise_for_status()
        clients.append(client)
        cookies.append(cookie_header(client))
        paths.append(started.json()["viser_path"])
    return clients, cookies, paths


def check_store(store: Any, horizon_s: float, dt_s: float) -> list[dict[str, Any]]:
    """Each participant's stored trials: passive trials, episodes, the episode's steps and end reason."""
    out = []
    for p in sorted(store.list_participants(STUDY), key=lambda p: p.external_pid or ""):
        session = p.progress["session_id"]
        logs = store.episode_logs(session)
        out.append(
            {
                "pid": p.external_pid,
                "passive_trials": len(store.passive_trials(session)),
                "episodes": len(logs),
                "steps": [len(log.steps) for log in logs],
                "end": [log.end["reason"] if log.end else None for log in logs],
                "expected_steps": round(horizon_s / dt_s),
            }
        )
    return out


def drive_round(
    n: int,
    horizon_s: float,
    seed: int,
    *,
    workers: int,
    nginx: bool = False,
    warmup_s: float = 3.0,
    profile: bool = False,
) -> dict[str, Any]:
    """One round: a fresh server with `workers` hunt worker processes (0: the hunts in the app's process),
    `n` participants driving their hunts to the end (module docstring); `nginx`: the participants reach
    the app through Debian's nginx (tools/nginx.py). `profile`: every frame loop under cProfile for the
    second half of the steady window (`Hunts.profile_frames`), summary in "profile"; the first half is
    measured unprofiled, as always."""
    from app.web.settings import Settings
    from testkit.server import LiveServer

    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        # every simulated participant comes from this machine's address: no per-address socket limit
        settings = Settings(
            data_dir=Path(tmp),
            admin_token=BENCH_ADMIN_TOKEN,
            hunt_workers=workers,
            websockets_per_client=100_000,
        )
        server = LiveServer(settings).start()
        stack.callback(server.stop)
        url, ws_url = server.url, server.ws_url
        nginx_pids: list[int] = []
        if nginx:
            from testkit.nginx import running_nginx

            run_dir = Path(tmp) / "nginx"
            url = stack.enter_context(running_nginx({"a": server.port}, run_dir=run_dir))
            ws_url = "ws" + url[len("http") :]
            master = int((run_dir / "nginx.pid").read_text())
            from testkit.server import child_pids

            nginx_pids = [master, *child_pids(master)]
        hunts = server.app.state.hunts
        hunts.warm()  # as `treasurehunt serve` does at start
        time.sleep(warmup_s)  # the warm-up a running server has had
        clients, cookies, paths = setup_participants(url, n, horizon_s)
        store = server.app.state.store
        ids = [p.id for p in sorted(store.list_participants(STUDY), key=lambda p: p.external_pid or "")]
        spec = ClientSpec(ws_url, url, STUDY, tuple(cookies), tuple(paths), horizon_s, seed)
        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx) as pool:
            future = pool.submit(run_clients, spec)
            started_at: dict[int, float] = {}
            ended_at: dict[int, float] = {}
            limit = time.monotonic() + 2 * horizon_s + 60  # a late loop stretches a hunt
            while len(started_at) < n and time.monotonic() < limit and not future.done():
                for i, pid in enumerate(ids):
                    if i not in started_at and (hunts.hud(pid) or {}).get("started"):
                        started_at[i] = time.monotonic()
                time.sleep(0.01)
            if len(started_at) < n:
                raise RuntimeError(f"only {len(started_at)} of {n} hunts started")
            w0 = max(started_at.values()) + 2.0
            w1 = min(started_at.values()) + horizon_s - 1.0
            if w1 - w0 < 1.0:
                raise ValueError(f"--seconds {horizon_s} leaves no steady window for {n} participants")
            time.sleep(max(w0 - time.monotonic(), 0))
            before = {s["worker"]: s for s in hunts.stats()}
            cpu0, t0, load0 = time.process_time(), time.monotonic(), os.getloadavg()
            nginx0 = proc_cpu_s(nginx_pids)
            if profile:  # the unprofiled half is the measurement; the profile runs in the other half
                w1 = t0 + (w1 - t0) / 2
            time.sleep(max(w1 - time.monotonic(), 0))
            after = {s["worker"]: s for s in hunts.stats()}
            cpu1, t1, load1 = time.process_time(), time.monotonic(), os.getloadavg()
            nginx1 = proc_cpu_s(nginx_pids)
            per_worker = {}
            for name, b in before.items():
                a = after.get(name)
                if a is None or a["pid"] != b["pid"]:
                    raise RuntimeError(f"hunt worker {name} changed during the window")
                per_worker[name] = {
                    "pid": a["pid"],
                    "hunts": a["hunts"],
                    "frames_s": a["frame_times_s"][len(b["frame_times_s"]) :],
                    "frames_cpu_s": a["frame_cpu_s"][len(b["frame_cpu_s"]) :],
                    "cpu_s": a["cpu_s"] - b["cpu_s"],
                    "frame_errors": a["frame_errors"] - b["frame_errors"],
                    "thread_cpu_s": {
                        k: v - b["thread_cpu_s"].get(k, 0.0) for k, v in a["thread_cpu_s"].items()
                    },
                }
            if profile:
                seconds = min(started_at.values()) + horizon_s - 1.0 - time.monotonic()
                profiled = profile_summary(hunts.profile_frames(seconds), per_worker)
            while len(ended_at) < n and time.monotonic() < limit:
                for i, pid in enumerate(ids):
                    if i not in ended_at and i in started_at and not hunts.running(pid):
                        ended_at[i] = time.monotonic()
                time.sleep(0.01)
            clients_out = future.result(timeout=max(limit - time.monotonic(), 1))
        time.sleep(0.5)  # the runner records the end of the last hunts
        stored = check_store(store, horizon_s, 0.1)
        for c in clients:
            c.close()
    app_cpu_s = cpu1 - cpu0  # this process: uvicorn, the relay, the app's sockets (and the hunts if 0)
    out = summarise_round(
        n,
        horizon_s,
        per_worker,
        (t0, t1),
        app_cpu_s,
        (load0, load1),
        started_at,
        ended_at,
        clients_out,
        stored,
    )
    out["workers"] = workers
    out["nginx"] = nginx
    out["nginx_cpu_percent_of_a_core"] = 100 * (nginx1 - nginx0) / (t1 - t0) if nginx else None
    if profile:
        out["profile"] = profiled
    return out


# What a frame's time is spent on: (part, the functions whose cumulative time it is, as
# `Hunts.profile_frames` names them: "file:line name", with * for the line). Times nest (a step draws its
# view), so each row says what it includes.
PROFILE_PARTS = (
    ("steps (episode, log row, view content, scene draw)", ("participants.py:* step",)),
    ("  of which the episode's step (physics, sensors, model)", ("episode.py:* step",)),
    ("  of which the log row to the store's sink", ("sink.py:* write",)),
    ("  of which the view's content (walls, targets)", ("first_person.py:* content",)),
    ("  of which drawing changed scene nodes", ("first_person.py:* draw",)),
    ("cameras (display pose, 2 messages when moved)", ("first_person.py:* set_camera",)),
    ("flushes (viser sends the client's window)", ("first_person.py:* flush",)),
    ("HUD diff and hand-over to the app", ("participants.py:* publish",)),
)


def _matches(name: str, pattern: str) -> bool:
    head, tail = pattern.split("*", 1)
    return name.startswith(head) and name.endswith(tail) and name[len(head) :].split(" ", 1)[0].isdigit()


def profile_summary(profiles: list[dict[str, Any]], per_worker: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Per worker: the frame loop's profiled parts (PROFILE_PARTS) in ms per frame, the top functions,
    and each thread's share of the worker's CPU over the unprofiled window."""
    out = {}
    for p in profiles:
        frames = max(p["frames"], 1)
        parts = []
        for label, patterns in PROFILE_PARTS:
            cum_s = sum(t for name, t in p["all"].items() if any(_matches(name, q) for q in patterns))
            parts.append({"part": label, "ms_per_frame": 1e3 * cum_s / frames})
        total = p["all"].get(next((n for n in p["all"] if _matches(n, "participants.py:* _frame")), ""), 0)
        out[p["worker"]] = {
            "frames": p["frames"],
            "frame_ms_profiled": 1e3 * total / frames,
            "parts": parts,
            "top": p["functions"][:15],
            "thread_cpu_s": per_worker.get(p["worker"], {}).get("thread_cpu_s", {}),
        }
    return out


def moving_spans(moving: list[tuple[float, bool]], end_t: float) -> list[tuple[float, float]]:
    """The (start, end) spans in which a participant held a key, from their (time, moving) changes."""
    spans, since = [], None
    for t, m in moving:
        if m and since is None:
            since = t
        elif not m and since is not None:
            spans.append((since, t))
            since = None
    if since is not None:
        spans.append((since, end_t))
    return spans


def summarise_round(
    n: int,
    horizon_s: float,
    per_worker: dict[str, dict[str, Any]],
    window: tuple[float, float],
    app_cpu_s: float,
    loads: tuple[Any, Any],
    started_at: dict[int, float],
    ended_at: dict[int, float],
    clients_out: dict[str, Any],
    stored: list[dict[str, Any]],
) -> dict[str, Any]:
    """A view is sent a frame only when its camera or scene changed, so frames are counted, and gaps
    measured, in the spans in which the participant held a key (there the camera moves every frame)."""
    t0, t1 = window
    wall = t1 - t0
    records = [ClientRecord(**r) for r in clients_out["records"]]

    def rate(ts: list[float]) -> float:
        return sum(t0 <= t < t1 for t in ts) / wall

    def in_spans(rec: ClientRecord) -> list[tuple[float, float]]:
        spans = moving_spans(rec.moving, t1)
        # from 0.1 s after the key (the keys message's way there) to the span's end, inside the window
        return [(max(a + 0.1, t0), min(b, t1)) for a, b in spans if min(b, t1) - max(a + 0.1, t0) > 0.3]

    def moving_rate_and_gap(rec: ClientRecord) -> tuple[float, float, float]:
        ts = np.asarray(rec.camera_frame_t)
        frames, held_s, gap = 0, 0.0, 0.0
        for a, b in in_spans(rec):
            inside = ts[(ts >= a) & (ts < b)]
            frames += len(inside)
            held_s += b - a
            edges = np.concatenate([[a], inside, [b]])
            gap = max(gap, float(np.diff(edges).max()))
        return (frames / held_s if held_s else float("nan")), gap, held_s / wall

    moving = [moving_rate_and_gap(r) for r in records]
    gaps = [g for _, g, _ in moving]
    all_frames = [f for w in per_worker.values() for f in w["frames_s"]]
    expected_steps = stored[0]["expected_steps"] if stored else None
    all_stored = (
        all(
            s["passive_trials"] == 1
            and s["episodes"] == 1
            and s["steps"] == [s["expected_steps"]]
            and s["end"] == ["time_up"]
            for s in stored
        )
        and len(stored) == n
    )
    return {
        "participants": n,
        "horizon_s": horizon_s,
        "window_s": wall,
        "frame": {"count": len(all_frames), **percentiles_ms(all_frames)},
        "per_worker": {
            name: {
                "pid": w["pid"],
                "hunts": w["hunts"],
                "rate_hz": len(w["frames_s"]) / wall,
                "cpu_percent_of_a_core": 100 * w["cpu_s"] / wall,
                "frame_errors": w["frame_errors"],
                **percentiles_ms(w["frames_s"]),
                "cpu": percentiles_ms(w["frames_cpu_s"]),
            }
            for name, w in per_worker.items()
        },
        "app_cpu_percent_of_a_core": 100 * app_cpu_s / wall,
        "loadavg_1min": [loads[0][0], loads[1][0]],
        "hunt_wall_s": [ended_at[i] - started_at[i] for i in sorted(ended_at) if i in started_at],
        "client_cpu_percent_of_a_core": clients_out["cpu_percent_of_a_core"],
        "frames_per_s": [rate(r.frame_t) for r in records],
        "camera_frames_per_s": [rate(r.camera_frame_t) for r in records],
        "camera_frames_per_s_moving": [m for m, _, _ in moving],
        "share_of_window_moving": [s for _, _, s in moving],
        "hud_per_s": [rate(r.hud_t) for r in records],
        "max_frame_gap_moving_ms": [1e3 * g for g in gaps],
        "dropped": sum(g > DROP_GAP_S for g in gaps),
        "keys_sent": [r.keys_sent for r in records],
        "ended": [r.ended for r in records],
        "closed_early": sum(r.viser_closed_early or r.app_closed_early for r in records),
        "errors": [e for r in records for e in r.errors][:20],
        "expected_steps": expected_steps,
        "stored": stored,
        "all_stored": all_stored,
    }


# --------------------------------------------------------------------------------------------------


def _fmt(values: list[float], spec: str = ".1f") -> str:
    if not values:
        return "-"
    return f"{min(values):{spec}}–{max(values):{spec}} (median {statistics.median(values):{spec}})"


def report(result: dict[str, Any]) -> str:
    lines = [
        f"command: {result['command']}",
        f"load average at start (1, 5, 15 min): {result['loadavg_start']}",
        f"cores: {os.cpu_count()}",
    ]
    lines.append(
        "drive: N participants, each a viser relay socket + the app socket, keys at 20 Hz; the 30 Hz frame "
        "loops (one per hunt worker) over the steady window; moving: while the participant holds a key"
    )
    head = (
        f"{'N':>3} {'W':>2} {'nginx':>5} {'frame p50':>9} {'p95':>6} {'p99':>6} {'max':>6} {'loop Hz':>7} "
        f"{'fps mov':>7} {'gap ms':>6} {'app CPU%':>8} {'wrk CPU%':>9} {'cli CPU%':>8} {'load':>5} "
        f"{'dropped':>7} {'closed':>6} {'stored':>6}"
    )
    lines.append(head)
    for r in result["drive"]:
        f = r["frame"]
        workers = r["per_worker"].values()
        loop_hz = min((w["rate_hz"] for w in workers), default=float("nan"))
        wcpu = "/".join(f"{w['cpu_percent_of_a_core']:.0f}" for w in workers) or "-"
        fps = [x for x in r["camera_frames_per_s_moving"] if x == x]
        fps_median = statistics.median(fps) if fps else float("nan")
        nginx = "yes" if r["nginx"] else "no"
        lines.append(
            f"{r['participants']:>3} {r['workers']:>2} {nginx:>5} {f['p50_ms']:>9.2f} "
            f"{f['p95_ms']:>6.2f} {f['p99_ms']:>6.2f} {f['max_ms']:>6.1f} {loop_hz:>7.1f} "
            f"{fps_median:>7.1f} {max(r['max_frame_gap_moving_ms']):>6.0f} "
            f"{r['app_cpu_percent_of_a_core']:>8.0f} {wcpu:>9} {r['client_cpu_percent_of_a_core']:>8.0f} "
            f"{r['loadavg_1min'][1]:>5.1f} {r['dropped']:>4}/{r['participants']:<2} "
            f"{r['closed_early']:>6} {'all' if r['all_stored'] else 'NO':>6}"
        )
    for r in result["drive"]:
        steps = sorted({k for x in r["stored"] for k in x["steps"]})
        where = f"N={r['participants']} W={r['workers']}{' nginx' if r['nginx'] else ''}"
        lines.append(
            f"  {where}: camera frames/s while moving {_fmt(r['camera_frames_per_s_moving'])} (share of the "
            f"window moving {_fmt(r['share_of_window_moving'], '.2f')}), all frames/s "
            f"{_fmt(r['frames_per_s'])}, HUD/s {_fmt(r['hud_per_s'])}, longest gap while moving ms "
            f"{_fmt(r['max_frame_gap_moving_ms'], '.0f')}; "
            f"hunt wall time s {_fmt(r['hunt_wall_s'], '.2f')} (horizon {r['horizon_s']:g}); steps stored "
            f"{steps} of {r['expected_steps']}; ends {sorted(set(map(str, r['ended'])))}"
            + (f"; client errors {sorted(set(r['errors']))}" if r["errors"] else "")
        )
        if r.get("nginx_cpu_percent_of_a_core") is not None:
            nginx_cpu = r["nginx_cpu_percent_of_a_core"]
            lines.append(f"        nginx (master and worker): CPU {nginx_cpu:.0f} % of a core")
        for name, w in r["per_worker"].items():
            lines.append(
                f"        {name} (pid {w['pid']}, {w['hunts']} hunts): frame p50 {w['p50_ms']:.2f} p99 "
                f"{w['p99_ms']:.2f} max {w['max_ms']:.1f} ms (its CPU time p50 {w['cpu']['p50_ms']:.2f} p99 "
                f"{w['cpu']['p99_ms']:.2f} ms), {w['rate_hz']:.1f} Hz, CPU "
                f"{w['cpu_percent_of_a_core']:.0f} % of a core, frames that raised {w['frame_errors']}"
            )
    for r in result["drive"]:
        for worker, p in r.get("profile", {}).items():
            lines.append(
                f"profile, N={r['participants']} W={r['workers']} {worker} (cProfile on the frame loop, "
                f"{p['frames']} frames, {p['frame_ms_profiled']:.2f} ms a frame under the profiler):"
            )
            for part in p["parts"]:
                lines.append(f"  {part['part']:<58} {part['ms_per_frame']:6.2f} ms/frame")
            cpu = p["thread_cpu_s"]
            total = sum(cpu.values()) or float("nan")
            lines.append(
                "  threads' share of the worker's CPU (unprofiled window): "
                + ", ".join(
                    f"{k} {100 * v / total:.0f} %" for k, v in sorted(cpu.items(), key=lambda kv: -kv[1])
                )
            )
            lines.append(
                "  top (cumulative ms/frame): "
                + "; ".join(
                    f"{t['function']} {1e3 * t['cum_s'] / max(p['frames'], 1):.2f}" for t in p["top"][:10]
                )
            )
    lines.extend(report_keys(result["keys"]))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", default="1,20,40", help="comma-separated counts, one round each")
    ap.add_argument(
        "--workers",
        default="2",
        help="comma-separated hunt worker counts (0: in the app's process); "
        "every count of --participants runs with each",
    )
    ap.add_argument(
        "--nginx", type=int, default=None, help="one more round: this many participants through nginx"
    )
    ap.add_argument("--seconds", type=float, default=60.0, help="the hunt's horizon in each round")
    ap.add_argument("--presses", type=int, default=40, help="key presses per view mode; 0 skips the browser")
    ap.add_argument("--seed", type=int, default=1, help="seed of the key random walks")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument(
        "--profile", action="store_true", help="cProfile the frame loops in the second half of each window"
    )
    ap.add_argument("--quick", action="store_true", help="2 participants, 6 s, 4 presses (a smoke run)")
    args = ap.parse_args(argv)
    if args.quick:
        args.participants, args.seconds, args.presses = "2", 6.0, 4
    try:
        counts = [int(x) for x in args.participants.split(",")]
        worker_counts = [int(x) for x in args.workers.split(",")]
    except ValueError:
        raise SystemExit(
            f"--participants and --workers must be comma-separated integers, got {args.participants!r}, "
            f"{args.workers!r}"
        ) from None
    if any(c < 1 for c in counts) or any(w < 0 for w in worker_counts):
        raise SystemExit("--participants must be positive and --workers not negative")

    command = "python benchmarks/bench_participants.py " + " ".join(sys.argv[1:] if argv is None else argv)
    result: dict[str, Any] = {
        "command": command.strip(),
        "loadavg_start": os.getloadavg(),
        "drive": [],
        "keys": [],
    }

    def save() -> None:  # after every round: a later failure loses nothing measured
        if args.json:
            args.json.write_text(json.dumps(result, indent=1, default=str) + "\n")

    rounds = [(n, w, False) for w in worker_counts for n in counts]
    if args.nginx:
        rounds.append((args.nginx, worker_counts[-1], True))
    for n, w, nginx in rounds:
        profiled = args.profile and not nginx
        one = drive_round(n, args.seconds, args.seed, workers=w, nginx=nginx, profile=profiled)
        result["drive"].append(one)
        print(f"[bench] round N={n} W={w}{' nginx' if nginx else ''} done", file=sys.stderr, flush=True)
        save()
    if args.presses:
        result["keys"] = browser_round(args.presses)
    result["loadavg_end"] = os.getloadavg()
    print(report(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
