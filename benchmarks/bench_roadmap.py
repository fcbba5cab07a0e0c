"""Roadmap costs on the shipped known maps: free space, PRM and cell builds, Dijkstra by networkx vs
scipy.sparse.csgraph (run by hand, not by the tests).

    python benchmarks/bench_roadmap.py [--repeats 7] [--samples 500] [--json FILE]

Per scenario (the known map of its obstacles, the body radius + 0.05 m clearance): the time to build the
free space, a PRM (`--samples`, k = 10) and the cell decomposition; then, on each roadmap with the agent
and one observation candidate per target joined (a re-plan joins them all), Dijkstra from all those
query nodes by each backend — the same graph, the same answer (checked), timed side by side. Pinned to
one core; CPU time of the process (`time.process_time`), medians over `--repeats`, the backends
interleaved so that machine noise hits both alike.
networkx's time includes building its graph from the roadmap (also shown apart, "(graph)").
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from sim.episode import Episode
from sim.scenario import load_scenario
from strategies.planning import roadmap as rm

SCENARIOS = ("human-study", "webots-a-15", "webots-b-15", "matlab-1", "lab-2")


def _timed(fn, *args, **kwargs):
    # CPU time of this process: on a machine shared with other jobs, wall time mostly measures waiting.
    t0 = time.process_time()
    out = fn(*args, **kwargs)
    return out, time.process_time() - t0


def bench_scenario(name: str, repeats: int, samples: int) -> dict:
    scenario = load_scenario(name)
    obs = Episode(scenario, "none", 0, known_map=True).reset()
    clearance = scenario.agent.radius_m + 0.05
    active = scenario.sensors.active.radius_m
    times: dict[str, list[float]] = {
        k: [] for k in ("free", "prm", "cells", "connect_prm", "connect_cells", *_dijkstra_keys())
    }
    sizes = {}
    for rep in range(repeats):
        free, t = _timed(rm.free_space_from_polygons, obs.obstacle_map, clearance)
        times["free"].append(t)
        prm, t = _timed(rm.build_prm, free, n_samples=samples, k=10, rng=np.random.default_rng(rep))
        times["prm"].append(t)
        cells, t = _timed(rm.build_cells, free)
        times["cells"].append(t)
        queries = [obs.pose[:2]]
        for tx, ty in scenario.target_positions():
            cand = rm.observation_candidates(free, (tx, ty), active_radius_m=active)
            if len(cand):
                queries.append(cand[0])
        queries = np.array(queries)
        for kind, roadmap in (("prm", prm), ("cells", cells)):
            (graph, ids), t = _timed(roadmap.connect, queries)
            times[f"connect_{kind}"].append(t)
            sizes[kind] = {"nodes": graph.n_nodes, "edges": len(graph.edges), "sources": len(ids)}
            results = {}
            order = rm.BACKENDS if rep % 2 == 0 else tuple(reversed(rm.BACKENDS))
            for backend in order:
                (dist, _), t = _timed(rm.shortest_paths, graph, ids, backend=backend)
                times[f"dijkstra_{kind}_{backend}"].append(t)
                results[backend] = dist
            np.testing.assert_allclose(results["csgraph"], results["networkx"], rtol=1e-12)
            # networkx's share that is building its graph (csgraph's includes building its sparse matrix)
            _, t = _timed(rm.networkx_graph, graph)
            times[f"nxgraph_{kind}"].append(t)
    med = {k: statistics.median(v) * 1e3 for k, v in times.items()}
    return {
        "scenario": name,
        "ms": med,
        "sizes": sizes,
        "cells": len(cells.cells),
        "targets": len(queries) - 1,
    }


def _dijkstra_keys() -> list[str]:
    keys = [f"dijkstra_{kind}_{b}" for kind in ("prm", "cells") for b in rm.BACKENDS]
    return [*keys, "nxgraph_prm", "nxgraph_cells"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    bench_scenario("lab-1", 1, 50)  # warm imports
    rows = [bench_scenario(name, args.repeats, args.samples) for name in SCENARIOS]
    print(f"known maps, PRM {args.samples} samples k = 10; median of {args.repeats} runs, CPU milliseconds")
    print(f"  {'scenario':<12} {'free':>6} {'prm':>6} {'cells':>6} {'#cells':>6} | Dijkstra, agent + targets")
    print(
        f"  {'':<12} {'':>6} {'':>6} {'':>6} {'':>6} | {'graph':<6} {'nodes':>6} {'edges':>6} {'src':>4}"
        f" {'csgraph':>8} {'networkx':>9} {'(graph)':>8} {'ratio':>6}"
    )
    for r in rows:
        ms = r["ms"]
        print(
            f"  {r['scenario']:<12} {ms['free']:6.1f} {ms['prm']:6.1f} {ms['cells']:6.1f} {r['cells']:6d} |"
        )
        for kind in ("prm", "cells"):
            s = r["sizes"][kind]
            cs, nx_ = ms[f"dijkstra_{kind}_csgraph"], ms[f"dijkstra_{kind}_networkx"]
            print(
                f"  {'':<12} {'':>6} {'':>6} {'':>6} {'':>6} | {kind:<6} {s['nodes']:6d} {s['edges']:6d} "
                f"{s['sources']:4d} {cs:8.2f} {nx_:9.2f} {ms[f'nxgraph_{kind}']:8.2f} {nx_ / cs:5.1f}×"
            )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
