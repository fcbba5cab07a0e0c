"""`create_app(settings)`: the FastAPI app with its store, live runs and uploads on `app.state` (read by
the routes through app.web.deps).

On start (the lifespan): open the store (migrating it to the current schema), set up the hash of the
experimenter token, close what a crash of this process left open (`recover_after_crash`), warm the sensing
kernels in the background. On stop (SIGINT or SIGTERM, through
uvicorn): stop the fit jobs' runner (a running fit is killed and marked interrupted), close every run
(unfinished episodes end with `stopped`, rows are committed, viser servers stop and free their ports),
then close the store.

Errors: each refusal of the study runner and the hunts answers its own status (app.web.errors, registered
here); an unexpected exception answers 500 with `{"detail": "internal error"}`: no stack trace and no path
reaches a client (the server's log has them).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, WebSocket
from fastapi.concurrency import run_in_threadpool
from fastapi.staticfiles import StaticFiles
from sqlalchemy.engine import make_url

import sim
from app.live.hunts import Hunts
from app.live.manager import AnonymousLimits, RunManager
from app.results.jobs import FitJobRunner
from app.store import Store, database_url_for
from app.store.engine import is_memory_sqlite
from app.study.runner import StudyRunner
from app.study.steps.active import CRASH_END_REASON, ActiveTrialSpec
from app.web import data, errors, fits, pages, results, runs, studies, study
from app.web.auth import ensure_admin_token
from app.web.bodies import BodyLimit
from app.web.caching import NoStore
from app.web.deps import get_runs
from app.web.origin import SameOriginWrites
from app.web.relay import FIRST_PERSON_VIEW, OBSERVER_VIEW, relay_viser
from app.web.routing import InstanceCookie
from app.web.settings import Settings, default_settings
from app.web.sockets import SocketLimit
from app.web.uploads import Uploads

log = logging.getLogger("treasurehunt.web")


def _warm_up() -> None:
    """Run a few steps once so the first watched run does not pay for imports and kernel loading."""
    from sim.episode import Episode
    from sim.runner import run_episode
    from sim.scenario import load_scenario
    from strategies.registry import make_strategy

    try:
        run_episode(Episode(load_scenario("lab-1"), "fog", 0), make_strategy("adaptive-switch"), max_steps=20)
    except Exception:
        log.exception("warm-up failed")


def recover_after_crash(store: Store, runner: StudyRunner, worker_id: str) -> None:
    """Close what a crash (or kill) of this process left open, before serving: its watch sessions' open
    episodes end `crashed` and the sessions are finished; its participants' hunts are recovered by the
    study runner (`StudyRunner.recover_after_crash`). Another process's (another worker id) are left."""
    for session in store.unfinished_sessions("watch"):
        if (session.meta or {}).get("worker", "") != worker_id:
            continue
        ended = store.end_open_episodes(session.id, CRASH_END_REASON)
        store.finish_session(session.id)
        log.warning(
            "watch session %s was cut by a crash: episodes %s end %r", session.id, ended, CRASH_END_REASON
        )
    for participant, index in runner.recover_after_crash():
        log.warning("participant %s: hunt (episode %d) was cut when the server stopped", participant, index)


def create_app(settings: Settings | None = None, *, warm_hunt_workers: bool = False) -> FastAPI:
    """The app. `warm_hunt_workers`: start the hunts' worker processes at once (`serve` does), not at the
    first participant's hunt."""
    settings = settings or default_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        url = database_url_for(settings.data_dir, settings.database_url)
        store = await run_in_threadpool(Store, url)
        app.state.store = store
        app.state.admin_token_hash, app.state.new_admin_token = ensure_admin_token(
            store, settings.admin_token
        )
        limits = AnonymousLimits(
            settings.anonymous_runs_per_client,
            settings.anonymous_starts_per_window,
            settings.anonymous_start_window_s,
        )
        run_manager = RunManager(
            store, max_runs=settings.max_runs, run_id_prefix=settings.worker_id, limits=limits
        )
        app.state.runs = run_manager
        app.state.uploads = Uploads()
        await run_in_threadpool(studies.ensure_demo_study, store)
        runner = StudyRunner(store, worker_id=settings.worker_id)
        app.state.study_runner = runner
        await run_in_threadpool(recover_after_crash, store, runner, settings.worker_id)

        def hunt_lost(participant_id: str, spec: ActiveTrialSpec) -> None:
            # its worker died: the log ends after the last committed step, then on_interrupt applies
            store.end_open_episodes(spec.session_id, "stopped", [spec.episode_index])
            runner.hunt_lost(participant_id, spec.episode_index)

        hunts = await run_in_threadpool(
            lambda: Hunts(
                store,
                url,
                workers=settings.hunt_worker_count,
                on_done=runner.active_done,
                on_lost=hunt_lost,
                name=settings.worker_id or "hunts",
            )
        )
        app.state.hunts = hunts
        # a study's fits, in child processes that open the database themselves: not an in-memory one
        fit_jobs = (
            None
            if is_memory_sqlite(make_url(url))
            else FitJobRunner(
                store,
                url,
                runner=settings.worker_id or "main",
                workers=settings.fit_workers,
                dask_address=settings.fit_dask_address,
            )
        )
        if fit_jobs is not None:
            await run_in_threadpool(fit_jobs.start)
        app.state.fit_jobs = fit_jobs
        threading.Thread(target=_warm_up, name="warm-up", daemon=True).start()
        if warm_hunt_workers:
            threading.Thread(target=hunts.warm, name="hunt-workers", daemon=True).start()
        try:
            yield
        finally:
            if fit_jobs is not None:
                await run_in_threadpool(fit_jobs.stop)
            await run_in_threadpool(run_manager.close)
            await run_in_threadpool(hunts.close)
            await run_in_threadpool(store.close)

    app = FastAPI(
        title="Treasure Hunt Lab",
        version=sim.__version__,
        description="Watch robot strategies hunt for treasure side by side; collect and export sessions.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.results_cache = results.StudyResultsCache()  # summaries of ended hunts, for /admin's results
    app.add_middleware(SameOriginWrites, allowed_origins=settings.allowed_origins)
    # every body bounded before a byte of it is read (app.web.bodies)
    app.add_middleware(BodyLimit, settings=settings)
    app.add_middleware(NoStore)  # outside the Origin check: a refusal is not kept either
    # outermost: a refused write is pinned too (behind a proxy, docs/app.md "Several app instances")
    app.add_middleware(InstanceCookie, worker_id=settings.worker_id)
    # websockets per client address: before anything else reads a handshake (app.web.sockets)
    app.add_middleware(SocketLimit, per_client=settings.websockets_per_client)
    app.include_router(pages.router)
    app.include_router(runs.router)
    app.include_router(data.router)
    app.include_router(study.router)
    app.include_router(results.router)
    app.include_router(fits.router)
    app.include_router(studies.router)
    app.mount("/static", StaticFiles(directory=settings.static_dir), name="static")
    for kind, handler in errors.HANDLERS.items():
        app.add_exception_handler(kind, handler)

    @app.websocket("/ws/viser/{scene_id}")
    async def viser_socket(websocket: WebSocket, scene_id: str) -> None:
        async def resolve(sid: str, ws: WebSocket) -> int | None:
            run = get_runs(ws).get(sid)
            if run is None or not runs.may_watch(ws, run):  # a replay: the experimenter's only
                return None
            return get_runs(ws).viser_port(sid)

        await relay_viser(websocket, scene_id, resolve, settings.allowed_origins, OBSERVER_VIEW)

    @app.websocket("/ws/study/{study_id}/viser")
    async def participant_view_socket(websocket: WebSocket, study_id: str) -> None:
        # the participant's cookie is checked by the resolver; the nonce binds the viser client to them
        await relay_viser(
            websocket, study_id, study.resolve_participant_view, settings.allowed_origins, FIRST_PERSON_VIEW
        )

    return app
