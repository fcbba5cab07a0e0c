"""`treasurehunt bench` and `app.batch`: files, statistics, executors, failures, presets, bad input.

Small batches only (lab-1 and lab-3, strategy script, episodes cut with --max-steps): the machine has two
shared cores.
"""

import csv
import json
import math
import struct
import subprocess
import sys
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest

from app import batch, presets
from app.cli import main

SCENARIOS = ("lab-1", "lab-3")
CONDITIONS = ("fog", "none")
SEEDS = (0, 1, 2)
MAX_STEPS = 200


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, check=False
    )


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def png_size(path):
    """Width and height from the PNG signature and IHDR chunk (fails on anything but a PNG)."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def without_wall_time(results):
    return [{k: v for k, v in r.row.items() if k != "wall_time_s"} for r in results]


@pytest.fixture(scope="module")
def bench_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    proc = cli(
        "bench",
        "--scenarios",
        ",".join(SCENARIOS),
        "--strategies",
        "script",
        "--conditions",
        ",".join(CONDITIONS),
        "--seeds",
        str(len(SEEDS)),
        "--jobs",
        "2",
        "--max-steps",
        str(MAX_STEPS),
        "--out",
        str(out),
    )
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_bench_writes_every_file_with_the_right_rows(bench_out):
    out, proc = bench_out
    runs = read_csv(out / "runs.csv")
    assert tuple(runs[0]) == batch.run_columns(["mode_share_script"])
    # One row per episode, in the order scenario, strategy, condition, seed.
    assert [(r["scenario"], r["condition"], int(r["seed"])) for r in runs] == [
        (s, c, seed) for s in SCENARIOS for c in CONDITIONS for seed in SEEDS
    ]
    assert all(r["strategy"] == "script" and r["error"] == "" for r in runs)
    assert all(int(r["steps"]) == MAX_STEPS and r["end_reason"] == "stopped" for r in runs)
    assert {r["n_targets"] for r in runs if r["scenario"] == "lab-1"} == {"6"}
    assert all(float(r["D_m"]) > 0 and float(r["wall_time_s"]) > 0 for r in runs)

    summary = read_csv(out / "summary.csv")
    assert tuple(summary[0]) == batch.summary_columns(["mode_share_script"])
    assert [(r["scenario"], r["condition"]) for r in summary] == [
        (s, c) for s in SCENARIOS for c in CONDITIONS
    ]
    assert all(r["n"] == "3" and r["n_failed"] == "0" for r in summary)
    doc = json.loads((out / "summary.json").read_text())
    assert doc["seeds"] == list(SEEDS) and len(doc["groups"]) == 4

    record = json.loads((out / "bench.json").read_text())
    assert record["command"][:2] == ["treasurehunt", "bench"]
    assert record["episodes"] == 12 and record["failed"] == 0
    assert record["executor"] == "process-pool" and record["jobs"] == 2
    assert record["elapsed_s"] >= record["run_s"] > 0
    assert record["episodes_per_s"] == pytest.approx(12 / record["run_s"])
    assert not (out / "errors.log").exists()
    # The printed table and the timing line.
    assert "scenario" in proc.stdout and "episodes/s" in proc.stdout
    assert "chunks" in proc.stderr  # the progress bar


def test_bench_draws_real_pngs(bench_out):
    out, _ = bench_out
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == sorted(
        f"{kind}_{s}_{c}.png" for kind in ("bars", "trajectories") for s in SCENARIOS for c in CONDITIONS
    )
    for name in names:
        width, height = png_size(out / name)
        assert width >= 300 and height >= 300
        assert (out / name).stat().st_size > 10_000  # drawn, not blank
    assert json.loads((out / "bench.json").read_text())["figures"] != []


def test_summary_equals_statistics_recomputed_from_runs_csv(bench_out):
    from scipy.stats import t as student_t

    out, _ = bench_out
    runs = read_csv(out / "runs.csv")
    summary = {(r["scenario"], r["strategy"], r["condition"]): r for r in read_csv(out / "summary.csv")}
    groups = {
        (g["scenario"], g["strategy"], g["condition"]): g
        for g in json.loads((out / "summary.json").read_text())["groups"]
    }
    for key, srow in summary.items():
        rows = [r for r in runs if (r["scenario"], r["strategy"], r["condition"]) == key]
        assert int(srow["n_all_classified"]) == sum(r["all_classified"] == "true" for r in rows)
        for metric in ("D_m", "N_v", "B_bits", "eta_P", "collisions", "time_s"):
            x = np.array([float(r[metric]) for r in rows if r[metric] != ""])
            mean, sd = x.mean(), x.std(ddof=1)
            half = student_t.ppf(0.975, len(x) - 1) * sd / math.sqrt(len(x))
            assert int(srow[f"{metric}_n"]) == len(x)
            assert float(srow[f"{metric}_mean"]) == pytest.approx(mean, rel=1e-12, abs=1e-12)
            assert float(srow[f"{metric}_sd"]) == pytest.approx(sd, rel=1e-12, abs=1e-12)
            assert float(srow[f"{metric}_ci95_low"]) == pytest.approx(mean - half, rel=1e-12, abs=1e-12)
            assert float(srow[f"{metric}_ci95_high"]) == pytest.approx(mean + half, rel=1e-12, abs=1e-12)
            assert groups[key]["metrics"][metric]["mean"] == float(srow[f"{metric}_mean"])
        # η_J = B/J is undefined when nothing was observed: no value, so no statistics.
        assert all(r["eta_J"] == "" for r in rows) and srow["eta_J_n"] == "0" and srow["eta_J_mean"] == ""


def test_summary_counts_distinct_trajectories_and_the_console_says_what_the_interval_is(bench_out):
    out, proc = bench_out
    runs = read_csv(out / "runs.csv")
    for srow in read_csv(out / "summary.csv"):
        key = (srow["scenario"], srow["strategy"], srow["condition"])
        hashes = {r["trajectory_hash"] for r in runs if (r["scenario"], r["strategy"], r["condition"]) == key}
        assert int(srow["n_distinct_trajectories"]) == len(hashes) >= 1
    assert "95 % CI of the mean" in proc.stdout and "n episodes per row" in proc.stdout


def _row(index, **metrics):
    row = dict.fromkeys(batch.RUN_COLUMNS)
    row.update(scenario="s", strategy="p", condition="fog", seed=index, n_targets=3, error=None)
    row.update(all_classified=False, wall_time_s=1.0, trajectory_hash=f"h{index}", **metrics)
    for m in batch.SUMMARY_METRICS:
        if row.get(m) is None:
            row[m] = 0.0
    return batch.EpisodeResult(index, row)


def test_eta_of_an_episode_below_the_minimum_path_is_flagged_and_left_out_of_the_eta_statistics():
    # a planner that found one target in 1.4 m (η_v 0.71) and stopped, beside two episodes that searched 40 m
    results = [
        _row(0, D_m=1.4, N_v=1, eta_v=1 / 1.4, short_path=True),
        _row(1, D_m=40.0, N_v=6, eta_v=0.15, short_path=False),
        _row(2, D_m=40.0, N_v=5, eta_v=0.125, short_path=False),
    ]
    (group,) = batch.summarise(results)
    assert group["n_short_path"] == 1
    assert group["metrics"]["eta_v"]["n"] == 2 and group["metrics"]["eta_v"]["mean"] == pytest.approx(0.1375)
    assert group["metrics"]["D_m"]["n"] == 3  # only η leaves the short episode out
    table = batch.summary_table([group])
    assert "1 with D < 2 m left out" in table and "short_path" in table
    (only_short,) = batch.summarise(results[:1])
    assert only_short["metrics"]["eta_v"]["mean"] is None  # never a figure to rank first
    assert batch.ETA_MIN_D_M == 2.0


def test_run_job_flags_a_short_path_and_fingerprints_the_trajectory():
    from sim.scenario import load_scenario

    scenario = load_scenario("lab-1")
    job = batch.Job(0, scenario, "script", "fog", 0)
    short = batch.run_job(job, batch.RunSettings(max_steps=3)).row
    longer = batch.run_job(job, batch.RunSettings(max_steps=200)).row
    assert short["D_m"] < batch.ETA_MIN_D_M and short["short_path"] is True
    assert longer["D_m"] >= batch.ETA_MIN_D_M and longer["short_path"] is False
    assert short["trajectory_hash"] != longer["trajectory_hash"]
    assert (
        batch.run_job(job, batch.RunSettings(max_steps=200)).row["trajectory_hash"]
        == longer["trajectory_hash"]
    )
    assert "contact_s" in longer and longer["contact_s"] >= 0.0


def test_student_ci95_on_known_numbers():
    stats = batch.student_ci95([1.0, 2.0, 3.0, 4.0, 5.0])
    # mean 3, sd √2.5, t(0.975, 4) = 2.776445105 (tables: 2.776).
    half = 2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5)
    assert stats["n"] == 5 and stats["mean"] == 3.0 and stats["sd"] == pytest.approx(math.sqrt(2.5))
    assert stats["ci95_low"] == pytest.approx(3.0 - half) and stats["ci95_high"] == pytest.approx(3.0 + half)
    assert half == pytest.approx(1.963243, abs=1e-6)
    # n = 2: t(0.975, 1) = 12.706.
    two = batch.student_ci95([0.0, 2.0])
    assert two["ci95_high"] - 1.0 == pytest.approx(12.706204736 * math.sqrt(2) / math.sqrt(2))
    assert batch.student_ci95([4.0]) == {"n": 1, "mean": 4.0, "sd": None, "ci95_low": None, "ci95_high": None}
    assert batch.student_ci95([])["mean"] is None
    assert batch.student_ci95([7.0, 7.0, 7.0])["ci95_low"] == 7.0


def small_plan(**kw):
    return batch.plan_batch(list(SCENARIOS), ["script"], list(CONDITIONS), list(SEEDS), **kw)


def test_results_are_identical_whatever_the_executor_workers_or_chunk_size():
    plan = small_plan()
    jobs = batch.expand_jobs(plan)
    settings = batch.RunSettings(max_steps=MAX_STEPS)
    reference = batch.execute(batch.chunk_jobs(jobs, 1), settings, jobs=1)
    assert [r.index for r in reference] == list(range(len(jobs)))
    runs = {
        "serial, chunks of 5": batch.execute(batch.chunk_jobs(jobs, 5), settings, jobs=1),
        "pool of 2, chunks of 1": batch.execute(batch.chunk_jobs(jobs, 1), settings, jobs=2),
        "pool of 2, chunks of 4": batch.execute(batch.chunk_jobs(jobs, 4), settings, jobs=2),
        "dask LocalCluster(2), chunks of 3": batch.execute(
            batch.chunk_jobs(jobs, 3), settings, jobs=2, dask="local"
        ),
    }
    for name, results in runs.items():
        assert without_wall_time(results) == without_wall_time(reference), name
        for a, b in zip(results, reference, strict=True):
            assert (a.trajectory is None) == (b.trajectory is None), name
            if a.trajectory is not None:
                assert np.array_equal(a.trajectory.poses, b.trajectory.poses), name
                assert a.trajectory.outcomes == b.trajectory.outcomes, name
    # The first seed of each combination keeps its trajectory, downsampled, start pose first.
    kept = [r for r in reference if r.trajectory is not None]
    assert [r.row["seed"] for r in kept] == [0] * 4
    assert np.allclose(kept[0].trajectory.poses[0], plan.scenarios[0].start_pose)


def test_chunks_cover_every_job_once_in_order():
    jobs = batch.expand_jobs(small_plan(figures=False))
    for size in (1, 5, 12, 50):
        chunks = batch.chunk_jobs(jobs, size)
        assert [j.index for c in chunks for j in c] == list(range(12))
        assert max(len(c) for c in chunks) <= size
    assert not any(j.trajectory for j in jobs)
    assert batch.default_chunk_size(720, 2) == 23 and batch.default_chunk_size(5, 2) == 1
    assert batch.default_chunk_size(100_000, 2) == 50
    with pytest.raises(ValueError, match="chunk size must be >= 1, got 0"):
        batch.chunk_jobs(jobs, 0)


def test_trajectory_keeps_outcomes_and_the_last_pose():
    header = {
        "start_pose": [0.0, 0.0, 0.0],
        "targets": [{"id": "a"}, {"id": "b"}, {"id": "c"}],
    }
    steps = []
    for k in range(10):
        test = outcome = None
        if k == 3:
            test, outcome = {"kind": "classify", "target": "a"}, {"accepted": True, "correct": True}
        if k == 5:
            test, outcome = {"kind": "classify", "target": "b"}, {"accepted": True, "correct": False}
        if k == 6:  # refused: c stays unclassified
            test, outcome = {"kind": "classify", "target": "c"}, {"accepted": False, "correct": None}
        steps.append({"pose": [k + 1.0, 0.0, 0.0], "test": test, "outcome": outcome})
    traj = batch._trajectory([header, *steps, {"type": "end"}], points=4)
    assert traj.target_ids == ("a", "b", "c")
    assert traj.outcomes == ("correct", "wrong", "unclassified")
    assert traj.poses[0, 0] == 0.0 and traj.poses[-1, 0] == 10.0 and len(traj.poses) <= 5


def broken_scenario(tmp_path):
    """lab-1 with a target fixed to a feature value of probability zero: it loads, but every episode
    fails when the world is drawn (at reset), on any executor."""
    from sim.scenario import load_scenario, scenario_json

    data = scenario_json(load_scenario("lab-1"))
    data["id"], data["aliases"] = "lab-1-impossible", []
    data["model"]["cpts"]["shape"]["table"] = [[1.0, 0.3], [0.0, 0.7]]
    data["targets"][0]["class"], data["targets"][0]["features"] = "treasure", {"shape": "cube"}
    path = tmp_path / "impossible.json"
    path.write_text(json.dumps(data))
    return path


def test_failing_episodes_give_error_rows_and_exit_1_with_everything_written(tmp_path):
    out = tmp_path / "out"
    proc = cli(
        "bench",
        "--scenarios",
        f"lab-1,{broken_scenario(tmp_path)}",
        "--strategies",
        "script",
        "--conditions",
        "fog",
        "--seeds",
        "2",
        "--jobs",
        "2",
        "--max-steps",
        "50",
        "--out",
        str(out),
    )
    assert proc.returncode == 1, proc.stderr
    assert "2 of 4 episodes failed" in proc.stderr
    runs = read_csv(out / "runs.csv")
    assert [(r["scenario"], r["error"] == "") for r in runs] == [
        ("lab-1", True),
        ("lab-1", True),
        ("lab-1-impossible", False),
        ("lab-1-impossible", False),
    ]
    bad = runs[2]
    assert "probability zero" in bad["error"] and bad["D_m"] == "" and bad["n_targets"] == "6"
    summary = read_csv(out / "summary.csv")
    assert [(r["n"], r["n_failed"]) for r in summary] == [("2", "0"), ("0", "2")]
    assert "Traceback" in (out / "errors.log").read_text()
    assert json.loads((out / "bench.json").read_text())["failed"] == 2
    for name in ("trajectories_lab-1-impossible_fog.png", "bars_lab-1-impossible_fog.png"):
        png_size(out / name)


def test_an_episode_that_raises_mid_batch_does_not_stop_the_others(tmp_path, monkeypatch, capsys):
    from strategies.base import ScriptedMotion

    original_reset, original_act = ScriptedMotion.reset, ScriptedMotion.act

    def reset(self, *, task, seed):
        original_reset(self, task=task, seed=seed)
        self.test_seed = seed

    def act(self, obs):
        if self.test_seed == 1 and obs.k == 20:
            raise RuntimeError("boom at step 20")
        return original_act(self, obs)

    # In this process (--jobs 1), so the patch applies.
    monkeypatch.setattr(ScriptedMotion, "reset", reset)
    monkeypatch.setattr(ScriptedMotion, "act", act)
    code = main(
        [
            "bench",
            "--scenarios",
            "lab-1",
            "--strategies",
            "script",
            "--conditions",
            "fog",
            "--seeds",
            "3",
            "--jobs",
            "1",
            "--max-steps",
            "40",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 1
    runs = read_csv(tmp_path / "runs.csv")
    assert [r["error"] for r in runs] == ["", "RuntimeError: boom at step 20", ""]
    assert runs[0]["steps"] == runs[2]["steps"] == "40"
    assert "1 of 3 episodes failed" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenarios", "lab-9"], "unknown scenario 'lab-9'"),
        (["--strategies", "script,teleport"], "unknown strategy ['teleport']"),
        (["--conditions", "fog,smoke"], "unknown condition term 'smoke'"),
        (["--seeds", "0"], "--seeds must be from 1 to 100000, got 0"),
        (["--jobs", "0"], "--jobs must be >= 1, got 0"),
        (["--chunk-size", "0"], "--chunk-size must be >= 1, got 0"),
        (["--max-steps", "0"], "--max-steps must be >= 1, got 0"),
        (["--scenarios", "lab-1,lab-1"], "scenario 'lab-1' is given twice"),
        (["--strategies", "replay"], "strategy 'replay' plays back one logged episode"),
        (["--params", "script"], "--params expects NAME=FILE, got 'script'"),
        (["--params", "script=/nonexistent/p.json"], "/nonexistent/p.json: no such parameter file"),
        (["--preset", "fog-moon"], "unknown preset 'fog-moon'"),
    ],
)
def test_bad_input_is_refused_naming_the_value(tmp_path, capsys, args, message):
    base = {"--scenarios": "lab-1", "--strategies": "script", "--conditions": "fog", "--seeds": "1"}
    given = dict(zip(args[::2], args[1::2], strict=True))
    argv = ["bench", "--out", str(tmp_path / "out"), "--max-steps", "5"]
    if "--preset" in given:
        argv += ["--preset", given["--preset"]]
    else:
        for key, value in {**base, **given}.items():
            argv += [key, value]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not (tmp_path / "out" / "runs.csv").exists()


def test_params_file_for_the_wrong_strategy_is_refused_before_running(tmp_path, capsys):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"strategy": "adaptive-switch", "params": {}}))
    argv = ["bench", "--scenarios", "lab-1", "--strategies", "script", "--conditions", "fog", "--seeds", "1"]
    assert main([*argv, "--params", f"script={path}", "--out", str(tmp_path / "o")]) == 2
    assert "these parameters are for 'adaptive-switch', not 'script'" in capsys.readouterr().err


def test_params_file_drives_the_strategy_and_is_recorded(tmp_path):
    from strategies.base import ScriptParams
    from strategies.params import save_params

    path = tmp_path / "slow.json"
    save_params("script", ScriptParams(speed_frac=0.2), path)
    fast = batch.execute([batch.expand_jobs(small_plan(figures=False))[:1]], batch.RunSettings(max_steps=50))
    plan = small_plan(figures=False, params_files={"script": str(path)})
    slow = batch.execute([batch.expand_jobs(plan)[:1]], batch.RunSettings(max_steps=50))
    assert slow[0].row["params_file"] == str(path) and fast[0].row["params_file"] is None
    assert slow[0].row["D_m"] < fast[0].row["D_m"]


@pytest.mark.parametrize("name", sorted(presets.PRESETS))
def test_real_presets_fail_cleanly_until_their_strategies_are_registered(name, tmp_path, capsys):
    from strategies.registry import strategy_names

    preset = presets.get_preset(name)
    missing = [s for s in preset.strategies if s not in strategy_names()]
    argv = ["bench", "--preset", name, "--seeds", "1", "--max-steps", "5", "--jobs", "1", "--no-figures"]
    code = main([*argv, "--out", str(tmp_path)])
    if missing:
        assert code == 2
        err = capsys.readouterr().err
        assert f"preset {name!r} needs strategies that are not registered yet: {missing}" in err
    else:  # all registered: the preset runs (one seed, five steps an episode)
        assert code == 0
        runs = read_csv(tmp_path / "runs.csv")
        assert len(runs) == len(preset.scenarios) * len(preset.strategies) * len(preset.conditions)


def test_the_presets_are_the_papers_experiments():
    webots = presets.get_preset("fog-webots")
    assert len(webots.scenarios) == 6 and len(webots.strategies) == 6 and webots.conditions == ("fog",)
    assert webots.seeds == 20
    assert presets.get_preset("fog-matlab").scenarios == ("matlab-1", "matlab-2", "matlab-3", "matlab-4")
    assert presets.get_preset("lab").strategies == ("adaptive-switch", "forward-explore")
    from sim.scenario import load_scenario

    for p in presets.PRESETS.values():
        for s in p.scenarios:
            assert load_scenario(s).id == s  # every scenario a preset names is shipped
    with pytest.raises(TypeError):
        presets.PRESETS["mine"] = webots  # type: ignore[index]
    presets.check_registered(webots, [*webots.strategies, "script"])  # all there: no error


def test_a_preset_fills_the_batch_and_options_override_it(tmp_path, monkeypatch):
    tiny = presets.Preset("tiny", "test only", ("lab-3", "lab-1"), ("script",), ("fog",), seeds=2)
    monkeypatch.setattr(presets, "PRESETS", MappingProxyType({"tiny": tiny}))
    out = tmp_path / "a"
    assert main(["bench", "--preset", "tiny", "--jobs", "1", "--max-steps", "5", "--out", str(out)]) == 0
    runs = read_csv(out / "runs.csv")
    assert [(r["scenario"], r["seed"]) for r in runs] == [
        ("lab-3", "0"),
        ("lab-3", "1"),
        ("lab-1", "0"),
        ("lab-1", "1"),
    ]
    record = json.loads((out / "bench.json").read_text())
    assert record["preset"] == "tiny" and record["seeds"] == [0, 1]
    out = tmp_path / "b"
    argv = ["bench", "--preset", "tiny", "--seeds", "1", "--seed-start", "7", "--conditions", "none,fog"]
    assert main([*argv, "--jobs", "1", "--max-steps", "5", "--no-figures", "--out", str(out)]) == 0
    runs = read_csv(out / "runs.csv")
    assert [(r["scenario"], r["condition"], r["seed"]) for r in runs] == [
        ("lab-3", "none", "7"),
        ("lab-3", "fog", "7"),
        ("lab-1", "none", "7"),
        ("lab-1", "fog", "7"),
    ]
    assert not list(out.glob("*.png"))
