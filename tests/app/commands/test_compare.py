"""`treasurehunt compare`: robots on the very worlds of a study's hunts. The helper study's "participants"
are adaptive-switch logged as a person's, so adaptive-switch run again on each world must give their very
metrics (the world, seed and start are reproduced); the results page then draws the robots' means."""

from __future__ import annotations

import csv
import io
import json

import pytest

from app.cli import main
from app.results import plots
from app.results.study import study_results
from app.store import Store
from tests.app.results.helpers import build_study


@pytest.fixture
def built(db_url):
    with Store(db_url) as store:
        yield store, build_study(store, n=4)


def test_robots_run_each_hunt_s_world_as_it_was(built, db_url, tmp_path, capsys):
    _, study = built
    out = tmp_path / "cmp.json"
    argv = ["compare", f"study:{study.study}", "--database-url", db_url, "--out", str(out)]
    assert main(argv) == 0
    doc = json.loads(out.read_text())
    assert doc["strategies"] == ["adaptive-switch", "frontier", "forward-explore"]
    assert doc["skipped"]["n_used"] == 12 and sum(doc["skipped"]["by_reason"].values()) == 1  # the cut hunt
    included = set(study.participants[:4]) - {study.excluded}
    assert {h["participant"] for h in doc["hunts"]} == included
    for h in doc["hunts"]:
        assert h["robots"]["adaptive-switch"] == h["person"], h  # the same world, seed and start
    assert set(doc["families"]) == {"none", "money", "fog"}
    fog = doc["families"]["fog"]
    assert fog["n_hunts"] == 4 and fog["robots"]["adaptive-switch"] == fog["person"]
    assert "12 hunts' worlds, 3 robots each" in capsys.readouterr().out


def test_bad_input_is_named(built, db_url, tmp_path, capsys):
    _, study = built
    out = str(tmp_path / "x.json")
    assert main(["compare", study.study, "--database-url", db_url, "--out", out]) == 2
    assert "give the study as study:ID" in capsys.readouterr().err
    assert main(["compare", "study:nope", "--database-url", db_url, "--out", out]) == 2
    assert "unknown study 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as usage:  # argparse's own usage error, in one line
        main(["compare", f"study:{study.study}", "--out", out, "--strategies", "nope,frontier"])
    assert usage.value.code == 2 and "unknown strategies nope; known:" in capsys.readouterr().err


def test_the_results_draw_the_latest_robots_job(built, db_url, tmp_path):
    store, study = built
    out = tmp_path / "fit.json"
    assert main(["compare", f"study:{study.study}", "--database-url", db_url, "--out", str(out),
                 "--strategies", "frontier,random-walk"]) == 0  # fmt: skip
    assert study_results(store, study.study).robots is None  # no job yet: nothing drawn
    job = store.create_fit_job(study.study, "robots")
    store.claim_fit_job("main")
    store.finish_fit_job(job, "done", files={"fit.json": out.read_text()})
    found = study_results(store, study.study)
    assert found.robots["job"] == job and found.robots["strategies"] == ["frontier", "random-walk"]
    assert "hunts" not in found.as_dict()["robots"]  # the JSON API gives the means, the CSV every run
    rows = list(csv.DictReader(io.StringIO(plots.plot_csv(found, "hunts").decode())))
    robot_rows = [r for r in rows if r["group"].startswith("robot: ")]
    assert len(robot_rows) == 2 * 12 and {r["group"] for r in robot_rows} == {
        "robot: frontier",
        "robot: random-walk",
    }
    png = plots.hunts(found, "png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png != plots.hunts(study_results(store, study.study), "svg")
    (tmp_path / "hunts-with-robots.png").write_bytes(png)
