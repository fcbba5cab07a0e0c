"""The budgeted choice (§Money, robots): which targets to visit, in which order, how many features at each.

Problem
-------
Given r detected, unclassified targets, choose reads k_i ∈ {0..n} and an open path from the agent over
the targets with k_i ≥ 1 (visited in `order`) maximising

    V = w_B Σ_i v_i(k_i) − w_D D − w_J Σ_i k_i     subject to   Σ_i k_i ≤ budget,

with D = start→order[0] + Σ order[j]→order[j+1] (an open path: no return, no fixed end — the paper's
planners "handle the problem without pre-specification of the final robot configuration"). The paper
calls this an MINLP; with v_i(k) tabulated it is a MILP, and exact as the CP-SAT model below.

- `solve_budget(instance, time_limit_s=, workers=, hint=, deterministic=)`: CP-SAT; optimal, or the best
  plan and its proven gap when the time cap is hit (`deterministic=True`: the same plan on every run);
- `brute_force_budget(instance)`: every order × every k vector (≤ 8 targets), the tests' reference;
- `solve_budget_milp(instance, time_limit_s=)`: HiGHS (`scipy.optimize.milp`) on an MTZ formulation of
  the same integer objective, the benchmark's comparison;
- `plan_objective(instance, order, reads)`: V of a plan in floats; `plan_objective_units` in integer units.

Conventions and refusals
------------------------
- Distances are metres, ``np.inf`` = no path (such an arc does not exist; a target with no finite way in is
  never visited). ``value_bits[i, k]`` NaN = k features are not available (fewer left; see
  `values.information_values`); available k must be a prefix 0..K_i. Negative distances or values, NaN
  distances, ``value_bits[:, 0] != 0``, a negative budget or weight, or mismatched shapes → ``ValueError``
  naming the field and quoting the value.
- The empty plan (visit nothing, V = 0) is always feasible, so nothing is ever "infeasible": budget 0, zero
  targets, or nothing worth its travel give the empty plan with status ``"empty"``.
- ``status``: ``"optimal"`` (proven, gap 0), ``"feasible"`` (time cap hit: ``gap`` = (bound − V*) / bound in
  integer units, proven; ``inf`` when the solver returned no bound), ``"empty"`` (proven optimal and empty).

Exactness: integer units
------------------------
CP-SAT needs integer coefficients, so the objective is scaled *once*, term by term, to integer units of
1 / `instance.units_per_bit` (default 10⁶ units per unit of V; with w_B = 1 a unit of V is a bit):
``gain_units[i, k] = round(S · (w_B v_i(k) − w_J k))`` and ``arc_units = round(S · w_D · d_m)``. Every
solver here optimises exactly Σ gain_units − Σ arc_units, so their optima agree to the unit; the float `V`
of the plan (``objective``) is recomputed from the plan and differs from units / S by rounding only
(≤ (r + 1) / (2S)).

Model (CP-SAT)
--------------
Node 0 is the agent, nodes 1..r the targets' observation poses. `AddCircuit` over arcs 0→i (start
distance), i→j (target distance), i→0 (cost 0: this closes the open path into a circuit) and self-loops
i→i ⇔ target i skipped; the depot's own self-loop ⇔ nothing visited (and then no target may be visited,
or the targets could form a circuit that leaves the agent out). One-hot reads x[i,k] with
Σ_k x[i,k] = visited_i and Σ k·x[i,k] ≤ budget. Exact reductions: read counts above the budget, and a
read count k whose gain is no more than that of a smaller k ≥ 1 (more budget for no more value at the
same route), are dropped. No reduction assumes the triangle inequality, so any non-negative matrices work.

First solution: a greedy plan (best gain per feature of budget, cheapest insertion) improved by 2-opt and
or-opt moves, ~10–25 ms for 30 targets; with a `hint` (a previous `BudgetPlan`), that plan is mapped by
`target_ids` when both have them, else by index — targets that disappeared dropped, arcs with no path and
over-budget reads repaired, new targets left unvisited — and the better of the two goes to `AddHint` as a
complete feasible solution. The search: the bound is the hard part (an open TSP over the visited targets),
so the workers run the LP with all cuts (linearization level 2, the circuit's subtour cuts): 1 worker
alone at level 2, 2 workers as [max_lp, default_lp] instead of CP-SAT's default LNS-heavy portfolio
(measured in benchmarks/bench_budget.py; docs/results_parts/budget.md).

One file, over 600 lines: the problem, its integer units, and the three solvers that must agree on them
to the unit (the tests hold CP-SAT against the brute force, the benchmark against the MILP); the unit
conversion and the plan's checks are private to them, and sharing them across files would expose them.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "BudgetInstance",
    "BudgetPlan",
    "brute_force_budget",
    "plan_objective",
    "plan_objective_units",
    "solve_budget",
    "solve_budget_milp",
]

#: Reference solvers enumerate every order: refuse instances where that would take minutes.
BRUTE_FORCE_MAX_TARGETS = 8


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class BudgetInstance:
    """One re-plan's data (see the module docstring for the conventions).

    Weights (the paper publishes none; chosen here): w_B = 1 per bit makes V a number of bits.
    The paper's premise is that without information cost "a greedy policy that observes all available
    features for any target is considered optimal" — so the per-feature cost w_J must sit below the value
    of the least informative feature (0.018 bit for the third feature of the human-study model), and the
    money pressure acts through the budget R: w_J = 0.01 bit/feature breaks ties between plans of equal
    information towards fewer reads. The paper's planners classify more targets over shorter paths than
    people, so travel must not stop them from visiting: w_D = 0.01 bit/m prices a 10 m detour at half the
    first feature of a human-study target (0.19 bit) and keeps paths short among plans of equal value.
    """

    start_to_target_m: np.ndarray  # (r,) agent → target i's observation pose; inf = unreachable
    target_to_target_m: np.ndarray  # (r, r) pose i → pose j (symmetry not required); diagonal ignored
    value_bits: np.ndarray  # (r, n+1): v_i(k), value_bits[:, 0] == 0; NaN = k not available
    budget: int | None  # features that may still be read, R − J (None = no money pressure)
    w_B: float = 1.0  # per bit
    w_D: float = 0.01  # per metre
    w_J: float = 0.01  # per feature read
    target_ids: tuple[str, ...] | None = None  # lets a hint from the previous re-plan be mapped by id
    units_per_bit: int = 1_000_000  # integer units per unit of V (see "Exactness")

    def __post_init__(self) -> None:
        start = np.array(self.start_to_target_m, dtype=float).reshape(-1)
        values = np.array(self.value_bits, dtype=float)
        r = start.shape[0]
        if values.ndim != 2 or values.shape[0] != r or values.shape[1] < 1:
            raise ValueError(
                f"value_bits must have shape (r, n + 1) = ({r}, n + 1) for r = {r} targets, "
                f"got {values.shape}"
            )
        inter = np.array(self.target_to_target_m, dtype=float)
        if r == 0 and inter.size == 0:
            inter = np.zeros((0, 0))
        if inter.shape != (r, r):
            raise ValueError(f"target_to_target_m must have shape ({r}, {r}), got {inter.shape}")
        for name, d in (("start_to_target_m", start), ("target_to_target_m", inter)):
            if np.isnan(d).any() or (d < 0).any():
                bad = d[np.isnan(d) | (d < 0)]
                raise ValueError(f"{name} must be >= 0 or inf, got {bad[:5].tolist()!r}")
        inter = inter.copy()
        np.fill_diagonal(inter, np.inf)  # no arc from a pose to itself
        if r and not np.all(values[:, 0] == 0.0):
            raise ValueError(f"value_bits[:, 0] must be 0 (reading nothing), got {values[:, 0].tolist()!r}")
        finite = ~np.isnan(values)
        if (values[finite] < 0).any() or np.isinf(values).any():
            raise ValueError(f"value_bits must be finite and >= 0 (or NaN), got {values.tolist()!r}")
        # Available read counts must be 0..K_i: once NaN, NaN to the end of the row.
        if (finite[:, 1:] & ~finite[:, :-1]).any():
            row = int(np.nonzero((finite[:, 1:] & ~finite[:, :-1]).any(axis=1))[0][0])
            raise ValueError(
                f"value_bits[{row}] has a number after a NaN ({values[row].tolist()!r}); "
                "NaN marks the read counts beyond the features left, so it must run to the end of the row"
            )
        if self.budget is not None and (
            isinstance(self.budget, bool) or int(self.budget) != self.budget or self.budget < 0
        ):
            raise ValueError(f"budget must be a non-negative integer or None, got {self.budget!r}")
        for name in ("w_B", "w_D", "w_J"):
            w = getattr(self, name)
            if not (math.isfinite(w) and w >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {w!r}")
        if not (isinstance(self.units_per_bit, int) and self.units_per_bit >= 1):
            raise ValueError(f"units_per_bit must be a positive integer, got {self.units_per_bit!r}")
        if self.target_ids is not None:
            ids = tuple(self.target_ids)
            if len(ids) != r or len(set(ids)) != r:
                raise ValueError(f"target_ids must be {r} distinct ids, got {list(ids)!r}")
            object.__setattr__(self, "target_ids", ids)
        object.__setattr__(self, "start_to_target_m", _readonly(start))
        object.__setattr__(self, "target_to_target_m", _readonly(inter))
        object.__setattr__(self, "value_bits", _readonly(values))
        if self.budget is not None:
            object.__setattr__(self, "budget", int(self.budget))

    @property
    def n_targets(self) -> int:
        return int(self.start_to_target_m.shape[0])

    @property
    def max_reads(self) -> np.ndarray:
        """K_i: the largest available read count of each target (0 when it has none left)."""
        return (~np.isnan(self.value_bits)).sum(axis=1) - 1

    def gain_units(self) -> np.ndarray:
        """(r, n+1) int64: round(S (w_B v_i(k) − w_J k)); entries of unavailable k are meaningless."""
        k = np.arange(self.value_bits.shape[1])
        gain = self.w_B * np.nan_to_num(self.value_bits) - self.w_J * k[None, :]
        return np.rint(gain * self.units_per_bit).astype(np.int64)

    def arc_units(self, distance_m: np.ndarray | float) -> np.ndarray:
        """round(S w_D d) for finite distances (int64; inf maps to a meaningless value, never used)."""
        d = np.where(np.isfinite(distance_m), distance_m, 0.0)
        return np.rint(np.asarray(d) * self.w_D * self.units_per_bit).astype(np.int64)


@dataclass(frozen=True)
class BudgetPlan:
    """A solution: `order` visits exactly the targets with reads > 0."""

    order: tuple[int, ...]  # indices of the targets to visit, in visiting order
    reads: tuple[int, ...]  # k_i for every target index 0..r−1
    objective: float  # w_B Σ v_i(k_i) − w_D D − w_J Σ k_i of this plan, recomputed in floats
    status: str  # "optimal" | "feasible" | "empty"
    gap: float  # proven relative gap (0.0 when optimal or empty)
    solve_time_s: float
    objective_units: int = 0  # the same objective in the solvers' integer units
    target_ids: tuple[str, ...] | None = None  # the instance's ids, so the plan can seed the next re-plan
    distance_m: float = 0.0  # D of this plan
    solver: str = field(default="", compare=False)  # "cp-sat", "brute-force", "highs", or "trivial"


# --- evaluation ------------------------------------------------------------------------------------
def _check_plan(instance: BudgetInstance, order: tuple[int, ...], reads: tuple[int, ...]) -> None:
    r = instance.n_targets
    if len(reads) != r:
        raise ValueError(f"reads must have one entry per target ({r}), got {list(reads)!r}")
    if len(set(order)) != len(order) or any(not 0 <= i < r for i in order):
        raise ValueError(f"order must list distinct target indices 0..{r - 1}, got {list(order)!r}")
    if sorted(order) != [i for i in range(r) if reads[i] > 0]:
        raise ValueError(f"order {list(order)!r} must visit exactly the targets with reads > 0 ({reads!r})")
    k_max = instance.max_reads
    for i, k in enumerate(reads):
        if not 0 <= k <= k_max[i]:
            raise ValueError(f"reads[{i}] = {k!r} is outside 0..{int(k_max[i])} (features left)")
    if instance.budget is not None and sum(reads) > instance.budget:
        raise ValueError(f"reads {list(reads)!r} exceed the budget {instance.budget}")


def _path_distance_m(instance: BudgetInstance, order: tuple[int, ...]) -> float:
    if not order:
        return 0.0
    d = float(instance.start_to_target_m[order[0]])
    for a, b in itertools.pairwise(order):
        d += float(instance.target_to_target_m[a, b])
    return d


def plan_objective(instance: BudgetInstance, order: tuple[int, ...], reads: tuple[int, ...]) -> float:
    """V = w_B Σ v_i(k_i) − w_D D − w_J Σ k_i of a plan (−inf when its path uses a missing arc)."""
    _check_plan(instance, tuple(order), tuple(reads))
    value = sum(float(instance.value_bits[i, k]) for i, k in enumerate(reads))
    return (
        instance.w_B * value
        - instance.w_D * _path_distance_m(instance, tuple(order))
        - instance.w_J * sum(reads)
    )


def plan_objective_units(instance: BudgetInstance, order: tuple[int, ...], reads: tuple[int, ...]) -> int:
    """The plan's objective in integer units (the solvers' objective); raises on a missing arc."""
    order, reads = tuple(order), tuple(reads)
    _check_plan(instance, order, reads)
    if not math.isfinite(_path_distance_m(instance, order)):
        raise ValueError(f"order {list(order)!r} uses an arc with no path (distance inf)")
    gain = instance.gain_units()
    total = sum(int(gain[i, k]) for i, k in enumerate(reads) if k > 0)
    if order:
        total -= int(instance.arc_units(instance.start_to_target_m[order[0]]))
        for a, b in itertools.pairwise(order):
            total -= int(instance.arc_units(instance.target_to_target_m[a, b]))
    return total


def _make_plan(
    instance: BudgetInstance,
    order: tuple[int, ...],
    reads: tuple[int, ...],
    *,
    proven: bool,
    gap: float,
    t0: float,
    solver: str,
) -> BudgetPlan:
    order, reads = tuple(int(i) for i in order), tuple(int(k) for k in reads)
    if proven:
        status, gap = ("optimal" if order else "empty"), 0.0
    else:
        status = "feasible"
    return BudgetPlan(
        order=order,
        reads=reads,
        objective=plan_objective(instance, order, reads),
        status=status,
        gap=float(gap),
        solve_time_s=time.perf_counter() - t0,
        objective_units=plan_objective_units(instance, order, reads),
        target_ids=instance.target_ids,
        distance_m=_path_distance_m(instance, order),
        solver=solver,
    )


def _read_options(instance: BudgetInstance) -> list[list[int]]:
    """Per target, the read counts k ≥ 1 worth considering: available, within the budget, undominated.

    k is dropped when some smaller k' ≥ 1 gains at least as much: same route, less budget, no less value.
    A target with no finite way in (from the agent or another target) gets none.
    """
    gain = instance.gain_units()
    k_max = instance.max_reads
    cap = instance.budget
    reachable = np.isfinite(instance.start_to_target_m) | np.isfinite(instance.target_to_target_m).any(axis=0)
    options = []
    for i in range(instance.n_targets):
        ks: list[int] = []
        best = None
        top = int(k_max[i]) if cap is None else min(int(k_max[i]), cap)
        for k in range(1, top + 1 if reachable[i] else 1):
            if best is None or gain[i, k] > best:
                ks.append(k)
                best = int(gain[i, k])
        options.append(ks)
    return options


def _trivial(instance: BudgetInstance, options: list[list[int]], t0: float) -> BudgetPlan | None:
    """The empty plan when nothing can be visited at all (no targets, budget 0, nothing reachable)."""
    if all(not ks for ks in options) or not np.isfinite(instance.start_to_target_m).any():
        return _make_plan(
            instance, (), (0,) * instance.n_targets, proven=True, gap=0.0, t0=t0, solver="trivial"
        )
    return None


# --- the reference: brute force ----------------------------------------------------------------------
def brute_force_budget(instance: BudgetInstance) -> BudgetPlan:
    """The exact optimum by enumeration of every order × every k vector (≤ 8 targets).

    For each set S of visited targets the objective splits into Σ_{i∈S} gain(k_i) (depends only on the k
    vector) minus the path cost (depends only on the order), so the maximum over every (order, k vector)
    of S is max over k vectors (every k_i ≥ 1, Σ k ≤ budget, enumerated) minus min over orders of S
    (every permutation, enumerated). Ties go to the lexicographically smallest (order, reads).
    """
    t0 = time.perf_counter()
    r = instance.n_targets
    if r > BRUTE_FORCE_MAX_TARGETS:
        raise ValueError(f"brute force is for at most {BRUTE_FORCE_MAX_TARGETS} targets, got {r}")
    gain = instance.gain_units()
    k_max = instance.max_reads
    start = instance.start_to_target_m
    inter = instance.target_to_target_m
    start_u = instance.arc_units(start)
    inter_u = instance.arc_units(inter)
    best_units, best_order, best_reads = 0, (), (0,) * r
    for size in range(1, r + 1):
        for subset in itertools.combinations(range(r), size):
            # Every k vector of the subset.
            best_gain, best_k = None, None
            for ks in itertools.product(*[range(1, int(k_max[i]) + 1) for i in subset]):
                if instance.budget is not None and sum(ks) > instance.budget:
                    continue
                g = sum(int(gain[i, k]) for i, k in zip(subset, ks, strict=True))
                if best_gain is None or g > best_gain:
                    best_gain, best_k = g, ks
            if best_gain is None:
                continue
            # Every order of the subset.
            best_cost, best_perm = None, None
            for perm in itertools.permutations(subset):
                if not math.isfinite(start[perm[0]]):
                    continue
                cost = int(start_u[perm[0]])
                feasible = True
                for a, b in itertools.pairwise(perm):
                    if not math.isfinite(inter[a, b]):
                        feasible = False
                        break
                    cost += int(inter_u[a, b])
                if feasible and (best_cost is None or cost < best_cost):
                    best_cost, best_perm = cost, perm
            if best_cost is None:
                continue
            units = best_gain - best_cost
            reads = [0] * r
            for i, k in zip(subset, best_k, strict=True):
                reads[i] = k
            if units > best_units or (
                units == best_units and (best_perm, tuple(reads)) < (best_order, best_reads)
            ):
                best_units, best_order, best_reads = units, best_perm, tuple(reads)
    return _make_plan(instance, best_order, best_reads, proven=True, gap=0.0, t0=t0, solver="brute-force")


# --- warm start ------------------------------------------------------------------------------------
def _repair_hint(
    instance: BudgetInstance, hint: BudgetPlan, options: list[list[int]]
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The hint as a feasible plan of this instance (see the module docstring)."""
    r = instance.n_targets
    if hint.target_ids is not None and instance.target_ids is not None:
        index_of = {tid: i for i, tid in enumerate(instance.target_ids)}
        mapped = [(index_of.get(hint.target_ids[i]), hint.reads[i]) for i in hint.order]
    else:
        mapped = [(i if i < r else None, hint.reads[i]) for i in hint.order]
    order: list[int] = []
    reads = [0] * r
    left = instance.budget
    for i, k in mapped:
        if i is None or reads[i] or not options[i]:
            continue
        d = instance.start_to_target_m[i] if not order else instance.target_to_target_m[order[-1], i]
        allowed = [c for c in options[i] if c <= k and (left is None or c <= left)]
        if not math.isfinite(d) or not allowed:
            continue
        order.append(i)
        reads[i] = allowed[-1]
        if left is not None:
            left -= reads[i]
    return tuple(order), tuple(reads)


# --- a quick heuristic plan (the first solution handed to CP-SAT) ---------------------------------------
def _path_units(order: list[int], start_u: np.ndarray, inter_u: np.ndarray) -> int:
    if not order:
        return 0
    return int(start_u[order[0]]) + sum(int(inter_u[a, b]) for a, b in itertools.pairwise(order))


def _heuristic_plan(
    instance: BudgetInstance, options: list[list[int]]
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """A good feasible plan in milliseconds: greedy best-ratio insertion, then 2-opt / or-opt on the path.

    Moves: visit a new target with one of its read counts at its cheapest insertion point, or raise the
    reads of a visited one; the move with the best gain per feature of budget is taken while it gains.
    Arcs with no path cost "infinity" (a large number), so they are never used.
    """
    r = instance.n_targets
    big = np.int64(1) << 50
    gain = instance.gain_units()
    start_u = np.where(
        np.isfinite(instance.start_to_target_m), instance.arc_units(instance.start_to_target_m), big
    )
    inter_u = np.where(
        np.isfinite(instance.target_to_target_m), instance.arc_units(instance.target_to_target_m), big
    )
    allowed = np.zeros(gain.shape, dtype=bool)
    for i, ks in enumerate(options):
        allowed[i, ks] = True
    k_of = np.arange(gain.shape[1])[None, :]
    left = instance.budget
    reads = np.zeros(r, dtype=np.int64)
    order: list[int] = []
    while True:
        # Cheapest insertion of every target at every place: between prev[p] and succ[p] (−1 = none).
        prev = np.array([-1, *order])
        succ = np.array([*order, -1])
        into = np.where(prev[None, :] < 0, start_u[:, None], inter_u[np.maximum(prev, 0), :].T)
        out = np.where(succ[None, :] < 0, 0, inter_u[:, np.maximum(succ, 0)])
        old = np.where(
            succ < 0,
            0,
            np.where(
                prev < 0, start_u[np.maximum(succ, 0)], inter_u[np.maximum(prev, 0), np.maximum(succ, 0)]
            ),
        )
        insert_cost = into + out - old[None, :]
        place = np.argmin(insert_cost, axis=1)
        extra = np.where(reads > 0, 0, insert_cost[np.arange(r), place])
        base = np.where(reads > 0, gain[np.arange(r), reads], 0)
        delta = gain - base[:, None] - extra[:, None]
        more = k_of - reads[:, None]
        ok = allowed & (more > 0) & (delta > 0) & (extra[:, None] < big)
        if left is not None:
            ok &= more <= left
        if not ok.any():
            break
        ratio = np.where(ok, delta / np.maximum(more, 1), -np.inf)
        i, k = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        if left is not None:
            left -= int(k - reads[i])
        if not reads[i]:
            order.insert(int(place[i]), int(i))
        reads[i] = k
    order = _improve_order(order, start_u, inter_u)
    return tuple(order), tuple(int(k) for k in reads)


def _improve_order(order: list[int], start_u: np.ndarray, inter_u: np.ndarray) -> list[int]:
    """2-opt (reverse a stretch) and or-opt (move one target) on the open path until neither improves.

    Each pass scores every candidate of a move type at once (numpy), then takes the best one.
    """
    n = len(order)
    if n < 2:
        return order
    path = np.array(order)

    def costs(paths: np.ndarray) -> np.ndarray:  # (m, n) candidate paths → (m,) units
        return start_u[paths[:, 0]] + inter_u[paths[:, :-1], paths[:, 1:]].sum(axis=1)

    idx = np.arange(n)
    a_idx, b_idx = np.triu_indices(n, 1)
    # 2-opt: position p of candidate (a, b) reads path[a + b − p] inside [a, b], path[p] elsewhere.
    inside = (idx[None, :] >= a_idx[:, None]) & (idx[None, :] <= b_idx[:, None])
    two_opt = np.where(inside, a_idx[:, None] + b_idx[:, None] - idx[None, :], idx[None, :])
    # or-opt: move the target at a to position b of the rest (a ≠ b).
    a_mv, b_mv = (m.ravel() for m in np.meshgrid(idx, idx, indexing="ij"))
    a_mv, b_mv = a_mv[a_mv != b_mv], b_mv[a_mv != b_mv]
    q = np.where(idx[None, :] < b_mv[:, None], idx[None, :], idx[None, :] - 1)  # place in the rest
    or_opt = np.where(q < a_mv[:, None], q, q + 1)
    or_opt = np.where(idx[None, :] == b_mv[:, None], a_mv[:, None], or_opt)
    candidates = np.vstack([two_opt, or_opt])
    best = int(costs(path[None, :])[0])
    for _ in range(10 * n):  # each pass strictly improves; the cap only bounds pathological cases
        scored = costs(path[candidates])
        row = int(np.argmin(scored))
        if scored[row] >= best:
            break
        path, best = path[candidates[row]], int(scored[row])
    return [int(i) for i in path]


# --- CP-SAT ----------------------------------------------------------------------------------------
def solve_budget(
    instance: BudgetInstance,
    *,
    time_limit_s: float = 2.0,
    workers: int = 2,
    hint: BudgetPlan | None = None,
    relative_gap: float = 0.0,
    deterministic: bool = False,
    parameters: Mapping[str, Any] | None = None,
) -> BudgetPlan:
    """The CP-SAT solution (module docstring); stops at `time_limit_s` or a proven `relative_gap`.

    `deterministic=False`: `time_limit_s` is wall-clock time for the whole call, so under load the plan
    found (never its optimality, when proven) can differ run to run. `deterministic=True`: the same
    instance gives the same plan every run, on any load — one worker (CP-SAT's single-thread search is
    reproducible; `workers` is ignored: its reproducible multi-worker mode, `interleave_search`, measured
    5–25× slower here) capped by deterministic time (`max_deterministic_time = time_limit_s`; measured
    here: one unit ≈ 1.2 CPU-seconds, ≈ 10 s of wall time at a load average of 12 on 2 cores); a
    wall-clock cap of max(60 s, 100 × `time_limit_s`) stays as a safety net against a runaway (only if
    that is hit does the result depend on the machine). With a tiny cap CP-SAT may stop before its first
    solution: the plan is then the first solution below (status "feasible", gap inf), deterministic too.

    `parameters`: CP-SAT `SatParameters` fields set last, over the choices above (a list replaces a
    repeated field: ``{"subsolvers": []}`` restores CP-SAT's own portfolio) — for benchmarks and tuning.
    """
    from ortools.sat.python import cp_model  # imported here: ortools costs ~0.3 s to import

    t0 = time.perf_counter()
    if not time_limit_s > 0:
        raise ValueError(f"time_limit_s must be > 0, got {time_limit_s!r}")
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    options = _read_options(instance)
    trivial = _trivial(instance, options, t0)
    if trivial is not None:
        return trivial
    r = instance.n_targets
    gain = instance.gain_units()
    start, inter = instance.start_to_target_m, instance.target_to_target_m
    start_u, inter_u = instance.arc_units(start), instance.arc_units(inter)

    model = cp_model.CpModel()
    x = {(i, k): model.new_bool_var(f"x_{i}_{k}") for i in range(r) for k in options[i]}
    visited = [model.new_bool_var(f"visit_{i}") for i in range(r)]
    empty = model.new_bool_var("empty")
    arcs: list[tuple[int, int, cp_model.IntVar]] = [(0, 0, empty)]
    start_arc: dict[int, cp_model.IntVar] = {}
    next_arc: dict[tuple[int, int], cp_model.IntVar] = {}
    end_arc: dict[int, cp_model.IntVar] = {}
    for i in range(r):
        model.add(sum(x[i, k] for k in options[i]) == visited[i])  # an empty sum fixes visited_i = 0
        arcs.append((i + 1, i + 1, visited[i].Not()))
        if not options[i]:
            continue
        model.add_implication(visited[i], empty.Not())
        if math.isfinite(start[i]):
            start_arc[i] = model.new_bool_var(f"s_{i}")
            arcs.append((0, i + 1, start_arc[i]))
        end_arc[i] = model.new_bool_var(f"e_{i}")
        arcs.append((i + 1, 0, end_arc[i]))
        for j in range(r):
            if j != i and options[j] and math.isfinite(inter[i, j]):
                next_arc[i, j] = model.new_bool_var(f"a_{i}_{j}")
                arcs.append((i + 1, j + 1, next_arc[i, j]))
    model.add_circuit(arcs)
    # Redundant: the path leaves the agent once, iff something is visited.
    model.add(sum(start_arc.values()) + empty == 1)
    if instance.budget is not None:
        model.add(sum(k * x[i, k] for i, k in x) <= instance.budget)
    model.maximize(
        sum(int(gain[i, k]) * x[i, k] for i, k in x)
        - sum(int(start_u[i]) * lit for i, lit in start_arc.items())
        - sum(int(inter_u[i, j]) * lit for (i, j), lit in next_arc.items())
    )

    # The first solution: the better of the repaired previous plan and the quick heuristic.
    fallback = _heuristic_plan(instance, options)
    if hint is not None:
        repaired = _repair_hint(instance, hint, options)
        if plan_objective_units(instance, *repaired) >= plan_objective_units(instance, *fallback):
            fallback = repaired
    h_order, h_reads = fallback
    succ = dict(itertools.pairwise(h_order))
    model.add_hint(empty, not h_order)
    for i in range(r):
        model.add_hint(visited[i], h_reads[i] > 0)
        for k in options[i]:
            model.add_hint(x[i, k], h_reads[i] == k)
    for i, lit in start_arc.items():
        model.add_hint(lit, bool(h_order) and h_order[0] == i)
    for i, lit in end_arc.items():
        model.add_hint(lit, bool(h_order) and h_order[-1] == i)
    for (i, j), lit in next_arc.items():
        model.add_hint(lit, succ.get(i) == j)

    solver = cp_model.CpSolver()
    # The cap covers the whole call: what the model building and the heuristic took comes off it.
    if deterministic:
        solver.parameters.max_deterministic_time = float(time_limit_s)
        solver.parameters.max_time_in_seconds = max(60.0, 100.0 * float(time_limit_s))
        workers = 1
    else:
        solver.parameters.max_time_in_seconds = max(float(time_limit_s) - (time.perf_counter() - t0), 0.01)
    solver.parameters.num_workers = workers
    solver.parameters.relative_gap_limit = float(relative_gap)
    # The bound is what is hard here (an open TSP over the visited targets): the LP with all cuts
    # (linearization level 2, the circuit's subtour cuts) proves it; see "Model" above for the figures.
    if workers == 1:
        solver.parameters.linearization_level = 2
    elif workers == 2:
        solver.parameters.subsolvers.extend(["max_lp", "default_lp"])
    for name, value in (parameters or {}).items():
        if not hasattr(solver.parameters, name):
            raise ValueError(f"CP-SAT has no parameter {name!r}")
        if isinstance(value, list | tuple):
            getattr(solver.parameters, name).clear()
            getattr(solver.parameters, name).extend(value)
        else:
            setattr(solver.parameters, name, value)
    status = solver.solve(model)
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        # No solution within the cap (only with a tiny cap): fall back on the repaired hint / empty plan.
        return _make_plan(instance, *fallback, proven=False, gap=math.inf, t0=t0, solver="cp-sat")
    reads = [0] * r
    for (i, k), lit in x.items():
        if solver.boolean_value(lit):
            reads[i] = k
    order: list[int] = []
    current = next((i for i, lit in start_arc.items() if solver.boolean_value(lit)), None)
    while current is not None:
        order.append(current)
        current = next(
            (j for j in range(r) if (current, j) in next_arc and solver.boolean_value(next_arc[current, j])),
            None,
        )
    objective_units = round(solver.objective_value)
    bound_units = float(solver.best_objective_bound)
    # Not `status == OPTIMAL`: with a `relative_gap` CP-SAT says OPTIMAL once within it; trust the bound.
    proven = bound_units <= objective_units
    gap = 0.0 if proven else (bound_units - objective_units) / max(abs(bound_units), 1.0)
    plan = _make_plan(instance, tuple(order), tuple(reads), proven=proven, gap=gap, t0=t0, solver="cp-sat")
    if plan.objective_units != objective_units:  # the decoded plan must be the solver's
        raise RuntimeError(
            f"CP-SAT reported {objective_units} units but its plan {plan.order}/{plan.reads} "
            f"has {plan.objective_units}"
        )
    return plan


# --- HiGHS on MTZ ----------------------------------------------------------------------------------
def solve_budget_milp(instance: BudgetInstance, *, time_limit_s: float = 60.0) -> BudgetPlan:
    """HiGHS (`scipy.optimize.milp`) on a Miller–Tucker–Zemlin formulation of the same integer objective.

    Variables: arc binaries (agent→i, i→j, i→end), read binaries y[i,k], and MTZ positions u_i ∈ [1, r]
    with u_j ≥ u_i + 1 − r (1 − a_ij), which forbid any cycle among the targets; in-degree = out-degree =
    visited_i for each target, the agent leaves at most once. Same reductions as the CP-SAT model.
    """
    from scipy.optimize import Bounds, LinearConstraint, milp

    t0 = time.perf_counter()
    options = _read_options(instance)
    trivial = _trivial(instance, options, t0)
    if trivial is not None:
        return trivial
    r = instance.n_targets
    gain = instance.gain_units()
    start, inter = instance.start_to_target_m, instance.target_to_target_m
    start_u, inter_u = instance.arc_units(start), instance.arc_units(inter)
    live = [i for i in range(r) if options[i]]

    columns: list[tuple[str, int, int]] = []  # (kind, a, b)
    cost: list[float] = []
    for i in live:
        for k in options[i]:
            columns.append(("y", i, k))
            cost.append(-float(gain[i, k]))  # milp minimises
        if math.isfinite(start[i]):
            columns.append(("s", i, -1))
            cost.append(float(start_u[i]))
        columns.append(("e", i, -1))
        cost.append(0.0)
        for j in live:
            if j != i and math.isfinite(inter[i, j]):
                columns.append(("a", i, j))
                cost.append(float(inter_u[i, j]))
    n_bin = len(columns)
    for i in live:
        columns.append(("u", i, -1))
        cost.append(0.0)
    col = {c: n for n, c in enumerate(columns)}
    rows: list[dict[int, float]] = []
    lower: list[float] = []
    upper: list[float] = []

    def add(coefs: dict[int, float], lo: float, hi: float) -> None:
        rows.append(coefs)
        lower.append(lo)
        upper.append(hi)

    for i in live:
        reads = {col["y", i, k]: -1.0 for k in options[i]}
        into = {col[c]: 1.0 for c in (("s", i, -1), *(("a", j, i) for j in live)) if c in col}
        out = {col[c]: 1.0 for c in (("e", i, -1), *(("a", i, j) for j in live)) if c in col}
        add({**into, **reads}, 0.0, 0.0)  # in-degree = visited
        add({**out, **reads}, 0.0, 0.0)  # out-degree = visited
    add({col["s", i, -1]: 1.0 for i in live if ("s", i, -1) in col}, 0.0, 1.0)
    if instance.budget is not None:
        add({col["y", i, k]: float(k) for i in live for k in options[i]}, 0.0, float(instance.budget))
    big = float(len(live))
    for (kind, i, j), n in col.items():
        if kind == "a":  # u_i − u_j + r a_ij ≤ r − 1
            add({col["u", i, -1]: 1.0, col["u", j, -1]: -1.0, n: big}, -np.inf, big - 1.0)

    matrix = np.zeros((len(rows), len(columns)))
    for row, coefs in enumerate(rows):
        for n, v in coefs.items():
            matrix[row, n] = v
    lo_b = np.zeros(len(columns))
    hi_b = np.ones(len(columns))
    lo_b[n_bin:], hi_b[n_bin:] = 1.0, big
    integrality = np.zeros(len(columns))
    integrality[:n_bin] = 1
    result = milp(
        np.array(cost),
        constraints=LinearConstraint(matrix, np.array(lower), np.array(upper)),
        integrality=integrality,
        bounds=Bounds(lo_b, hi_b),
        options={"time_limit": float(time_limit_s), "mip_rel_gap": 0.0, "presolve": True},
    )
    if result.x is None:
        return _make_plan(instance, (), (0,) * r, proven=False, gap=math.inf, t0=t0, solver="highs")
    on = {c for c, v in zip(columns, result.x, strict=True) if c[0] != "u" and v > 0.5}
    reads = [0] * r
    for kind, i, k in on:
        if kind == "y":
            reads[i] = k
    order: list[int] = []
    current = next((i for kind, i, _ in on if kind == "s"), None)
    while current is not None and len(order) <= r:
        order.append(current)
        current = next((j for kind, i, j in on if kind == "a" and i == current), None)
    units = plan_objective_units(instance, tuple(order), tuple(reads))
    bound = -float(getattr(result, "mip_dual_bound", np.nan))
    proven = result.status == 0
    gap = 0.0 if proven else ((bound - units) / max(abs(bound), 1.0) if math.isfinite(bound) else math.inf)
    return _make_plan(instance, tuple(order), tuple(reads), proven=proven, gap=gap, t0=t0, solver="highs")
