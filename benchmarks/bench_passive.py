"""Time per decision of the passive heuristics, beside scikit-learn's CategoricalNB, and scaling in n.

    python -m benchmarks.bench_passive [--repeats 15] [--out bench_passive.json]

1. Car data (n = 6): one decision through ``predict`` on a single row, and per row of a 500-row batch,
   for ProbGain, LogOdds, InfoFree, BayesOptimal and CategoricalNB, measured side by side (round robin
   within each repeat, so all see the same machine load). Medians over repeats.
2. Scaling: random binary tables, n = 4 ... 1000, single row and batched; log-log slope fitted.
3. Exhaustive search over all 2^n feature subsets (ProbGain's objective) for n = 4 ... 20, with the
   fitted slope of log2(time) against n (1.0 = time doubles with each feature).

CategoricalNB is shown twice: its public ``predict`` (what a user calls; most of its time on one row is
input validation) and "CategoricalNB compute", its own computation alone (``_joint_log_likelihood`` and the
argmax, which skip the validation), so the ratio is not read as arithmetic alone.

Targets: <= 10 µs per single decision at n = 6, >= 10x faster than CategoricalNB.predict on one
row. The process is pinned to one core (the first it may use), like the other benchmarks; the machine is
shared: read medians, and expect a few µs of jitter.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from types import MappingProxyType

import numpy as np
import sklearn
from sklearn.naive_bayes import CategoricalNB

from strategies.car_experiment import CarExperimentConfig, load_car_data, split_indices
from strategies.passive import BayesOptimal, InfoFree, LogOdds, ProbGain, time_discount
from strategies.time_pressure import TimePressure, full_use_lambda

HEURISTICS = MappingProxyType({"ProbGain": ProbGain, "LogOdds": LogOdds, "InfoFree": InfoFree})


def _per_call_us(fn, rows, repeats: int) -> list[float]:
    """Per-call times [µs] of fn over ``rows``, one figure per repeat."""
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        for r in rows:
            fn(r)
        out.append((time.perf_counter() - start) / len(rows) * 1e6)
    return out


def _round_robin(cases: dict, repeats: int) -> dict[str, float]:
    """Median per-call µs for each named (fn, inputs) case, interleaved repeat by repeat."""
    samples = {name: [] for name in cases}
    for _ in range(repeats):
        for name, (fn, inputs) in cases.items():
            samples[name] += _per_call_us(fn, inputs, 1)
    return {name: float(np.median(v)) for name, v in samples.items()}


def car_benchmark(repeats: int) -> dict:
    data = load_car_data()
    train, test = split_indices(1728, CarExperimentConfig(n_splits=1, seed=0))[0]
    X_train, y_train, X_test = data.X[train], data.y[train], np.ascontiguousarray(data.X[test])
    pressure = TimePressure()
    models = {}
    for name, cls in HEURISTICS.items():
        est = cls(class_prior="equal", min_categories=data.n_categories).fit(X_train, y_train)
        lam = full_use_lambda(est, pressure.no_pressure_deadline_s).lambda_s
        models[name] = est.set_params(lambda_s=lam, deadline_s=pressure.deadline_s("moderate"))
    models["BayesOptimal"] = BayesOptimal(class_prior="equal").fit(X_train, y_train)
    models["CategoricalNB"] = CategoricalNB(class_prior=[0.5, 0.5]).fit(X_train, y_train)
    rows = [X_test[i : i + 1] for i in range(200)]
    cnb = models["CategoricalNB"]

    def cnb_compute(X):  # predict without its input validation (check_is_fitted, _check_X)
        return cnb.classes_[np.argmax(cnb._joint_log_likelihood(X), axis=1)]

    assert all((cnb_compute(r) == cnb.predict(r)).all() for r in rows)
    fns = {n: m.predict for n, m in models.items()} | {"CategoricalNB compute": cnb_compute}
    single = _round_robin({n: (f, rows) for n, f in fns.items()}, repeats)
    batch = _round_robin({n: (f, [X_test]) for n, f in fns.items()}, max(repeats, 25))
    batch = {n: t / len(X_test) for n, t in batch.items()}
    return {"single_row_us": single, "batched_us_per_row": batch, "n_features": 6, "batch_rows": len(X_test)}


def _random_model(cls, n: int, rng: np.random.Generator):
    m = 2000
    y = rng.integers(0, 2, m)
    p = rng.uniform(0.1, 0.9, (2, n))
    X = (rng.random((m, n)) < p[y]).astype(np.intp)
    est = cls(deadline_s=1.0, lambda_s=0.05, class_prior="equal", min_categories=2).fit(X, y)
    return est, np.ascontiguousarray(X[:500])


def _slope(ns, ts) -> float:
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def scaling_benchmark(repeats: int) -> dict:
    ns = [4, 8, 16, 32, 64, 128, 256, 512, 1000]
    rng = np.random.default_rng(0)
    out = {}
    for name, cls in HEURISTICS.items():
        single, batch = [], []
        for n in ns:
            est, X = _random_model(cls, n, rng)
            rows = [X[i : i + 1] for i in range(100)]
            single.append(float(np.median(_per_call_us(est.predict, rows, repeats))))
            batch.append(float(np.median(_per_call_us(est.predict, [X], repeats))) / len(X))
        upper = [i for i, n in enumerate(ns) if n >= 64]
        out[name] = {
            "n": ns,
            "single_row_us": single,
            "batched_us_per_row": batch,
            "slope_single_all": _slope(ns, single),
            "slope_single_n_ge_64": _slope([ns[i] for i in upper], [single[i] for i in upper]),
            "slope_batched_all": _slope(ns, batch),
            "slope_batched_n_ge_64": _slope([ns[i] for i in upper], [batch[i] for i in upper]),
        }
    return out


def exhaustive_best_subset(values: np.ndarray, gamma: float) -> tuple[int, float]:
    """argmax over all non-empty subsets S of γ^|S| Σ_{j∈S} v_j, by building all 2^n sums (O(2^n))."""
    sums = np.zeros(1)
    sizes = np.zeros(1, dtype=np.intp)
    for v in values:
        sums = np.concatenate([sums, sums + v])
        sizes = np.concatenate([sizes, sizes + 1])
    scores = gamma**sizes * sums
    scores[0] = -np.inf  # the empty subset is not a decision
    best = int(np.argmax(scores))
    return int(sizes[best]), float(scores[best])


def exhaustive_benchmark(repeats: int) -> dict:
    ns = list(range(4, 21, 2))
    rng = np.random.default_rng(1)
    gamma = time_discount(1.0, 0.05)
    times, heuristic = [], []
    for n in ns:
        est, X = _random_model(ProbGain, n, rng)
        d = est.decide(X[:1])
        v = d.values[0]
        reps = max(3, repeats // 3) if n >= 18 else repeats
        times.append(float(np.median(_per_call_us(lambda vv: exhaustive_best_subset(vv, gamma), [v], reps))))
        heuristic.append(float(np.median(_per_call_us(est.predict, [X[:1]] * 50, repeats))))
        # Same optimum as the heuristic's prefix (values >= 0 with equal priors).
        _, score = exhaustive_best_subset(v, gamma)
        chosen = gamma ** int(d.n_used[0]) * float(v[d.used[0]].sum())
        assert np.isclose(score, chosen, rtol=1e-9), (n, score, chosen)
    slope = float(np.polyfit(ns, np.log2(times), 1)[0])
    tail = [i for i, n in enumerate(ns) if n >= 12]
    slope_tail = float(np.polyfit([ns[i] for i in tail], np.log2([times[i] for i in tail]), 1)[0])
    return {
        "n": ns,
        "exhaustive_us": times,
        "heuristic_single_row_us": heuristic,
        "slope_log2_time_per_feature": slope,
        "slope_log2_time_per_feature_n_ge_12": slope_tail,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = parser.parse_args(argv)
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})

    car = car_benchmark(args.repeats)
    print(f"Car data, n = 6, medians over {args.repeats} repeats (µs per decision), core {core}")
    print(f"{'':21} {'single row':>11} {'batched/row':>12} {'CNB / this (1 row)':>19}")
    cnb = car["single_row_us"]["CategoricalNB"]
    for name, t in car["single_row_us"].items():
        print(f"{name:21} {t:11.2f} {car['batched_us_per_row'][name]:12.3f} {cnb / t:18.1f}x")
    worst = max(car["single_row_us"][n] for n in (*HEURISTICS, "BayesOptimal"))
    print(
        f"target <= 10 µs at n = 6: {'met' if worst <= 10 else 'NOT met'} (slowest {worst:.2f} µs); "
        f">= 10x CategoricalNB: {'met' if cnb / worst >= 10 else 'NOT met'} ({cnb / worst:.1f}x); "
        f"against CategoricalNB's computation alone "
        f"({car['single_row_us']['CategoricalNB compute']:.2f} µs): "
        f"{car['single_row_us']['CategoricalNB compute'] / worst:.1f}x\n"
    )

    scaling = scaling_benchmark(args.repeats)
    print("Scaling in n (random binary tables), µs per decision: single row | batched per row")
    ns = scaling["ProbGain"]["n"]
    print(f"{'n':>6} " + " ".join(f"{name:>21}" for name in HEURISTICS))
    for i, n in enumerate(ns):
        cells = [
            f"{s['single_row_us'][i]:9.2f} | {s['batched_us_per_row'][i]:9.3f}" for s in scaling.values()
        ]
        print(f"{n:>6} " + " ".join(f"{c:>21}" for c in cells))
    for name, s in scaling.items():
        print(
            f"{name}: log-log slope single {s['slope_single_all']:.2f} "
            f"(n >= 64: {s['slope_single_n_ge_64']:.2f}), batched {s['slope_batched_all']:.2f} "
            f"(n >= 64: {s['slope_batched_n_ge_64']:.2f})"
        )

    ex = exhaustive_benchmark(args.repeats)
    print("\nExhaustive search over all 2^n subsets (ProbGain objective) vs the heuristic, µs")
    for n, te, th in zip(ex["n"], ex["exhaustive_us"], ex["heuristic_single_row_us"], strict=True):
        print(f"{n:>6} {te:14.1f} {th:9.2f}")
    print(
        f"slope of log2(time) per feature: {ex['slope_log2_time_per_feature']:.2f} "
        f"(n >= 12: {ex['slope_log2_time_per_feature_n_ge_12']:.2f}; 1.0 = doubling per feature)"
    )

    if args.out is not None:
        meta = {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "sklearn": sklearn.__version__,
            "machine": platform.machine(),
            "repeats": args.repeats,
            "core": core,
        }
        args.out.write_text(
            json.dumps({"meta": meta, "car": car, "scaling": scaling, "exhaustive": ex}, indent=1)
        )
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
