"""`treasurehunt fit money` and `treasurehunt fit recover money`, run in-process on small logs."""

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
from strategies.params import load_params
from strategies.registry import make_strategy
from strategies.softmax_money import SoftmaxMoneyParams

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("money_logs")
    scenario = load_scenario("human-study")
    paths = []
    for condition, seeds in (("money", (1, 2)), ("none", (3,))):
        path = folder / f"{condition}.jsonl"
        with JsonlWriter(path) as w:  # several episodes in one file, as `export` writes them
            for seed in seeds:
                agent = make_strategy("softmax-money", params={"omega_B": 25.0, "omega_J": 2.5})
                run_episode(Episode(scenario, condition, seed, known_map=True), agent, log=w)
        paths.append(path)
    return paths


def test_fit_money_writes_a_params_file_the_strategy_loads_and_the_figures(logs, tmp_path, capsys):
    out, figures = tmp_path / "params.json", tmp_path / "fig"
    code = main(
        ["fit", "money", *map(str, logs), "--out", str(out), "--figures", str(figures), "--bootstrap", "20"]
    )
    assert code == 0, capsys.readouterr().err
    doc = json.loads(out.read_text())
    assert doc["schema"] == "treasurehunt.fit.money/1" and doc["strategy"] == "softmax-money"
    assert doc["params_condition"] == "money"
    assert set(doc["conditions"]) == {"money", "none"}
    money = doc["conditions"]["money"]
    assert money["n_episodes"] == 2 and money["visits_left_out"] == 0
    assert money["I_IG"] == pytest.approx(money["omega_B"] / money["omega_D"])
    # Two episodes are too few independent units for a bootstrap: no interval, and the flags say why.
    assert money["n_bootstrap"] == 0 and money["omega_B_ci95"] is None and money["I_IC_ci95"] is None
    assert {(f["parameter"], f["flag"]) for f in money["flags"]} == {
        (q, "no-interval") for q in ("omega_B", "omega_D", "omega_J", "I_IG", "I_IC")
    }
    assert money["n_reading_decisions"] >= 20 and "params_refused" not in doc
    params = load_params("softmax-money", SoftmaxMoneyParams, out)
    assert params.omega_B == money["omega_B"] and params.temperature == 1.0
    stdout = capsys.readouterr().out
    assert "money: 2 episodes" in stdout and "beta_B=" in stdout and "(no interval)" in stdout
    _same_flags_on_console(doc, stdout)

    with (figures / "money_fit.csv").open() as f:
        assert [r["condition"] for r in csv.DictReader(f)] == ["money", "none"]
    with (figures / "decisions.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert sum(r["condition"] == "money" for r in rows) == money["n_decisions"]
    assert all(0 < float(r["p_chosen"]) <= 1 for r in rows)
    assert (figures / "indices.png").read_bytes()[:8] == PNG_MAGIC
    assert (
        load_params("softmax-money", SoftmaxMoneyParams, figures / "softmax-money.none.json").omega_B
        == (doc["conditions"]["none"]["omega_B"])
    )

    # The loop closes: the fitted agent runs from the file.
    bench = tmp_path / "bench"
    code = main(
        ["bench", "--scenarios", "human-study", "--strategies", "softmax-money", "--conditions", "money",
         "--seeds", "1", "--jobs", "1", "--max-steps", "200", "--params", f"softmax-money={out}",
         "--out", str(bench), "--no-figures"]
    )  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert (bench / "runs.csv").exists()


def _same_flags_on_console(doc: dict, stdout: str) -> None:
    lines = stdout.splitlines()
    for c in doc["conditions"].values():
        for f in c["flags"]:
            assert any(f["parameter"] in ln and f["flag"] in ln and f["reason"] in ln for ln in lines), f


def _write(path, condition, seed, omega, max_steps=None):
    with JsonlWriter(path) as w:
        agent = make_strategy("softmax-money", params=omega)
        run_episode(Episode(load_scenario("human-study"), condition, seed, known_map=True), agent, log=w,
                    max_steps=max_steps)  # fmt: skip
    return path


def test_one_episode_of_three_decisions_has_no_interval_and_no_params_without_force(tmp_path, capsys):
    """The case that found it: one episode with 3 decisions printed 95 % intervals of zero width and
    wrote its weights into the parameter file."""
    log = _write(tmp_path / "short.jsonl", "money", 1, {"omega_B": 20.0}, max_steps=115)
    out = tmp_path / "p.json"
    assert main(["fit", "money", str(log), "--out", str(out), "--bootstrap", "50"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(out.read_text())
    c = doc["conditions"]["money"]
    assert c["n_episodes"] == 1 and c["n_decisions"] == 3 and c["n_reading_decisions"] == 3
    assert all(c[f"{q}_ci95"] is None for q in ("omega_B", "omega_D", "omega_J", "I_IG", "I_IC"))
    flags = {(f["parameter"], f["flag"]) for f in c["flags"]}
    assert {("omega_B", "not-identified"), ("omega_J", "not-identified"), ("omega_B", "no-interval")} <= flags
    assert "strategy" not in doc and "params" not in doc
    assert "omega_B not-identified: 3 of 3 decisions read a feature" in doc["params_refused"]
    assert "no softmax-money params written" in captured.out and "--force" in captured.err
    _same_flags_on_console(doc, captured.out)
    with pytest.raises(
        ValueError, match=r"p\.json: holds no parameters: condition 'money': no softmax-money"
    ):
        load_params("softmax-money", SoftmaxMoneyParams, out)


def test_a_wrong_sign_weight_is_refused_without_force_and_written_with_a_note_with_it(tmp_path, capsys):
    """The case that found it: β_J < 0 written into the parameter file as omega_J without a word, and I_IC
    null in the JSON but "n/a [inf, inf]" on the console."""
    log = _write(tmp_path / "eager.jsonl", "none", 3, {"omega_B": 25.0, "omega_J": -1.0})  # reads for fun
    out, figures = tmp_path / "p.json", tmp_path / "fig"
    argv = ["fit", "money", str(log), "--out", str(out), "--bootstrap", "0", "--figures", str(figures)]
    assert main(argv) == 0
    captured = capsys.readouterr()
    doc = json.loads(out.read_text())
    c = doc["conditions"]["none"]
    assert c["omega_J"] < 0 and c["I_IC"] is None and c["I_IC_ci95"] is None
    assert {("omega_J", "wrong-sign"), ("I_IC", "undefined")} <= {
        (f["parameter"], f["flag"]) for f in c["flags"]
    }
    assert "params" not in doc and "omega_J wrong-sign" in doc["params_refused"]
    assert "I_IC=n/a (no interval)" in captured.out and "[inf" not in captured.out
    _same_flags_on_console(doc, captured.out)
    per_condition = json.loads((figures / "softmax-money.none.json").read_text())
    assert "params" not in per_condition and "omega_J wrong-sign" in per_condition["params_refused"]

    assert main([*argv, "--force"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(out.read_text())
    assert doc["strategy"] == "softmax-money" and doc["params"]["omega_J"] == c["omega_J"]
    assert doc["params_forced"].startswith("written with --force although omega_J wrong-sign: beta_J = ")
    assert "written with --force" in captured.out and "params_forced" in captured.out
    assert load_params("softmax-money", SoftmaxMoneyParams, out).omega_J < 0
    per_condition = json.loads((figures / "softmax-money.none.json").read_text())
    assert per_condition["params"]["omega_J"] < 0 and "omega_J wrong-sign" in per_condition["params_forced"]


def test_fit_money_params_condition_must_be_in_the_logs(logs, tmp_path, capsys):
    out = tmp_path / "p.json"
    code = main(
        ["fit", "money", str(logs[0]), "--out", str(out), "--bootstrap", "0", "--params-condition", "fog"]
    )
    assert code == 2
    assert "--params-condition 'fog': the logs have conditions ['money']" in capsys.readouterr().err
    assert not out.exists()


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("treasurehunt: error:"), err
    return err[0]


def test_bad_input_is_one_error_line(tmp_path, capsys):
    out = tmp_path / "out.json"
    passive = tmp_path / "passive.jsonl"
    header = passive_header([{"name": "colour", "values": ["red", "blue"], "validity": 0.7}])
    write_passive_log(passive, header, [])
    assert main(["fit", "money", str(passive), "--out", str(out)]) == 2
    assert "a passive-task log; this analysis reads episode logs" in _one_error_line(capsys)

    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    assert main(["fit", "money", str(empty), "--out", str(out)]) == 2
    assert "empty" in _one_error_line(capsys)

    idle = tmp_path / "idle.jsonl"  # an episode in which no target was ever tested
    with JsonlWriter(idle) as w:
        run_episode(
            Episode(load_scenario("human-study"), "money", 0), make_strategy("script"), log=w, max_steps=20
        )
    assert main(["fit", "money", str(idle), "--out", str(out)]) == 2
    assert "['money']: no decision points" in _one_error_line(capsys)
    assert not out.exists()

    assert main(["fit", "recover", "money", "--agents", "2", "--out", str(tmp_path / "r")]) == 2
    assert "--agents must be >= 3" in _one_error_line(capsys)


def test_recover_money_writes_tables_and_figure(tmp_path, capsys):
    out = tmp_path / "rec"
    code = main(
        [
            "fit",
            "recover",
            "money",
            "--agents",
            "3",
            "--episodes-per-agent",
            "1",
            "--seed",
            "4",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    with (out / "agents.csv").open() as f:
        agents = list(csv.DictReader(f))
    assert len(agents) == 3 and all(int(a["decisions"]) > 0 for a in agents)
    for a in agents:  # an agent that read a feature fewer than 20 times is marked as such
        assert ("omega_J not-identified" in a["flags"]) == (int(a["reading_decisions"]) < 20)
    for a in agents:
        assert float(a["true_beta_B"]) == pytest.approx(
            float(a["true_omega_B"]) / float(a["true_temperature"]), rel=1e-5
        )
    assert len(list((out / "logs").glob("agent-*.jsonl"))) == 3
    elsewhere = tmp_path / "rec2"  # --logs elsewhere: the output folder is still made
    code = main(["fit", "recover", "money", "--agents", "3", "--episodes-per-agent", "1", "--seed", "4",
                 "--out", str(elsewhere), "--logs", str(tmp_path / "logs2")])  # fmt: skip
    assert code == 0 and (elsewhere / "agents.csv").read_text() == (out / "agents.csv").read_text()
    assert len(list((tmp_path / "logs2").glob("agent-*.jsonl"))) == 3
    doc = json.loads((out / "recovery.json").read_text())
    assert [r["quantity"] for r in doc["recovery"]] == ["beta_B", "beta_D", "beta_J", "I_IG", "I_IC"]
    assert doc["known_map"] is True and doc["agents"] == 3
    assert (out / "recovery.png").read_bytes()[:8] == PNG_MAGIC
    assert "beta_D: r = " in capsys.readouterr().out
