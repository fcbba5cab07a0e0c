"""`treasurehunt fit passive` and `treasurehunt fit recover passive`, run in-process on small logs."""

from __future__ import annotations

import csv
import json

import pytest

from app.cli import main
from sim.episode import Episode
from sim.log import JsonlWriter
from sim.passive_log import PassiveTrialRecord, passive_header, write_passive_log
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.fit.passive import simulate_heuristic_agent, simulate_subset_agent
from strategies.registry import make_strategy
from strategies.stimuli import DEFAULT_CUES

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
CUE_ROWS = [{"name": c.name, "values": list(c.values), "validity": c.validity} for c in DEFAULT_CUES]


def _write(path, participant, trials, answers, *, missed=False):
    recs = [
        PassiveTrialRecord(
            id=f"t{i}",
            phase=t.phase,
            block=t.block,
            trial=t.trial,
            left_cues=t.left,
            right_cues=t.right,
            correct_side=t.correct_side,
            response=None if missed and t.phase == "test" else a,
            rt_ms=None if missed and t.phase == "test" else 400.0,
            deadline_ms=t.deadline_ms,
            timed_out=missed and t.phase == "test",
            feedback=t.feedback,
        )
        for i, (t, a) in enumerate(zip(trials, answers, strict=True))
    ]
    write_passive_log(path, passive_header(CUE_ROWS, participant=participant, group="x"), recs)
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("passive_logs")
    paths = []
    for i, level in enumerate(("none", "moderate", "intense", "intense")):
        trials, answers = simulate_heuristic_agent("ProbGain", level, 0.3, 0.1, seed=i, cues=DEFAULT_CUES)
        paths.append(_write(folder / f"h{i}.jsonl", f"p{i}", trials, answers))
    trials, answers = simulate_subset_agent([1, 1, 0, 0], "moderate", 0.05, seed=9, cues=DEFAULT_CUES)
    paths.append(_write(folder / "s.jsonl", "p9", trials, answers))
    return paths


def _error(capsys, argv) -> str:
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("treasurehunt: error: ") and "\n" not in err, err
    return err


def test_fit_passive_writes_the_document_tables_and_figures(logs, tmp_path, capsys):
    out, figures = tmp_path / "fit.json", tmp_path / "fig"
    code = main(["fit", "passive", *map(str, logs), "--out", str(out), "--figures", str(figures)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    doc = json.loads(out.read_text())
    assert doc["schema"] == "treasurehunt.fit.passive/1" and doc["include_training"] is False
    assert [lv["level"] for lv in doc["levels"]] == ["none", "moderate", "intense"]
    assert [lv["n_participants"] for lv in doc["levels"]] == [1, 2, 2]
    assert len(doc["participants"]) == 5
    assert doc["choice_rules"] == {"ProbGain": 2, "LogOdds": 1, "InfoFree": 2}
    p9 = next(p for p in doc["participants"] if p["participant"] == "p9")
    assert p9["best_subset"]["cues"] == ["colour", "shape"] and p9["n_answered"] == 240
    level = doc["levels"][1]
    # LogOdds is take-the-best at every λ on this table: its λ is null, with the reason
    logodds = level["heuristics"]["LogOdds"]
    assert logodds["lambda_s"] is None and logodds["params"] is None and logodds["lambda_interval_s"] is None
    assert "whole γ grid" in logodds["not_identified"]["lambda_s"]
    assert all(p["heuristics"]["LogOdds"]["lambda_s"] is None for p in doc["participants"])
    identified = [n for n, e in level["heuristics"].items() if "lambda_s" not in e["not_identified"]]
    assert identified  # ProbGain and InfoFree switch rules within the grid
    for name in identified:
        entry = level["heuristics"][name]
        assert entry["params"]["estimator"] == f"strategies.passive:{name}"
        assert entry["params"]["params"]["deadline_s"] == 0.75
        assert entry["params"]["params"]["lambda_s"] == entry["lambda_s"]
        lo, hi = entry["lambda_interval_s"]
        assert lo <= entry["lambda_s"] and (hi is None or entry["lambda_s"] <= hi)
    # the fitted λ builds the heuristic it names
    import strategies.passive

    getattr(strategies.passive, identified[0])(**level["heuristics"][identified[0]]["params"]["params"])
    assert "-0.0" not in out.read_text()  # λ = 0 at γ = 1 is written 0.0
    with (figures / "enumeration.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 5 * 16 and sum(int(r["best"]) for r in rows) == 5
    assert doc["levels"][1]["pooled_best_subset"]["n_features"] in range(5)
    with (figures / "enumeration_levels.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3 * 16 and sum(int(r["best"]) for r in rows) == 3
    with (figures / "heuristics.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 5 * 3
    with (figures / "profile.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 3 * 3 * doc["gamma_grid"]["points"]
    for name in ("features_used.png", "enumeration.png", "profile.png"):
        assert (figures / name).read_bytes()[:8] == PNG_MAGIC
    assert "moderate" in captured.out and f"wrote {out}" in captured.out


def test_include_training_adds_the_training_deadline(logs, tmp_path, capsys):
    out = tmp_path / "fit.json"
    assert main(["fit", "passive", str(logs[1]), "--out", str(out), "--include-training"]) == 0
    doc = json.loads(out.read_text())
    assert [lv["level"] for lv in doc["levels"]] == ["none", "moderate"]  # training is at 2 s
    assert doc["participants"][0]["n_answered"] == 240


def test_bad_input_is_one_line_exit_2(logs, tmp_path, capsys):
    out = tmp_path / "fit.json"
    episode = tmp_path / "episode.jsonl"
    with JsonlWriter(episode) as w:
        run_episode(
            Episode(load_scenario("human-study"), "none", 0),
            make_strategy("forward-explore"),
            log=w,
            max_steps=3,
        )
    assert "episode log" in _error(capsys, ["fit", "passive", episode, "--out", out])
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    assert "empty file" in _error(capsys, ["fit", "passive", empty, "--out", out])
    trials, answers = simulate_subset_agent([1, 0, 0, 0], "none", 0.0, seed=1, cues=DEFAULT_CUES)
    missed = _write(tmp_path / "missed.jsonl", "p1", trials, answers, missed=True)
    err = _error(capsys, ["fit", "passive", missed, "--out", out])
    assert "no answered test trials" in err and "--include-training" in err
    header_only = tmp_path / "header.jsonl"
    write_passive_log(header_only, passive_header(CUE_ROWS), [])
    assert "no answered test trials" in _error(capsys, ["fit", "passive", header_only, "--out", out])
    assert "No such file" in _error(capsys, ["fit", "passive", tmp_path / "missing.jsonl", "--out", out])
    assert not out.exists()


def test_recover_writes_recovery_tables_and_figures(tmp_path, capsys):
    out = tmp_path / "rec"
    code = main(["fit", "recover", "passive", "--agents", "3", "--seed", "1", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert len(list((out / "logs").glob("*.jsonl"))) == 6
    summary = json.loads((out / "recovery.json").read_text())
    h, s = summary["heuristic_agents"], summary["subset_agents"]
    assert h["n"] == 3 and s["n"] == 3
    assert (
        sum(map(sum, h["confusion"]["counts"])) == 3 and sum(map(sum, h["confusion_evidence"]["counts"])) == 3
    )
    assert set(h["parameters"]) == {"gamma", "lambda_s", "lapse", "features_used_mean"}
    assert set(h["by_heuristic"]) == {"ProbGain", "LogOdds", "InfoFree"}
    assert "--agents 3 --seed 1" in summary["command"]
    with (out / "recovery_heuristic.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["heuristic"] for r in rows] == ["ProbGain", "LogOdds", "InfoFree"]
    for r in rows:  # the draws are inside their ranges
        assert 0.2 <= float(r["gamma_true"]) <= 1 and 0 <= float(r["lapse_true"]) <= 0.2
    with (out / "recovery_subset.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 3
    for name in ("recovery_heuristic.png", "recovery_confusion.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
    assert "heuristic agents: 3" in captured.out


def test_recover_with_times_that_scale_with_the_deadline_recovers_lambda_on_a_pooled_fit(tmp_path, capsys):
    """45 heuristic agents (15 a level) whose response times are in proportion to the deadline, with
    lognormal noise — not the fit's own form — fitted in one call over the three deadlines, as a study's
    export is: the form chosen by AIC lets the constants differ by deadline, and λ and the heuristic come
    back (issue's target: λ r ≥ 0.9, the heuristic ≥ 90 % among agents the data can tell apart)."""
    out = tmp_path / "rec"
    argv = ["fit", "recover", "passive", "--agents", "45", "--seed", "1", "--out", str(out)]
    assert main([*argv, "--rt-noise", "scaled-lognormal"]) == 0
    rt = json.loads((out / "recovery.json").read_text())["response_times"]
    assert rt["form"] != "shared" and rt["simulated"]["noise"] == "scaled-lognormal"
    h = rt["heuristic_agents"]
    assert h["parameters"]["lambda_s"]["pearson_r"] >= 0.9
    assert h["diagonal_fraction_reading_more"] >= 0.9
    # the lognormal times are not the model's Normal ones: the check says so, at every deadline
    assert rt["poor_fit_deadlines_ms"] == [2000.0, 750.0, 500.0]
    assert "--rt-noise scaled-lognormal" in json.loads((out / "recovery.json").read_text())["command"]
    capsys.readouterr()


def test_more_passive_logs_than_the_fit_holds_at_once_is_one_line_naming_the_limit(
    logs, tmp_path, capsys, monkeypatch
):
    """The trials are held in memory while the fit runs: past MAX_PASSIVE_LOG_BYTES of logs it refuses
    before reading a row, saying how to fit the participants in parts."""
    from app.commands.fit import logs as logs_module

    size = sum(p.stat().st_size for p in logs[:2])
    monkeypatch.setattr(logs_module, "MAX_PASSIVE_LOG_BYTES", size - 1)
    message = _error(
        capsys, ["fit", "passive", str(logs[0]), str(logs[1]), "--out", str(tmp_path / "f.json")]
    )
    assert "fit passive reads at most" in message and "in parts" in message
    assert not (tmp_path / "f.json").exists()
    monkeypatch.setattr(logs_module, "MAX_PASSIVE_LOG_BYTES", size)
    assert main(["fit", "passive", str(logs[0]), str(logs[1]), "--out", str(tmp_path / "f.json")]) == 0


def test_recover_checks_its_options(tmp_path, capsys):
    out = tmp_path / "rec"
    assert "--agents" in _error(capsys, ["fit", "recover", "passive", "--agents", "0", "--out", out])
    assert "--gamma-min" in _error(capsys, ["fit", "recover", "passive", "--gamma-min", "1.5", "--out", out])
    with pytest.raises(SystemExit) as exc:
        main(["fit", "recover", "passive", "--validities", "0.8,zero", "--out", str(out)])
    assert exc.value.code == 2
    assert "comma-separated numbers" in capsys.readouterr().err


def test_a_log_given_twice_is_counted_once(logs, tmp_path, capsys):
    out = tmp_path / "fit.json"
    assert main(["fit", "passive", str(logs[4]), str(logs[4]), "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    (p9,) = doc["participants"]
    assert p9["n_trials"] == 240 and p9["n_duplicates"] == 240 and doc["n_duplicates"] == 240
    assert "240 repeated trial(s)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("phase", "warmup", "phase 'warmup' is not one of ['training', 'test']"),
        ("deadline_ms", 0, "deadline_ms must be > 0, got 0"),
        ("timed_out", True, "on a trial marked timed_out: true"),
    ],
)
def test_an_unusable_trial_is_one_line_naming_file_and_line(logs, tmp_path, capsys, field, value, message):
    lines = logs[4].read_text().splitlines()
    row = json.loads(lines[5])  # line 6: the fifth trial
    row[field] = value
    bad = tmp_path / "bad.jsonl"
    bad.write_text("\n".join([*lines[:5], "", json.dumps(row), *lines[6:]]) + "\n")  # a blank line too
    err = _error(capsys, ["fit", "passive", bad, "--out", tmp_path / "fit.json"])
    assert f"{bad}:7: " in err and message in err


def test_the_response_time_fit_is_written_beside_the_choice_fit_and_says_what_it_assumes(
    logs, tmp_path, capsys
):
    out = tmp_path / "fit.json"
    assert main(["fit", "passive", str(logs[1]), str(logs[4]), "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert "beyond the paper" in doc["rt"]["assumption"] and doc["rt"]["n_rt"] == 480
    assert {p["participant"] for p in doc["rt"]["participants"]} == {"p1", "p9"}
    assert set(doc["rt"]["levels"][0]["heuristics"]) == {"ProbGain", "LogOdds", "InfoFree"}
    assert doc["levels"][0]["heuristics"]  # the choice-only fit is still there
    # the form across deadlines, its AIC beside the others', each deadline's parameters and check
    rt = doc["rt"]
    assert rt["form"] in {f["form"] for f in rt["forms"]}
    assert [p["deadline_ms"] for p in rt["params"]] == [g["deadline_ms"] for g in rt["goodness"]]
    assert all(len(g["deciles"]) == 9 and g["ks_d"] is not None for g in rt["goodness"])
    assert rt["flags"] == [
        {
            "parameter": f"rt at {g['deadline_ms']:g} ms",
            "flag": "poor-fit",
            "reason": rt["flags"][i]["reason"],
        }
        for i, g in enumerate(g for g in rt["goodness"] if g["poor"])
    ]
    printed = capsys.readouterr().out
    assert "choices + response times" in printed and f"form across deadlines: {rt['form']}" in printed
    assert main(["fit", "passive", str(logs[1]), str(logs[4]), "--out", str(out), "--rt-form", "scaled"]) == 0
    forced = json.loads(out.read_text())["rt"]
    # these logs have one deadline, where the forms coincide: the output names it `shared`
    assert len(forced["params"]) == 1 and [f["form"] for f in forced["forms"]] == [forced["form"]] == [
        "shared"
    ]
    capsys.readouterr()
    assert main(["fit", "passive", str(logs[1]), "--out", str(out), "--no-rt"]) == 0
    assert json.loads(out.read_text())["rt"] is None
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["fit", "passive", "--help"])
    assert "beyond the paper" in " ".join(capsys.readouterr().out.split())
