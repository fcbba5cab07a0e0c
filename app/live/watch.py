"""A watch run: one episode per strategy, stepped in lockstep on the same world and seed, drawn live.

| piece | what it does |
|---|---|
| `RunSpec` / `LaneSpec` | what to run: scenario, condition, seed, and per lane a strategy (with |
|  | parameters) or a logged episode to replay |
| `Lane` | one episode and its strategy; writes every row to its store sink; keeps live metrics |
| `WatchRun` | the loop, on its own thread: each tick (20 Hz) applies the queued commands, steps every |
|  | lane as often as the speed asks, draws the scene and flushes viser |

Speeds: `1x`, `4x`, `16x` advance simulated time by that multiple of wall time; `max` steps for what is
left of each tick after drawing (as long as the last draw took) and a margin, then draws.

Commands (`WatchRun.command`, from any thread): `pause`, `resume`, `step` (one step of every lane,
paused), `speed`, `restart` (same seed), `new_seed`, `follow` (a lane, or None: back to the overview),
`depth_rays`. Every start or restart is a new session in the store, so each watched run can be found,
exported and replayed later. The loop never runs on the server's event loop; the web layer reads
`snapshot()`, a plain dict rebuilt after every tick.
"""

from __future__ import annotations

import queue
import random
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from app.live.scene import IN_VIEW, REVEALED, RIGHT, UNSEEN, WRONG, LaneView, ObserverScene, lane_colour_hex
from sim.episode import Episode, StepResult
from sim.geometry import wrap_angle
from sim.interface import Classify, Observe
from sim.log import EpisodeLog, end_row, header_row, step_row
from sim.metrics import ETA_MIN_D_M, MetricsAccumulator
from sim.world import Scenario
from strategies.base import Strategy

TICK_HZ = 20.0
SPEEDS: Mapping[str, float | None] = {"1x": 1.0, "4x": 4.0, "16x": 16.0, "max": None}
TICK_MARGIN_S = 0.005  # at "max": time left free in each tick for the server's other threads
SERIES_EVERY_S = 1.0  # one N_v(t) point per simulated second (and one at every classification)
TICK_HISTORY = 4096  # tick durations kept for the benchmark


@dataclass(frozen=True)
class LaneSpec:
    strategy: str  # a registered name, or "replay"
    params: Any = None  # the strategy's parameter instance (None: its defaults)
    params_source: str | None = None  # the uploaded file's name, for the log and the page
    replay: EpisodeLog | None = None  # for "replay": the logged episode to play back
    label: str | None = None

    @property
    def display(self) -> str:
        if self.label:
            return self.label
        return self.strategy + (f" ({self.params_source})" if self.params_source else "")


@dataclass(frozen=True)
class RunSpec:
    scenario: Scenario
    scenario_label: str
    condition: str
    seed: int
    lanes: tuple[LaneSpec, ...]
    known_map: bool = False
    meta: Mapping[str, Any] = field(default_factory=dict)  # kept with each session (uploaded scenario…)


class _Sink(Protocol):
    """The part of a store sink a lane uses."""

    def write(self, row: Mapping[str, Any]) -> None: ...

    def close(self) -> None: ...


class Lane:
    """One strategy's episode. `start` resets it; `step` advances it one step (no-op once done)."""

    def __init__(self, spec: LaneSpec, run: RunSpec, make_strategy: Callable[[LaneSpec], Strategy]) -> None:
        self.spec = spec
        self._run = run
        self._make_strategy = make_strategy
        n = run.scenario.n_targets
        self._index = {t.id: i for i, t in enumerate(run.scenario.targets)}
        self.revealed = np.zeros(n, dtype=bool)
        self.result = np.zeros(n, dtype=np.int64)  # UNSEEN, or RIGHT / WRONG once classified
        self.in_view = np.zeros(n, dtype=bool)

    def start(self, seed: int, sink: _Sink | None) -> None:
        run = self._run
        self.episode = Episode(run.scenario, run.condition, seed, known_map=run.known_map)
        self.obs = self.episode.reset()
        self.strategy = self._make_strategy(self.spec)
        self.strategy.reset(task=self.episode.task, seed=seed)
        header = header_row(self.episode, self.strategy.name, getattr(self.strategy, "params", None))
        self.sink = sink
        if sink is not None:
            sink.write(header)
        self.metrics = MetricsAccumulator(header)
        self.pose = self.episode.start_pose  # drawn by reset() when the scenario has a start region
        self.prev_pose = self.pose  # the pose one step earlier: the view interpolates between the two
        self.mode: str | None = None
        self.done = False
        self.end_reason: str | None = None
        self.error: str | None = None
        self.k = 0
        self.t_s = 0.0
        self.series: list[tuple[float, int]] = [(0.0, 0)]
        self.revealed[:] = False
        self.result[:] = UNSEEN
        self.in_view[:] = False

    def step(self) -> None:
        if self.done:
            return
        if getattr(self.strategy, "exhausted", False):  # a replayed log that ended early: so does its lane
            self._end("stopped")
            return
        try:
            action = self.strategy.act(self.obs)
            result = self.episode.step(action)
        except Exception as exc:
            self.error = f"{type(exc).__name__}: {exc}"
            self._end("stopped")
            return
        row = step_row(result)
        if self.sink is not None:
            self.sink.write(row)
        self.metrics.add(row)
        self._note(result)
        self.obs = result.observation
        if result.done:
            self._end(result.end_reason or "stopped")

    def _note(self, result: StepResult) -> None:
        self.k = result.k + 1
        self.t_s = result.t_s
        self.prev_pose = self.pose
        self.pose = result.pose
        self.mode = result.action.mode
        self.in_view[:] = False
        for tid in result.visible_ids:
            i = self._index.get(tid)
            if i is not None:  # false alarms (`?k.j`) are nobody
                self.in_view[i] = True
        o = result.outcome
        test = result.action.test
        if o is not None and o.accepted and test is not None:
            i = self._index[test.target_id]
            if isinstance(test, Observe):
                self.revealed[i] = True
            elif isinstance(test, Classify):
                self.result[i] = RIGHT if result.truth is not None and result.truth.correct else WRONG
                self.series.append((self.t_s, self.metrics.classified))
        if self.t_s - self.series[-1][0] >= SERIES_EVERY_S - 1e-9:
            self.series.append((self.t_s, self.metrics.classified))

    def _end(self, reason: str) -> None:
        self.done = True
        self.end_reason = reason
        if self.series[-1][0] != self.t_s:
            self.series.append((self.t_s, self.metrics.classified))
        if self.sink is not None:
            self.sink.write(end_row(self.k, self.t_s, reason))
            self.sink.close()
            self.sink = None

    def stop(self) -> None:
        """End an unfinished episode with reason `stopped` (restart, shutdown)."""
        if not self.done:
            self._end("stopped")

    def drawn_pose(self, alpha: float) -> tuple[float, float, float]:
        """The pose a fraction `alpha` of the way from the previous step's to this one's."""
        (x0, y0, a0), (x1, y1, a1) = self.prev_pose, self.pose
        turn = wrap_angle(a1 - a0)
        return (x0 + alpha * (x1 - x0), y0 + alpha * (y1 - y0), a0 + alpha * turn)

    def target_states(self) -> np.ndarray:
        states = np.where(self.in_view, IN_VIEW, UNSEEN)
        states = np.where(self.revealed, REVEALED, states)
        return np.where(self.result != UNSEEN, self.result, states)

    def status(self) -> dict[str, Any]:
        m = self.metrics.metrics(self.end_reason)
        return {
            "strategy": self.spec.strategy,
            "label": self.spec.display,
            "t_s": round(self.t_s, 3),
            "D_m": m.D_m,
            "N_v": m.N_v,
            "N": m.n_targets,
            "correct": m.correct,
            "J": m.J,
            "B_bits": m.B_bits,
            "eta_v": m.eta_v,
            "mode": self.mode,
            "collisions": m.collisions,
            "contact_s": round(m.contact_s, 1),
            "short_path": m.D_m < ETA_MIN_D_M,  # η_v over so short a path is flagged on the page
            "done": self.done,
            "end_reason": self.end_reason,
            "error": self.error,
        }


class WatchRun:
    """The loop of one watch run. `start()` launches its thread; `close()` ends it and its episodes."""

    def __init__(
        self,
        run_id: str,
        spec: RunSpec,
        scene: ObserverScene,
        *,
        make_strategy: Callable[[LaneSpec], Strategy],
        open_session: Callable[[RunSpec, int], tuple[str | None, Callable[[int], _Sink | None]]],
        finish_session: Callable[[str], None] = lambda _sid: None,
        tick_hz: float = TICK_HZ,
    ) -> None:
        self.run_id = run_id
        self.spec = spec
        self.scene = scene
        self._open_session = open_session
        self._finish_session = finish_session
        self.tick_s = 1.0 / tick_hz
        self.lanes = [Lane(ls, spec, make_strategy) for ls in spec.lanes]
        self._commands: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=f"watch-{run_id[:8]}", daemon=True)
        self._lock = threading.Lock()
        self._snapshot: dict[str, Any] = {}
        self.paused = False
        self.speed = "1x"
        self.follow: int | None = None
        self.depth_rays = False
        self.seed = spec.seed
        self.session_id: str | None = None
        self.tick_times_s: deque[float] = deque(maxlen=TICK_HISTORY)
        self.ticks_done = 0
        self.steps_taken = 0  # lockstep steps (each advances every unfinished lane once)
        self.error: str | None = None
        self.created_at = time.time()
        self._due_steps = 0.0
        self._version = 0
        self._draw_s = 0.0  # how long the last draw and publish took

    # ------------------------------------------------------------------------------------------
    def start(self) -> None:
        self._begin(self.seed)
        self._draw()
        self._publish()
        self._thread.start()

    def command(self, cmd: Mapping[str, Any]) -> None:
        """Queue a command (validated by the web layer); the loop applies it at its next tick."""
        self._commands.put(dict(cmd))

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return self._snapshot

    def close(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        self._end_session()

    @property
    def finished(self) -> bool:
        return all(lane.done for lane in self.lanes)

    # ------------------------------------------------------------------------------------------
    def _begin(self, seed: int) -> None:
        self.seed = seed
        self.session_id, sink_for = self._open_session(self.spec, seed)
        for i, lane in enumerate(self.lanes):
            lane.start(seed, sink_for(i))
        self.steps_taken = 0
        self._due_steps = 0.0

    def _end_session(self) -> None:
        for lane in self.lanes:
            lane.stop()
        if self.session_id is not None:
            self._finish_session(self.session_id)
            self.session_id = None

    def _loop(self) -> None:
        next_tick = time.perf_counter()
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                changed = self._apply_commands()
                changed |= self._advance(t0)
                t1 = time.perf_counter()
                if changed or self._moving():
                    self._draw()
                self._publish()
                self._draw_s = time.perf_counter() - t1
            except Exception as exc:
                self.error = f"{type(exc).__name__}: {exc}"
                self.paused = True
                self._publish()
            self.tick_times_s.append(time.perf_counter() - t0)
            self.ticks_done += 1
            next_tick += self.tick_s
            delay = next_tick - time.perf_counter()
            if delay < -self.tick_s:  # fell behind by more than a tick: do not try to catch up
                next_tick = time.perf_counter()
                delay = 0.0
            self._stop.wait(max(0.0, delay))

    def _apply_commands(self) -> bool:
        changed = False
        while True:
            try:
                cmd = self._commands.get_nowait()
            except queue.Empty:
                return changed
            kind = cmd["type"]
            if kind == "pause":
                self.paused = True
            elif kind == "resume":
                self.paused = False
                self._due_steps = 0.0
            elif kind == "step":
                self.paused = True
                changed |= self._step_all()
            elif kind == "speed":
                self.speed = cmd["value"]
                self._due_steps = 0.0
            elif kind in ("restart", "new_seed"):
                self._end_session()
                seed = self.seed if kind == "restart" else random.SystemRandom().randrange(2**31)
                self.scene.clear_trails()
                self._begin(seed)
                changed = True
            elif kind == "follow":
                self.follow = cmd.get("lane")
                changed = True  # draw now: a choice made while paused moves the cameras at once
                if self.follow is None:
                    self.scene.overview()
            elif kind == "depth_rays":
                self.depth_rays = bool(cmd["on"])
                changed = True

    def _step_all(self) -> bool:
        if self.finished:
            return False
        for lane in self.lanes:
            lane.step()
        self.steps_taken += 1
        if self.finished and self.session_id is not None:
            self._finish_session(self.session_id)
        return True

    def _advance(self, t0: float) -> bool:
        if self.paused or self.finished:
            return False
        factor = SPEEDS[self.speed]
        stepped = False
        if factor is None:
            budget_s = self.tick_s - self._draw_s - TICK_MARGIN_S
            while time.perf_counter() - t0 < budget_s and self._step_all():
                stepped = True
            return stepped
        dt = self.spec.scenario.dt_s
        self._due_steps = min(self._due_steps + factor * self.tick_s / dt, 4 * factor * self.tick_s / dt + 1)
        while self._due_steps >= 1.0:
            self._due_steps -= 1.0
            stepped |= self._step_all()
        return stepped

    def _moving(self) -> bool:
        return not (self.paused or self.finished or self.error)

    def _draw(self) -> None:
        # Between steps (1× steps every other tick) the robots are drawn part of the way from the last
        # pose to the current one, so that motion is smooth at the tick rate, one step behind the state.
        alpha = min(1.0, self._due_steps) if self._moving() and SPEEDS[self.speed] is not None else 1.0
        views = [
            LaneView(
                lane.drawn_pose(alpha) if not lane.done else lane.pose,
                lane.target_states(),
                np.asarray(lane.obs.depth_m) if self.depth_rays else None,
            )
            for lane in self.lanes
        ]
        server = self.scene.server
        with server.atomic():
            self.scene.update(views)
            if self.follow is not None and 0 <= self.follow < len(self.lanes):
                self.scene.follow(self.follow, self.lanes[self.follow].pose)
        server.flush()

    def _publish(self) -> None:
        if self.error:
            state = "error"
        elif self.finished:
            state = "finished"
        else:
            state = "paused" if self.paused else "running"
        t_s = max((lane.t_s for lane in self.lanes), default=0.0)
        snapshot = {
            "run_id": self.run_id,
            "session_id": self.session_id,
            "state": state,
            "error": self.error,
            "speed": self.speed,
            "follow": self.follow,
            "depth_rays": self.depth_rays,
            "scenario": self.spec.scenario_label,
            "condition": self.spec.condition,
            "seed": self.seed,
            "seed_text": str(self.seed),  # a 128-bit seed whole: a browser's JSON numbers are doubles
            "t_s": round(t_s, 3),
            "horizon_s": self.lanes[0].episode.resolved.horizon_s if self.lanes else None,
            "lanes": [lane.status() | {"colour": lane_colour_hex(i)} for i, lane in enumerate(self.lanes)],
            # the series are append-only lists; the web layer sends each observer what it has not seen
            "series": [list(lane.series) for lane in self.lanes],
        }
        with self._lock:
            if {k: v for k, v in self._snapshot.items() if k != "version"} == snapshot:
                return  # nothing changed (paused, finished): observers are pushed nothing new
            self._version += 1
            self._snapshot = {"version": self._version, **snapshot}
