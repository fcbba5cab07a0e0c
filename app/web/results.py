"""A study's results for the experimenter (app.results); every route needs the experimenter token.

| route | what |
|---|---|
| `GET /api/studies/{id}/results` | the counts, the passive table, every hunt's row, the plots' names |
| `GET /api/studies/{id}/results/{plot}.png`, `.svg` | a plot (app.results.plots): `accuracy`, `rt`, |
|  | `hunts`, `trajectories-<condition>` |
| `GET /api/studies/{id}/results/{plot}.csv` | the data that plot shows |
| `GET /api/studies/{id}/results/trajectories-<condition>.areas` | the trajectory panels' pixel boxes, |
|  | each with its participant, session and episode (the page's image map: a click replays it) |

The results are read again at most every `FRESH_S` seconds per study (a page asks for the table and its
plots at once); a hunt that has ended is summarised once (`app.results.study.ResultsCache`); a plot is drawn
again only when what it shows has changed (`StudyResultsCache.image`).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response
from pydantic import BaseModel, ConfigDict
from starlette.requests import HTTPConnection

from app.results.study import CONDITION_ORDER, ResultsCache, StudyResults, study_results
from app.store import Store
from app.web.auth import AdminDep
from app.web.deps import StoreDep
from app.web.downloads import download
from app.web.errors import ERROR_RESPONSES

router = APIRouter(prefix="/api/studies", responses=ERROR_RESPONSES)
FRESH_S = 3.0
MAX_IMAGES = 64  # plots kept (a study has 4-7; each a few hundred kB)
PLOTS = ("accuracy", "rt", "hunts")


class PngResponse(Response):
    media_type = "image/png"


class SvgResponse(Response):
    media_type = "image/svg+xml"


class CsvResponse(Response):
    media_type = "text/csv"


class StudyResultsCache:
    """The app's `ResultsCache`, each study's latest results with the time they were read, and the plots
    drawn from them: an image is drawn again only when its study's results have changed
    (`StudyResults.fingerprint`), so a page opened on a study nobody added to since is answered at once."""

    def __init__(self, max_images: int = MAX_IMAGES) -> None:
        self.hunts = ResultsCache()
        self._lock = threading.Lock()
        self._reading: dict[str, threading.Lock] = {}  # one read of a study at a time: the others wait for it
        self._recent: dict[str, tuple[float, StudyResults]] = {}
        self._fingerprints: dict[int, str] = {}  # id(results) -> its fingerprint, for the latest results
        self._images: OrderedDict[tuple[str, str, str], tuple[str, bytes]] = OrderedDict()
        self.max_images = max_images

    def image(self, study_id: str, results: StudyResults, plot: str, fmt: str, draw) -> bytes:
        """The plot's image for these results: the one drawn before when they have not changed."""
        with self._lock:
            fingerprint = self._fingerprints.get(id(results))
        if fingerprint is None:
            fingerprint = results.fingerprint()
        key = (study_id, plot, fmt)
        with self._lock:
            kept = self._images.get(key)
            if kept is not None and kept[0] == fingerprint:
                self._images.move_to_end(key)
                return kept[1]
        image = draw()
        with self._lock:
            self._images[key] = (fingerprint, image)
            self._images.move_to_end(key)
            while len(self._images) > self.max_images:
                self._images.popitem(last=False)
        return image

    def results(self, store: Store, study_id: str) -> StudyResults:
        from app.store import UnknownStudy

        with self._lock:
            reading = self._reading.setdefault(study_id, threading.Lock())
        with reading:  # a page asks for the table and every plot at once: they share one read
            with self._lock:
                recent = self._recent.get(study_id)
            if recent is not None and time.monotonic() - recent[0] < FRESH_S:
                # a robots job that has just finished is shown at once (it changes the hunts plot)
                robots = recent[1].robots
                if (robots or {}).get("job") == store.latest_done_fit_job_id(study_id, "robots"):
                    return recent[1]
            try:
                results = study_results(store, study_id, self.hunts)
            except UnknownStudy:
                raise HTTPException(404, f"no study {study_id!r}") from None
            fingerprint = results.fingerprint()
            with self._lock:
                before = self._recent.get(study_id)
                if before is not None:
                    self._fingerprints.pop(id(before[1]), None)
                self._recent[study_id] = (time.monotonic(), results)
                self._fingerprints[id(results)] = fingerprint
            return results


def get_results_cache(conn: HTTPConnection) -> StudyResultsCache:
    return conn.app.state.results_cache


CacheDep = Annotated[StudyResultsCache, Depends(get_results_cache)]


def _plots(results: StudyResults) -> list[str]:
    seen = {h["condition"] for h in results.hunts}
    return [*PLOTS, *(f"trajectories-{c}" for c in CONDITION_ORDER if c in seen)]


class StudyRef(BaseModel):
    id: str
    name: str


class StudyResultsOut(BaseModel):
    """app.results.study.StudyResults: `people` (the counts), `passive` (a row per group × phase ×
    deadline: `PASSIVE_COLUMNS`), `hunts` (a row per hunt: `HUNT_COLUMNS`), `plots` (their names), `robots`
    (the latest `robots` job: its id, time, strategies and their means per condition family; or null)."""

    model_config = ConfigDict(extra="allow")
    study: StudyRef
    people: dict[str, Any]
    passive: list[dict[str, Any]]
    hunts: list[dict[str, Any]]
    plots: list[str]
    robots: dict[str, Any] | None = None


class PanelOut(BaseModel):
    participant_id: str
    session_id: str
    episode: int
    x0: int  # the panel's box in the image's pixels (from its top left)
    y0: int
    x1: int
    y1: int


class AreasOut(BaseModel):
    width_px: int
    height_px: int
    areas: list[PanelOut]


@router.get("/{study_id}/results", response_model=StudyResultsOut)
async def results(_: AdminDep, store: StoreDep, cache: CacheDep, study_id: str) -> dict[str, Any]:
    found = await run_in_threadpool(cache.results, store, study_id)
    return {**found.as_dict(), "plots": _plots(found)}


def _maps(results: StudyResults) -> dict[str, Any]:
    """The worlds of the hunts, by scenario id (a world that is not shipped is drawn without its map)."""
    from sim.scenario import ScenarioError, load_scenario

    maps: dict[str, Any] = {}
    for scenario_id in {h["scenario_id"] for h in results.hunts}:
        try:
            maps[scenario_id] = load_scenario(scenario_id)
        except (ScenarioError, OSError, ValueError):
            continue
    return maps


def _known(found: StudyResults, plot: str) -> None:
    known = _plots(found)
    if plot not in known:
        raise HTTPException(404, {"message": f"no plot {plot!r} for this study", "known": known})


def _image(
    store: Store, cache: StudyResultsCache, study_id: str, plot: str, fmt: Literal["png", "svg"]
) -> bytes:
    from app.results import plots

    found = cache.results(store, study_id)
    _known(found, plot)
    if plot.startswith("trajectories-"):
        condition = plot.removeprefix("trajectories-")
        return cache.image(
            study_id, found, plot, fmt, lambda: plots.trajectories(found, condition, _maps(found), fmt).image
        )
    draw = {"accuracy": plots.accuracy, "rt": plots.rt, "hunts": plots.hunts}[plot]
    return cache.image(study_id, found, plot, fmt, lambda: draw(found, fmt))


@router.get(
    "/{study_id}/results/{plot}.png",
    response_class=PngResponse,
    responses=download(PngResponse, "the plot, as PNG (app.results.plots)"),
)
async def plot_png(_: AdminDep, store: StoreDep, cache: CacheDep, study_id: str, plot: str) -> PngResponse:
    return PngResponse(await run_in_threadpool(_image, store, cache, study_id, plot, "png"))


@router.get(
    "/{study_id}/results/{plot}.svg",
    response_class=SvgResponse,
    responses=download(SvgResponse, "the plot, as SVG (app.results.plots)"),
)
async def plot_svg(_: AdminDep, store: StoreDep, cache: CacheDep, study_id: str, plot: str) -> SvgResponse:
    return SvgResponse(await run_in_threadpool(_image, store, cache, study_id, plot, "svg"))


@router.get(
    "/{study_id}/results/{plot}.csv",
    response_class=CsvResponse,
    responses=download(CsvResponse, "the data the plot shows, as CSV (app.results.plots)"),
)
async def plot_csv(_: AdminDep, store: StoreDep, cache: CacheDep, study_id: str, plot: str) -> CsvResponse:
    from app.results import plots

    def build() -> bytes:
        found = cache.results(store, study_id)
        _known(found, plot)
        return plots.plot_csv(found, plot)

    return CsvResponse(await run_in_threadpool(build))


@router.get("/{study_id}/results/{plot}.areas", response_model=AreasOut)
async def plot_areas(
    _: AdminDep, store: StoreDep, cache: CacheDep, study_id: str, plot: str
) -> dict[str, Any]:
    from app.results import plots

    def build() -> dict[str, Any]:
        found = cache.results(store, study_id)
        _known(found, plot)
        if not plot.startswith("trajectories-"):
            raise HTTPException(404, f"{plot!r} has no areas: only the trajectory plots do")
        width, height, areas = plots.trajectory_areas(found, plot.removeprefix("trajectories-"))
        keys = ("participant_id", "session_id", "episode", "x0", "y0", "x1", "y1")
        return {
            "width_px": width,
            "height_px": height,
            "areas": [dict(zip(keys, a, strict=True)) for a in areas],
        }

    return await run_in_threadpool(build)
