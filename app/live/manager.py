"""The live runs of one app process: each watch run with its own loopback viser server.

| call | what |
|---|---|
| `create(spec, client=...)` | start a viser server on 127.0.0.1 (a free port), draw the worlds, start |
|  | the loop; returns the run and its control token |
| `get(run_id)`, `viser_port(run_id)` | look a run up (the relay asks for the port of a run id) |
| `may_control(run_id, token)` | whether a token is the one returned when the run started |
| `close_run(run_id)`, `close()` | end runs: unfinished episodes get an end row `stopped`, rows are |
|  | committed, viser servers stop and free their ports |

A watch run gets a viser server of its own because everything on a server's `server.scene` reaches
every client of that server: a run's observers share its scene, and nobody else's. Run ids are 128 random
bits: knowing one lets a browser watch that run; controlling it (commands, stopping) takes the control
token returned at its start (192 random bits, kept here only as a hash) or the experimenter's token.

Capacity: at most `max_runs` runs live at once (each is a thread and a viser server). A run started
without the experimenter token is anonymous (`client` names who asked, e.g. their address): a client has
at most `limits.live_per_client` anonymous runs live and starts at most `limits.starts_per_window` in
`limits.window_s`. When a new run would pass a cap, the oldest finished run under that cap is closed; an
experimenter's run (`client=None`) may also close the oldest anonymous run, finished or not, so that
anonymous runs never refuse the experimenter. Otherwise the start is refused (`TooManyRuns`).
Anonymous runs are stored as sessions of source `anonymous`, apart from the lab's.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import io
import secrets
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import viser

from app.live.scene import ObserverScene
from app.live.watch import LaneSpec, RunSpec, WatchRun
from app.store import EpisodeSink, Store
from sim.episode import Episode
from strategies.base import Strategy


class TooManyRuns(RuntimeError):
    def __init__(self, message: str, retry_after_s: float | None = None) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


@dataclass(frozen=True)
class AnonymousLimits:
    """What one client may start without the experimenter token (docs/app.md, Security)."""

    live_per_client: int = 2
    starts_per_window: int = 12
    window_s: float = 300.0


@dataclass
class _Entry:
    run: WatchRun
    server: viser.ViserServer
    client: str | None  # who started it without the experimenter token; None: the experimenter
    control_sha256: str


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def _quiet_viser_server() -> viser.ViserServer:
    """A viser server on a free loopback port; its banner (which prints the loopback URL) is not shown:
    browsers reach it only through the app's relay."""
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False, label="Treasure Hunt Lab")
    server.gui.configure_theme(show_share_button=False, show_logo=False)
    server.gui.main_panel.minimize()  # the page beside the view has the controls and metrics
    return server


def _strategy_for(spec: LaneSpec) -> Strategy:
    from strategies.base import ReplayStrategy
    from strategies.registry import make_strategy

    if spec.replay is not None:
        return ReplayStrategy(spec.replay)
    return make_strategy(spec.strategy, params=spec.params)


class RunManager:
    def __init__(
        self,
        store: Store | None,
        *,
        max_runs: int = 4,
        run_id_prefix: str = "",
        make_strategy: Callable[[LaneSpec], Strategy] | None = None,
        limits: AnonymousLimits | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self._store = store
        self.max_runs = max_runs
        self.limits = limits or AnonymousLimits()
        self._clock = clock
        self._prefix = f"{run_id_prefix}-" if run_id_prefix else ""
        self._make_strategy = make_strategy or _strategy_for
        self._runs: dict[str, _Entry] = {}
        self._starts: dict[str, deque[float]] = {}  # client → clock times of their recent anonymous starts
        self._lock = threading.Lock()

    # ------------------------------------------------------------------------------------------
    def create(self, spec: RunSpec, *, client: str | None = None) -> tuple[WatchRun, str]:
        """Start a run for `client` (None: the experimenter); the run and its control token."""
        with self._lock:
            now = self._clock()
            if client is not None:
                self._make_room_for(client, now)
            self._make_room(client)
            run_id = self._prefix + secrets.token_hex(16)
            token = secrets.token_urlsafe(24)
            server = _quiet_viser_server()
            try:
                # an episode built only to read the sensors in effect (after fog) for the drawing
                probe = Episode(spec.scenario, spec.condition, spec.seed)
                task = probe.task
                scene = ObserverScene(
                    server,
                    spec.scenario,
                    [lane.display for lane in spec.lanes],
                    passive_radius_m=task.passive.radius_m,
                    passive_angle_rad=task.passive.angle_rad,
                    active_radius_m=task.active.radius_m,
                    active_angle_rad=task.active.angle_rad,
                    fog_radius_m=probe.resolved.fog_radius_m if probe.condition.fog else None,
                    depth_angles_rad=task.depth_angles_rad,
                )
                source = "lab" if client is None else "anonymous"
                run = WatchRun(
                    run_id,
                    spec,
                    scene,
                    make_strategy=self._make_strategy,
                    open_session=lambda spec, seed: self._open_session(spec, seed, source),
                    finish_session=self._finish_session,
                )
                run.start()
            except BaseException:
                server.stop()
                raise
            self._runs[run_id] = _Entry(run, server, client, _digest(token))
            if client is not None:
                self._starts.setdefault(client, deque()).append(now)
            return run, token

    def get(self, run_id: str) -> WatchRun | None:
        with self._lock:
            entry = self._runs.get(run_id)
        return entry.run if entry else None

    def may_control(self, run_id: str, token: str | None) -> bool:
        with self._lock:
            entry = self._runs.get(run_id)
        return (
            entry is not None
            and token is not None
            and hmac.compare_digest(_digest(token), entry.control_sha256)
        )

    def viser_port(self, run_id: str) -> int | None:
        with self._lock:
            entry = self._runs.get(run_id)
        return entry.server.get_port() if entry else None

    def viser_servers(self) -> list[viser.ViserServer]:
        with self._lock:
            return [entry.server for entry in self._runs.values()]

    def runs(self) -> list[WatchRun]:
        with self._lock:
            return [entry.run for entry in self._runs.values()]

    def close_run(self, run_id: str) -> bool:
        with self._lock:
            return self._close_locked(run_id)

    def close(self) -> None:
        with self._lock:
            for run_id in list(self._runs):
                self._close_locked(run_id)

    # ------------------------------------------------------------------------------------------
    def _make_room_for(self, client: str, now: float) -> None:
        """The anonymous client's own caps: starts in the window, runs live."""
        limits = self.limits
        for who in list(self._starts):  # forget starts that left the window
            starts = self._starts[who]
            while starts and starts[0] <= now - limits.window_s:
                starts.popleft()
            if not starts:
                del self._starts[who]
        starts = self._starts.get(client, ())
        if len(starts) >= limits.starts_per_window:
            wait_s = starts[0] + limits.window_s - now
            raise TooManyRuns(
                f"{len(starts)} runs were started from {client} in the last {limits.window_s:g} s, the limit "
                f"without the experimenter token; try again in {wait_s:.0f} s",
                retry_after_s=wait_s,
            )
        mine = [e for e in self._runs.values() if e.client == client]
        if len(mine) < limits.live_per_client:
            return
        done = sorted((e.run for e in mine if e.run.finished), key=lambda r: r.created_at)
        if not done:
            raise TooManyRuns(
                f"{len(mine)} runs started from {client} are live (the limit without the experimenter token "
                f"is {limits.live_per_client}) and none has finished; stop one first"
            )
        self._close_locked(done[0].run_id)

    def _make_room(self, client: str | None) -> None:
        """The process's cap: close the oldest finished anonymous run; for the experimenter, then the
        oldest anonymous run, then their own oldest finished one."""
        if len(self._runs) < self.max_runs:
            return
        entries = sorted(self._runs.values(), key=lambda e: e.run.created_at)
        anonymous = [e for e in entries if e.client is not None]
        order = [e for e in anonymous if e.run.finished]
        if client is None:
            order += [e for e in anonymous if not e.run.finished]
            order += [e for e in entries if e.client is None and e.run.finished]
        if not order:
            raise TooManyRuns(
                f"{len(self._runs)} runs are live (the limit is {self.max_runs}) and none can be closed "
                "for this one; stop one first"
            )
        self._close_locked(order[0].run.run_id)

    def _close_locked(self, run_id: str) -> bool:
        entry = self._runs.pop(run_id, None)
        if entry is None:
            return False
        try:
            entry.run.close()
        finally:
            with contextlib.redirect_stdout(io.StringIO()):
                entry.server.stop()
        return True

    def _open_session(
        self, spec: RunSpec, seed: int, source: str
    ) -> tuple[str | None, Callable[[int], EpisodeSink | None]]:
        if self._store is None:
            return None, lambda _i: None
        meta = {
            "scenario": spec.scenario.id,
            "scenario_label": spec.scenario_label,
            "condition": spec.condition,
            "seed": seed,
            "known_map": spec.known_map,
            "strategies": [
                {"name": lane.strategy, "label": lane.display, "params_source": lane.params_source}
                for lane in spec.lanes
            ],
            **spec.meta,
            "worker": self._prefix.rstrip("-"),  # whose restart closes it after a crash (app.web.factory)
        }
        label = f"watch {spec.scenario_label} {spec.condition} seed {seed}: " + ", ".join(
            lane.display for lane in spec.lanes
        )
        session_id = self._store.create_session("watch", label, meta, source=source)
        return session_id, lambda i: self._store.episode_sink(session_id, i)

    def _finish_session(self, session_id: str) -> None:
        if self._store is not None:
            self._store.finish_session(session_id)
