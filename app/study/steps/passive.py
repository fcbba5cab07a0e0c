"""Step `passive`: the two-stimulus task: pick the treasure of two, under a deadline.

    {"kind": "passive", "name": "...", "phase": "training" | "test", "blocks": 1, "trials": 240,
     "deadline_ms": 2000 | "group", "feedback": true}

`trials` is per block; `deadline_ms: "group"` takes the participant's group's `passive_test_deadline_ms`
(the paper: 2 s for no pressure, 750 ms moderate, 500 ms intense). The page (static/js/steps/passive.js)
asks for each trial and answers it:

| request | what |
|---|---|
| `POST .../passive/next` | the current trial, issued (asking again returns the same one): its id, the two |
|  | stimuli's cue vectors, the deadline; never the correct side |
| `POST .../passive/answer` | `{id, response, rt_ms, timed_out}`: stored (idempotent by trial id), then |
|  | the next trial; `correct` only with feedback (training): in a test block the page learns nothing |

Draws: a trial's design cell (the treasure's side, balanced in each block) is drawn per block under the
key `passive-sides/{step}/{block}`; its pair under `passive/{step}/{trial}/0/0`, the first attempt's key,
which every repeat of the trial reuses: a repeat shows the very pair the participant saw before. The trial
stores its key (`draw`). A request draws the current trial only, whatever the step's size.

The server's clock: a trial is stamped when it is issued and when its answer arrives (`server_ms`); an
answer later than the trial's deadline plus the protocol's `network_allowance_ms` is stored as timed out
(`late`, the page's answer kept as `client_response`), and a page's `rt_ms` that does not fit the server's
interval is flagged (`rt_flag`).

A reload: a trial shown and not answered when the page reloads is stored as interrupted, then repeated or
skipped (`on_interrupt`). A repeat adds neither evidence nor time: it shows the same pair, and its deadline
runs from the trial's first showing (progress `shown_at_ms`): the page is given what is left of it, and an
answer counts as late from the first showing. When the deadline passed before the reload came back, the
trial is stored timed out (a second row, attempt + 1) and the next one follows. So reloading can never do
better than letting the trial run out, and the export counts each participant's interruptions.
"""

from __future__ import annotations

import dataclasses
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, RootModel, model_validator

from app.study.draws import draw_key, rng
from app.study.errors import InvalidInput, NotCurrent
from app.study.progress import Progress
from app.study.steps.base import (
    Action,
    Handled,
    In,
    Out,
    StepContext,
    StepKind,
    StepModel,
    StopHunt,
    TrialRow,
    ViewOut,
)
from sim.passive_log import PassiveTrialRecord

if TYPE_CHECKING:
    from strategies.stimuli import PassiveTrial


class PassiveStep(StepModel):
    kind: Literal["passive"]
    name: str = Field(min_length=1)
    phase: Literal["training", "test"]
    blocks: int = Field(default=1, ge=1, le=20)
    trials: int = Field(gt=0, le=2000)  # per block
    deadline_ms: int | Literal["group"] = "group"
    feedback: bool = False

    @model_validator(mode="after")
    def _deadline(self) -> PassiveStep:
        if isinstance(self.deadline_ms, int) and not 0 < self.deadline_ms <= 60_000:
            raise ValueError(f"deadline_ms must be 1..60000 or 'group', got {self.deadline_ms}")
        return self

    @property
    def n_trials(self) -> int:
        return self.blocks * self.trials


class AnswerIn(In):
    id: str = Field(min_length=1, max_length=128)
    response: Literal["left", "right"] | None = None
    rt_ms: float | None = Field(default=None, ge=0, le=600_000)
    timed_out: bool


class CueOut(Out):
    name: str
    values: list[str]


class PassiveView(ViewOut):
    kind: Literal["passive"]
    name: str
    phase: Literal["training", "test"]
    feedback: bool
    trial: int
    n_trials: int
    deadline_ms: int
    cues: list[CueOut]


class PassiveTrialOut(Out):
    id: str
    trial: int
    n_trials: int
    left: list[int]  # the left stimulus's cue values, in the view's cue order
    right: list[int]
    deadline_ms: int
    feedback: bool


class AnswerStoredOut(Out):
    stored: Literal[True]
    duplicate: Literal[False]
    timed_out: bool  # by the page's word or by the server's clock (late)
    correct: bool | None  # with feedback only


class AnswerDuplicateOut(Out):
    """The answer was stored before (a re-sent one): acknowledged again, nothing changes."""

    stored: Literal[False]
    duplicate: Literal[True]
    correct: bool | None


class AnswerOut(RootModel[AnswerStoredOut | AnswerDuplicateOut]):
    """The answer's acknowledgement: stored now, or stored before."""


# -- the trials --------------------------------------------------------------------------------------------


def deadline_ms(ctx: StepContext, step: PassiveStep) -> int:
    if step.deadline_ms == "group":
        return ctx.protocol.group(ctx.participant.group).passive_test_deadline_ms
    return step.deadline_ms


def block_base(ctx: StepContext, step_index: int) -> int:
    """How many passive blocks come before step `step_index`: the protocol numbers blocks across its steps."""
    return sum(s.blocks for s in ctx.protocol.steps[:step_index] if isinstance(s, PassiveStep))


def draw(ctx: StepContext, step: PassiveStep) -> tuple[str, PassiveTrial]:
    """The current trial and its draw key: the first attempt's, whatever the attempt (module docstring:
    Draws)."""
    from strategies.stimuli import CueValidityTable, block_sides, draw_trial

    progress = ctx.progress
    secret, i, j = progress.secret, progress.step, progress.trial
    assert secret is not None  # the runner gives every participant a secret before any draw
    block, k = divmod(j, step.trials)
    side_left = bool(block_sides(step.trials, rng(draw_key(secret, f"passive-sides/{i}/{block}")))[k])
    key = draw_key(secret, f"passive/{i}/{j}/0/0")
    trial = draw_trial(
        CueValidityTable(),
        phase=step.phase,
        block=block + 1,  # numbered from 1 within the step, as generate_trials does
        trial=k,
        left_is_treasure=side_left,
        deadline_ms=deadline_ms(ctx, step),
        feedback=step.feedback,
        rng=rng(key),
    )
    return key, trial


def shown_at_ms(progress: Progress) -> float | None:
    """When the current trial was first shown: its deadline runs from here, across repeats."""
    return progress.shown_at_ms if progress.shown_at_ms is not None else progress.issued_at_ms


def record(
    ctx: StepContext,
    step: PassiveStep,
    trial: PassiveTrial,
    response: str | None,
    rt_ms: float | None,
    timed_out: bool,
    *,
    interrupted: bool = False,
) -> PassiveTrialRecord:
    """The issued trial as a row of the passive log."""
    assert ctx.progress.issued is not None
    # draw_trial numbers a step's blocks from 1; the protocol numbers them across its steps
    return trial.record(
        ctx.progress.issued,
        response,
        rt_ms,
        timed_out,
        phase=step.phase,
        block=block_base(ctx, ctx.progress.step) + trial.block - 1,
        feedback=step.feedback,
        interrupted=interrupted,
    )


def rt_flag(rt_ms: float | None, server_ms: float | None, allowance_ms: int) -> str | None:
    """Why the page's RT does not fit the server's interval: the page times from stimulus onset, which
    comes after the server issued the trial and before the answer left, so rt_ms ≤ server_ms, and the
    difference (the network both ways and the drawing) stays within the network allowance."""
    if rt_ms is None or server_ms is None:
        return None
    if rt_ms > server_ms:
        return "rt_above_server_interval"
    if server_ms - rt_ms > allowance_ms:
        return "rt_below_server_interval"
    return None


def feedback(trial: PassiveTrialRecord) -> dict[str, bool | None]:
    """Win/lose, in training only: in a test block the page learns nothing about the correct side."""
    if not trial.feedback or trial.response is None:
        return {"correct": None}
    return {"correct": trial.response == trial.correct_side}


def utc(epoch_ms: float | None) -> datetime | None:
    return None if epoch_ms is None else datetime.fromtimestamp(epoch_ms / 1000.0, UTC)


# -- what the page sees and sends ----------------------------------------------------------------------------


def view(ctx: StepContext, step: PassiveStep) -> dict[str, Any]:
    from strategies.stimuli import DEFAULT_CUES

    return {
        "kind": "passive",
        "name": step.name,
        "phase": step.phase,
        "feedback": step.feedback,
        "trial": ctx.progress.trial,
        "n_trials": step.n_trials,
        "deadline_ms": deadline_ms(ctx, step),
        "cues": [{"name": c.name, "values": list(c.values)} for c in DEFAULT_CUES],
    }


def next_trial(ctx: StepContext, _: None) -> Handled:
    """The current trial, issued: the server's clock on it runs from here, its deadline from its first
    showing (a repeat gets what is left of it; asking again: the same one)."""
    step = ctx.current(PassiveStep)
    _, trial = draw(ctx, step)
    progress = None
    if ctx.progress.issued is None:
        now_ms = ctx.now_ms()
        first_ms = ctx.progress.shown_at_ms if ctx.progress.shown_at_ms is not None else now_ms
        progress = ctx.progress.replace(
            issued=ctx.progress.trial_id(), issued_at_ms=now_ms, shown_at_ms=first_ms
        )
    issued = progress or ctx.progress
    full_ms = deadline_ms(ctx, step)
    first_ms = shown_at_ms(issued)
    spent_ms = 0.0 if first_ms is None or issued.issued_at_ms is None else issued.issued_at_ms - first_ms
    return Handled(
        progress,
        {
            "id": issued.issued,
            "trial": issued.trial,
            "n_trials": step.n_trials,
            "left": list(trial.left),
            "right": list(trial.right),
            "deadline_ms": max(0, round(full_ms - spent_ms)),
            "feedback": step.feedback,
        },
    )


def answer(ctx: StepContext, body: AnswerIn) -> Handled:
    """Store the answer to the issued trial and move on; an answer stored before is acknowledged again
    (`duplicate`) and changes nothing. The server's interval decides whether it was in time."""
    received_ms = ctx.received_ms if ctx.received_ms is not None else ctx.now_ms()
    progress = ctx.progress
    if body.id != progress.issued:
        stored = {t.id: t for t in ctx.store.passive_trials(progress.session_id)}
        if body.id in stored:
            return Handled(None, {"stored": False, "duplicate": True, **feedback(stored[body.id])})
        raise NotCurrent(f"trial {body.id!r} is not the current trial")
    step = ctx.current(PassiveStep)
    key, trial = draw(ctx, step)
    client_timed_out = body.timed_out
    client_response = None if client_timed_out else body.response
    if not client_timed_out and client_response not in ("left", "right"):
        raise InvalidInput("response must be 'left' or 'right' unless the trial timed out")
    issued_ms, first_ms = progress.issued_at_ms, shown_at_ms(progress)
    server_ms = None if issued_ms is None else round(max(received_ms - issued_ms, 0.0), 1)
    allowance_ms = ctx.protocol.network_allowance_ms
    # a repeat's deadline runs from the trial's first showing: a reload buys no time
    since_first_ms = None if first_ms is None else received_ms - first_ms
    late = (
        not client_timed_out
        and since_first_ms is not None
        and since_first_ms > trial.deadline_ms + allowance_ms
    )
    timed_out = client_timed_out or late
    try:
        row = dataclasses.replace(
            record(ctx, step, trial, None if timed_out else client_response, body.rt_ms, timed_out),
            draw=key,
            server_ms=server_ms,
            late=late,
            rt_flag=rt_flag(body.rt_ms, server_ms, allowance_ms),
            client_response=client_response if late else None,
        )
    except ValueError as exc:  # the record names the field the page sent wrong
        raise InvalidInput(str(exc)) from None
    return Handled(
        progress.next_trial(step.n_trials),
        {"stored": True, "duplicate": False, "timed_out": timed_out, **feedback(row)},
        (TrialRow(progress.session_id, row, issued_at=utc(issued_ms), received_at=utc(received_ms)),),
    )


def resume(ctx: StepContext, step: PassiveStep, _: StopHunt | None) -> Handled | None:
    """The page reloaded: a trial shown and not answered is stored as interrupted, then `on_interrupt`; a
    repeat whose deadline (from its first showing) has passed is stored timed out too and skipped. One
    whose answer is stored already (by a server that stored the answer and its progress apart and died
    between them) is passed: answered once, never issued again."""
    progress = ctx.progress
    if progress.issued is None:
        return None
    stored = {t.id: t for t in ctx.store.passive_trials(progress.session_id)}.get(progress.issued)
    if stored is not None and not stored.interrupted:
        return Handled(progress.next_trial(step.n_trials))
    key, trial = draw(ctx, step)
    row = record(ctx, step, trial, None, None, False, interrupted=True)
    cut = TrialRow(progress.session_id, dataclasses.replace(row, draw=key), utc(progress.issued_at_ms))
    after = progress.interrupted(ctx.protocol.on_interrupt, step.n_trials)
    first_ms = shown_at_ms(progress)
    if after.step != progress.step or after.trial != progress.trial or first_ms is None:
        return Handled(after, rows=(cut,))  # skipped
    now_ms = ctx.now_ms()
    if now_ms - first_ms < trial.deadline_ms:
        return Handled(after, rows=(cut,))  # repeated, with what is left of its deadline
    timed_out = after.replace(issued=after.trial_id(), issued_at_ms=now_ms)
    late_ctx = dataclasses.replace(ctx, progress=timed_out)
    row = record(late_ctx, step, trial, None, None, True)
    late = TrialRow(
        progress.session_id,
        dataclasses.replace(row, draw=key, server_ms=round(now_ms - first_ms, 1)),
        issued_at=utc(first_ms),
        received_at=utc(now_ms),
    )
    return Handled(timed_out.next_trial(step.n_trials), rows=(cut, late))


KIND = StepKind(
    PassiveStep,
    view,
    PassiveView,
    actions=(
        Action("passive/next", next_trial, response=PassiveTrialOut, summary="the current passive trial"),
        Action(
            "passive/answer",
            answer,
            body=AnswerIn,
            response=AnswerOut,
            timed=True,
            summary="the answer to the current passive trial",
        ),
    ),
    resume=resume,
)
