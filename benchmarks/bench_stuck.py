"""Stuck robots: every strategy on the generated pillar worlds and the shipped ones, full
length, with the stuck detector of the conformance test (`testkit/stuck.py`).

Per episode: time in contact [s], collisions, the longest stretch without progress [s], targets found
and classified, and wall time [s]. Prints one row per episode and a median per strategy.

    python -m benchmarks.bench_stuck --seeds 3 --jobs 2 --out benchmarks/results/bench_stuck.json

Wall time side by side (the target: prm-explore within 3× the others' wall time per episode): `--warmup`
runs every strategy once for 30 s in each worker before anything is timed (numba kernels loaded, OR-Tools
and shapely imported: a first episode pays ~1 s for them), the episodes are interleaved strategy by
strategy, and `--ratio-to S` prints each strategy's median wall time as a multiple of S's.

    python -m benchmarks.bench_stuck --strategies prm-explore,frontier,wall-follow,adaptive-switch \
        --worlds pillars-s4-2x3-p8,pillars-s5-2x3-p8,pillars-s6-2x3-p8 --conditions none --seeds 3 \
        --warmup --ratio-to prm-explore --out benchmarks/results/bench_stuck_walltime.json

`pillars-s4..s6` (15 targets, 8 pillars on the default 2 × 3 rooms) are the worlds prm-explore's long
runs were found on; the conformance worlds are `testkit.stuck.PILLAR_WORLDS`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

from sim.episode import Episode
from sim.log import MemoryLog
from sim.runner import run_episode
from sim.scenario import load_scenario, with_random_start
from strategies.registry import make_strategy, strategy_names
from testkit.stuck import (
    CONTACT_SHARE_MAX,
    FAMILY_WORLDS,
    LIVELOCK_S,
    NO_PROGRESS_S,
    PILLAR_WORLDS,
    SPIN_TURNS,
    FamilyWorld,
    PillarWorld,
    pillar_scenario,
    strategy_problems,
    stuck_report,
)

# Chosen before any run, larger than the conformance worlds: 15 targets and 8 pillars.
LARGE_WORLDS = tuple(
    PillarWorld(seed=s, targets=15, rows=2, cols=3, width_m=20.0, height_m=20.0, pillars=8) for s in (4, 5, 6)
)


def _scenario(name: str, random_start: bool = False):
    """A generated world by id (pillars, or `corridor-sN-rM` / `maze-sN-rM` of any seed and target count),
    else a shipped scenario; with `random_start`, its start pose drawn from the episode's seed."""
    family, _, rest = name.partition("-s")
    seed, _, targets = rest.partition("-r")
    if family in ("corridor", "maze") and seed.isdigit() and targets.isdigit():
        sc = pillar_scenario(FamilyWorld(family, int(seed), int(targets)))
    else:
        sc = next((pillar_scenario(w) for w in (*PILLAR_WORLDS, *LARGE_WORLDS) if w.id == name), None)
        sc = load_scenario(name) if sc is None else sc
    return with_random_start(sc) if random_start else sc


def _warm_up(strategies: list[str]) -> None:
    """Each strategy once for 30 s, untimed: a worker's initializer (`--warmup`)."""
    sc = pillar_scenario(PILLAR_WORLDS[0])
    for strategy in strategies:
        run_episode(Episode(sc, "none", 0), make_strategy(strategy), log=MemoryLog(), max_steps=300)


def one(job: tuple[str, str, str, int, float, bool]) -> dict:
    strategy, world, condition, seed, horizon_s, random_start = job
    sc = _scenario(world, random_start)
    ep = Episode(sc, condition, seed)
    log = MemoryLog()
    t0 = time.perf_counter()
    run_episode(ep, make_strategy(strategy), log=log, max_steps=round(horizon_s / sc.dt_s))
    wall_s = time.perf_counter() - t0
    r = stuck_report(log.rows)
    return {
        "strategy": strategy,
        "world": world,
        "condition": condition,
        "seed": seed,
        "t_s": log.rows[-1]["t_s"],
        "contact_s": round(r.contact_steps * sc.dt_s, 1),
        "contact_share": round(r.contact_share, 4),
        "collisions": r.collisions,
        "no_progress_s": r.longest_no_progress_s,
        "no_progress_from_s": r.no_progress_from_s,
        "livelock_s": r.longest_livelock_s,
        "turns_in_place": r.most_turns_in_place,
        "found": r.found,
        "classified": r.classified,
        "n_targets": r.n_targets,
        "wall_s": round(wall_s, 2),
        "stuck": strategy_problems(strategy, log.rows),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--strategies", default=",".join(n for n in strategy_names() if n not in ("replay", "lagged"))
    )
    ap.add_argument(
        "--worlds",
        default=",".join(w.id for w in (*PILLAR_WORLDS, *FAMILY_WORLDS)),
        help="generated worlds (pillars-…, corridor-sN-rM, maze-sN-rM) or shipped scenarios",
    )
    ap.add_argument("--random-start", action="store_true", help="start poses drawn from the seeds")
    ap.add_argument("--conditions", default="none,money,fog")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--horizon", type=float, default=600.0, help="seconds per episode (default 600)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--warmup", action="store_true", help="run each strategy once untimed per worker first")
    ap.add_argument("--ratio-to", metavar="S", help="print median wall times as multiples of strategy S's")
    ap.add_argument("--out")
    args = ap.parse_args()
    jobs = [  # strategies innermost: machine noise hits them alike
        (s, w, c, seed, args.horizon, args.random_start)
        for seed in range(1, args.seeds + 1)
        for w in args.worlds.split(",")
        for c in args.conditions.split(",")
        for s in args.strategies.split(",")
    ]
    warm = (_warm_up, (args.strategies.split(","),)) if args.warmup else (None, ())
    with contextlib.ExitStack() as stack:
        if args.jobs == 1:  # in this process: `python -m cProfile -m benchmarks.bench_stuck --jobs 1` sees it
            if warm[0] is not None:
                warm[0](*warm[1])
            results = map(one, jobs)
        else:
            pool = stack.enter_context(ProcessPoolExecutor(args.jobs, initializer=warm[0], initargs=warm[1]))
            results = pool.map(one, jobs)
        rows = []
        for row in results:
            rows.append(row)
            print(
                f"{row['strategy']:<16} {row['world']:<22} {row['condition']:<6} s{row['seed']} "
                f"contact {row['contact_s']:6.1f} s  coll {row['collisions']:4d}  "
                f"no-progress {row['no_progress_s']:6.1f} s  found {row['found']:2d} "
                f"classified {row['classified']:2d}/{row['n_targets']:2d}  wall {row['wall_s']:6.2f} s"
                + ("  STUCK: " + "; ".join(row["stuck"]) if row["stuck"] else ""),
                flush=True,
            )
    print(
        f"\nthresholds: contact share > {CONTACT_SHARE_MAX:.0%}, no progress >= {NO_PROGRESS_S:g} s, "
        f"livelock >= {LIVELOCK_S:g} s, spinning > {SPIN_TURNS:g} turns in place"
    )
    print(
        "strategy          episodes stuck  contact_s  collisions  no_progress_s  found  classified  wall_s"
        " (medians)"
    )
    for s in dict.fromkeys(r["strategy"] for r in rows):
        mine = [r for r in rows if r["strategy"] == s]
        med = {
            k: statistics.median(r[k] for r in mine)
            for k in ("contact_s", "collisions", "no_progress_s", "found", "classified", "wall_s")
        }
        print(
            f"{s:<16} {len(mine):8d} {sum(bool(r['stuck']) for r in mine):5d}  {med['contact_s']:9.1f}  "
            f"{med['collisions']:10.1f}  {med['no_progress_s']:13.1f}  {med['found']:5.1f}  "
            f"{med['classified']:10.1f}  {med['wall_s']:6.2f}"
        )
    if args.ratio_to:
        ref = statistics.median(r["wall_s"] for r in rows if r["strategy"] == args.ratio_to)
        print(f"\nmedian wall time per episode, and {args.ratio_to}'s as a multiple of it:")
        for s in dict.fromkeys(r["strategy"] for r in rows):
            med = statistics.median(r["wall_s"] for r in rows if r["strategy"] == s)
            sim = statistics.median(r["t_s"] for r in rows if r["strategy"] == s)
            print(
                f"  {s:<16} {med:6.2f} s  (simulated {sim:5.1f} s)  {args.ratio_to} / {s}: {ref / med:4.2f}×"
            )
    if args.ratio_to:
        everyone = statistics.median(r["wall_s"] for r in rows)
        print(
            f"  all strategies' episodes: median {everyone:.2f} s; {args.ratio_to}'s median is "
            f"{ref / everyone:.2f}× it"
        )
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"command": vars(args), "episodes": rows}, f, indent=1)


if __name__ == "__main__":
    main()
