"""All four fits of a whole study: N participants of the paper protocol, fitted as an experimenter fits them.

    python benchmarks/bench_fit_study.py [--participants 100] [--jobs 1,2] [--data-dir DIR] [--json FILE]
        [--dask ADDRESS|local]

The study (built once into an SQLite store as the app keeps it, or reused from --data-dir): N participants
(a third in each deadline group) of the paper protocol — 240 training and 240 test passive trials each,
answered by one of the three heuristics with drawn λ and lapse and response times from the RT model, and
three hunts of 600 s on human-study: none and fog by AdaptiveSwitch with drawn (b, K, γ, β), money by
softmax-money with drawn ω (recorded as the person's `keyboard` hunts, so the fits treat them as people's).

What is timed is the command a user runs, in a fresh process each: `treasurehunt fit passive|money|lag|fog
study:bench --data-dir DIR --out F` (`fit fog` with `--jobs J`: the only fit with worker processes; its
progress bar off), wall and CPU of the process and its workers, for each value of --jobs, one after another
on the same store. The target (issue 24): all four within 10 min with
--jobs 2 on this 2-core machine. With --dask, `fit fog` runs once more on that cluster (its --dask option:
the episodes held by the cluster's workers). The load average before and after is printed: run it alone.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

FITS = ("passive", "money", "lag", "fog")
PARALLEL = ("fog",)  # the fits that take --jobs (the others run in one process)
TARGET_S = 600.0


def build(data_dir: Path, n: int, seed: int = 0) -> dict:
    import numpy as np

    from app.commands.fit.passive.recovery import trial_records
    from app.store import Store, database_url_for
    from app.study.protocol import load_protocol
    from sim.episode import Episode
    from sim.log import MemoryLog
    from sim.runner import run_episode
    from sim.scenario import load_scenario
    from strategies.fit.passive import HEURISTICS, simulate_heuristic_agent
    from strategies.fit.passive.rt import RtParams, simulate_rts
    from strategies.registry import make_strategy
    from strategies.stimuli import DEFAULT_CUES, TEST_DEADLINES_MS

    scenario = load_scenario("human-study")
    rng = np.random.default_rng(seed)
    names = list(HEURISTICS)
    groups = list(TEST_DEADLINES_MS)
    rt = RtParams(250.0, 60.0, 40.0)
    counts = {"passive_trials": 0, "hunt_steps": 0}
    data_dir.mkdir(parents=True, exist_ok=True)
    with Store(database_url_for(data_dir)) as store:
        study = store.create_study("bench", load_protocol("paper").to_document(), study_id="bench")
        for i in range(n):
            group = groups[i % 3]
            pid = store.create_participant(study, external_pid=f"BENCH-{i:05d}", group=group)
            meta = {
                "protocol": "paper",
                "group": group,
                "passive_cues": [
                    {"name": c.name, "values": list(c.values), "validity": c.validity} for c in DEFAULT_CUES
                ],
                "prior": 0.5,
            }
            session = store.create_session("participant", f"paper {group}", meta, participant_id=pid)
            gamma = float(rng.uniform(0.2, 1.0))
            lam = -TEST_DEADLINES_MS[group] / 1000.0 * math.log(gamma)
            trials, answers = simulate_heuristic_agent(
                names[i % 3], group, lam, float(rng.uniform(0, 0.2)), seed=int(rng.integers(2**31)),
                cues=DEFAULT_CUES,
            )  # fmt: skip
            n_used = rng.integers(
                1, 4, size=len(trials)
            )  # features read: only the times' spread matters here
            rts = simulate_rts(n_used, rt, np.random.default_rng([seed, i])).tolist()
            for record in trial_records(trials, answers, rts):  # trial ids are unique in the store
                store.add_passive_trial(session, replace(record, id=f"p{i}-{record.id}"))
            counts["passive_trials"] += len(trials)
            b = rng.dirichlet([1.0, 1.0, 1.0])
            adaptive = {
                "b": [float(v) for v in b],
                "K": int(rng.integers(50, 401)),
                "gamma": float(rng.uniform(0.1, 0.9)),
                "beta": float(np.exp(rng.uniform(-1.4, 1.4))),
            }
            money = {
                "omega_B": float(np.exp(rng.uniform(1.0, 4.0))),
                "omega_J": float(np.exp(rng.uniform(-1.0, 1.5))),
            }
            for index, (condition, strategy, params) in enumerate(
                (("none", "adaptive-switch", adaptive), ("money", "softmax-money", money),
                 ("fog", "adaptive-switch", adaptive))
            ):  # fmt: skip
                memory = MemoryLog()
                episode = Episode(
                    scenario, condition, seed * 1_000_003 + i * 3 + index, known_map=condition == "money"
                )
                run_episode(episode, make_strategy(strategy, params=params), log=memory)
                memory.rows[0]["agent"] = {"name": "keyboard", "params": {}}
                sink = store.episode_sink(session, index)
                for row in memory.rows:
                    sink.write(row)
                sink.close()
                counts["hunt_steps"] += len(memory.rows) - 2
            store.update_participant(pid, finished=True)
    return counts


def _run_fit(analysis: str, data_dir: Path, out: Path, jobs: int, dask: str | None = None) -> dict:
    cmd = [sys.executable, "-m", "app.cli", "fit", analysis, "study:bench", "--data-dir", str(data_dir)]
    cmd += ["--out", str(out / f"{analysis}-jobs{jobs}{'-dask' if dask else ''}.json")]
    if analysis in PARALLEL:
        cmd += ["--jobs", str(jobs)] + (["--dask", dask] if dask else [])
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=os.environ | {"TQDM_DISABLE": "1"})
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {
        "analysis": analysis,
        "jobs": jobs,
        "dask": dask,
        "wall_s": wall,
        "cpu_s": cpu,
        "command": " ".join(cmd[2:]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--participants", type=int, default=100)
    ap.add_argument("--jobs", default="1,2", help="values of the fits' --jobs to time (default 1,2)")
    ap.add_argument("--fits", default=",".join(FITS))
    ap.add_argument(
        "--data-dir", type=Path, default=Path("out/bench-fit-study"), help="the store (kept, reused)"
    )
    ap.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="fit fog on this Dask scheduler (or 'local': a LocalCluster of --jobs workers), after the runs "
        "on worker processes",
    )
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    jobs = [int(j) for j in args.jobs.split(",")]
    fits = [f for f in args.fits.split(",") if f]
    result: dict = {"participants": args.participants, "load_before": os.getloadavg(), "runs": []}
    marker = args.data_dir / f"built-{args.participants}.json"
    if marker.is_file():
        result["study"] = json.loads(marker.read_text())
        print(f"reusing the study of {args.participants} participants in {args.data_dir}")
    else:
        if args.data_dir.exists() and any(args.data_dir.iterdir()):
            raise SystemExit(f"{args.data_dir} holds something else: give an empty or new --data-dir")
        started = time.perf_counter()
        result["study"] = build(args.data_dir, args.participants) | {"build_s": time.perf_counter() - started}
        marker.write_text(json.dumps(result["study"]) + "\n")
        print(f"built the study in {result['study']['build_s']:.0f} s: {result['study']}")
    out = args.data_dir / "fits"
    out.mkdir(exist_ok=True)
    for j in jobs:
        total = 0.0
        for analysis in fits:
            run = _run_fit(analysis, args.data_dir, out, j)
            result["runs"].append(run)
            total += run["wall_s"]
            print(
                f"fit {analysis:<8} --jobs {j}: wall {run['wall_s']:7.1f} s  cpu {run['cpu_s']:7.1f} s",
                flush=True,
            )
        verdict = "met" if total <= TARGET_S else "NOT met"
        print(f"all {len(fits)} fits, --jobs {j}: {total:.0f} s (target <= {TARGET_S:.0f} s: {verdict})")
        result[f"total_jobs{j}_s"] = total
    if args.dask:
        for analysis in [f for f in fits if f in PARALLEL]:
            run = _run_fit(analysis, args.data_dir, out, jobs[-1], args.dask)
            result["runs"].append(run)
            print(
                f"fit {analysis:<8} --jobs {jobs[-1]} --dask {args.dask}: wall {run['wall_s']:7.1f} s  "
                f"cpu {run['cpu_s']:7.1f} s (the Dask workers' CPU where they are this process' children)",
                flush=True,
            )
    result["load_after"] = os.getloadavg()
    print(f"load average before {tuple(round(x, 2) for x in result['load_before'])}, after "
          f"{tuple(round(x, 2) for x in result['load_after'])}")  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
