"""A scripted walk of four participants through the demo protocol, with the runner's public calls only, that
records what the runner stores as each one's progress and what it answers (for the stored-format test).

The walk: participant 1 passes every step (a passive trial cut by a reload and repeated, one timed out,
one late, an active-training item passed too early, a hunt cut by a reload and repeated, then ended);
participant 2's hunt is lost with its process; participant 3's is recovered after a crash; participant 4
holds a progress row from before the secret draws. The clock is the test's: it moves only when the walk
moves it. Ids the store draws at random (sessions, participants) are recorded by their order of appearance.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from typing import Any
from unittest import mock

from app.study.protocol import load_protocol

SECRETS = ["5a" * 16, "a5" * 16, "3c" * 16, "c3" * 16, "0f" * 16]
# a device report as the page sends it (static/js/steps/device.js)
DEVICE = {"renderer": "ANGLE (test GPU)", "vendor": "Google Inc.", "width_px": 1280, "height_px": 800}
DEVICE |= {"fps": 60.0, "key": " ", "touch": False}


class Clock:
    def __init__(self) -> None:
        self.ms = 1.8e12

    def __call__(self) -> float:
        return self.ms


class Record:
    """What the walk saw, with the store's random ids named by their order of appearance."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self._ids: dict[str, str] = {}

    def add(self, what: str, value: Any) -> None:
        text = json.dumps(value, sort_keys=True, default=repr)
        for raw, name in self._ids.items():
            text = text.replace(raw, name)
        self.lines.append(f"{what} {text}")

    def name(self, raw: str, kind: str) -> None:
        if raw not in self._ids:
            self._ids[raw] = f"<{kind}{len(self._ids)}>"


def walk(store: Any, runner_module: Any) -> list[str]:
    """Runs the walk on a store holding no studies; `runner_module` is app.study.runner, whose clock
    (`_now_ms`) and secrets (`new_secret`) the walk replaces while it runs."""
    clock, secrets = Clock(), iter(SECRETS)
    with (
        mock.patch.object(runner_module, "_now_ms", clock),
        mock.patch.object(runner_module, "new_secret", lambda: next(secrets)),
    ):
        return _walk(store, runner_module, clock)


def _walk(store: Any, runner_module: Any, clock: Clock) -> list[str]:
    record = Record()
    update = store.update_participant

    def spy(participant_id: str, **kw: Any) -> Any:
        if kw.get("progress") is not None:
            record.name(kw["progress"]["session_id"], "session")
            record.add("progress", kw["progress"])
        return update(participant_id, **kw)

    answer = store.add_passive_trial_with_progress

    def spy_answer(session_id: str, trial: Any, **kw: Any) -> Any:  # a trial row with its progress
        record.name(kw["progress"]["session_id"], "session")
        record.add("progress", kw["progress"])
        return answer(session_id, trial, **kw)

    store.update_participant = spy
    store.add_passive_trial_with_progress = spy_answer
    demo = load_protocol("demo")
    store.create_study(demo.name, demo.to_document(), study_id="demo")
    runner = runner_module.StudyRunner(store)

    def enter(pid: str) -> Any:
        p, _ = runner.enter("demo", pid, True)
        record.name(p.id, "participant")
        return p

    def see(p: Any) -> dict[str, Any]:
        view = runner.view(p)
        record.add("view", view)
        return view

    def call(what: str, fn: Callable[[], Any]) -> Any:
        try:
            out = fn()
        except ValueError as exc:  # NotCurrent, TooEarly: the refusal is part of the record
            record.add(what, {"refused": type(exc).__name__, "message": str(exc)})
            return None
        record.add(what, out)
        return out

    def to_active(p: Any, *, script: bool) -> dict[str, Any]:
        cut = late = early = False
        while True:
            view = see(p)
            kind = view["kind"]
            if kind == "device":
                call("device", lambda v=view: runner.device(p, v["step"], DEVICE))
            elif kind == "instructions":
                call("advance", lambda v=view: runner.advance(p, v["step"]))
            elif kind == "attention":
                call("attention", lambda v=view: runner.attention(p, v["step"], 0))
            elif kind == "passive":
                trial = call("next", lambda: runner.next_passive(p))
                clock.ms += 400
                if script and view["phase"] == "training" and view["trial"] == 1 and not cut:
                    cut = True  # a reload with the trial on screen
                    call("resume", lambda: runner.resume(p))
                    continue
                timed_out = script and view["phase"] == "training" and view["trial"] == 2
                if script and view["phase"] == "test" and not late:
                    late, clock.ms = True, clock.ms + 5000  # the answer arrives after the deadline
                answer = {"id": trial["id"], "response": None if timed_out else "left"}
                answer |= {"rt_ms": None if timed_out else 300.0, "timed_out": timed_out}
                call("answer", lambda a=answer: runner.answer_passive(p, a))
                call("answer again", lambda a=answer: runner.answer_passive(p, a))  # a re-sent answer
            elif kind == "active_training":
                if script and not early:
                    early = True  # passed before its time: refused, nothing stored
                    call("advance", lambda v=view: runner.advance(p, v["step"], v["trial"]))
                clock.ms += 10_000
                call("advance", lambda v=view: runner.advance(p, v["step"], v["trial"]))
            else:
                return view

    def spec(p: Any) -> Any:
        s = runner.active_trial(p)
        fields = {k: v for k, v in vars(s).items() if k != "start_region"}
        region = s.start_region
        fields["start_region"] = None if region is None else [region.vertices_m, region.theta_min_rad]
        record.add("spec", fields)
        return s

    p1 = enter("P-1")
    to_active(p1, script=True)
    spec(p1)
    call("resume", lambda: runner.resume(p1, stop_active=lambda _pid: True))  # a reload while it runs
    see(p1)
    second = spec(p1)
    spec(p1)  # asked again: the same hunt, still running
    clock.ms += 30_000
    call("done", lambda: runner.active_done(p1.id, second.episode_index))
    call("done again", lambda: runner.active_done(p1.id, second.episode_index))
    view = see(p1)
    call("debrief", lambda: runner.debrief(p1, view["step"], "fun"))
    see(p1)
    call("fullscreen", lambda: runner.fullscreen(p1, "exit", None))

    p2 = enter("P-2")
    to_active(p2, script=False)
    lost = spec(p2)
    call("lost", lambda: runner.hunt_lost(p2.id, lost.episode_index))
    see(p2)

    p3 = enter("P-3")
    to_active(p3, script=False)
    spec(p3)
    call("recovered", lambda: runner_module.StudyRunner(store).recover_after_crash())
    see(p3)

    p4 = enter("P-4")
    legacy = {"seed": 1234567890123, "session_id": store.get_participant(p4.id).progress["session_id"]}
    legacy |= {"step": 2, "trial": 0, "attempt": 0, "issued": None, "episode": 0, "running_episode": None}
    update(p4.id, progress=legacy)
    see(p4)
    call("advance", lambda: runner.advance(p4, 2))
    see(p4)
    store.update_participant, store.add_passive_trial_with_progress = update, answer
    for p in (p1, p2, p3, p4):  # what was stored of each: passive trials, events
        session_id = store.get_participant(p.id).progress["session_id"]
        trials = [dataclasses.asdict(t) for t in store.passive_trials(session_id)]
        record.add("trials", trials)
        events = [(e.kind, e.step, e.data) for e in store.participant_events(participant_id=p.id)]
        record.add("events", events)
    return record.lines
