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
key `passive-sides/{step}/{block}`; its pair per attempt under `passive/{step}/{trial}/{attempt}/{redraw}`,
and a repeat's pair differs from the attempt before (redrawn under the next key until it does). The trial
stores its key (`draw`). A request draws the current trial only, whatever the step's size.

The server's clock: a trial is stamped when it is issued and when its answer arrives (`server_ms`); an
answer later than the trial's deadline plus the protocol's `network_allowance_ms` is stored as timed out
(`late`, the page's answer kept as `client_response`), and a page's `rt_ms` that does not fit the server's
interval is flagged (`rt_flag`). A trial shown and not answered when the page reloads is stored as
interrupted, then repeated with a fresh pair of the same design cell, or skipped (`on_interrupt`).
"""

from __future__ import annotations

import dataclasses
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, RootModel, model_validator

from app.study.draws import draw_key, rng
from app.study.errors import InvalidInput, NotCurrent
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

MAX_REDRAWS = 1000  # a repeat's pair differs from the one before; two equal pairs in a row are rare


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
    """The current trial and its draw key (module docstring: Draws)."""
    from strategies.stimuli import CueValidityTable, block_sides, draw_trial

    progress = ctx.progress
    secret, i, j = progress.secret, progress.step, progress.trial
    assert secret is not None  # the runner gives every participant a secret before any draw
    block, k = divmod(j, step.trials)
    side_left = bool(block_sides(step.trials, rng(draw_key(secret, f"passive-sides/{i}/{block}")))[k])
    table = CueValidityTable()
    before = None
    for attempt in range(progress.attempt + 1):
        for redraw in range(MAX_REDRAWS):
            key = draw_key(secret, f"passive/{i}/{j}/{attempt}/{redraw}")
            trial = draw_trial(
                table,
                phase=step.phase,
                block=block + 1,  # numbered from 1 within the step, as generate_trials does
                trial=k,
                left_is_treasure=side_left,
                deadline_ms=deadline_ms(ctx, step),
                feedback=step.feedback,
                rng=rng(key),
            )
            if (trial.left, trial.right) != before:
                break
        before = (trial.left, trial.right)
    return key, trial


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
    """The current trial, issued: the server's clock on it runs from here (asking again: the same one)."""
    step = ctx.current(PassiveStep)
    _, trial = draw(ctx, step)
    progress = None
    if ctx.progress.issued is None:
        progress = ctx.progress.replace(issued=ctx.progress.trial_id(), issued_at_ms=ctx.now_ms())
    issued = progress or ctx.progress
    return Handled(
        progress,
        {
            "id": issued.issued,
            "trial": issued.trial,
            "n_trials": step.n_trials,
            "left": list(trial.left),
            "right": list(trial.right),
            "deadline_ms": deadline_ms(ctx, step),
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
    issued_ms = progress.issued_at_ms
    server_ms = None if issued_ms is None else round(max(received_ms - issued_ms, 0.0), 1)
    allowance_ms = ctx.protocol.network_allowance_ms
    late = not client_timed_out and server_ms is not None and server_ms > trial.deadline_ms + allowance_ms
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
        TrialRow(progress.session_id, row, issued_at=utc(issued_ms), received_at=utc(received_ms)),
    )


def resume(ctx: StepContext, step: PassiveStep, _: StopHunt | None) -> Handled | None:
    """The page reloaded: a trial shown and not answered is stored as interrupted, then `on_interrupt`.
    One whose answer is stored already (by a server that stored the answer and its progress apart and
    died between them) is passed: answered once, never issued again."""
    progress = ctx.progress
    if progress.issued is None:
        return None
    stored = {t.id: t for t in ctx.store.passive_trials(progress.session_id)}.get(progress.issued)
    if stored is not None and not stored.interrupted:
        return Handled(progress.next_trial(step.n_trials))
    key, trial = draw(ctx, step)
    row = record(ctx, step, trial, None, None, False, interrupted=True)
    return Handled(
        progress.interrupted(ctx.protocol.on_interrupt, step.n_trials),
        row=TrialRow(progress.session_id, dataclasses.replace(row, draw=key), utc(progress.issued_at_ms)),
    )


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
