"""Step `debrief`: what the study was about, and an optional comment.

    {"kind": "debrief", "title": "...", "text": "...", "comments": true}

The page (static/js/steps/debrief.js) shows the text (and a comment box when `comments`) and sends
`POST .../debrief {step, comment}`; a comment is stored when the step asks for one.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from app.study.steps.base import Action, Handled, In, StepContext, StepKind, StepModel, ViewOut


class DebriefStep(StepModel):
    kind: Literal["debrief"]
    title: str = "About this study"
    text: str = Field(min_length=1)
    comments: bool = False  # a free-text box whose answer is stored


class DebriefIn(In):
    step: int = Field(ge=0)
    comment: str | None = Field(default=None, max_length=4000)


class DebriefView(ViewOut):
    kind: Literal["debrief"]
    title: str
    text: str
    comments: bool


def view(_: StepContext, step: DebriefStep) -> dict[str, Any]:
    return {"kind": "debrief", "title": step.title, "text": step.text, "comments": step.comments}


def read(ctx: StepContext, body: DebriefIn) -> Handled:
    """The participant read the debrief (and left `comment`, stored when the step asks for comments)."""
    step = ctx.at(body.step, DebriefStep)
    if body.comment and step.comments:
        ctx.store.add_participant_event(
            ctx.participant.id, "debrief", {"comment": body.comment}, step=body.step
        )
    return Handled(ctx.progress.next_step())


KIND = StepKind(
    DebriefStep,
    view,
    DebriefView,
    actions=(Action("debrief", read, body=DebriefIn, summary="the debrief read (and a comment)"),),
)
