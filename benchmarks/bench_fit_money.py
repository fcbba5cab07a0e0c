"""Cost of the money IRL (`strategies.fit.money`) against model size, beside tabular MaxEnt (`irl-maxent`).

    python -m benchmarks.bench_fit_money [--repeats 7] [--out benchmarks/results/bench_fit_money.json]

1. Reading: `decisions_from_log` per episode, on softmax-money episodes of human-study under money.
2. Fit vs model size: `fit_decisions` (no bootstrap, and with 200 bootstrap resamples) on 540 decisions —
   the paper's six participants × three trials × 30 targets — drawn from the model on choice sets of
   1, 3, 10 and 30 detected targets (4 candidates each: k = 0..3), i.e. 4 to 120 candidates a decision.
3. Tabular MaxEnt IRL (`irl-maxent` 0.1.0's `irl`: Ziebart's backward and forward passes on a dense
   states × states × actions tensor) on its own N×N grid world, N = 5, 10, 15, 20, with 50 demonstrations,
   to show how a grid MDP's cost grows — and the state count our workspace would need (below). Whether
   its reward came out finite is recorded (its backward pass runs a fixed number of steps and can
   overflow); its `irl_causal` fails on numpy 2 (`np.float`), so it is not timed.
   irl-maxent is not a dependency: the section runs when it can be imported (e.g.
   `pip install --target /tmp/irlm irl-maxent` and PYTHONPATH=/tmp/irlm), else it says so.

The process is pinned to one core like the other benchmarks; the machine is shared: read medians.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from sim.episode import Episode
from sim.log import MemoryLog, parse_rows
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.fit.money import Decision, candidates, choice_probabilities, decisions_from_log, fit_decisions
from strategies.registry import make_strategy

BETA = (20.0, 0.5, 2.0)


def _median_s(fn, repeats: int) -> float:
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return float(np.median(out))


def _synthetic(n_targets: int, n_decisions: int, rng: np.random.Generator) -> list[Decision]:
    info = np.array([0.0, 0.19, 0.31, 0.32])
    out = []
    for i in range(n_decisions):
        targets = [(f"t{j}", *rng.uniform(0, 10, 2), 0) for j in range(n_targets)]
        choices, f = candidates(tuple(rng.uniform(0, 10, 2)), targets, 30, info)
        c = int(rng.choice(len(choices), p=choice_probabilities(f, BETA)))
        out.append(Decision(i // 30, i, choices[c][0], choices[c][1], tuple(choices), f, c))
    return out


def bench_reading(repeats: int) -> dict:
    scenario = load_scenario("human-study")
    logs = []
    for seed in (1, 2, 3):
        log = MemoryLog()
        run_episode(Episode(scenario, "money", seed, known_map=True), make_strategy("softmax-money"), log=log)
        logs.append(parse_rows(log.rows))
    per_episode = _median_s(lambda: [decisions_from_log(log) for log in logs], repeats) / len(logs)
    return {
        "episodes": len(logs),
        "median_steps": float(np.median([len(log.steps) for log in logs])),
        "decisions_from_log_ms_per_episode": per_episode * 1e3,
    }


def bench_fit(repeats: int) -> list[dict]:
    rows = []
    rng = np.random.default_rng(0)
    for n_targets in (1, 3, 10, 30):
        decisions = _synthetic(n_targets, 540, rng)
        fit0 = _median_s(lambda d=decisions: fit_decisions(d, n_bootstrap=0), repeats)
        fit200 = _median_s(lambda d=decisions: fit_decisions(d, n_bootstrap=200), max(1, repeats // 3))
        fit = fit_decisions(decisions, n_bootstrap=0)
        rows.append(
            {
                "targets_per_decision": n_targets,
                "candidates_per_decision": 4 * n_targets,
                "decisions": 540,
                "fit_ms": fit0 * 1e3,
                "fit_with_200_bootstrap_s": fit200,
                "beta": list(fit.beta),
            }
        )
    return rows


def bench_irl_maxent(repeats: int) -> dict:
    try:
        import irl_maxent.gridworld as W
        import irl_maxent.maxent as M
        import irl_maxent.optimizer as O
        import irl_maxent.trajectory as T
    except ImportError:
        return {"available": False, "note": "irl-maxent not importable: section skipped"}
    rows = []
    for size in (5, 10, 15, 20):
        world = W.GridWorld(size=size)
        reward = np.zeros(world.n_states)
        reward[-1] = 1.0
        features = W.state_features(world)
        terminal = [world.n_states - 1]
        rng_state = np.random.get_state()
        np.random.seed(0)  # irl-maxent draws with the global numpy generator; restored below

        def policy(s: int, world=world) -> int:
            x, y = world.state_index_to_point(s)
            return 0 if x < world.size - 1 and (y == world.size - 1 or np.random.rand() < 0.5) else 2

        demos = list(T.generate_trajectories(50, world, policy, 0, terminal))

        def run(world=world, features=features, terminal=terminal, demos=demos):
            return M.irl(world.p_transition, features, terminal, demos, O.ExpSga(lr=O.linear_decay(lr0=0.2)),
                         O.Constant(1.0), eps=1e-3)  # fmt: skip

        with np.errstate(all="ignore"):  # its overflow is recorded below, not printed
            seconds = _median_s(run, max(1, repeats // 3))
            finite = bool(np.all(np.isfinite(run())))
        np.random.set_state(rng_state)
        rows.append(
            {
                "grid": f"{size}x{size}",
                "states": world.n_states,
                "transition_tensor_MB": world.p_transition.nbytes / 1e6,
                "irl_s": seconds,
                "reward_finite": finite,
            }
        )
    return {"available": True, "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    reading = bench_reading(args.repeats)
    print(
        f"decisions_from_log: {reading['decisions_from_log_ms_per_episode']:.1f} ms per episode "
        f"(median {reading['median_steps']:.0f} steps)"
    )
    fits = bench_fit(args.repeats)
    print("fit_decisions on 540 decisions:")
    print("  candidates/decision   fit [ms]   fit + 200 bootstrap [s]")
    for r in fits:
        boot = r["fit_with_200_bootstrap_s"]
        print(f"  {r['candidates_per_decision']:>19}   {r['fit_ms']:>8.1f}   {boot:>10.2f}")
    tabular = bench_irl_maxent(args.repeats)
    if tabular["available"]:
        print("irl-maxent irl (tabular, 4 actions, 50 demonstrations):")
        print("  grid     states   P tensor [MB]   irl [s]   reward finite")
        for r in tabular["rows"]:
            mb, finite = r["transition_tensor_MB"], r["reward_finite"]
            print(f"  {r['grid']:<7} {r['states']:>6}   {mb:>13.2f}   {r['irl_s']:>7.2f}   {finite}")
    else:
        print(tabular["note"])
    # Why not a grid MaxEnt IRL: the state count of a discretised workspace MDP for the human-study task.
    cells, headings, budget, revealed = 50 * 50, 8, 31, 4**30
    print(
        f"grid MDP of human-study at 0.2 m: {cells} cells x {headings} headings x {budget} budget values x "
        f"4^30 = {float(cells * headings * budget * revealed):.2e} states with the targets' revealed state"
    )
    if args.out:
        args.out.write_text(
            json.dumps(
                {
                    "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
                    "reading": reading,
                    "fit": fits,
                    "irl_maxent": tabular,
                },
                indent=1,
            )
            + "\n"
        )


if __name__ == "__main__":
    main()
