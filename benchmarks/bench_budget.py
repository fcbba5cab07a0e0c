"""The budgeted choice on 30 targets: CP-SAT (as the planners call it, and alternatives) beside HiGHS on MTZ.

    python -m benchmarks.bench_budget [--seeds 7] [--time-limit 2] [--highs-cap 60] [--json out.json]

Instances (the speed target's size): 30 targets and the agent at uniform random points of a 10 m × 10 m room,
straight-line distances (no obstacles: the solver's difficulty is the same), R = 30, n = 4, weights the
`BudgetInstance` defaults (w_B = 1, w_D = 0.01 /m, w_J = 0.01 /feature). Values v_i(k) from
`strategies.planning.values.information_values` on a naive-Bayes model of the passive task's 4 binary
cues with the project's validities 0.8 / 0.7 / 0.6 / 0.55 (`strategies.stimuli.DEFAULT_CUES`; the paper
publishes none; the human-study model has only n = 3 features). Two value draws:

- ``fresh``: no feature of any target read yet (every row the same: the first plan of an episode);
- ``mixed``: each target has 0, 1 or 2 features already revealed, their values sampled from the model
  (rows differ: a re-plan mid-episode).

Part 1, per seed and draw, side by side in one run: `solve_budget` as the planners call it (2 workers:
the [max_lp, default_lp] portfolio), 1 worker (linearization level 2), CP-SAT's own 2-worker portfolio
(``parameters={"subsolvers": [], "linearization_level": 1}``) and that portfolio at linearization level
2, all capped at ``--time-limit`` seconds of wall time for the whole call, and HiGHS
(`scipy.optimize.milp`) on the MTZ model capped at ``--highs-cap``.
Reported: median and p90 of wall time over seeds, how many proved optimal, median and max of the proven
gap, and the objective each reached (units, compared with the best found).

Part 2: re-plan time as targets grow, 5 / 10 / 20 / 30 (``fresh``): cold, and warm-started from the plan of
the same instance with its last target missing (the hint mapped by target id), default settings.

``--heuristic-vs JSON`` prints only how far the first-solution heuristic falls short of the best plan
of each instance in an earlier run's JSON.

Not pinned to a core (CP-SAT's two workers use both). The machine is shared: the load average is printed
beside the figures; read ratios measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import ortools
import scipy

from sim.model import MeasurementModel, Variable
from strategies.planning.budget import BudgetInstance, solve_budget, solve_budget_milp
from strategies.planning.values import information_values
from strategies.stimuli import DEFAULT_CUES

CONFIGS = {
    "cp-sat 2w (planner)": {"workers": 2},
    "cp-sat 1w lin2": {"workers": 1},
    "cp-sat 2w default": {"workers": 2, "parameters": {"subsolvers": [], "linearization_level": 1}},
    "cp-sat 2w default lin2": {"workers": 2, "parameters": {"subsolvers": [], "linearization_level": 2}},
}


def cue_model() -> MeasurementModel:
    """Naive Bayes over the passive task's 4 binary cues: P(X_l = 1 | treasure) = w_l = P(X_l = 0 | not)."""
    cls = Variable("class", ("treasure", "not-treasure"))
    features = [Variable(c.name, c.values) for c in DEFAULT_CUES]
    likelihoods = {
        f.name: [[1 - c.validity, c.validity], [c.validity, 1 - c.validity]]
        for f, c in zip(features, DEFAULT_CUES, strict=True)
    }
    return MeasurementModel.naive_bayes(cls, features, [0.5, 0.5], likelihoods)


def instance(model: MeasurementModel, seed: int, r: int, draw: str, budget: int = 30) -> BudgetInstance:
    rng = np.random.default_rng(seed)
    points = rng.uniform(0, 10, (r + 1, 2))
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    rows = []
    _, features = model.compiled.sample(r, rng)
    for i in range(r):
        read = int(rng.integers(0, 3)) if draw == "mixed" else 0
        rows.append(information_values(model, [int(v) for v in features[i, :read]]))
    ids = tuple(f"t{i}" for i in range(r))
    return BudgetInstance(d[0, 1:], d[1:, 1:], np.array(rows), budget, target_ids=ids)


def _summary(rows: list[dict]) -> dict:
    times = np.array([row["wall_s"] for row in rows])
    gaps = np.array([row["gap"] for row in rows])
    return {
        "median_s": float(np.median(times)),
        "p90_s": float(np.percentile(times, 90)),
        "optimal": int(sum(row["status"] in ("optimal", "empty") for row in rows)),
        "n": len(rows),
        "median_gap": float(np.median(gaps)),
        "max_gap": float(np.max(gaps)),
        "worst_units_below_best": int(max(row["below_best"] for row in rows)),
    }


def solver_comparison(model, seeds: int, time_limit_s: float, highs_cap_s: float, draws) -> dict:
    out: dict = {}
    for draw in draws:
        per: dict[str, list[dict]] = {name: [] for name in [*CONFIGS, "highs mtz"]}
        for seed in range(seeds):
            inst = instance(model, seed, 30, draw)
            results = {}
            for name, kwargs in CONFIGS.items():
                c0 = time.process_time()
                plan = solve_budget(inst, time_limit_s=time_limit_s, **kwargs)
                results[name] = (plan, time.process_time() - c0)
            if highs_cap_s > 0:
                c0 = time.process_time()
                plan = solve_budget_milp(inst, time_limit_s=highs_cap_s)
                results["highs mtz"] = (plan, time.process_time() - c0)
            best = max(plan.objective_units for plan, _ in results.values())
            for name, (plan, cpu_s) in results.items():
                per[name].append(
                    {
                        "seed": seed,
                        "wall_s": plan.solve_time_s,
                        "cpu_s": cpu_s,
                        "status": plan.status,
                        "gap": plan.gap,
                        "objective_units": plan.objective_units,
                        "below_best": best - plan.objective_units,
                        "visited": len(plan.order),
                        "reads": sum(plan.reads),
                        "distance_m": plan.distance_m,
                        "load_1min": os.getloadavg()[0],
                    }
                )
        out[draw] = {name: {"summary": _summary(rows), "runs": rows} for name, rows in per.items() if rows}
    return out


def heuristic_vs(model, path: Path) -> list[tuple[str, int, float]]:
    """The first-solution heuristic's shortfall [bit] from the best plan of an earlier run's JSON."""
    from strategies.planning import budget

    data = json.loads(path.read_text())
    rows = []
    for draw, table in data["comparison"].items():
        for run in next(iter(table.values()))["runs"]:
            seed = run["seed"]
            best = max(entry["runs"][seed]["objective_units"] for entry in table.values())
            inst = instance(model, seed, 30, draw)
            plan = budget._heuristic_plan(inst, budget._read_options(inst))
            rows.append((draw, seed, (best - budget.plan_objective_units(inst, *plan)) / inst.units_per_bit))
    return rows


def growth(model, seeds: int, time_limit_s: float, sizes=(5, 10, 20, 30)) -> dict:
    out: dict = {}
    for size in sizes:
        rows = {"cold": [], "warm": []}
        for seed in range(seeds):
            full = instance(model, seed, size, "fresh")
            smaller = BudgetInstance(
                full.start_to_target_m[:-1],
                full.target_to_target_m[:-1, :-1],
                full.value_bits[:-1],
                full.budget,
                target_ids=full.target_ids[:-1],
            )
            previous = solve_budget(smaller, time_limit_s=time_limit_s)
            for mode, hint in (("cold", None), ("warm", previous)):
                plan = solve_budget(full, time_limit_s=time_limit_s, hint=hint)
                rows[mode].append(
                    {"seed": seed, "wall_s": plan.solve_time_s, "status": plan.status, "gap": plan.gap}
                )
        out[str(size)] = {
            mode: {
                "median_s": float(np.median([x["wall_s"] for x in v])),
                "p90_s": float(np.percentile([x["wall_s"] for x in v], 90)),
                "optimal": int(sum(x["status"] in ("optimal", "empty") for x in v)),
                "n": len(v),
                "max_gap": float(max(x["gap"] for x in v)),
            }
            for mode, v in rows.items()
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=7)
    parser.add_argument("--time-limit", type=float, default=2.0, help="CP-SAT cap per call [s] (wall)")
    parser.add_argument("--highs-cap", type=float, default=60.0, help="HiGHS cap per call [s]; 0 skips it")
    parser.add_argument("--draws", default="fresh,mixed", help="value draws, comma-separated")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument(
        "--heuristic-vs",
        type=Path,
        default=None,
        help="only: the first-solution heuristic vs this JSON's best",
    )
    args = parser.parse_args(argv)
    model = cue_model()
    if args.heuristic_vs:
        rows = heuristic_vs(model, args.heuristic_vs)
        for draw, seed, short in rows:
            print(f"{draw:6s} seed {seed}: heuristic {short:.6f} bit below the best plan found")
        shortfalls = [short for _, _, short in rows]
        print(f"median {np.median(shortfalls):.6f} bit, max {max(shortfalls):.6f} bit")
        return 0
    draws = [d for d in args.draws.split(",") if d]
    bad = [d for d in draws if d not in ("fresh", "mixed")]
    if bad:
        parser.error(f"unknown draw(s) {bad!r}; expected 'fresh' and/or 'mixed'")
    load_before = os.getloadavg()[0]
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    comparison = solver_comparison(model, args.seeds, args.time_limit, args.highs_cap, draws)
    grown = growth(model, args.seeds, args.time_limit)
    load_after = os.getloadavg()[0]

    command = " ".join(["python -m benchmarks.bench_budget", *(sys.argv[1:] if argv is None else argv)])
    print(f"# {command}")
    print(
        f"# bench_budget {started}; python {platform.python_version()}, ortools {ortools.__version__}, "
        f"scipy {scipy.__version__}; {os.cpu_count()} cores; load average (1 min) {load_before:.1f} → "
        f"{load_after:.1f}"
    )
    print(
        f"30 targets, R = 30, n = 4 (4-cue model), {args.seeds} seeds; CP-SAT cap {args.time_limit:g} s wall"
    )
    for draw, table in comparison.items():
        print(
            f"\n[{draw}]  {'solver':24s} {'median s':>9s} {'p90 s':>7s} {'optimal':>8s} {'median gap':>11s}"
            f" {'max gap':>8s} {'worst below best (units)':>25s}"
        )
        for name, entry in table.items():
            s = entry["summary"]
            print(
                f"{'':9s}{name:24s} {s['median_s']:9.2f} {s['p90_s']:7.2f} {s['optimal']:>4d}/{s['n']:<3d}"
                f" {100 * s['median_gap']:10.2f}% {100 * s['max_gap']:7.2f}%"
                f" {s['worst_units_below_best']:>25d}"
            )
    print("\nRe-plan time as targets grow (fresh draw, R = 30, planner settings): median / p90 s, optimal")
    print(f"{'targets':>8s} {'cold':>22s} {'warm (one target added)':>26s}")
    for size, entry in grown.items():
        cells = [
            f"{entry[m]['median_s']:.2f} / {entry[m]['p90_s']:.2f}  {entry[m]['optimal']}/{entry[m]['n']}"
            for m in ("cold", "warm")
        ]
        print(f"{size:>8s} {cells[0]:>22s} {cells[1]:>26s}")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "started": started,
                    "load_1min": [load_before, load_after],
                    "args": {k: str(v) for k, v in vars(args).items()},
                    "comparison": comparison,
                    "growth": grown,
                },
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
