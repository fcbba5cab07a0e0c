"""Step `instructions`: a page of text; Continue (or Space) moves on.

    {"kind": "instructions", "title": "...", "text": "..."}

The page (static/js/steps/instructions.js) shows the title and text and sends `POST .../advance {step}`.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from app.study.progress import Progress
from app.study.steps.base import StepContext, StepKind, StepModel, ViewOut


class InstructionsStep(StepModel):
    kind: Literal["instructions"]
    title: str = "Instructions"
    text: str = Field(min_length=1)


class InstructionsView(ViewOut):
    kind: Literal["instructions"]
    title: str
    text: str


def view(_: StepContext, step: InstructionsStep) -> dict[str, Any]:
    return {"kind": "instructions", "title": step.title, "text": step.text}


def advance(ctx: StepContext, _step: InstructionsStep, _trial: int | None) -> Progress:
    return ctx.progress.next_step()


KIND = StepKind(InstructionsStep, view, InstructionsView, advance=advance)
