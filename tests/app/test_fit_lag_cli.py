"""`treasurehunt fit lag` and `treasurehunt fit recover lag`, run in-process on small logs."""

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
from strategies.registry import make_strategy

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lag_logs")
    scenario = load_scenario("human-study")
    paths = []
    for condition in ("none", "money"):
        path = folder / f"{condition}.jsonl"
        with JsonlWriter(path) as w:  # two episodes in one file, as `export` writes them
            for seed in (1, 2):
                run_episode(
                    Episode(scenario, condition, seed), make_strategy("forward-explore"), log=w, max_steps=400
                )
        paths.append(path)
    return paths


def test_fit_lag_writes_the_document_and_figures(logs, tmp_path, capsys):
    out, figures = tmp_path / "lag.json", tmp_path / "fig"
    code = main(
        ["fit", "lag", *map(str, logs), "--out", str(out), "--figures", str(figures), "--max-lag", "5"]
    )
    assert code == 0, capsys.readouterr().err
    doc = json.loads(out.read_text())
    assert doc["schema"] == "treasurehunt.fit.lag/1" and doc["max_lag"] == 5
    assert set(doc["conditions"]) == {"none", "money"}
    for c in doc["conditions"].values():
        assert c["episodes"] == 2 and c["rows"] == 2 * (400 - 6)
        assert [t["m"] for t in c["tests"]] == [1, 2, 3, 4, 5]
        assert all(t["p_value"] == t["p_chi2"] for t in c["tests"])  # χ² unless --permutations
    assert doc["p_value"] == "asymptotic chi2(df)"
    stdout = capsys.readouterr().out
    assert "none: 2 episodes" in stdout and "(paper: 9)" in stdout and "flags:" in stdout
    with (figures / "lag_tests.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 10
    with (figures / "lagged_tables.csv").open() as f:
        table = list(csv.DictReader(f))
    none_m1 = sum(int(r["count"]) for r in table if r["condition"] == "none" and r["m"] == "1")
    assert none_m1 == 2 * (400 - 1)
    assert (figures / "lag_pvalues.png").read_bytes()[:8] == PNG_MAGIC


def test_fit_lag_params_files_drive_the_lagged_strategy(logs, tmp_path, capsys):
    out, params = tmp_path / "lag.json", tmp_path / "params"
    argv = ["fit", "lag", str(logs[0]), "--out", str(out), "--max-lag", "3", "--params-dir", str(params)]
    # χ² p-values and a tiny α: the selection stops at the first test whose p did not underflow.
    argv += ["--base", "random-walk", "--alpha", "1e-100"]
    assert main(argv) == 0, capsys.readouterr().err
    selected = json.loads(out.read_text())["conditions"]["none"]["selected_lag"]
    assert selected is not None
    doc = json.loads((params / "lagged_none.json").read_text())
    assert doc == {"strategy": "lagged", "params": {"base": "random-walk", "delay_steps": selected - 1}}
    agent = make_strategy("lagged", params_file=params / "lagged_none.json")
    assert agent.params["delay_steps"] == selected - 1


def test_fit_lag_permutation_p_values(logs, tmp_path, capsys):
    out = tmp_path / "lag.json"
    argv = ["fit", "lag", str(logs[0]), "--out", str(out), "--max-lag", "2", "--permutations", "50"]
    assert main(argv) == 0, capsys.readouterr().err
    doc = json.loads(out.read_text())
    assert doc["p_value"] == "within-window permutation, 50 draws"
    assert all(1 / 51 <= t["p_value"] <= 1 for t in doc["conditions"]["none"]["tests"])


def test_a_scripted_participant_gets_not_tested_and_the_same_flags_on_console_and_in_json(tmp_path, capsys):
    """The case that found it: a scripted participant's hunts printed "selected lag 1" from a test with
    0 degrees of freedom and counted its empty episodes. Driving straight all the time, its decision
    never varies: no test has a degree of freedom."""
    path = tmp_path / "scripted.jsonl"
    scenario = load_scenario("human-study")
    with JsonlWriter(path) as w:
        for seed, steps in ((1, 300), (2, 4)):  # the second is too short for the common sample
            agent = make_strategy("script", params={"max_turn_frac": 0.0})
            run_episode(Episode(scenario, "money", seed), agent, log=w, max_steps=steps)
    out, params = tmp_path / "lag.json", tmp_path / "params"
    argv = ["fit", "lag", str(path), "--out", str(out), "--max-lag", "3", "--params-dir", str(params)]
    assert main(argv) == 0, capsys.readouterr().err
    assert not list(params.glob("*.json"))  # no lag, no `lagged` parameter file
    c = json.loads(out.read_text())["conditions"]["money"]
    assert c["episodes"] == 1 and c["episodes_without_rows"] == 1 and c["rows"] == 300 - 4
    assert c["selected_lag"] is None and c["selection"] == "not-tested"
    assert c["last_significant_lag"] is None
    assert all(not t["tested"] and t["p_value"] is None and not t["rejected"] for t in c["tests"])
    assert {(f["parameter"], f["flag"]) for f in c["flags"]} >= {
        ("test m=1", "not-tested"),
        ("selected_lag", "not-tested"),
        ("episodes", "skipped"),
    }
    stdout = capsys.readouterr().out
    assert "money: 1 episodes (1 without rows left out), 296 rows, 0 of 3 tests tested" in stdout
    assert "selected lag none (not tested)" in stdout and "Holm-Bonferroni" in stdout
    assert "money: no lagged parameters (selected lag not tested)" in stdout
    for f in c["flags"]:  # every flag of the file is a row of the console's table
        assert any(
            f["parameter"] in line and f["flag"] in line and f["reason"] in line
            for line in stdout.splitlines()
        )


def _error(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("treasurehunt: error: ")
    return err


def test_bad_inputs_are_one_line_errors(logs, tmp_path, capsys):
    out = str(tmp_path / "x.json")
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    assert "empty" in _error(capsys, ["fit", "lag", str(empty), "--out", out])

    passive = tmp_path / "passive.jsonl"
    header = passive_header([{"name": "colour", "values": ["red", "blue"], "validity": 0.7}])
    write_passive_log(passive, header, [])
    assert "a passive-task log" in _error(capsys, ["fit", "lag", str(passive), "--out", out])

    short = tmp_path / "short.jsonl"
    with JsonlWriter(short) as w:
        run_episode(
            Episode(load_scenario("human-study"), "none", 0),
            make_strategy("forward-explore"),
            log=w,
            max_steps=8,
        )
    assert "no usable rows" in _error(capsys, ["fit", "lag", str(short), "--out", out])

    assert "No such file" in _error(capsys, ["fit", "lag", str(tmp_path / "missing.jsonl"), "--out", out])
    assert "alpha" in _error(capsys, ["fit", "lag", str(logs[0]), "--out", out, "--alpha", "2"])
    assert "permutations" in _error(
        capsys, ["fit", "lag", str(logs[0]), "--out", out, "--permutations", "-1"]
    )


def test_recover_writes_recovery_tables(tmp_path, capsys):
    out = tmp_path / "rec"
    argv = ["fit", "recover", "lag", "--agents", "2", "--seed", "4", "--out", str(out)]
    argv += ["--episodes-per-agent", "1", "--max-delay", "2", "--max-lag", "4", "--conditions", "none"]
    assert main(argv) == 0, capsys.readouterr().err
    with (out / "recovery.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2
    for r in rows:
        assert int(r["true_lag"]) == int(r["delay_steps"]) + 1 and 0 <= int(r["delay_steps"]) <= 2
        assert {"selected_lag", "last_significant_lag", "p_m1", "p_m4"} <= set(r)
    summary = json.loads((out / "recovery.json").read_text())
    assert summary["conditions"]["none"]["agents"] == 2
    assert set(summary["conditions"]["none"]) == {"agents", "selected_lag", "last_significant_lag"}
    with (out / "confusion_none_selected_lag.csv").open() as f:
        matrix = list(csv.reader(f))
    assert matrix[0][1:] == ["1", "2", "3", "4", ">4"]
    assert sum(int(v) for row in matrix[1:] for v in row[1:]) == 2
    assert (out / "recovery_confusion.png").read_bytes()[:8] == PNG_MAGIC


def test_recover_refuses_bad_options(tmp_path, capsys):
    base = ["fit", "recover", "lag", "--out", str(tmp_path / "r"), "--agents", "1"]
    assert "--max-delay" in _error(capsys, [*base, "--max-delay", "10"])
    assert "--agents" in _error(
        capsys, ["fit", "recover", "lag", "--out", str(tmp_path / "r"), "--agents", "0"]
    )
    assert "unknown strategy" in _error(capsys, [*base, "--base", "nope"])
