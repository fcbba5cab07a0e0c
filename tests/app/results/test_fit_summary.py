"""The results page's summary of a passive fit's response-time block (app.results.fit_summary): per level
the constants of that level's deadline, the form chosen across deadlines with each form's AIC, each
deadline's check of the response times, and its poor-fit flags among the page's flags."""

from __future__ import annotations

from app.cli import main
from app.results.fit_summary import fit_summary


def test_the_response_time_table_shows_each_deadlines_constants_the_form_and_the_check(tmp_path, capsys):
    rec = tmp_path / "rec"
    argv = ["fit", "recover", "passive", "--agents", "9", "--seed", "3", "--out", str(rec)]
    assert main([*argv, "--rt-noise", "scaled-lognormal"]) == 0
    out = tmp_path / "fit.json"
    assert (
        main(["fit", "passive", *map(str, sorted((rec / "logs").glob("agent-h*.jsonl"))), "--out", str(out)])
        == 0
    )
    capsys.readouterr()
    summary = fit_summary("passive", {"fit.json": out.read_text()})
    (rt,) = [t for t in summary["tables"] if t["title"].startswith("choices and response times")]
    assert "form across deadlines:" in rt["title"] and "AIC" in rt["title"]
    assert rt["columns"][-1] == "RT check (Kolmogorov–Smirnov)"
    levels = {row[0]: row for row in rt["rows"]}
    assert set(levels) == {"none", "moderate", "intense"}
    t0 = {name: float(row[2]) for name, row in levels.items()}
    assert t0["intense"] < t0["none"]  # times in proportion to the deadline: the constants follow it
    assert all(str(row[-1]).startswith("D ") for row in rt["rows"])
    poor = [row[0] for row in rt["rows"] if str(row[-1]).endswith("poor")]
    flagged = [f for f in summary["flags"] if f["flag"] == "poor-fit"]
    assert len(flagged) == len(poor) and all(f["where"] == "response times" for f in flagged)
