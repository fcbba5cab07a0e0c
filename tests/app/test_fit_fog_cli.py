"""`treasurehunt fit fog` and `treasurehunt fit recover fog`, run in-process on short logs: the files
written, the loop back into `bench --params`, and bad input answered in one line with exit 2."""

from __future__ import annotations

import csv
import json

import pytest

from app.cli import main
from sim.episode import Episode
from sim.log import JsonlWriter
from sim.passive_log import passive_header, write_passive_log
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.adaptive import AdaptiveSwitch, AdaptiveSwitchParams
from strategies.exploration import ForwardExploreParams
from strategies.params import load_params
from strategies.stimuli import DEFAULT_CUES

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _log(path, strategy, seeds, condition="fog+time=100", scenario="matlab-1"):
    sc = load_scenario(scenario)
    with JsonlWriter(path) as writer:  # several episodes in one file, as `export` writes them
        for seed in seeds:
            run_episode(Episode(sc, condition, seed), strategy, log=writer)
    return path


@pytest.fixture(scope="module")
def adaptive_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("logs") / "as.jsonl"
    return _log(path, AdaptiveSwitch(AdaptiveSwitchParams(K=40, gamma=0.5)), [3, 4])


def test_fit_fog_writes_params_report_and_figures_that_bench_runs(adaptive_log, tmp_path, capsys):
    out, figures = tmp_path / "params.json", tmp_path / "fig"
    code = main(
        ["fit", "fog", str(adaptive_log), "--out", str(out), "--figures", str(figures), "--k-grid", "20,80"]
    )
    captured = capsys.readouterr()
    stdout = captured.out
    params = load_params("adaptive-switch", AdaptiveSwitchParams, out)
    assert code == 0 and f"AdaptiveSwitch: K={params.K} " in stdout
    # on these logs the first restart of each run does not show and the old search took K = 20;
    # K = 40 is on no grid, and the votes of later timeouts (divisors) and the refinement find it
    assert params.K == 40
    forward = load_params("forward-explore", ForwardExploreParams, tmp_path / "params.forward-explore.json")
    assert 0 < forward.turn_probability < 0.5
    report = json.loads((tmp_path / "params.report.json").read_text())
    assert report["schema"] == "treasurehunt.fit.fog/1" and report["n_episodes"] == 2
    assert report["adaptive_switch"]["K"] == params.K and not report["adaptive_switch"]["b1_identifiable"]
    assert report["settings"]["lapse"] == "fitted" and 0 < report["adaptive_switch"]["lapse"] < 0.5
    # every flag is in the report and a warning on stderr
    flags = report["adaptive_switch"]["flags"] + report["forward_explore"]["flags"]
    warnings = [line for line in captured.err.splitlines() if line.startswith("treasurehunt: warning: ")]
    assert sorted(w.removeprefix("treasurehunt: warning: ") for w in warnings) == sorted(
        f["message"] for f in flags
    )
    assert {r["K"] for r in report["adaptive_switch"]["k_profile"]} >= {20, 80, params.K}
    with open(figures / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and all(r["better"] == "adaptive-switch" for r in rows)
    for name in ("loglik_comparison.png", "k_profile.png"):
        assert (figures / name).read_bytes()[:8] == PNG_MAGIC
    bench = tmp_path / "bench"
    code = main(
        [
            "bench", "--scenarios", "matlab-1", "--strategies", "adaptive-switch", "--conditions",
            "fog+time=20", "--seeds", "1", "--jobs", "1", "--params", f"adaptive-switch={out}",
            "--no-figures", "--out", str(bench),
        ]
    )  # fmt: skip
    assert code == 0
    with open(bench / "runs.csv", newline="") as f:
        (run,) = list(csv.DictReader(f))
    assert run["strategy"] == "adaptive-switch"


def test_fit_fog_on_worker_processes_or_dask_writes_the_same_fit(adaptive_log, tmp_path, capsys):
    outputs = {}
    for name, extra in (("1", ["--jobs", "1"]), ("2", ["--jobs", "2"]), ("dask", ["--dask", "local"])):
        out = tmp_path / f"jobs{name}.json"
        assert main(["fit", "fog", str(adaptive_log), "--out", str(out), "--k-grid", "20,80", *extra]) == 0
        report = json.loads(out.with_name(out.stem + ".report.json").read_text())
        report.pop("fit_s")  # its wall time
        outputs[name] = (out.read_text(), report)
    assert outputs["1"] == outputs["2"] == outputs["dask"]
    capsys.readouterr()
    nowhere = "tcp://127.0.0.1:9"
    err = _error(capsys, ["fit", "fog", adaptive_log, "--out", tmp_path / "x.json", "--dask", nowhere])
    assert f"cannot reach the Dask scheduler at {nowhere!r}" in err and not (tmp_path / "x.json").exists()
    with pytest.raises(SystemExit):
        main(["fit", "fog", str(adaptive_log), "--out", str(tmp_path / "x.json"), "--jobs", "0"])
    assert "argument --jobs: must be >= 1" in capsys.readouterr().err


def _error(capsys, argv) -> str:
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("treasurehunt: error:"), err
    return err


def test_bad_input_is_one_line_exit_2(tmp_path, capsys):
    out = tmp_path / "p.json"
    passive = tmp_path / "passive.jsonl"
    cues = [{"name": c.name, "values": list(c.values), "validity": c.validity} for c in DEFAULT_CUES]
    write_passive_log(passive, passive_header(cues, participant="p1"), [])
    assert "passive-task log" in _error(capsys, ["fit", "fog", passive, "--out", out])
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    assert "empty" in _error(capsys, ["fit", "fog", empty, "--out", out])
    clear = _log(tmp_path / "clear.jsonl", AdaptiveSwitch(), [0], condition="time=5")
    assert "under fog" in _error(capsys, ["fit", "fog", clear, "--out", out])
    header_only = tmp_path / "header.jsonl"
    short = _log(tmp_path / "short.jsonl", AdaptiveSwitch(), [0], condition="fog+time=1")
    header_only.write_text(short.read_text().splitlines()[0] + "\n")
    assert "no steps" in _error(capsys, ["fit", "fog", header_only, "--out", out])
    assert "No such file" in _error(capsys, ["fit", "fog", tmp_path / "missing.jsonl", "--out", out])


def test_recover_writes_recovery_tables_and_figures(tmp_path, capsys):
    out = tmp_path / "rec"
    argv = ["fit", "recover", "fog", "--agents", "2", "--forward-agents", "1", "--episodes", "1"]
    argv += ["--condition", "fog+time=60", "--jobs", "1", "--k-grid", "50,200", "--out", str(out)]
    assert main(argv) == 0
    stdout = capsys.readouterr().out
    assert "model recovery" in stdout
    summary = json.loads((out / "recovery.json").read_text())
    assert summary["n_agents"] == 3 and set(summary["parameters"]) == {
        "K", "b_ratio", "gamma", "beta", "turn_probability"
    }  # fmt: skip
    assert sum(map(sum, summary["confusion"]["counts"])) == 3
    with open(out / "recovery.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 3
    for name in ("recovery.png", "recovery_loglik.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC


def test_recover_checks_its_options(tmp_path, capsys):
    out = tmp_path / "rec"
    assert "--agents" in _error(capsys, ["fit", "recover", "fog", "--agents", "0", "--out", out])
    assert "fog" in _error(capsys, ["fit", "recover", "fog", "--condition", "none", "--out", out])
