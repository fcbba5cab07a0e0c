"""The participants' hunts of one process (a hunt worker's, app.live.hunts): one loopback viser server for
all of them, a per-client scene for each view.

| part | what |
|---|---|
| `Hunt` | one participant's active trial: an `Episode` stepped at real time (one step per dt) with a |
|        | `KeyboardStrategy`, rows written through the store's sink as they happen, the participant's |
|        | view (`first_person`) and HUD computed from the episode's state |
| `ParticipantHub` | the shared viser server (per-client scenes on one server held 20 participants |
|                  | at 20 Hz; a server each did not: docs/architecture.md, "viser"), the 30 Hz frames, |
|                  | the binding of viser clients to participants |

Binding: viser does not say who a connection is. The app's relay authenticates the participant, asks the
hub for a one-time nonce (`bind_nonce`) and sends it upstream as the `X-Treasurehunt-Bind` header; the hub
reads it when viser accepts the connection (`viser_internals.on_socket_open`) and from then on draws that
participant's view into that client's scene. A connection without a valid nonce is given nothing
(nothing is ever put on `server.scene`). A reload is a new client: it gets the view rebuilt from the
episode's state.

Frames: every 1/30 s each view's camera is set at the avatar's pose, moved on from the last step by the
keys held now (at most one step ahead), and sent only if it moved; when a participant's keys change, their
camera is sent at once (`nudge`), so a key shows within a few milliseconds instead of after the next 10 Hz
step; the step then corrects the pose (a wall stops the body). Scene content changes at steps only, and
only what changed is sent: a view whose camera and scene did not change is sent nothing. The frames run
as callbacks on viser's own event loop thread, so that they never wait for the GIL while that loop
serialises and compresses what they queued (`_tick`, `viser_internals.event_loop`).

The clock: a hunt's view is drawn into the first viser client that attaches (its first camera report),
but its clock (time left, the first step) starts only when the page reports that the view has drawn its
first frame of that scene (`view_ready`, the hunt socket's `{"type": "view_ready"}`; the HUD's
`view_attached` tells the page the scene was sent, as viser's client draws its empty scene before), or
`VIEW_GRACE_S` after that attachment if no report comes, whichever is first; its first step then falls
in the frame of the step period the fewest hunts step in (`_step_phase`). On software WebGL the first
frame came seconds after the attachment, and those seconds were the participant's. Until the clock
starts keys, reveals and classifications do nothing. The first step row records how the clock
started (`clock`: `started_by` `view_ready` or `grace`, `after_view_s` since the attachment). A
participant who never reports (or delays it) sees the start view, standing still, for at most the
grace: so the grace is short. Every step row records `lag_s`: how long after its due time (the clock's
first step plus k·dt) step k ran. A frame loop that falls behind takes at most 3 steps a frame and then
lets real time win (the steps it could not take are not taken), so a hunt on a starved machine runs slower
than real time, and its lag grows by what was skipped: the export flags a hunt whose lag passed the
protocol's `max_hunt_lag_s` (app.exports.study).

Keys expire: a keys message holds for `KEY_HOLD_S` of the hunt's clock. The page repeats it every
`KEY_REFRESH_MS` while a key is held; a step scheduled more than `KEY_HOLD_S` after the last keys message
arrived releases the keys. So a key-up that is lost or late (a page starved by software WebGL, a network
stall) stops the avatar within `KEY_HOLD_S` of the hunt's clock: at most 5 steps at dt = 0.1 s, plus the
step under way and one late step — 7 steps, 0.84 m at the study's 1.2 m/s (tests/app/web/test_hunt_keys.py).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import io
import logging
import math
import secrets
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from app.live import viser_internals
from app.live.first_person import DisplayFrame, FirstPersonScene, OpaqueLabels, ViewBuilder
from app.store import Store
from app.study.steps.active import ActiveTrialSpec
from sim.episode import Episode
from sim.interface import Classify, Observe
from sim.log import end_row, header_row, step_row
from strategies.keyboard import KeyboardStrategy

log = logging.getLogger("treasurehunt.participants")

BIND_HEADER = "X-Treasurehunt-Bind"
FRAME_HZ = 30.0  # camera re-asserted 30 times a second; a key change is drawn at once (nudge)
KEY_REFRESH_MS = 100  # the page repeats the held keys this often (static/js/steps/active.js)
KEY_HOLD_S = 0.5  # keys not repeated for this long are released (five refreshes missed)
# the clock starts this long after the view attached if the page never reports its first frame: the most
# a participant can look at the start view before their time runs (module docstring: The clock)
VIEW_GRACE_S = 5.0
REFUSALS = {  # short messages for the HUD: the episode's reasons name target ids, which must stay hidden
    "not_in_active_view": "Get closer: the object must be right in front of you.",
    "budget_exhausted": "No coins left.",
    "already_revealed": "That feature is already revealed.",
    "all_revealed": "Every feature of this object is revealed.",
    "out_of_order": "Features are revealed in order.",
    "already_classified": "You have already classified this object.",
    "not_detected": "You have not seen that object.",
}


def _quiet_server() -> viser.ViserServer:
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False, label="first-person view")
    server.gui.configure_theme(show_share_button=False, show_logo=False)
    server.gui.main_panel.minimize()
    return server


def _advance(pose: tuple[float, float, float], v_mps: float, w_radps: float, dt_s: float) -> tuple:
    x, y, theta = pose
    if abs(w_radps) < 1e-9:
        return x + v_mps * dt_s * math.cos(theta), y + v_mps * dt_s * math.sin(theta), theta
    r = v_mps / w_radps
    t2 = theta + w_radps * dt_s
    return x + r * (math.sin(t2) - math.sin(theta)), y - r * (math.cos(t2) - math.cos(theta)), t2


class Hunt:
    """One participant's active trial (see the module docstring). All methods run under `self.lock`."""

    def __init__(self, spec: ActiveTrialSpec, store: Store) -> None:
        from sim.scenario import load_scenario

        scenario = load_scenario(spec.scenario)
        if spec.horizon_s is not None:
            scenario = dataclasses.replace(
                scenario, limits=dataclasses.replace(scenario.limits, horizon_s=spec.horizon_s)
            )
        if spec.start_region is not None:
            # the protocol's start region: the start pose comes from the hunt's secret seed like the world
            # (the header's start_pose is the drawn one; the world, and its content hash, are the scenario's)
            scenario = dataclasses.replace(scenario, start_region=spec.start_region)
        self.spec = spec
        self.lock = threading.RLock()
        self.episode = Episode(scenario, spec.condition, spec.seed)
        self.keyboard = KeyboardStrategy()
        self._keys_lock = threading.Lock()  # a fresh press is never undone by a stale expiry check
        self.keys_at = 0.0  # wall clock (monotonic) of the last keys message
        self.obs = self.episode.reset()
        self.keyboard.reset(task=self.episode.task, seed=spec.seed)
        self.sink = store.episode_sink(spec.session_id, spec.episode_index)
        header = header_row(self.episode, self.keyboard.name, {})
        # which trial of the protocol this hunt is, and its attempt (a repeat after a cut is attempt 1, ...):
        # the export's episodes.csv names them, so repeats can be told from first hunts
        header["study_trial"] = {"step": spec.step, "trial": spec.trial, "attempt": spec.attempt}
        self.sink.write(header)
        rng = np.random.default_rng(secrets.randbits(128))  # the display frame and labels: not from the seed
        self.labels = OpaqueLabels(rng)
        self.builder = ViewBuilder(scenario, self.episode.task, DisplayFrame.random(rng), self.labels)
        self.pose = self.episode.start_pose
        self.content = self.builder.content(self.pose, self.obs)
        self.views: dict[int, FirstPersonScene] = {}
        self.dt_s = scenario.dt_s
        self.eye_height_m = scenario.agent.eye_height_m
        self.next_step_at: float | None = None  # wall clock (monotonic) of the next step; None: not started
        self.attached_at: float | None = None  # wall clock (monotonic) of the first view's attachment
        self.clock: dict[str, Any] | None = None  # how the clock started, for the first step row
        self.clock_started_at: float | None = None  # wall clock (monotonic) of the clock's start
        self.first_step_at: float | None = None  # when step 0 was due: step k is due k·dt later
        self.last_step_at = 0.0
        self.k = 0
        self.t_s = 0.0
        self.message: str | None = None
        self.end_reason: str | None = None
        self.hud_listeners: list[Callable[[dict[str, Any]], None]] = []
        self._hud_sent: dict[str, Any] | None = None

    @property
    def done(self) -> bool:
        return self.end_reason is not None

    # -- what the participant does -----------------------------------------------------------------
    @property
    def started(self) -> bool:
        return self.next_step_at is not None

    def press(self, forward: int, turn: int) -> bool:
        """The keys held now (the page repeats them while held; see the module docstring: Keys expire).
        Before the clock starts they do nothing (the page repeats them, so a key held then counts from
        the next repeat)."""
        if not self.started:
            return False
        with self._keys_lock:
            changed = self.keyboard.press(forward, turn)
            self.keys_at = time.monotonic()
        return changed

    def _expire_keys(self, step_at: float) -> None:
        with self._keys_lock:
            if self.keyboard.held != (0, 0) and step_at - self.keys_at > KEY_HOLD_S:
                self.keyboard.press(0, 0)

    def reveal(self, label: str) -> None:
        if not self.started:
            return
        target = self._within_reach(label)
        if target is not None:
            self.keyboard.decide(Observe(target))

    def classify(self, label: str, value: str) -> None:
        if value not in self.episode.scenario.model.class_variable.values:
            raise ValueError(
                f"class must be one of {list(self.episode.scenario.model.class_variable.values)}"
            )
        if not self.started:
            return
        target = self._within_reach(label)
        if target is not None:
            self.keyboard.decide(Classify(target, value))

    def _within_reach(self, label: str) -> str | None:
        """The target behind `label` if it is within reach now, else None with the reason on the HUD (and
        no decision: nothing is stored). Within reach is the sim's own S_I: the inspection sector with line
        of sight from the current pose (`Observation.in_active`). The sim checks a reveal so at its step,
        but a classification only needs a target seen once; the participant's rules (the page and the
        instructions) allow only the object in reach, so a classification from afar is refused here."""
        target = self.labels.target_id(label)
        if target is None:
            self.message = "That object is not in view."
            return None
        if target not in {v.id for v in self.obs.in_active()}:
            self.message = REFUSALS["not_in_active_view"]
            return None
        return target

    # -- time ------------------------------------------------------------------------------------------
    def attach(self, client: viser.ClientHandle) -> None:
        """Draw the view into `client`'s scene. The first one starts the wait for the page's report of
        its first frame (module docstring: The clock)."""
        view = FirstPersonScene(client, self.eye_height_m, self.content.pose, self.content.fog_radius_m)
        view.draw(self.content)
        view.flush()
        self.views[client.client_id] = view
        if self.attached_at is None:
            self.attached_at = time.monotonic()
            self.publish()  # the page waits for this to know that its next drawn frame shows the scene

    def start_clock(self, started_by: str, start_at: Callable[[float], float] | None = None) -> bool:
        """Start the clock (`started_by`: "view_ready" or "grace"): the first step at `start_at(dt_s)`
        (the hub's choice of phase), else now. Only once; True if it started now. (The hub starts it
        only once a view is attached.)"""
        if self.started or self.done:
            return False
        now = time.monotonic()
        self.next_step_at = self.last_step_at = start_at(self.dt_s) if start_at is not None else now
        after_view_s = None if self.attached_at is None else round(now - self.attached_at, 3)
        self.clock = {"started_by": started_by, "after_view_s": after_view_s}
        self.clock_started_at = now
        self.first_step_at = self.next_step_at
        return True

    def detach(self, client_id: int) -> None:
        self.views.pop(client_id, None)

    def step(self) -> None:
        self._expire_keys(self.last_step_at)  # the clock of this step (the frame loop sets it first)
        result = self.episode.step(self.keyboard.act(self.obs))
        row = step_row(result)
        if result.k == 0 and self.clock is not None:
            row["clock"] = self.clock
        if self.first_step_at is not None:  # how far behind real time the hunt is (module docstring)
            row["lag_s"] = round(max(0.0, time.monotonic() - self.first_step_at - result.k * self.dt_s), 3)
        self.sink.write(row)
        self.k, self.t_s = result.k + 1, result.t_s
        self.pose, self.obs = result.pose, result.observation
        if result.outcome is not None:
            o = result.outcome
            self.message = (
                REFUSALS.get(o.code, "Not possible now.")
                if not o.accepted
                else (f"{o.feature}: {o.value}" if o.kind == "observe" else f"Classified as {o.label}.")
            )
        content = self.builder.content(self.pose, self.obs)
        if content != self.content:  # standing still changes nothing: send nothing
            self.content = content
            for view in self.views.values():
                view.draw(content)
        if result.done:
            self._end(result.end_reason)

    def stop(self, reason: str = "stopped") -> None:
        if not self.done:
            self._end(reason)

    def _end(self, reason: str) -> None:
        self.end_reason = reason
        self.sink.write(end_row(self.k, self.t_s, reason))
        self.sink.close()  # the end row is committed before the next trial can begin

    def display_pose(self, now: float) -> tuple[float, float, float]:
        """The avatar's pose for a frame at `now`, display frame (module docstring: Frames)."""
        pose = self.pose
        if self.started and not self.done:
            forward, turn = self.keyboard.held
            agent = self.episode.scenario.agent
            ahead_s = min(max(now - self.last_step_at, 0.0), self.dt_s)
            pose = _advance(pose, forward * agent.max_speed_mps, turn * agent.max_turn_rate_radps, ahead_s)
        frame = self.builder.frame
        x, y = frame.point(pose[0], pose[1])
        return x, y, frame.heading(pose[2])

    def hud(self) -> dict[str, Any]:
        """The HUD: only what the participant may know (no ids, classes, counts of targets, positions)."""
        obs = self.obs
        target = None
        active = obs.in_active()
        if active:
            v = active[0]
            revealed = obs.revealed.get(v.id, ())
            target = {
                "label": self.labels.label(v.id),
                "features": [
                    {"name": f.name, "value": revealed[i] if i < len(revealed) else None}
                    for i, f in enumerate(self.episode.scenario.model.features)
                ],
                "classified": obs.classified.get(v.id),
                # where it is on screen: the page points to it when it is at the view's edge or beyond
                "bearing_deg": self.builder.bearing_deg(self.pose, v.id),
            }
        horizon = self.episode.resolved.horizon_s
        return {
            "type": "hud",
            "started": self.started,
            "view_attached": self.attached_at is not None,
            "time_left_s": round(max(horizon - self.t_s, 0.0), 1),
            "budget_left": obs.budget_left,
            "spent": obs.spent,
            "classified": len(obs.classified),
            "target": target,
            "heading_deg": round(math.degrees(self.builder.frame.heading(self.pose[2]))) % 360,  # display
            "contact": bool(obs.contact),  # touching a wall: the page shows it
            "message": self.message,
            "ended": self.end_reason,
        }

    def publish(self) -> None:
        hud = self.hud()
        if hud != self._hud_sent:
            self._hud_sent = hud
            for listener in list(self.hud_listeners):
                listener(hud)


class ParticipantHub:
    def __init__(
        self,
        store: Store,
        on_done: Callable[[str, int], None],
        *,
        frame_hz: float = FRAME_HZ,
        view_grace_s: float = VIEW_GRACE_S,
    ) -> None:
        self._store = store
        self._view_grace_s = view_grace_s
        self._on_done = on_done
        self._frame_s = 1.0 / frame_hz
        self._lock = threading.RLock()
        self._binds: dict[str, str] = {}  # nonce → participant id (one use)
        self._owner: dict[int, str] = {}  # viser client id → participant id
        self._hunts: dict[str, Hunt] = {}
        self.frame_times_s: collections.deque[float] = collections.deque(maxlen=20_000)
        # the same frames' CPU time on the frame thread: wall minus CPU is waiting (the GIL, the OS)
        self.frame_cpu_s: collections.deque[float] = collections.deque(maxlen=20_000)
        self.frame_errors = 0  # frames, steps and views that raised (each is logged)
        self.server = _quiet_server()
        viser_internals.on_socket_open(self.server, BIND_HEADER, self._on_connection)
        self.server.on_client_connect(self._on_client)
        self.server.on_client_disconnect(self._on_client_gone)
        self._stop = threading.Event()
        self._stopped = threading.Event()  # the loop saw the stop: no frame runs any more
        self._dirty: set[str] = set()  # participants whose keys changed since the last frame
        self._nudge_pending = False
        # The frames run on viser's own event loop thread (module docstring: Frames), as callbacks
        self._loop = viser_internals.event_loop(self.server)
        self._next_frame = time.monotonic()
        self._loop.call_soon_threadsafe(self._tick)

    @property
    def port(self) -> int:
        return self.server.get_port()

    # -- binding viser clients to participants ----------------------------------------------------------
    def bind_nonce(self, participant_id: str) -> str:
        nonce = secrets.token_urlsafe(24)
        with self._lock:
            self._binds[nonce] = participant_id
        return nonce

    def _on_connection(self, client_id: int, nonce: str | None) -> None:
        # runs in viser's loop when the socket opens, before the client's first message
        with self._lock:
            participant = self._binds.pop(nonce, None) if nonce else None
            if participant is not None:
                self._owner[client_id] = participant

    def _on_client(self, client: viser.ClientHandle) -> None:
        with self._lock:
            participant = self._owner.get(client.client_id)
            hunt = self._hunts.get(participant) if participant else None
        if hunt is not None:
            with hunt.lock:
                if not hunt.done:
                    hunt.attach(client)

    def _on_client_gone(self, client: viser.ClientHandle) -> None:
        with self._lock:
            participant = self._owner.pop(client.client_id, None)
            hunt = self._hunts.get(participant) if participant else None
        if hunt is not None:
            with hunt.lock:
                hunt.detach(client.client_id)

    # -- hunts ----------------------------------------------------------------------------------------
    def start(self, spec: ActiveTrialSpec) -> Hunt:
        """The participant's hunt for `spec` (the running one if it is that trial already)."""
        with self._lock:  # held while building (a few ms): two starts of one trial make one hunt
            hunt = self._hunts.get(spec.participant_id)
            if hunt is not None and hunt.spec.episode_index == spec.episode_index and not hunt.done:
                return hunt
            new = Hunt(spec, self._store)
            old = self._hunts.get(spec.participant_id)
            self._hunts[spec.participant_id] = new
            clients = [cid for cid, p in self._owner.items() if p == spec.participant_id]
        if old is not None:
            with old.lock:
                old.stop()
        handles = self.server.get_clients()
        with new.lock:
            for cid in clients:
                if cid in handles:
                    new.attach(handles[cid])
        return new

    def view_ready(self, participant_id: str) -> bool:
        """The participant's page drew its view's first frame: their clock starts (module docstring: The
        clock); True if it started now (not before a view is attached, and only once)."""
        hunt = self.hunt(participant_id)
        if hunt is None:
            return False
        with hunt.lock:
            if hunt.attached_at is None:  # no view was drawn here: nothing can have been seen
                return False
            started = hunt.start_clock("view_ready", self._step_phase)
            if started:
                hunt.publish()
        return started

    def _step_phase(self, dt_s: float) -> float:
        """When a hunt starting now takes its first step: in the frame of its step period (dt_s spans
        dt_s / frame_s frames) that the fewest running hunts step in, so that the steps of a batch of
        participants who start together spread over the frames instead of piling into one."""
        now = time.monotonic()
        slots = max(round(dt_s / self._frame_s), 1)
        counts = [0] * slots
        with self._lock:
            hunts = list(self._hunts.values())
        for hunt in hunts:
            at = hunt.next_step_at
            if at is not None and not hunt.done and hunt.dt_s == dt_s:
                counts[int(((at - now) % dt_s) / self._frame_s) % slots] += 1
        return now + counts.index(min(counts)) * self._frame_s

    def nudge(self, participant_id: str) -> None:
        """The participant's keys changed: send their camera now, not at the next frame (~1 ms, not 33)."""
        with self._lock:
            self._dirty.add(participant_id)
            if self._nudge_pending:
                return
            self._nudge_pending = True
        with contextlib.suppress(RuntimeError):  # the loop is closed: the server is stopping
            self._loop.call_soon_threadsafe(self._nudged)

    @property
    def n_hunts(self) -> int:
        with self._lock:
            return len(self._hunts)

    def hunt(self, participant_id: str) -> Hunt | None:
        with self._lock:
            return self._hunts.get(participant_id)

    def stop(self, participant_id: str) -> bool:
        """Interrupt the participant's running hunt (its log ends `stopped`); True if one was running."""
        with self._lock:
            hunt = self._hunts.pop(participant_id, None)
        if hunt is None:
            return False
        with hunt.lock:
            was_running = not hunt.done
            hunt.stop()
            hunt.publish()
        return was_running

    def close(self, reason: str = "stopped") -> None:
        """Stop the frame loop and every hunt (their logs end with `reason`), then the viser server."""
        self._stop.set()
        with contextlib.suppress(RuntimeError):
            self._loop.call_soon_threadsafe(self._tick)  # sees the stop at once
            self._stopped.wait(timeout=5)
        with self._lock:
            hunts = list(self._hunts.values())
            self._hunts.clear()
        for hunt in hunts:
            with hunt.lock:
                hunt.stop(reason)
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()

    # -- the frame loop -----------------------------------------------------------------------------
    def _tick(self) -> None:
        """One frame, on viser's event loop; it schedules the next. Running there, and not on a thread
        of its own, the frame never waits for the GIL while viser's loop serialises and compresses the
        windows it queued (one thread holds both): at 20 participants a frame thread's p99 was ~2.5× its
        CPU time (benchmarks/bench_participants.py, docs/app.md "Capacity")."""
        if self._stop.is_set():
            self._stopped.set()
            return
        started = time.monotonic()
        try:
            cpu = time.thread_time()
            self._frame(started)
            self.frame_times_s.append(time.monotonic() - started)
            self.frame_cpu_s.append(time.thread_time() - cpu)
        except Exception:
            self.frame_errors += 1
            log.exception("participants' frame failed")
        now = time.monotonic()
        self._next_frame += self._frame_s
        if self._next_frame < now:
            self._next_frame = now + self._frame_s  # late: do not try to catch up frames, steps catch up
        self._loop.call_at(self._next_frame, self._tick)  # the loop's clock is time.monotonic

    def _nudged(self) -> None:
        """Keys changed (`nudge`): those participants' cameras now, between frames."""
        with self._lock:
            dirty, self._dirty = self._dirty, set()
            self._nudge_pending = False
        if self._stop.is_set():
            return
        try:
            self._cameras(dirty, time.monotonic())
        except Exception:
            self.frame_errors += 1
            log.exception("participants' cameras failed")

    def _cameras(self, participants: set[str], now: float) -> None:
        """Between frames: only the cameras of participants whose keys just changed."""
        for participant in participants:
            hunt = self.hunt(participant)
            if hunt is None:
                continue
            with hunt.lock:
                if hunt.done or hunt.next_step_at is None:
                    continue
                pose = hunt.display_pose(now)
                for view in hunt.views.values():
                    view.set_camera(pose)
                    view.flush()

    def _frame(self, now: float) -> None:
        with self._lock:
            hunts = list(self._hunts.items())
        for participant, hunt in hunts:
            ended = False
            with hunt.lock:
                if hunt.done:
                    continue
                if (
                    not hunt.started
                    and hunt.attached_at is not None
                    and now - hunt.attached_at >= self._view_grace_s
                ):  # the page never said its view drew: the clock starts anyway
                    hunt.start_clock("grace", self._step_phase)
                if hunt.next_step_at is not None:
                    steps = 0
                    while not hunt.done and now >= hunt.next_step_at and steps < 3:
                        # the clock moves first: a step that fails is not taken again next frame
                        hunt.last_step_at = hunt.next_step_at
                        hunt.next_step_at += hunt.dt_s
                        steps += 1
                        try:
                            hunt.step()
                        except Exception:
                            self.frame_errors += 1
                            log.exception("a participant's step failed (their hunt goes on)")
                    if now - hunt.next_step_at > hunt.dt_s:  # more than a step behind: real time wins
                        hunt.next_step_at = now + hunt.dt_s
                        hunt.last_step_at = now
                    pose = hunt.display_pose(now)
                    for view in hunt.views.values():
                        try:
                            view.set_camera(pose)
                            view.flush()
                        except Exception:
                            self.frame_errors += 1
                            log.exception("a participant's frame failed")
                ended = hunt.done
                if not ended:
                    hunt.publish()
                index = hunt.spec.episode_index
            if ended:  # the runner moves on first, so a page told "ended" finds the next step
                with self._lock:
                    if self._hunts.get(participant) is hunt:
                        del self._hunts[participant]
                try:
                    self._on_done(participant, index)
                except Exception:
                    log.exception("recording the end of a hunt failed")
                with hunt.lock:
                    hunt.publish()
