"""Per-mode time shares in a batch: `mode_share_<mode>` columns of runs.csv (the union of the modes seen,
sorted) and their statistics in summary.csv and summary.json, the same whatever the executor."""

import csv
import json
from collections import Counter

import pytest

from app import batch
from app.cli import main
from sim.episode import Episode
from sim.log import MemoryLog
from sim.runner import run_episode
from strategies.registry import make_strategy

MAX_STEPS = 150
STRATEGIES = ("script", "adaptive-switch")


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    out = tmp_path_factory.mktemp("modes")
    argv = ["bench", "--scenarios", "lab-1", "--strategies", ",".join(STRATEGIES), "--conditions", "fog"]
    argv += ["--seeds", "2", "--max-steps", str(MAX_STEPS), "--no-figures", "--jobs", "1", "--out", str(out)]
    assert main(argv) == 0
    return out


def logged_shares(strategy, seed):
    from sim.scenario import load_scenario

    memory = MemoryLog()
    episode = Episode(load_scenario("lab-1"), "fog", seed)
    run_episode(episode, make_strategy(strategy), log=memory, max_steps=MAX_STEPS)
    steps = memory.rows[1:-1]
    return {m: n / len(steps) for m, n in Counter(r["mode"] for r in steps).items()}


def test_runs_csv_has_one_column_per_mode_seen_sorted_with_the_fraction_of_steps(out):
    runs = read_csv(out / "runs.csv")
    modes = sorted({m for s in STRATEGIES for seed in (0, 1) for m in logged_shares(s, seed)})
    assert "wall-follow" in modes and "script" in modes
    columns = [f"mode_share_{m}" for m in modes]
    assert tuple(runs[0]) == batch.run_columns(columns)
    for row in runs:
        shares = logged_shares(row["strategy"], int(row["seed"]))
        for m in modes:
            assert float(row[f"mode_share_{m}"]) == shares.get(m, 0.0), (row["strategy"], m)
        assert sum(float(row[c]) for c in columns) == pytest.approx(1.0)


def test_the_summary_gives_each_mode_share_its_statistics(out):
    runs = read_csv(out / "runs.csv")
    summary = read_csv(out / "summary.csv")
    groups = json.loads((out / "summary.json").read_text())["groups"]
    modes = [c for c in runs[0] if c.startswith("mode_share_")]
    assert tuple(summary[0]) == batch.summary_columns(modes)
    for srow, group in zip(summary, groups, strict=True):
        rows = [r for r in runs if r["strategy"] == srow["strategy"]]
        for m in modes:
            mean = sum(float(r[m]) for r in rows) / len(rows)
            assert float(srow[f"{m}_mean"]) == pytest.approx(mean, rel=1e-12, abs=1e-15)
            assert srow[f"{m}_n"] == "2"
            assert group["metrics"][m]["mean"] == float(srow[f"{m}_mean"])


def test_mode_shares_are_the_same_whatever_the_executor_or_chunking():
    plan = batch.plan_batch(["lab-1"], list(STRATEGIES), ["fog"], [0, 1, 2], figures=False)
    jobs = batch.expand_jobs(plan)
    settings = batch.RunSettings(max_steps=60)

    def shares(results):
        return [{k: v for k, v in r.row.items() if k.startswith("mode_share_")} for r in results]

    reference = batch.execute(batch.chunk_jobs(jobs, 1), settings, jobs=1)
    assert all(shares(reference))
    assert shares(batch.execute(batch.chunk_jobs(jobs, 4), settings, jobs=2)) == shares(reference)


def test_a_failed_episode_has_no_mode_shares(tmp_path):
    ok = batch.EpisodeResult(0, {**dict.fromkeys(batch.RUN_COLUMNS), "mode_share_script": 1.0})
    failed = batch.EpisodeResult(1, {**dict.fromkeys(batch.RUN_COLUMNS), "error": "RuntimeError: boom"})
    batch.write_runs_csv(tmp_path / "runs.csv", [ok, failed])
    rows = read_csv(tmp_path / "runs.csv")
    assert [r["mode_share_script"] for r in rows] == ["1.0", ""]
