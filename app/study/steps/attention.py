"""Step `attention`: an attention check, scored on the server.

    {"kind": "attention", "name": "...", "title": "...", "question": "...", "options": ["...", ...],
     "answer": 1}

`answer` is the index of the right option; it is never sent to the page. The page
(static/js/steps/attention.js) shows the question and options and sends `POST .../attention {step, option}`;
the answer is stored with whether it was right, and the participant moves on.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from app.study.errors import InvalidInput
from app.study.steps.base import Action, Handled, In, StepContext, StepKind, StepModel, ViewOut


class AttentionStep(StepModel):
    kind: Literal["attention"]
    name: str = Field(min_length=1)
    title: str = "A quick question"
    question: str = Field(min_length=1, max_length=2000)
    options: tuple[str, ...] = Field(min_length=2, max_length=10)
    answer: int = Field(ge=0)  # index into options; scored on the server, never sent to the page

    @model_validator(mode="after")
    def _answer(self) -> AttentionStep:
        if self.answer >= len(self.options):
            raise ValueError(f"answer must index options (0..{len(self.options) - 1}), got {self.answer}")
        return self


class AttentionIn(In):
    step: int = Field(ge=0)
    option: int = Field(ge=0, le=100)


class AttentionView(ViewOut):
    kind: Literal["attention"]
    name: str
    title: str
    question: str
    options: list[str]


def view(_: StepContext, step: AttentionStep) -> dict[str, Any]:
    # the right option stays on the server
    return {
        "kind": "attention",
        "name": step.name,
        "title": step.title,
        "question": step.question,
        "options": list(step.options),
    }


def answer(ctx: StepContext, body: AttentionIn) -> Handled:
    """Store and score the answer (an option's index); move on."""
    step = ctx.at(body.step, AttentionStep)
    if not 0 <= body.option < len(step.options):
        raise InvalidInput(f"option must be 0..{len(step.options) - 1}, got {body.option}")
    ctx.store.add_participant_event(
        ctx.participant.id,
        "attention",
        {
            "name": step.name,
            "option": body.option,
            "answer": step.options[body.option],
            "correct": body.option == step.answer,
        },
        step=body.step,
    )
    return Handled(ctx.progress.next_step())


KIND = StepKind(
    AttentionStep,
    view,
    AttentionView,
    actions=(Action("attention", answer, body=AttentionIn, summary="the answer to an attention check"),),
)
