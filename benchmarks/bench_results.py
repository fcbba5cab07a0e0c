"""A study's results page with many participants: /admin's results of a study of N participants.

    python benchmarks/bench_results.py [--participants 200] [--repeats 3] [--json FILE]

The study: N participants (half in each of two deadline groups), each with 40 passive trials and three hunts
(none, money, fog) of 60 s at 10 Hz, in an SQLite store as the app keeps it. The hunts are real logs of
adaptive-switch on human-study, six distinct ones copied under each participant (the cost is the store's
rows, not whose they are). What is timed, on the app as `treasurehunt serve` runs it (uvicorn in this
process):

- `GET /api/studies/{id}/results`: cold (a fresh app: every hunt's steps read once) and warm (ended hunts
  summarised already; the counts and passive trials read again), medians over repeats;
- each plot's PNG (warm), and all of them;
- Chromium: /admin, click the study's Results, until every plot image has loaded (median over repeats):
  in a fresh app, and in the app whose results and plots were just read (the plots are kept until the
  study's results change: this is a second look at a study nobody added to).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import httpx

from app.store import PassiveTrialRecord, Store, database_url_for
from app.study.protocol import load_protocol
from app.web.settings import Settings
from sim.episode import Episode
from sim.log import MemoryLog
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.registry import make_strategy
from testkit.chromium import CHROMIUM, CHROMIUM_ARGS
from testkit.server import LiveServer

TOKEN = "bench-results-token-0123456789"


def _hunts() -> dict[str, list[list[dict]]]:
    out: dict[str, list[list[dict]]] = {}
    for condition, name in (("none", "time=60"), ("money", "money+time=60"), ("fog", "fog+time=60")):
        for seed in (1, 2):
            memory = MemoryLog()
            run_episode(
                Episode(load_scenario("human-study"), name, seed),
                make_strategy("adaptive-switch"),
                log=memory,
            )
            memory.rows[0]["agent"] = {"name": "keyboard", "params": {}}
            out.setdefault(condition, []).append(memory.rows)
    return out


def build(data_dir: Path, n: int) -> tuple[str, int]:
    hunts = _hunts()
    steps = 0
    with Store(database_url_for(data_dir)) as store:
        study = store.create_study("bench", load_protocol("paper").to_document(), study_id="bench")
        for i in range(n):
            group = "500ms" if i % 2 else "no-pressure"
            pid = store.create_participant(study, external_pid=f"BENCH-{i:05d}", group=group)
            session = store.create_session(
                "participant", f"p{i}", {"group": group}, study_id=study, participant_id=pid
            )
            for k in range(40):
                phase = "training" if k < 10 else "test"
                answered = k % 7 != 0
                store.add_passive_trial(
                    session,
                    PassiveTrialRecord(
                        f"p{i}-t{k}", phase, 0 if phase == "training" else 1, k, (1, k % 2), (0, 1), "left",
                        ("left" if k % 3 else "right") if answered else None,
                        300.0 + (k * 37 + i) % 400 if answered else None,
                        500.0 if group == "500ms" and phase == "test" else None,
                        not answered, phase == "training",
                    ),
                )  # fmt: skip
            for index, condition in enumerate(("none", "money", "fog")):
                rows = hunts[condition][i % 2]
                sink = store.episode_sink(session, index)
                for row in rows:
                    sink.write(row)
                sink.close()
                steps += len(rows) - 2
            store.update_participant(pid, finished=True)
    return study, steps


def _time(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--participants", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    out: dict = {"participants": args.participants, "load_before": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        t0 = time.perf_counter()
        study, steps = build(data, args.participants)
        out["build_s"], out["step_rows"] = time.perf_counter() - t0, steps
        print(f"built {args.participants} participants, {steps} step rows in {out['build_s']:.1f} s")
        headers = {"Authorization": f"Bearer {TOKEN}"}
        cold, warm, plots, page_cold, page_warm = [], [], {}, [], []
        browser = CHROMIUM.exists()
        for _ in range(args.repeats):
            if browser:  # a fresh app: the page's first load reads every hunt's steps
                server = LiveServer(Settings(data_dir=data, admin_token=TOKEN, hunt_workers=0)).start()
                try:
                    page_cold.append(_page(server.url, study))
                finally:
                    server.stop()
            server = LiveServer(Settings(data_dir=data, admin_token=TOKEN, hunt_workers=0)).start()
            try:
                with httpx.Client(base_url=server.url, headers=headers, timeout=300) as client:
                    url = f"/api/studies/{study}/results"
                    cold.append(_time(lambda: client.get(url).raise_for_status()))  # noqa: B023
                    time.sleep(3.1)  # past FRESH_S: read again, ended hunts from the cache
                    warm.append(_time(lambda: client.get(url).raise_for_status()))  # noqa: B023
                    names = client.get(url).json()["plots"]
                    for name in names:
                        plots.setdefault(name, []).append(
                            _time(lambda: client.get(f"{url}/{name}.png").raise_for_status())  # noqa: B023
                        )
                if browser:
                    time.sleep(3.1)
                    page_warm.append(_page(server.url, study))
            finally:
                server.stop()
        out["results_cold_s"] = statistics.median(cold)
        out["results_warm_s"] = statistics.median(warm)
        out["plot_png_s"] = {k: statistics.median(v) for k, v in plots.items()}
        out["plots_total_s"] = sum(out["plot_png_s"].values())
        out["page_cold_s"] = statistics.median(page_cold) if page_cold else None
        out["page_warm_s"] = statistics.median(page_warm) if page_warm else None
        out["samples"] = {"cold": cold, "warm": warm, "page_cold": page_cold, "page_warm": page_warm}
    out["load_after"] = os.getloadavg()
    cold_s, warm_s = out["results_cold_s"], out["results_warm_s"]
    print(f"GET results: cold {cold_s:.2f} s, warm {warm_s:.2f} s (medians of {args.repeats})")
    for name, s in out["plot_png_s"].items():
        print(f"  {name}.png: {s:.2f} s")
    print(f"  all plots, one after another: {out['plots_total_s']:.2f} s")
    if out["page_cold_s"] is not None:
        print("Chromium: /admin, Results clicked, until every plot has loaded:")
        print(f"  a fresh app {out['page_cold_s']:.2f} s, ended hunts summarised {out['page_warm_s']:.2f} s")
    print(f"load average before {out['load_before']}, after {out['load_after']}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")


def _page(url: str, study: str) -> float:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1366, "height": 768})
        page.goto(url + "/admin")
        page.fill("#token", TOKEN)
        page.click("button[type=submit]")
        page.wait_for_selector(f"#studies button[data-results='{study}']")
        t0 = time.perf_counter()
        page.click(f"#studies button[data-results='{study}']")
        page.wait_for_selector("#results figure.plot img")
        page.wait_for_function(
            "[...document.querySelectorAll('#results figure.plot img')]"
            ".every((i) => i.complete && i.naturalWidth > 0)",
            timeout=300_000,
        )
        elapsed = time.perf_counter() - t0
        browser.close()
    return elapsed


if __name__ == "__main__":
    main()
