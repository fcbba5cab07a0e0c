"""A study's plots (app/results/plots.py): real PNG and SVG files, the CSV of what each shows, and the
trajectory panels' boxes inside the image, one per participant."""

from __future__ import annotations

import csv
import io

import pytest
from PIL import Image

from app.results import plots
from app.results.study import HUNT_COLUMNS, PASSIVE_COLUMNS, study_results
from sim.scenario import load_scenario
from tests.app.results.helpers import build_study


@pytest.fixture
def results(store):
    return study_results(store, build_study(store, n=4).study)


def _png(data: bytes) -> Image.Image:
    image = Image.open(io.BytesIO(data))
    image.load()
    assert image.format == "PNG"
    return image


def _rows(data: bytes) -> list[list[str]]:
    return list(csv.reader(io.StringIO(data.decode("utf-8"))))


def test_each_plot_is_a_png_and_an_svg(results):
    for draw in (plots.accuracy, plots.rt, plots.hunts):
        image = _png(draw(results, "png"))
        assert image.width >= 600 and image.height >= 400
        assert sum(1 for n in image.convert("L").histogram() if n) > 10  # something is drawn, not a blank
        assert draw(results, "svg").lstrip().startswith(b"<?xml") and b"<svg" in draw(results, "svg")


def test_each_plot_s_csv_is_the_data_it_shows(results):
    header, *rows = _rows(plots.plot_csv(results, "accuracy"))
    assert tuple(header) == PASSIVE_COLUMNS and len(rows) == len(results.passive)
    header, *rows = _rows(plots.plot_csv(results, "rt"))
    assert header == ["group", "phase", "deadline_ms", "rt_ms"]
    assert len(rows) == sum(len(v) for v in results.rts.values())
    header, *rows = _rows(plots.plot_csv(results, "hunts"))
    assert tuple(header) == HUNT_COLUMNS and len(rows) == len(results.hunts)
    header, *rows = _rows(plots.plot_csv(results, "trajectories-fog"))
    fog = [p for h, p in zip(results.hunts, results.hunt_paths, strict=True) if h["condition"] == "fog"]
    assert len(rows) == sum(len(p) for p in fog) and header[-2:] == ["x_m", "y_m"]
    with pytest.raises(KeyError):
        plots.plot_csv(results, "nothing")


def test_the_trajectory_panels_are_one_per_participant_inside_the_image(results):
    figure = plots.trajectories(results, "fog", {"lab-1": load_scenario("lab-1")})
    image = _png(figure.image)
    assert (image.width, image.height) == (figure.width_px, figure.height_px)
    participants = sorted({h["participant_id"] for h in results.hunts if h["condition"] == "fog"})
    assert sorted(a[0] for a in figure.areas) == participants
    for _, session, episode, x0, y0, x1, y1 in figure.areas:
        assert 0 <= x0 < x1 <= image.width and 0 <= y0 < y1 <= image.height
        hunt = next(h for h in results.hunts if h["session_id"] == session and h["episode"] == episode)
        assert hunt["condition"] == "fog"
    boxes = [a[3:] for a in figure.areas]
    assert len(set(boxes)) == len(boxes)  # no two panels share a box


def test_a_study_without_data_draws_a_plot_that_says_so(store):
    empty = study_results(store, store.create_study("empty"))
    for draw in (plots.accuracy, plots.rt, plots.hunts):
        assert _png(draw(empty, "png")).width > 0
    assert plots.trajectories(empty, "fog", {}).areas == ()
