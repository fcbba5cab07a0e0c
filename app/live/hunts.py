"""The participants' hunts as the web app sees them: in this process, or spread over worker processes.

| part | what |
|---|---|
| `LocalHunts` (app.live.local_hunts) | hunts in the process that holds it: a `ParticipantHub` (its |
|                  | loopback viser server and 30 Hz frame loop) and the calls the web app makes, by |
|                  | participant id; what a hunt tells (its HUD, its end) goes to two callbacks |
| `worker_main`, `WorkerProcess` (app.live.workers) | a worker process (its own store connection, a |
|                  | `LocalHunts`, and a pipe to the app), and the app's end of one: starts it, calls it, |
|                  | reads what it tells, sees it die |
| `Hunts` (here) | what the routes use: routes each participant to a worker (or to a `LocalHunts` here |
|                  | when `workers=0`), keeps their latest HUD and the HUD listeners of their sockets, |
|                  | and handles a worker's death |
Why workers: one Python process runs one core at a time (the GIL), and at 20 participants the steps,
the per-client scenes, viser's serialisation and compression and the relay's byte pumping all compete for
it (a frame's p99 was 54 ms, with every hunt in the app's process: docs/app.md, "Participants at once").
A worker holds the hunts it was given — their episodes, viser server, frame loop and store sink — and the
app process keeps the HTTP routes, the relay and the study runner.
The relay connects a participant's viser socket to the port of their worker (`view_target`), and their
key messages go down the worker's pipe.

Routing: a participant is given a worker the first time they need one (their viser socket or their hunt's
start): the live worker with the fewest running hunts (then the fewest participants), a new one only when
every live worker already has hunts (so a test or a pilot with one participant starts one process). They
keep it while it lives.

A worker that dies (killed, out of memory) is seen by its pipe closing: each of its running hunts gets an
end row `stopped` after its last committed step (its sink commits every second and at the end, so at
most the last second of steps is lost), the study runner applies the protocol's `on_interrupt`
(`on_lost`), the participant's sockets are told `ended: stopped`, and a new worker is started in its place
(after 1 s, doubling up to 30 s while starts keep failing).

The pipe's messages: app.live.workers.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from sqlalchemy.engine import make_url

from app.live.local_hunts import LocalHunts
from app.live.participants import ParticipantHub
from app.live.workers import CALL_TIMEOUT_S, HuntsUnavailable, WorkerProcess
from app.store import Store
from app.store.engine import is_memory_sqlite
from app.study.steps.active import ActiveTrialSpec

__all__ = ["Hunts", "HuntsUnavailable"]

log = logging.getLogger("treasurehunt.hunts")

HudListener = Callable[[dict[str, Any]], None]
RESTART_DELAY_S = (1.0, 30.0)  # first delay, cap (doubling while restarts fail)


class Hunts:
    """The participants' hunts (module docstring). `on_done(participant, episode_index)`: a hunt ended by
    itself; `on_lost(participant, spec)`: a hunt's worker died under it (its log is not ended yet)."""

    def __init__(
        self,
        store: Store,
        database_url: str,
        *,
        workers: int,
        on_done: Callable[[str, int], None],
        on_lost: Callable[[str, ActiveTrialSpec], None],
        name: str = "",
    ) -> None:
        if workers and is_memory_sqlite(make_url(database_url)):
            log.warning("an in-memory SQLite store cannot be shared with worker processes: hunts run here")
            workers = 0
        self._store = store
        self._url = database_url
        self._on_done_cb, self._on_lost_cb = on_done, on_lost
        self._name = name or "hunts"
        self._lock = threading.RLock()
        self._slots: list[WorkerProcess | None] = [None] * workers
        self._restart_delay_s = [RESTART_DELAY_S[0]] * workers
        self._local: LocalHunts | None = None
        if not workers:
            self._local = LocalHunts(store, on_done=self._done, on_hud=self._hud)
        self._where: dict[str, WorkerProcess | LocalHunts] = {}  # participant → who holds their hunt
        self._running: dict[str, ActiveTrialSpec] = {}  # participant → spec of their running hunt
        self._last_hud: dict[str, dict[str, Any]] = {}
        self._listeners: dict[str, list[HudListener]] = {}
        self._closed = False
        self.restarts = 0  # workers started again after a death (for tests and the log)

    @property
    def workers(self) -> int:
        return len(self._slots)

    @property
    def local_hub(self) -> ParticipantHub | None:
        """The in-process hub when `workers=0` (tests look inside it), else None."""
        return None if self._local is None else self._local.hub

    # -- workers ------------------------------------------------------------------------------------
    def _spawn(self, slot: int) -> WorkerProcess:
        worker = WorkerProcess(
            slot,
            self._url,
            f"{self._name}-worker{slot}",
            on_hud=self._hud,
            on_done=self._done,
            on_death=self._death,
        )
        self._slots[slot] = worker
        return worker

    def warm(self) -> None:
        """Start every worker now (a server does at start: the first participant then waits for none)."""
        with self._lock:
            for slot, worker in enumerate(self._slots):
                if worker is None and not self._closed:
                    self._spawn(slot)

    def _live(self) -> list[WorkerProcess]:
        return [w for w in self._slots if w is not None and w.alive]

    def _choose(self) -> WorkerProcess | LocalHunts:
        """A holder for a participant without one (module docstring: Routing). Called under the lock."""
        if self._local is not None:
            return self._local
        if self._closed:
            raise HuntsUnavailable("the server is stopping")
        running = {id(w): 0 for w in self._live()}
        assigned = dict(running)
        for participant, holder in self._where.items():
            if id(holder) in running:
                assigned[id(holder)] += 1
                running[id(holder)] += participant in self._running
        live = sorted(self._live(), key=lambda w: (running[id(w)], assigned[id(w)], w.slot))
        if live and running[id(live[0])] == 0:
            return live[0]
        empty = [slot for slot, w in enumerate(self._slots) if w is None]
        if empty:
            return self._spawn(empty[0])
        if live:
            return live[0]
        raise HuntsUnavailable("every hunt worker is restarting: try again in a few seconds")

    def _holder(self, participant_id: str, *, assign: bool) -> WorkerProcess | LocalHunts | None:
        with self._lock:
            holder = self._where.get(participant_id)
            if holder is not None and (isinstance(holder, LocalHunts) or holder.alive):
                return holder
            if not assign:
                return None
            holder = self._choose()
            self._where[participant_id] = holder
            return holder

    @staticmethod
    def _call(holder: WorkerProcess | LocalHunts, method: str, *args: Any) -> Any:
        if isinstance(holder, LocalHunts):
            return getattr(holder, method)(*args)
        return holder.call(method, *args)

    # -- events from the hunts ------------------------------------------------------------------------
    def _hud(self, participant_id: str, hud: dict[str, Any]) -> None:
        with self._lock:
            self._last_hud[participant_id] = hud
            listeners = list(self._listeners.get(participant_id, ()))
        for listener in listeners:
            try:
                listener(hud)
            except Exception:
                log.exception("a HUD listener failed")
        if hud.get("ended"):
            with self._lock:
                if participant_id not in self._running:  # told: nothing of that hunt is kept here
                    self._last_hud.pop(participant_id, None)

    def _done(self, participant_id: str, episode_index: int) -> None:
        with self._lock:
            spec = self._running.get(participant_id)
            if spec is not None and spec.episode_index == episode_index:
                del self._running[participant_id]
        try:
            self._on_done_cb(participant_id, episode_index)
        except Exception:
            log.exception("recording the end of a hunt failed")

    def _death(self, worker: WorkerProcess) -> None:
        with self._lock:
            lost = [p for p, h in self._where.items() if h is worker]
            specs = {p: self._running.pop(p) for p in lost if p in self._running}
            for p in lost:
                del self._where[p]
            if self._closed:
                return
        code = worker.process.exitcode
        log.error(
            "hunt worker %s (pid %s) died (exit code %s): %d running hunts end 'stopped'",
            worker.name, worker.process.pid, code, len(specs),
        )  # fmt: skip
        for participant, spec in specs.items():
            try:
                self._on_lost_cb(participant, spec)
            except Exception:
                log.exception("ending the hunt of participant %s after its worker died failed", participant)
            with self._lock:
                last = dict(self._last_hud.get(participant) or {"type": "hud", "started": True})
            last.update(ended="stopped", message="The hunt was interrupted by the server.")
            self._hud(participant, last)
        threading.Thread(target=self._restart, args=(worker.slot,), daemon=True).start()

    def _restart(self, slot: int) -> None:
        delay = self._restart_delay_s[slot]
        time.sleep(delay)
        with self._lock:
            if self._closed or (self._slots[slot] is not None and self._slots[slot].alive):
                return
            worker = self._spawn(slot)
            self.restarts += 1
        if worker.wait_ready():
            self._restart_delay_s[slot] = RESTART_DELAY_S[0]
        else:
            self._restart_delay_s[slot] = min(2 * delay, RESTART_DELAY_S[1])

    # -- what the routes call ---------------------------------------------------------------------------
    def start(self, spec: ActiveTrialSpec) -> dict[str, Any]:
        """Start (or find running) the participant's hunt for `spec`; its first HUD."""
        participant = spec.participant_id
        holder = self._holder(participant, assign=True)
        hud = self._call(holder, "start", spec)
        with self._lock:
            self._running[participant] = spec
            self._last_hud[participant] = hud
        return hud

    def stop(self, participant_id: str) -> bool:
        """Interrupt the participant's running hunt (its log ends `stopped`); True if one was running."""
        holder = self._holder(participant_id, assign=False)
        if holder is None:
            return False
        try:
            was_running = bool(self._call(holder, "stop", participant_id))
        except HuntsUnavailable:
            return False  # its worker died: the death handler ends it
        with self._lock:
            self._running.pop(participant_id, None)
        return was_running

    def running(self, participant_id: str) -> bool:
        with self._lock:
            return participant_id in self._running

    def hud(self, participant_id: str) -> dict[str, Any] | None:
        """The participant's latest HUD while their hunt runs (or just ended), else None."""
        with self._lock:
            if participant_id not in self._running and participant_id not in self._listeners:
                return None
            return self._last_hud.get(participant_id)

    def subscribe(self, participant_id: str, listener: HudListener) -> Callable[[], None]:
        """`listener(hud)` for each new HUD of the participant (from another thread); returns the undo."""
        with self._lock:
            self._listeners.setdefault(participant_id, []).append(listener)

        def unsubscribe() -> None:
            with self._lock:
                listeners = self._listeners.get(participant_id, [])
                with contextlib.suppress(ValueError):
                    listeners.remove(listener)
                if not listeners:
                    self._listeners.pop(participant_id, None)

        return unsubscribe

    def keys(self, participant_id: str, forward: int, turn: int) -> None:
        holder = self._holder(participant_id, assign=False)
        if holder is not None:
            holder.keys(participant_id, forward, turn)

    def view_ready(self, participant_id: str) -> bool:
        """The participant's page drew its view's first frame: their hunt's clock starts (or has)."""
        holder = self._holder(participant_id, assign=False)
        if holder is None:
            return False
        return bool(self._call(holder, "view_ready", participant_id))

    def reveal(self, participant_id: str, label: str) -> None:
        holder = self._holder(participant_id, assign=False)
        if holder is not None:
            self._call(holder, "reveal", participant_id, label)

    def classify(self, participant_id: str, label: str, value: str) -> None:
        holder = self._holder(participant_id, assign=False)
        if holder is not None:
            self._call(holder, "classify", participant_id, label, value)

    def t_s(self, participant_id: str) -> float | None:
        holder = self._holder(participant_id, assign=False)
        if holder is None or not self.running(participant_id):
            return None
        try:
            return self._call(holder, "t_s", participant_id)
        except HuntsUnavailable:
            return None

    def view_target(self, participant_id: str) -> tuple[int, str]:
        """(viser port, one-time binding nonce) of the process that holds (or will hold) the hunt."""
        holder = self._holder(participant_id, assign=True)
        return tuple(self._call(holder, "bind", participant_id))  # type: ignore[return-value]

    def stats(self) -> list[dict[str, Any]]:
        """Each live process's frame loop durations and CPU (benchmarks)."""
        if self._local is not None:
            return [self._local.stats() | {"worker": "local"}]
        out = []
        for worker in self._live():
            with contextlib.suppress(HuntsUnavailable, concurrent.futures.TimeoutError):
                out.append(worker.call("stats") | {"worker": worker.name})
        return out

    def profile_frames(self, seconds: float) -> list[dict[str, Any]]:
        """Each live process's frame loop under cProfile for `seconds`, at once (benchmarks)."""
        if self._local is not None:
            return [self._local.profile_frames(seconds) | {"worker": "local"}]
        workers = self._live()
        with concurrent.futures.ThreadPoolExecutor(max(len(workers), 1)) as pool:
            runs = [
                pool.submit(w.call, "profile_frames", seconds, timeout_s=seconds + CALL_TIMEOUT_S)
                for w in workers
            ]
            return [run.result() | {"worker": w.name} for run, w in zip(runs, workers, strict=True)]

    def worker_of(self, participant_id: str) -> tuple[str, int | None] | None:
        """(name, process id) of the worker holding the participant (None: none, or `workers=0`)."""
        with self._lock:
            holder = self._where.get(participant_id)
        if not isinstance(holder, WorkerProcess) or not holder.alive:
            return None
        return holder.name, holder.process.pid

    def worker_pids(self) -> list[int]:
        return [w.process.pid for w in self._live() if w.process.pid is not None]

    def close(self) -> None:
        """Stop every hunt (logs end `stopped`, rows committed) and every worker."""
        with self._lock:
            self._closed = True
            workers = [w for w in self._slots if w is not None]
        if self._local is not None:
            self._local.close()
        for worker in workers:
            worker.close()
