"""`treasurehunt fit design`: recovery against the amount of data a protocol gives each participant, and
the options of the recoveries it runs (`fit recover passive --test-trials/--deadlines-ms`, `fit recover
money --bootstrap/--horizon-s`, `fit recover fog --horizon-s`)."""

from __future__ import annotations

import argparse
import csv
import json

import pytest

from app.cli import main
from app.commands.fit.design import cells, protocol_design
from app.study.protocol import load_protocol, parse_protocol_text
from sim.passive_log import read_passive_log

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _design_args(**kw) -> argparse.Namespace:
    base = dict(agents=4, seed=0, passive_trials=None, hunts=None, analyses=["passive", "money", "fog"])
    base.update(jobs=None, bootstrap=20)
    return argparse.Namespace(**(base | kw))


def test_the_paper_protocol_gives_its_deadlines_trials_and_hunts():
    d = protocol_design(load_protocol("paper"))
    assert d.deadlines_ms == (2000, 750, 500)
    assert d.passive_test_trials == 240  # 2 blocks of 120
    assert (d.scenario, d.money_hunts, d.money_budget, d.money_horizon_s) == ("human-study", 1, 30, 600.0)
    assert (d.fog_hunts, d.fog_horizon_s) == (1, 600.0)


def test_cells_add_the_protocols_own_amount_and_carry_its_settings():
    todo = cells(_design_args(), protocol_design(load_protocol("paper")))
    passive = [c for c in todo if c["analysis"] == "passive"]
    assert [c["n"] for c in passive] == [60, 120, 240, 480]  # 240: the protocol's, also a default
    assert "2000,750,500" in passive[0]["argv"]
    money = [c for c in todo if c["analysis"] == "money"]
    assert [c["n"] for c in money] == [1, 2, 3, 5]
    assert money[0]["argv"][money[0]["argv"].index("--condition") + 1] == "money=30"
    assert money[0]["argv"][money[0]["argv"].index("--horizon-s") + 1] == "600"
    demo = cells(_design_args(passive_trials=[10]), protocol_design(load_protocol("demo")))
    assert [c["n"] for c in demo if c["analysis"] == "passive"] == [10]  # given: only those
    assert [c["n"] for c in demo if c["analysis"] == "fog"] == [1, 2, 3, 5]
    assert not [c for c in demo if c["analysis"] == "money"]  # the demo has no money hunt


def test_bad_analyses_and_a_protocol_with_nothing_to_design_for_are_named():
    with pytest.raises(ValueError, match="unknown lag"):
        cells(_design_args(analyses=["lag"]), protocol_design(load_protocol("paper")))
    with pytest.raises(ValueError, match="no passive test step, no money or fog hunt"):
        cells(_design_args(analyses=["money"]), protocol_design(load_protocol("demo")))


def test_a_protocol_whose_hunts_use_two_scenarios_is_refused():
    doc = json.loads(load_protocol("demo").model_dump_json())
    active = next(s for s in doc["steps"] if s["kind"] == "active")
    doc["steps"].insert(doc["steps"].index(active) + 1, {**active, "name": "second", "scenario": "lab-1"})
    with pytest.raises(ValueError, match="several scenarios"):
        protocol_design(parse_protocol_text(json.dumps(doc), "two.json"))


def test_fit_design_runs_each_cell_as_its_recovery_and_tabulates_them(tmp_path, capsys):
    out = tmp_path / "design"
    argv = ["fit", "design", "demo", "--out", str(out), "--agents", "3", "--passive-trials", "12,48"]
    code = main([*argv, "--hunts", "1"])
    assert code == 0
    table = capsys.readouterr().out
    doc = json.loads((out / "design.json").read_text())
    assert doc["protocol"]["deadlines_ms"] == [750, 500] and doc["protocol"]["fog_horizon_s"] == 30.0
    assert [(c["analysis"], c["n"]) for c in doc["cells"]] == [("passive", 12), ("passive", 48), ("fog", 1)]
    # each cell is the recovery command's own run, in its folder, rerunnable from what design.json says
    for cell in doc["cells"]:
        assert cell["command"].startswith(f"treasurehunt fit recover {cell['analysis']} --agents 3 --seed 0")
        assert (out / f"{cell['analysis']}-{cell['n']}" / "recovery.json").is_file()
    quantities = {(r["analysis"], r["quantity"]) for r in doc["rows"]}
    assert {("passive", "λ (choices + RT)"), ("passive", "heuristic (choices)"), ("fog", "K")} <= quantities
    assert {("fog", "model (BIC)")} <= quantities
    fog_k = next(r for r in doc["rows"] if r["quantity"] == "K")
    assert fog_k["true_in_ci95"] is None and fog_k["flagged"] is not None  # flags, not intervals
    assert fog_k["protocol"] is True  # the demo has one fog hunt
    with open(out / "design.csv", newline="", encoding="utf-8") as f:
        assert len(list(csv.DictReader(f))) == len(doc["rows"])
    assert (out / "design.png").read_bytes().startswith(PNG_MAGIC)
    md = (out / "design.md").read_text()
    assert "| quantity | 12 | 48 |" in md and "| quantity | 1* |" in md
    assert md.strip() in table
    # the passive cells simulated the asked number of test trials at the protocol's deadlines
    log = next((out / "passive-48" / "logs").glob("agent-h*.jsonl"))
    test = [t for t in read_passive_log(log).trials if t.phase == "test"]
    assert len(test) == 48 and {t.deadline_ms for t in test} <= {750, 500}


def test_fit_recover_passive_takes_trial_counts_and_deadlines(tmp_path, capsys):
    out = tmp_path / "rec"
    argv = ["fit", "recover", "passive", "--agents", "6", "--seed", "2", "--out", str(out)]
    code = main([*argv, "--test-trials", "20", "--test-blocks", "2", "--deadlines-ms", "1500,400"])
    assert code == 0
    summary = json.loads((out / "recovery.json").read_text())
    assert summary["test_trials_per_agent"] == 40
    assert summary["groups"] == [
        {"group": "1500ms", "test_deadline_ms": 1500},
        {"group": "400ms", "test_deadline_ms": 400},
    ]
    h = summary["response_times"]["heuristic_agents"]
    assert 0 <= h["true_lambda_in_ci95"] <= 1 and 0 <= h["lambda_ci95_bounded"] <= 1
    for log in (out / "logs").glob("*.jsonl"):
        trials = read_passive_log(log).trials
        test = [t for t in trials if t.phase == "test"]
        assert len(test) == 40 and len({t.deadline_ms for t in test}) == 1
    with pytest.raises(SystemExit):
        main(["fit", "recover", "passive", "--out", str(out), "--deadlines-ms", "750,-1"])
    assert "expected integers >= 1" in capsys.readouterr().err
    assert main(
        ["fit", "recover", "passive", "--agents", "1", "--out", str(out), "--deadlines-ms", "750,750"]
    )
    assert "--deadlines-ms: a deadline given twice in [750, 750]" in capsys.readouterr().err


def test_fit_recover_money_bootstrap_intervals_hold_the_truth_and_need_five_hunts(tmp_path):
    out = tmp_path / "money"
    argv = ["fit", "recover", "money", "--agents", "3", "--bootstrap", "30"]
    code = main([*argv, "--episodes-per-agent", "5", "--horizon-s", "120", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "recovery.json").read_text())
    assert summary["horizon_s"] == 120 and summary["bootstrap"] == 30
    cover = {c["quantity"]: c for c in summary["intervals"]}
    assert cover["beta_D"]["agents"] == 3 and cover["beta_D"]["with_interval"] >= 1
    assert 0 <= cover["beta_D"]["true_in_ci95"] <= 1
    rows = [json.loads(line) for line in (out / "logs" / "agent-000.jsonl").read_text().splitlines()]
    assert {r["condition"]["horizon_s"] for r in rows if r["type"] == "header"} == {120.0}
    assert max(r["t_s"] for r in rows if r["type"] == "step") <= 120.0 + 1e-6
    few = tmp_path / "few"
    assert main([*argv, "--episodes-per-agent", "2", "--out", str(few)]) == 0
    cover = json.loads((few / "recovery.json").read_text())["intervals"]
    assert all(c["with_interval"] == 0 and c["true_in_ci95"] is None for c in cover)  # 2 hunts: none
