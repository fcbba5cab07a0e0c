"""Per-step cost of each strategy (run by hand, not by the tests).

    python benchmarks/bench_strategies.py [--steps 3000] [--repeats 3] [--scenario S] [--condition C]
                                          [--strategies a,b,...]

The §Money planners (`prm`, `cells`, their `-explore` variants) re-plan at detections, so their per-step
cost is an average over steps with and without a re-plan; measure them where they plan, e.g.
`--scenario human-study --condition money --strategies prm,cells,prm-explore,cells-explore,greedy-read-all`.

For each registered strategy: one episode of `--steps` steps (or to its end), timed twice in the same
process — the strategy's `act()` alone, and the whole step (act + Episode.step + building the log row).
Pinned to one core; medians over repeats, strategies interleaved so that machine noise hits all alike.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

from sim.episode import Episode
from sim.log import step_row
from sim.scenario import load_scenario
from strategies.registry import make_strategy, strategy_names


def one_run(scenario, condition: str, name: str, steps: int, seed: int) -> tuple[float, float, int]:
    episode = Episode(scenario, condition, seed)
    obs = episode.reset()
    strategy = make_strategy(name)
    strategy.reset(task=episode.task, seed=seed)
    act_s = 0.0
    start = time.perf_counter()
    n = 0
    for _ in range(min(steps, episode.max_steps)):
        t0 = time.perf_counter()
        action = strategy.act(obs)
        act_s += time.perf_counter() - t0
        result = episode.step(action)
        step_row(result)
        n += 1
        if result.done:
            break
        obs = result.observation
    total_s = time.perf_counter() - start
    return act_s / n * 1e6, total_s / n * 1e6, n


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenario", default="webots-a-15")
    parser.add_argument("--condition", default="fog")
    parser.add_argument("--strategies", help="comma-separated names (default: every registered one)")
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    scenario = load_scenario(args.scenario)
    names = args.strategies.split(",") if args.strategies else [n for n in strategy_names() if n != "replay"]
    for name in names:  # compile kernels, warm caches
        one_run(scenario, args.condition, name, 50, 0)
    samples: dict[str, list[tuple[float, float, int]]] = {n: [] for n in names}
    for repeat in range(args.repeats):
        for name in names:
            samples[name].append(one_run(scenario, args.condition, name, args.steps, repeat + 1))
    print(f"{args.scenario} under {args.condition}, up to {args.steps} steps, median of {args.repeats} runs")
    print(f"  {'strategy':<16} {'act() µs':>9} {'step µs':>9} {'steps/s':>9}")
    out = {}
    for name in names:
        act = statistics.median(s[0] for s in samples[name])
        step = statistics.median(s[1] for s in samples[name])
        out[name] = {"act_us": act, "step_us": step, "steps_per_s": 1e6 / step}
        print(f"  {name:<16} {act:9.1f} {step:9.1f} {1e6 / step:9.0f}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
