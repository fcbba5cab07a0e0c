"""Time of the fog fit: AdaptiveSwitch (and ForwardExplore) fitted to 18 episodes of 600 s.

    python -m benchmarks.bench_fit_fog [--episodes 18] [--out bench_fit_fog.json]

The paper's data are six participants × three trials of 600 s under fog. The 18 episodes are simulated
first (AdaptiveSwitch with b = (0.2, 0.5, 0.3), K = 150, γ = 0.4, β = 1.5, cycling through webots-a-7,
webots-b-7 and matlab-1..4, seeds 0..17), through `run_episode` into a `MemoryLog`; then the public calls
are timed one after another: `replay_episode` for every episode (rebuilding the observations), then
`fit_adaptive` (default K grid and proposals) and `fit_forward` on the replayed episodes. Wall-clock and
process CPU time are both reported: the machine is shared, and CPU time is the steadier figure.

Target: fitting AdaptiveSwitch to the 18 episodes <= 60 s on this 2-core machine. The fit is
single-process.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from sim.episode import Episode
from sim.log import MemoryLog, parse_rows
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.adaptive import AdaptiveSwitch, AdaptiveSwitchParams
from strategies.fit.fog import fit_adaptive, fit_forward, replay_episode

SCENARIOS = ("webots-a-7", "webots-b-7", "matlab-1", "matlab-2", "matlab-3", "matlab-4")
TRUE = AdaptiveSwitchParams(b=(0.2, 0.5, 0.3), K=150, gamma=0.4, beta=1.5)


def _timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=18)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    scenarios = {name: load_scenario(name) for name in SCENARIOS}
    logs = []
    for i in range(args.episodes):
        sc = scenarios[SCENARIOS[i % len(SCENARIOS)]]
        memory = MemoryLog()
        run_episode(Episode(sc, "fog", i), AdaptiveSwitch(TRUE), log=memory)
        logs.append((parse_rows(memory.rows), sc))
    steps = sum(len(log.steps) for log, _ in logs)
    episodes, replay_wall, replay_cpu = _timed(lambda: [replay_episode(log, sc) for log, sc in logs])
    adaptive, as_wall, as_cpu = _timed(lambda: fit_adaptive(episodes))
    forward, fe_wall, fe_cpu = _timed(lambda: fit_forward(episodes))
    result = {
        "episodes": args.episodes,
        "steps": steps,
        "true": {"K": TRUE.K, "b_ratio": 0.5 / 0.8, "gamma": TRUE.gamma, "beta": TRUE.beta},
        "fitted": {
            "K": adaptive.params.K,
            "b_ratio": adaptive.b_ratio,
            "gamma": adaptive.params.gamma,
            "beta": adaptive.params.beta,
            "k_tried": [k for k, _ in adaptive.k_profile],
            "turn_probability": forward.params.turn_probability,
        },
        "seconds": {
            "replay_wall": replay_wall,
            "replay_cpu": replay_cpu,
            "fit_adaptive_wall": as_wall,
            "fit_adaptive_cpu": as_cpu,
            "fit_forward_wall": fe_wall,
            "fit_forward_cpu": fe_cpu,
            "replay_plus_fit_adaptive_wall": replay_wall + as_wall,
        },
        "load_average": os.getloadavg(),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }
    s = result["seconds"]
    print(f"{args.episodes} episodes, {steps} steps; true K={TRUE.K}, fitted K={adaptive.params.K}")
    print(f"replay_episode (all)   wall {s['replay_wall']:7.1f} s   cpu {s['replay_cpu']:7.1f} s")
    print(f"fit_adaptive           wall {s['fit_adaptive_wall']:7.1f} s   cpu {s['fit_adaptive_cpu']:7.1f} s")
    print(f"fit_forward            wall {s['fit_forward_wall']:7.1f} s   cpu {s['fit_forward_cpu']:7.1f} s")
    total = s["replay_cpu"] + s["fit_adaptive_cpu"]
    print(f"target: replay + fit_adaptive <= 60 s: {'met' if total <= 60 else 'NOT met'} ({total:.1f} s cpu)")
    print(f"load average during the run: {result['load_average']}")
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
