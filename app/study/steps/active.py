"""Step `active`: the hunts in 3D, one per condition.

    {"kind": "active", "name": "...", "scenario": "human-study", "display_name": "the treasure hunt",
     "order": "fixed" | "shuffled", "feedback": false, "fullscreen": true,
     "conditions": [{"condition": "none", "horizon_s": 600}, {"condition": "money", "budget": 30},
                    {"condition": "fog"}],
     "start_region": "anywhere" | "fixed" | {"box_m": [x0, y0, x1, y1], "theta_deg": [-180, 180]}}

A trial's `horizon_s` (default: the scenario's) and `budget` (money only; default the scenario's R) are its
own. `display_name` is all a participant is told of a scenario. `start_region` (default `"anywhere"`):
each hunt's start pose is drawn from the hunt's secret draw, anywhere in the free workspace with any
heading, or in the given region (`box_m` or `polygon_m`, and `theta_deg`: as a scenario's
`agent.start_region`, checked against the scenario); `"fixed"` starts every hunt at the scenario's own
start. `fullscreen` asks for fullscreen at a hunt's start; each exit is stored.

Draws: a shuffled step's order under the key `3/{step}`; a hunt's world (classes, features, recognition
noise, start pose) under `hunt/{step}/{trial}/{attempt}`, whose 128-bit integer is the episode's seed.

A hunt's life, as the runner's calls (each under the participant's lock):

| call | here | what |
|---|---|---|
| `active_trial` | `start` | the current hunt's `ActiveTrialSpec`, marked running (the web app starts it) |
| `active_done` | `ended` | its episode ended (time up or all classified): the next trial |
| `resume` | `resume` | the page reloaded while it ran: stopped (its log ends `stopped`), `on_interrupt` |
| `hunt_lost` | `lost` | the process running it died and its log was ended: `on_interrupt` |
| `recover_after_crash` | `recover` | this process died while it ran: log ends `crashed`, `on_interrupt`; |
|  |  | the next start page says the server restarted |
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from app.study.draws import seed
from app.study.progress import Progress
from app.study.steps.base import (
    Handled,
    Model,
    StepContext,
    StepKind,
    StepModel,
    StepProblem,
    StopHunt,
    ViewOut,
    check_scenario,
)

if TYPE_CHECKING:
    from sim.world import StartRegion

CRASH_END_REASON = "crashed"  # the end reason of an episode the server's crash cut (recover_after_crash)
NOTICES = {
    "hunt_repeated": "Your last hunt was interrupted (the page reloaded, the connection broke or the "
    "server restarted). It starts again from the beginning, in a new room; what you did before is kept.",
    "hunt_skipped": "Your last hunt was interrupted (the page reloaded, the connection broke or the "
    "server restarted). What you did is kept, and the study goes on with the next part.",
}
# the same, when the server's restart cut the hunt (`notice_cause` restart): the page says why
RESTART_NOTICES = {
    "hunt_repeated": "The server restarted while your last hunt was running, so it was cut. It starts "
    "again from the beginning, in a new room; what you did before is kept.",
    "hunt_skipped": "The server restarted while your last hunt was running, so it was cut. What you did "
    "is kept, and the study goes on with the next part.",
}
CONDITION_LABELS = {
    "none": "No pressure: take the time you need.",
    "money": "Money: each feature you reveal costs one coin.",
    "fog": "Fog: you see only what is near you.",
}
HUMAN_CLASS_LABELS = {"treasure": "Treasure", "not-treasure": "Not a treasure"}


class ActiveTrial(Model):
    condition: Literal["none", "money", "fog"]
    horizon_s: float | None = Field(default=None, gt=0, le=3600)
    budget: int | None = Field(default=None, ge=0, le=1000)

    @model_validator(mode="after")
    def _budget(self) -> ActiveTrial:
        if self.budget is not None and self.condition != "money":
            raise ValueError("budget is set only for a money trial")
        return self


class StartRegionIn(Model):
    box_m: tuple[float, float, float, float] | None = None
    polygon_m: tuple[tuple[float, float], ...] | None = Field(default=None, min_length=3, max_length=64)
    theta_deg: tuple[float, float] = (-180.0, 180.0)

    @model_validator(mode="after")
    def _one(self) -> StartRegionIn:
        if (self.box_m is None) == (self.polygon_m is None):
            raise ValueError("a start region is a box_m or a polygon_m (one of the two)")
        return self


class ActiveStep(StepModel):
    kind: Literal["active"]
    name: str = Field(min_length=1)
    scenario: str = "human-study"
    display_name: str = "the treasure hunt"
    conditions: tuple[ActiveTrial, ...] = Field(min_length=1, max_length=20)
    order: Literal["fixed", "shuffled"] = "fixed"
    feedback: bool = False
    start_region: Literal["anywhere", "fixed"] | StartRegionIn = "anywhere"
    fullscreen: bool = True  # asked for at the hunt's start; every exit is stored

    @cached_property
    def hunts_start_region(self) -> StartRegion | None:
        """`start_region(self)`, parsed once per protocol (against its scenario: ~50 ms)."""
        return start_region(self)


class ActiveView(ViewOut):
    kind: Literal["active"]
    name: str
    trial: int
    n_trials: int
    condition: Literal["none", "money", "fog"]
    condition_text: str
    display_name: str
    horizon_s: float
    budget: int | None  # money only
    class_values: list[str]
    class_labels: list[str]  # as the participant reads them
    feature_names: list[str]
    running: bool
    duration_text: str
    fullscreen: bool
    notice: str | None  # why this hunt starts again, or why one was skipped


@dataclass(frozen=True)
class ActiveTrialSpec:
    """What the hunt needs to start the participant's current active trial (server side only)."""

    participant_id: str
    session_id: str
    step: int
    trial: int
    episode_index: int
    scenario: str
    condition: str  # "none" | "money" | "fog" (with the budget: "money=30")
    horizon_s: float | None
    seed: int  # 128 bits: the hunt's draw key as an integer
    display_name: str
    start_region: StartRegion | None = None  # the region the start pose is drawn from; None: the scenario's
    attempt: int = 0  # how often this trial was cut and started again (its log header's `study_trial`)


def human_label(value: str) -> str:
    """A class value as a participant reads it (`not-treasure` -> `Not a treasure`)."""
    return HUMAN_CLASS_LABELS.get(value) or value.replace("-", " ").replace("_", " ").capitalize()


def duration_text(seconds: float) -> str:
    """`30 seconds`, `1 minute`, `2 minutes 30 seconds`: what a hunt's start tells the participant."""
    total = max(0, round(seconds))
    minutes, rest = divmod(total, 60)
    parts = []
    if minutes:
        parts.append(f"{minutes} minute{'s' if minutes != 1 else ''}")
    if rest or not minutes:
        parts.append(f"{rest} second{'s' if rest != 1 else ''}")
    return " ".join(parts)


def start_region(step: ActiveStep) -> StartRegion | None:
    """The `sim.world.StartRegion` a hunt of this step draws its start pose from (with the hunt's key,
    the episode's fourth seed stream), or None for the scenario's own start (`"start_region": "fixed"`)."""
    from sim.scenario import load_scenario, parse_scenario, scenario_json, with_random_start

    scenario = load_scenario(step.scenario)
    if step.start_region == "fixed":
        return scenario.start_region
    if step.start_region == "anywhere":
        return with_random_start(scenario).start_region
    doc = scenario_json(scenario)
    doc["agent"]["start_region"] = step.start_region.model_dump(mode="json", exclude_none=True)
    return parse_scenario(doc, f"{step.scenario} (the protocol's start region)").start_region


# -- the current hunt ------------------------------------------------------------------------------------


def order(ctx: StepContext, step: ActiveStep) -> list[int]:
    """The step's conditions in the participant's order."""
    indices = list(range(len(step.conditions)))
    if step.order == "shuffled":
        assert ctx.progress.secret is not None
        np.random.default_rng(seed(ctx.progress.secret, 3, ctx.progress.step)).shuffle(indices)
    return indices


def spec(ctx: StepContext, step: ActiveStep) -> ActiveTrialSpec:
    progress = ctx.progress
    assert progress.secret is not None
    i, j = progress.step, progress.trial
    trial = step.conditions[order(ctx, step)[j]]
    condition = trial.condition
    if condition == "money" and trial.budget is not None:
        condition = f"money={trial.budget}"
    return ActiveTrialSpec(
        participant_id=ctx.participant.id,
        session_id=progress.session_id,
        step=i,
        trial=j,
        episode_index=progress.episode,
        scenario=step.scenario,
        condition=condition,
        horizon_s=trial.horizon_s,
        seed=seed(progress.secret, "hunt", i, j, progress.attempt),
        display_name=step.display_name,
        start_region=step.hunts_start_region,
        attempt=progress.attempt,
    )


def view(ctx: StepContext, step: ActiveStep) -> dict[str, Any]:
    from sim.scenario import load_scenario

    hunt = spec(ctx, step)
    scenario = load_scenario(step.scenario)
    trial = step.conditions[order(ctx, step)[ctx.progress.trial]]
    horizon_s = hunt.horizon_s if hunt.horizon_s is not None else scenario.limits.horizon_s
    classes = scenario.model.class_variable.values
    return {
        "kind": "active",
        "name": step.name,
        "trial": ctx.progress.trial,
        "n_trials": len(step.conditions),
        "condition": trial.condition,
        "condition_text": CONDITION_LABELS[trial.condition],
        "display_name": step.display_name,
        "horizon_s": horizon_s,
        "budget": (trial.budget if trial.budget is not None else scenario.limits.budget)
        if trial.condition == "money"
        else None,
        "class_values": list(classes),
        "class_labels": [human_label(v) for v in classes],
        "feature_names": [f.name for f in scenario.model.features],
        "running": ctx.progress.running_episode is not None,
        "duration_text": duration_text(horizon_s),
        "fullscreen": step.fullscreen,
        "notice": notice_text(ctx.progress),
    }


def notice_text(progress: Progress) -> str | None:
    """Why this hunt starts again, or why one was skipped, as the start page says it."""
    if progress.notice is None:
        return None
    texts = RESTART_NOTICES if progress.notice_cause == "restart" else NOTICES
    return texts[progress.notice]


def start(ctx: StepContext) -> tuple[Progress | None, ActiveTrialSpec]:
    """The current hunt's spec, and the progress that marks it running (None: it already runs; a reload
    before its end interrupts it)."""
    step = ctx.current(ActiveStep)
    hunt = spec(ctx, step)
    if ctx.progress.running_episode is not None:
        return None, hunt
    # the process whose restart recovers it: its worker id
    running = ctx.progress.replace(
        running_episode=ctx.progress.episode, notice=None, notice_cause=None, running_worker=ctx.worker_id
    )
    return running, hunt


def ended(ctx: StepContext, episode_index: int) -> Progress | None:
    """The hunt of `episode_index` ended by itself: the next trial (None: it was counted already)."""
    progress = ctx.progress
    if progress.running_episode != episode_index:
        return None  # already counted (interrupted by a reload)
    step = ctx.current(ActiveStep)
    done = progress.replace(running_episode=None, episode=progress.episode + 1)
    return done.next_trial(len(step.conditions))


def interrupted(ctx: StepContext, step: ActiveStep) -> Progress:
    """The running hunt was cut (its log already ends): counted, then `on_interrupt`; the next hunt's start
    page says why it starts again (or why one was skipped)."""
    on_interrupt = ctx.protocol.on_interrupt
    cut = ctx.progress.replace(running_episode=None, running_worker=None, episode=ctx.progress.episode + 1)
    return cut.interrupted(on_interrupt, len(step.conditions)).replace(
        notice="hunt_repeated" if on_interrupt == "repeat" else "hunt_skipped", notice_cause=None
    )


def lost(ctx: StepContext, episode_index: int) -> Progress | None:
    """The process running the hunt of `episode_index` died and its log was ended (`stopped`)."""
    if ctx.progress.running_episode != episode_index:
        return None  # already counted (a reload, or its own end)
    return interrupted(ctx, ctx.current(ActiveStep))


def resume(ctx: StepContext, step: ActiveStep, stop_hunt: StopHunt | None) -> Handled | None:
    """The page (re)loaded: a running hunt is stopped here, or, when no process here runs it (another
    instance behind the proxy, or this one before a restart), its log is ended where it was cut."""
    index = ctx.progress.running_episode
    if index is None:
        return None
    stopped_here = bool(stop_hunt(ctx.participant.id)) if stop_hunt is not None else False
    if not stopped_here:
        ctx.store.end_open_episodes(ctx.progress.session_id, CRASH_END_REASON, [index])
    return Handled(interrupted(ctx, step))


def recover(ctx: StepContext) -> Progress | None:
    """At start: the hunt this process was running when it died ends `crashed` after its last committed
    step; an episode whose own end row was committed before the crash counts as done."""
    progress = ctx.progress
    index = progress.running_episode
    if index is None:
        return None
    ctx.store.end_open_episodes(progress.session_id, CRASH_END_REASON, [index])
    reason = ctx.store.episode_end_reasons(progress.session_id).get(index)
    progress = progress.replace(
        running_episode=None, running_worker=None, episode=max(progress.episode, index) + 1
    )
    steps = ctx.protocol.steps
    step = steps[progress.step] if progress.step < len(steps) else None
    if isinstance(step, ActiveStep):
        if reason is not None and reason not in (CRASH_END_REASON, "stopped"):
            return progress.next_trial(len(step.conditions))  # it had ended
        on_interrupt = ctx.protocol.on_interrupt
        # the start page says why the hunt starts again (or was skipped): the server restarted
        return progress.interrupted(on_interrupt, len(step.conditions)).replace(
            notice="hunt_repeated" if on_interrupt == "repeat" else "hunt_skipped", notice_cause="restart"
        )
    return progress


def check(step: ActiveStep) -> None:
    check_scenario(step.scenario)
    if isinstance(step.start_region, StartRegionIn):
        try:
            step.hunts_start_region  # noqa: B018 (parsed against the scenario now, and kept)
        except ValueError as exc:
            raise StepProblem("start_region", str(exc)) from None


KIND = StepKind(ActiveStep, view, ActiveView, resume=resume, check=check)
