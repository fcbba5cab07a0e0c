"""Step `consent`: always the protocol's first step, and only there; nothing is stored before it.

    {"kind": "consent", "title": "...", "text": "..."}

The study page shows it before entry (`GET /api/study/{id}` sends its title and text) and enters with
`POST .../enter {consent: true}`; the participant's progress starts at the step after it. Were it ever the
current step, the page would show it as an instructions page.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from app.study.progress import Progress
from app.study.steps.base import StepContext, StepKind, StepModel
from app.study.steps.instructions import InstructionsView


class ConsentStep(StepModel):
    kind: Literal["consent"]
    title: str = "Consent"
    text: str = Field(min_length=1)


def view(_: StepContext, step: ConsentStep) -> dict[str, Any]:
    return {"kind": "instructions", "title": step.title, "text": step.text}


def advance(ctx: StepContext, _step: ConsentStep, _trial: int | None) -> Progress:
    return ctx.progress.next_step()


KIND = StepKind(ConsentStep, view, InstructionsView, advance=advance)
