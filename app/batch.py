"""Batch runs: every scenario × strategy × condition × seed, headless, in chunks on a pool or on Dask.

| step | function |
|---|---|
| check the names, load scenarios and parameter files once | `plan_batch` → `BatchPlan` |
| one job per episode, in a fixed order (scenario, strategy, condition, seed) | `expand_jobs` |
| group consecutive jobs into chunks: one task per chunk | `chunk_jobs`, `default_chunk_size` |
| run the chunks serially, on a process pool, or on a Dask cluster | `execute` (calls `run_chunk`) |
| per scenario × strategy × condition: n, mean, s.d., 95 % CI, distinct trajectories | `summarise` |
| runs.csv, summary.csv, summary.json | `write_runs_csv`, `write_summary_csv`, `write_summary_json` |
| the journal: the plan, each episode as it ends (resume) | `plan_record`, `journal_line`, `read_journal` |

One task per episode costs Dask about twice the time of a process pool (measured on a 2-core machine);
with chunks both are equal. Jobs carry the loaded `Scenario` and the strategy's parameter instance rather
than names and paths, so a worker never re-loads a scenario (pickling a chunk pickles its shared scenario
once) and a remote Dask worker needs no access to the files. No module keeps state: nothing is cached
across chunks.

Per-mode time shares: each episode's row has `mode_share_<mode>`, the fraction of its steps whose step
row has that `mode` label (e.g. AdaptiveSwitch's wall-follow, area-coverage, random-walk, interact,
pursue); steps without a label count in none, so an episode's shares sum to at most 1. The columns of a
batch are fixed by its results: the union of the modes seen, sorted, after the metrics (`run_columns`);
an episode that never used a mode has 0.0 there (a failed one, nothing). The summary gives each of them
the statistics of a metric (`summary_columns`).

Two guards against reading too much into a summary:
- η over a tiny path: an episode with D below `ETA_MIN_D_M` (2 m) has `short_path` set; its η figures stay
  in runs.csv but are left out of the group's η statistics (`n_short_path` counts them), so one target
  found in 1.4 m (η_v 0.7) can't top a table of robots that searched a whole world.
- one trajectory read as many: a deterministic strategy from a fixed start gives the same path for every
  seed. Each episode's `trajectory_hash` fingerprints its true poses; `n_distinct_trajectories` counts them
  per group, and the console prints it beside n (`--start random` gives a spread).

Results are the same rows whatever the executor, the number of workers or the chunk size (sorted by job
index; only `wall_time_s` differs between runs). An episode that raises gives a row with `error` set and
no metrics, and the batch goes on.

The journal (`episodes.jsonl`, JSON Lines) is written before the first episode and appended to, one line per
finished episode (its row, trajectory and traceback), as each chunk finishes: a crash, a kill or Ctrl-C keeps
every finished episode, and a resumed batch runs only the jobs the journal lacks. Its rows read back as the
very same values (floats as repr), so a resumed batch gives the rows of an uninterrupted one.

One file, over 600 lines, for one pipeline: the table above is its map, a function per step. The row
schema (`RUN_COLUMNS`, the mode columns) is made by the running half and read by the writing half, and
the journal's writer and reader must stay side by side for a resumed batch to repeat an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim.conditions import Condition
from sim.episode import Episode
from sim.log import EpisodeLog
from sim.metrics import ETA_MIN_D_M, Metrics, metrics_from_log
from sim.runner import run_episode
from sim.scenario import load_scenario, with_random_start
from sim.world import Scenario

ID_COLUMNS = ("scenario", "strategy", "condition", "seed", "params_file")
_METRIC_FIELDS = tuple(f.name for f in dataclasses.fields(Metrics))
RUN_COLUMNS = (
    *ID_COLUMNS,
    "n_targets",
    "all_classified",
    "steps",
    "wall_time_s",
    *(m for m in _METRIC_FIELDS if m not in ("n_targets", "steps")),
    "short_path",
    "trajectory_hash",
    "error",
)
# Numeric columns summarised per group (booleans are counted instead, strings are not summarised).
SUMMARY_METRICS = (*(m for m in _METRIC_FIELDS if m not in ("n_targets", "end_reason")), "wall_time_s")
GROUP_COLUMNS = ("scenario", "strategy", "condition")
MODE_SHARE = "mode_share_"  # + the mode label: a column of runs.csv
ETA_METRICS = ("eta_P", "eta_B", "eta_J", "eta_v")
TRAJECTORY_POINTS = 1500  # poses kept for a trajectory figure (downsampled; the last pose always kept)


@dataclass(frozen=True)
class RunSettings:
    max_steps: int | None = None  # cut episodes short (tests, quick looks); None = the horizon
    trajectory_points: int = TRAJECTORY_POINTS


@dataclass(frozen=True, eq=False)
class Job:
    """One episode to run. `index` is its place in the batch, which orders the results."""

    index: int
    scenario: Scenario
    strategy: str
    condition: str
    seed: int
    params: Any = None  # the strategy's frozen parameter instance, or None for its defaults
    params_file: str | None = None  # where `params` came from (a column of runs.csv)
    trajectory: bool = False  # keep the poses and per-target outcomes for a figure


@dataclass(frozen=True)
class Trajectory:
    """What a trajectory figure needs of one episode."""

    poses: np.ndarray  # (m, 3) true x_m, y_m, θ_rad, downsampled, start pose first
    target_ids: tuple[str, ...]
    outcomes: tuple[str, ...]  # per target: "correct", "wrong" or "unclassified"


@dataclass(frozen=True)
class EpisodeResult:
    index: int
    row: Mapping[str, Any]  # one row of runs.csv (RUN_COLUMNS)
    trajectory: Trajectory | None = None
    traceback: str | None = None


@dataclass(frozen=True)
class BatchPlan:
    """A checked batch: scenarios loaded, conditions canonical, parameters read."""

    scenarios: tuple[Scenario, ...]
    strategies: tuple[str, ...]
    conditions: tuple[str, ...]
    seeds: tuple[int, ...]
    params: Mapping[str, tuple[str, Any]] = field(default_factory=dict)  # strategy → (file, instance)
    figures: bool = True

    @property
    def n_episodes(self) -> int:
        return len(self.scenarios) * len(self.strategies) * len(self.conditions) * len(self.seeds)


# ------------------------------------------------------------------------------------------------
def _no_duplicates(kind: str, values: Sequence[str]) -> None:
    seen: set[str] = set()
    for v in values:
        if v in seen:
            raise ValueError(f"{kind} {v!r} is given twice")
        seen.add(v)


def plan_batch(
    scenarios: Sequence[str],
    strategies: Sequence[str],
    conditions: Sequence[str],
    seeds: Sequence[int],
    *,
    params_files: Mapping[str, str] | None = None,
    figures: bool = True,
    start: str = "scenario",
) -> BatchPlan:
    """Check every name before anything runs; errors are `ValueError`s that quote the bad value.

    `start`: "scenario" (each scenario's start pose, or its start region) or "random" (a start drawn from
    each episode's seed over the whole free workspace, `sim.scenario.with_random_start`)."""
    from strategies.params import load_params
    from strategies.registry import REGISTRY, make_strategy, strategy_names

    for kind, values in (("scenarios", scenarios), ("strategies", strategies), ("conditions", conditions)):
        if not values:
            raise ValueError(f"no {kind} given")
    if not seeds:
        raise ValueError("no seeds given")
    bad_seeds = [s for s in seeds if isinstance(s, bool) or not isinstance(s, int) or s < 0]
    if bad_seeds:
        raise ValueError(f"seeds must be non-negative integers, got {bad_seeds}")
    if start not in ("scenario", "random"):
        raise ValueError(f"start must be 'scenario' or 'random', got {start!r}")
    loaded = tuple(load_scenario(name) for name in scenarios)
    if start == "random":
        loaded = tuple(with_random_start(sc) for sc in loaded)
    _no_duplicates("scenario", [sc.id for sc in loaded])
    unknown = [s for s in strategies if s not in REGISTRY]
    if unknown:
        raise ValueError(f"unknown strategy {unknown}; registered strategies are {strategy_names()}")
    _no_duplicates("strategy", strategies)
    if "replay" in strategies:
        raise ValueError("strategy 'replay' plays back one logged episode; use `treasurehunt run` for it")
    canonical = tuple(Condition.parse(c).name for c in conditions)
    _no_duplicates("condition", canonical)
    params: dict[str, tuple[str, Any]] = {}
    for name, path in (params_files or {}).items():
        if name not in strategies:
            raise ValueError(
                f"--params names strategy {name!r}, which is not in the batch {list(strategies)}"
            )
        _, params_cls = REGISTRY[name].load()
        if params_cls is None:
            raise ValueError(f"strategy {name!r} takes no parameters (--params {name}={path})")
        params[name] = (str(path), load_params(name, params_cls, path))
    for name in strategies:
        # Build each strategy once here, so that a strategy that cannot be built fails before the batch.
        make_strategy(name, params=params.get(name, (None, None))[1])
    return BatchPlan(loaded, tuple(strategies), canonical, tuple(int(s) for s in seeds), params, figures)


def expand_jobs(plan: BatchPlan) -> list[Job]:
    """Every combination, in the order scenario, strategy, condition, seed. The first seed of each
    scenario × strategy × condition keeps its trajectory when the plan draws figures."""
    jobs = []
    for scenario in plan.scenarios:
        for strategy in plan.strategies:
            file, params = plan.params.get(strategy, (None, None))
            for condition in plan.conditions:
                for i, seed in enumerate(plan.seeds):
                    jobs.append(
                        Job(
                            len(jobs),
                            scenario,
                            strategy,
                            condition,
                            seed,
                            params,
                            file,
                            trajectory=plan.figures and i == 0,
                        )
                    )
    return jobs


def default_chunk_size(n_episodes: int, workers: int) -> int:
    """About 16 chunks per worker, at most 50 episodes each: small enough that the last chunks do not
    leave a worker idle for long and the progress bar moves, large enough that the per-task cost of the
    executor (~1 ms for a process pool, a few ms for Dask) is small beside episodes of 0.1–1 s."""
    return max(1, min(50, math.ceil(n_episodes / (16 * max(1, workers)))))


def chunk_jobs(jobs: Sequence[Job], chunk_size: int) -> list[tuple[Job, ...]]:
    if chunk_size < 1:
        raise ValueError(f"chunk size must be >= 1, got {chunk_size}")
    return [tuple(jobs[i : i + chunk_size]) for i in range(0, len(jobs), chunk_size)]


# ------------------------------------------------------------------------------------------------
class _Rows(list):
    """A log sink that keeps the rows as they come: the runner builds a fresh dict per row, so no copy
    (MemoryLog copies each row)."""

    def write(self, row: Mapping[str, Any]) -> None:
        self.append(row)


def _identity(job: Job) -> dict[str, Any]:
    return {
        "scenario": job.scenario.id,
        "strategy": job.strategy,
        "condition": job.condition,
        "seed": job.seed,
        "params_file": job.params_file,
        "n_targets": job.scenario.n_targets,
    }


def _trajectory(rows: Sequence[Mapping[str, Any]], points: int) -> Trajectory:
    header, steps = rows[0], rows[1:-1]
    poses = np.array([header["start_pose"], *(r["pose"] for r in steps)], dtype=float)
    stride = max(1, math.ceil(len(poses) / max(2, points)))
    keep = poses[::stride]
    if (len(poses) - 1) % stride:
        keep = np.vstack([keep, poses[-1:]])
    ids = tuple(t["id"] for t in header["targets"])
    outcome = dict.fromkeys(ids, "unclassified")
    for r in steps:
        test, out = r["test"], r["outcome"]
        if test is not None and test["kind"] == "classify" and out is not None and out["accepted"]:
            outcome[test["target"]] = "correct" if out["correct"] else "wrong"
    return Trajectory(keep, ids, tuple(outcome[i] for i in ids))


def trajectory_hash(steps: Sequence[Mapping[str, Any]]) -> str:
    """A fingerprint of an episode's true poses (to µm and µrad): equal for two episodes that moved alike."""
    poses = np.round(np.array([r["pose"] for r in steps], dtype=float).reshape(-1, 3), 6)
    return hashlib.sha256(poses.tobytes()).hexdigest()[:16]


def _mode_shares(steps: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    counts: dict[str, int] = {}
    for r in steps:
        if r["mode"] is not None:
            counts[r["mode"]] = counts.get(r["mode"], 0) + 1
    return {f"{MODE_SHARE}{m}": counts[m] / len(steps) for m in sorted(counts)}


def mode_columns(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    """The `mode_share_*` columns of these rows: the union of the modes seen, sorted."""
    return sorted({k for row in rows for k in row if k.startswith(MODE_SHARE)})


def run_columns(modes: Sequence[str]) -> tuple[str, ...]:
    """The columns of runs.csv for a batch whose `mode_columns` are `modes`."""
    return (*RUN_COLUMNS[:-1], *modes, RUN_COLUMNS[-1])


def run_job(job: Job, settings: RunSettings) -> EpisodeResult:
    """Run one episode; any exception becomes an error row (with its traceback kept aside)."""
    from strategies.registry import make_strategy

    start = time.perf_counter()
    row: dict[str, Any] = dict.fromkeys(RUN_COLUMNS)
    row.update(_identity(job))
    try:
        episode = Episode(job.scenario, job.condition, job.seed)
        strategy = make_strategy(job.strategy, params=job.params)
        rows = _Rows()
        run_episode(episode, strategy, log=rows, max_steps=settings.max_steps)
        # The runner wrote header, steps, end in order: no need for parse_rows' checks and copies.
        metrics = metrics_from_log(EpisodeLog(rows[0], rows[1:-1], rows[-1]))
        shares = _mode_shares(rows[1:-1])
        fingerprint = trajectory_hash(rows[1:-1])
        trajectory = _trajectory(rows, settings.trajectory_points) if job.trajectory else None
        del rows  # an episode's log is dropped as soon as its metrics are taken
    except Exception as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["wall_time_s"] = time.perf_counter() - start
        return EpisodeResult(job.index, row, None, traceback.format_exc())
    row.update(metrics.as_dict())
    row.update(shares)
    row["short_path"] = metrics.D_m < ETA_MIN_D_M
    row["trajectory_hash"] = fingerprint
    row["all_classified"] = metrics.N_v == metrics.n_targets
    row["wall_time_s"] = time.perf_counter() - start
    return EpisodeResult(job.index, row, trajectory)


def run_chunk(chunk: Sequence[Job], settings: RunSettings) -> list[EpisodeResult]:
    """The unit of work sent to a worker."""
    return [run_job(job, settings) for job in chunk]


def _failed_chunk(chunk: Sequence[Job], exc: BaseException) -> list[EpisodeResult]:
    # The chunk itself failed (a worker died, the chunk could not be sent): every episode in it is an error.
    message = f"chunk failed: {type(exc).__name__}: {exc}"
    text = "".join(traceback.format_exception(exc))
    out = []
    for job in chunk:
        row: dict[str, Any] = dict.fromkeys(RUN_COLUMNS)
        row.update(_identity(job))
        row["error"] = message
        out.append(EpisodeResult(job.index, row, None, text))
    return out


# ------------------------------------------------------------------------------------------------
def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def executor_name(jobs: int, dask: str | None) -> str:
    if dask is None:
        return "serial" if jobs == 1 else "process-pool"
    return "dask-local" if dask == "local" else f"dask:{dask}"


ChunkDone = Callable[[list[EpisodeResult]], None]


def execute(
    chunks: Sequence[Sequence[Job]],
    settings: RunSettings,
    *,
    jobs: int = 1,
    dask: str | None = None,
    on_chunk: ChunkDone | None = None,
) -> list[EpisodeResult]:
    """Run the chunks: in this process (jobs == 1), on `jobs` worker processes, or on Dask (`dask` an
    scheduler address, or "local" for a LocalCluster of `jobs` single-threaded workers). `on_chunk` is
    called with each finished chunk's results, in completion order. Returns the results by job index."""
    if jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {jobs}")
    done = on_chunk or (lambda results: None)
    results: list[EpisodeResult] = []

    def collect(chunk_results: list[EpisodeResult]) -> None:
        results.extend(chunk_results)
        done(chunk_results)

    if dask is not None:
        _execute_dask(chunks, settings, dask, jobs, collect)
    elif jobs == 1:
        for chunk in chunks:
            collect(run_chunk(chunk, settings))
    else:
        _execute_pool(chunks, settings, jobs, collect)
    results.sort(key=lambda r: r.index)
    return results


def _execute_pool(
    chunks: Sequence[Sequence[Job]], settings: RunSettings, jobs: int, collect: ChunkDone
) -> None:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    pool = ProcessPoolExecutor(max_workers=jobs)
    try:
        futures = {pool.submit(run_chunk, chunk, settings): chunk for chunk in chunks}
        for future in as_completed(futures):
            exc = future.exception()
            collect(_failed_chunk(futures[future], exc) if exc is not None else future.result())
    finally:
        # On Ctrl-C do not wait for the chunks still queued.
        pool.shutdown(wait=True, cancel_futures=True)


_DASK_MISSING = "--dask needs dask.distributed: pip install 'treasurehunt[dask]' (or 'dask[distributed]')"


@contextlib.contextmanager
def dask_client(address: str, jobs: int) -> Iterator[Any]:
    """A dask.distributed Client of the scheduler at `address`, or of a LocalCluster of `jobs`
    single-threaded worker processes for "local"; closed (and the cluster with it) at the exit. A
    ValueError saying what is missing when dask.distributed is not installed or nothing answers there."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ValueError(_DASK_MISSING) from None
    import logging

    cluster = None
    if address == "local":
        cluster = LocalCluster(
            n_workers=jobs,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,  # no web dashboard: it would need a free port and bokeh
            silence_logs=logging.WARNING,
        )
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _execute_dask(
    chunks: Sequence[Sequence[Job]], settings: RunSettings, address: str, jobs: int, collect: ChunkDone
) -> None:
    try:
        from dask.distributed import as_completed
    except ImportError:
        raise ValueError(_DASK_MISSING) from None
    with dask_client(address, jobs) as client:
        # pure=False: every chunk is new work (hashing the chunk's arguments for a key would cost time).
        futures = client.map(run_chunk, list(chunks), settings=settings, pure=False)
        chunk_of = {f.key: c for f, c in zip(futures, chunks, strict=True)}
        for future in as_completed(futures):
            if future.status == "error":
                collect(_failed_chunk(chunk_of[future.key], future.exception()))
            else:
                collect(future.result())


# ------------------------------------------------------------------------------------------------
def student_ci95(values: Sequence[float]) -> dict[str, float | int | None]:
    """n, mean, sample s.d. (ddof 1) and the 95 % Student-t interval mean ± t(0.975, n−1)·sd/√n.
    The s.d. and interval are None for n < 2; everything is None for n = 0."""
    n = len(values)
    if n == 0:
        return {"n": 0, "mean": None, "sd": None, "ci95_low": None, "ci95_high": None}
    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if n < 2:
        return {"n": 1, "mean": mean, "sd": None, "ci95_low": None, "ci95_high": None}
    from scipy.stats import t as student_t

    sd = float(x.std(ddof=1))
    half = float(student_t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    return {"n": n, "mean": mean, "sd": sd, "ci95_low": mean - half, "ci95_high": mean + half}


def summarise(results: Iterable[EpisodeResult]) -> list[dict[str, Any]]:
    """One entry per scenario × strategy × condition, in the order of the results. Failed episodes are
    counted (`n_failed`) and left out of the statistics; a metric that is undefined for an episode (η with
    D = 0) is left out of that metric's statistics only, so each metric has its own n. The mode shares of
    the batch (`mode_columns`) follow the metrics, 0.0 for an episode that never used the mode. The η
    statistics leave out episodes with `short_path` (counted in `n_short_path`); `n_distinct_trajectories`
    counts the different `trajectory_hash`es."""
    results = list(results)
    modes = mode_columns(r.row for r in results)
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for r in results:
        groups.setdefault(tuple(r.row[c] for c in GROUP_COLUMNS), []).append(r.row)
    out = []
    for key, rows in groups.items():
        ok = [r for r in rows if r["error"] is None]
        long_enough = [r for r in ok if not r.get("short_path")]
        out.append(
            {
                **dict(zip(GROUP_COLUMNS, key, strict=True)),
                "n_targets": rows[0]["n_targets"],
                "n": len(ok),
                "n_failed": len(rows) - len(ok),
                "n_all_classified": sum(bool(r["all_classified"]) for r in ok),
                "n_short_path": len(ok) - len(long_enough),
                "n_distinct_trajectories": len({r.get("trajectory_hash") for r in ok}),
                "metrics": {
                    **{
                        m: student_ci95(
                            [
                                float(r[m])
                                for r in (long_enough if m in ETA_METRICS else ok)
                                if r[m] is not None
                            ]
                        )
                        for m in SUMMARY_METRICS
                    },
                    **{m: student_ci95([float(r.get(m, 0.0)) for r in ok]) for m in modes},
                },
            }
        )
    return out


STAT_KEYS = ("n", "mean", "sd", "ci95_low", "ci95_high")
SUMMARY_COLUMNS = (
    *GROUP_COLUMNS,
    "n_targets",
    "n",
    "n_failed",
    "n_all_classified",
    "n_short_path",
    "n_distinct_trajectories",
    *(f"{m}_{s}" for m in SUMMARY_METRICS for s in STAT_KEYS),
)


def _flat(group: Mapping[str, Any]) -> dict[str, Any]:
    row = {k: v for k, v in group.items() if k != "metrics"}
    for m, stats in group["metrics"].items():
        for s in STAT_KEYS:
            row[f"{m}_{s}"] = stats[s]
    return row


def _csv_value(value: Any) -> str:
    # Floats as repr (shortest text that reads back as the same float); None as an empty field.
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def _write_csv(path: Path, columns: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> None:
    import csv

    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_csv_value(row.get(c)) for c in columns])


def summary_columns(modes: Sequence[str]) -> tuple[str, ...]:
    """The columns of summary.csv for a batch whose `mode_columns` are `modes`."""
    return (*SUMMARY_COLUMNS, *(f"{m}_{s}" for m in modes for s in STAT_KEYS))


def write_runs_csv(path: Path, results: Iterable[EpisodeResult]) -> None:
    rows = [r.row for r in results]
    modes = mode_columns(rows)
    filled = ({**dict.fromkeys(modes, 0.0 if r["error"] is None else None), **r} for r in rows)
    _write_csv(path, run_columns(modes), filled)


def write_summary_csv(path: Path, groups: Sequence[Mapping[str, Any]]) -> None:
    modes = [m for m in (groups[0]["metrics"] if groups else ()) if m.startswith(MODE_SHARE)]
    _write_csv(path, summary_columns(modes), (_flat(g) for g in groups))


def write_summary_json(path: Path, groups: Sequence[Mapping[str, Any]], plan: BatchPlan) -> None:
    doc = {
        "ci": "95 % Student t: mean ± t(0.975, n − 1) · sd / √n, sd with ddof 1",
        "eta_min_D_m": ETA_MIN_D_M,
        "eta_note": "η statistics leave out episodes with D below eta_min_D_m (n_short_path counts them)",
        "seeds": list(plan.seeds),
        "groups": list(groups),
    }
    path.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")


def write_errors(path: Path, results: Iterable[EpisodeResult]) -> int:
    """The tracebacks of failed episodes, one block each; returns how many failed (no file if none)."""
    failed = [r for r in results if r.row["error"] is not None]
    if failed:
        with open(path, "w", encoding="utf-8") as f:
            for r in failed:
                row = r.row
                f.write(
                    f"== {row['scenario']} {row['strategy']} {row['condition']} seed {row['seed']}\n"
                    f"{r.traceback or row['error']}\n"
                )
    return len(failed)


JOURNAL = "episodes.jsonl"


def plan_record(plan: BatchPlan, max_steps: int | None, start: str = "scenario") -> dict[str, Any]:
    """What makes the rows of a batch what they are, as plain values: a resumed batch must match it."""
    from strategies.params import params_to_dict

    return {
        "scenarios": [sc.id for sc in plan.scenarios],
        "scenario_hashes": [sc.content_hash for sc in plan.scenarios],
        "strategies": list(plan.strategies),
        "conditions": list(plan.conditions),
        "seeds": list(plan.seeds),
        "max_steps": max_steps,
        "start": start,
        "params": {
            name: {"file": file, "values": params_to_dict(inst)} for name, (file, inst) in plan.params.items()
        },
        "figures": plan.figures,
    }


def journal_line(result: EpisodeResult) -> str:
    """One finished episode as a line of the journal."""
    traj = result.trajectory
    doc = {
        "type": "episode",
        "index": result.index,
        "row": dict(result.row),
        "trajectory": None
        if traj is None
        else {
            "poses": traj.poses.tolist(),
            "target_ids": list(traj.target_ids),
            "outcomes": list(traj.outcomes),
        },
        "traceback": result.traceback,
    }
    return json.dumps(doc, separators=(",", ":")) + "\n"


def read_journal(path: Path) -> tuple[dict[str, Any], list[EpisodeResult]]:
    """The plan line and the finished episodes of a journal (the last of each index). A line cut short
    by a kill is skipped: its episode counts as not run."""
    plan: dict[str, Any] | None = None
    results: dict[int, EpisodeResult] = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                doc = json.loads(line)
            except json.JSONDecodeError:
                continue
            if not isinstance(doc, dict):
                continue
            if doc.get("type") == "plan" and plan is None:
                plan = doc
            elif doc.get("type") == "episode":
                t = doc["trajectory"]
                traj = (
                    None
                    if t is None
                    else Trajectory(
                        np.array(t["poses"], dtype=float).reshape(-1, 3),
                        tuple(t["target_ids"]),
                        tuple(t["outcomes"]),
                    )
                )
                results[doc["index"]] = EpisodeResult(doc["index"], doc["row"], traj, doc["traceback"])
    if plan is None:
        raise ValueError(f"{path}: not a bench journal (no plan line)")
    return plan, [results[i] for i in sorted(results)]


def _pm(stats: Mapping[str, Any], fmt: str) -> str:
    if stats["mean"] is None:
        return "-"
    if stats["ci95_low"] is None:
        return format(stats["mean"], fmt)
    return f"{stats['mean']:{fmt}} ± {(stats['ci95_high'] - stats['ci95_low']) / 2:{fmt}}"


def summary_table(groups: Sequence[Mapping[str, Any]]) -> str:
    """A compact text table: mean ± 95 % CI half-width of D, N_v, η_v per group, then a legend."""
    head = (
        "scenario", "strategy", "condition", "n (distinct)", "all", "D [m]", "N_v", "η_v [1/m]",
        "contact [s]", "failed",
    )  # fmt: skip
    lines = [head]
    notes = set()
    for g in groups:
        m = g["metrics"]
        distinct = g.get("n_distinct_trajectories", g["n"])
        eta = _pm(m["eta_v"], ".3f")
        if g.get("n_short_path"):
            eta += f" (n {m['eta_v']['n']}; {g['n_short_path']} with D < {ETA_MIN_D_M:g} m left out)"
            notes.add("short")
        if g["n"] > 1 and distinct == 1:
            notes.add("one")
        lines.append(
            (
                g["scenario"],
                g["strategy"],
                g["condition"],
                f"{g['n']} ({distinct})",
                f"{g['n_all_classified']}/{g['n']}",
                _pm(m["D_m"], ".1f"),
                _pm(m["N_v"], ".1f") + f" /{g['n_targets']}",
                eta,
                _pm(m["contact_s"], ".1f") if "contact_s" in m else "-",
                str(g["n_failed"]),
            )
        )
    widths = [max(len(row[i]) for row in lines) for i in range(len(head))]
    table = "\n".join("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)) for row in lines)
    legend = [
        "mean ± half-width of the 95 % CI of the mean (Student t, n − 1 degrees of freedom); n episodes per "
        "row, (distinct) of them with different trajectories; contact: time touching a wall"
    ]
    if "one" in notes:
        legend.append(
            "a row with (1) ran one trajectory n times (a deterministic strategy from a fixed start): its "
            "± 0 is no certainty; --start random gives a spread"
        )
    if "short" in notes:
        legend.append(
            f"η figures of episodes with D < {ETA_MIN_D_M:g} m are left out of η (runs.csv: short_path)"
        )
    return table + "\n" + "\n".join(legend)
