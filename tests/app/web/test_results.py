"""A study's results over HTTP (app/web/results.py): the experimenter's token, the JSON, each plot as PNG,
SVG and CSV, the trajectory panels' areas, and names that do not exist refused by name."""

from __future__ import annotations

import csv
import io

import pytest

from tests.app.results.helpers import build_study


@pytest.fixture
def study(client):
    return build_study(client.app.state.store, n=2)


def test_results_need_the_experimenter_token(client, study):
    assert client.get(f"/api/studies/{study.study}/results").status_code == 401
    assert client.get(f"/api/studies/{study.study}/results/hunts.png").status_code == 401


def test_the_results_and_every_plot_they_name(client, study, admin_headers):
    r = client.get(f"/api/studies/{study.study}/results", headers=admin_headers)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["people"]["included"] == 2 and len(body["hunts"]) == 2 * 3 + 1
    assert body["plots"] == [
        "accuracy",
        "rt",
        "hunts",
        "trajectories-none",
        "trajectories-money",
        "trajectories-fog",
    ]
    assert all(isinstance(h["seed"], str) for h in body["hunts"])
    for name in body["plots"]:
        png = client.get(f"/api/studies/{study.study}/results/{name}.png", headers=admin_headers)
        assert png.headers["content-type"] == "image/png" and png.content[:8] == b"\x89PNG\r\n\x1a\n", name
        svg = client.get(f"/api/studies/{study.study}/results/{name}.svg", headers=admin_headers)
        assert svg.headers["content-type"].startswith("image/svg+xml") and b"<svg" in svg.content
        data = client.get(f"/api/studies/{study.study}/results/{name}.csv", headers=admin_headers)
        assert data.headers["content-type"].startswith("text/csv")
        assert len(list(csv.reader(io.StringIO(data.text)))) > 1, name
    areas = client.get(
        f"/api/studies/{study.study}/results/trajectories-fog.areas", headers=admin_headers
    ).json()
    assert {a["participant_id"] for a in areas["areas"]} == set(study.participants[:2])
    assert all(0 <= a["x0"] < a["x1"] <= areas["width_px"] for a in areas["areas"])


@pytest.mark.parametrize(
    ("path", "needle"),
    [
        ("nope/results", "nope"),
        ("{study}/results/pie.png", "pie"),
        ("{study}/results/hunts.gif", "Not Found"),
        ("{study}/results/trajectories-rain.png", "trajectories-rain"),
        ("{study}/results/hunts.areas", "only the trajectory plots"),
    ],
)
def test_unknown_studies_and_plots_are_404_naming_them(client, study, admin_headers, path, needle):
    r = client.get("/api/studies/" + path.format(study=study.study), headers=admin_headers)
    assert r.status_code == 404 and needle in r.text, r.text


def test_a_plot_is_drawn_again_only_when_its_study_has_changed(client, study, admin_headers, monkeypatch):
    from app.results import plots
    from app.store import PassiveTrialRecord
    from app.web import results

    monkeypatch.setattr(results, "FRESH_S", 0.0)  # the results read again at every request
    drawn: list[str] = []
    original = plots.accuracy

    def counting(found, fmt):
        drawn.append(fmt)
        return original(found, fmt)

    monkeypatch.setattr(plots, "accuracy", counting)
    url = f"/api/studies/{study.study}/results/accuracy"
    first = client.get(url + ".png", headers=admin_headers).content
    assert client.get(url + ".png", headers=admin_headers).content == first
    client.get(url + ".svg", headers=admin_headers)
    assert drawn == ["png", "svg"]  # each format once: nothing changed between the requests
    trial = PassiveTrialRecord(
        id="late-one", phase="test", block=1, trial=9, left_cues=(1, 1), right_cues=(0, 0),
        correct_side="left", response="right", rt_ms=777.0, deadline_ms=500.0, timed_out=False,
        feedback=False,
    )  # fmt: skip
    client.app.state.store.add_passive_trial(study.sessions[0], trial)  # a participant answered one more
    assert client.get(url + ".png", headers=admin_headers).content != first
    assert drawn == ["png", "svg", "png"]
