"""Step `active_training`: what treasure looks like, before the hunts: objects shown feature by feature,
then their class.

    {"kind": "active_training", "name": "...", "scenario": "human-study", "trials": 100,
     "feature_ms": 700, "class_ms": 1200}

The items are drawn from the scenario's model under the key `2/{step}` (app.study.draws). The page
(static/js/steps/active_training.js) shows each item's features, `feature_ms` apart, then its class for
`class_ms`, and sends `POST .../advance {step, trial}`. The server paces them: an item passed before it has
been shown for its features' and class's times, counted from when it became current on the server, is
refused (`TooEarly`, naming the wait).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field

from app.study.draws import seed
from app.study.errors import NotCurrent, TooEarly
from app.study.progress import Progress
from app.study.steps.base import Out, StepContext, StepKind, StepModel, ViewOut, check_scenario


class ActiveTrainingStep(StepModel):
    kind: Literal["active_training"]
    name: str = Field(min_length=1)
    scenario: str = "human-study"
    trials: int = Field(gt=0, le=1000)
    feature_ms: int = Field(default=700, gt=0, le=10_000)  # each feature is shown for this long
    class_ms: int = Field(default=1200, gt=0, le=10_000)  # then the class


class FeatureOut(Out):
    name: str
    value: str


class TrainingItemOut(Out):
    features: list[FeatureOut]
    class_: str = Field(alias="class")


class ActiveTrainingView(ViewOut):
    kind: Literal["active_training"]
    name: str
    trial: int
    n_trials: int
    feature_ms: int
    class_ms: int
    items: list[TrainingItemOut]  # the current item and those after it


def items(ctx: StepContext, step: ActiveTrainingStep) -> list[dict[str, Any]]:
    """The step's items, drawn under its key."""
    from sim.scenario import load_scenario

    assert ctx.progress.secret is not None
    model = load_scenario(step.scenario).model
    generator = np.random.default_rng(seed(ctx.progress.secret, 2, ctx.progress.step))
    classes, features = model.compiled.sample(step.trials, generator)
    return [
        {
            "features": [
                {"name": f.name, "value": f.values[int(v)]} for f, v in zip(model.features, row, strict=True)
            ],
            "class": model.class_variable.values[int(c)],
        }
        for c, row in zip(classes, features, strict=True)
    ]


def view(ctx: StepContext, step: ActiveTrainingStep) -> dict[str, Any]:
    return {
        "kind": "active_training",
        "name": step.name,
        "trial": ctx.progress.trial,
        "n_trials": step.trials,
        "feature_ms": step.feature_ms,
        "class_ms": step.class_ms,
        "items": items(ctx, step)[ctx.progress.trial :],
    }


def advance(ctx: StepContext, step: ActiveTrainingStep, trial: int | None) -> Progress:
    """The page is done with item `trial`: the next one, once this one has been shown for its times."""
    from sim.scenario import load_scenario

    progress = ctx.progress
    if trial != progress.trial:
        raise NotCurrent(f"item {trial} is not the current item")
    shown_ms = len(load_scenario(step.scenario).model.features) * step.feature_ms + step.class_ms
    since_ms = progress.current_since_ms()
    since_ms = ctx.now_ms() if since_ms is None else since_ms
    wait_ms = math.ceil(since_ms + shown_ms - ctx.now_ms())
    if wait_ms > 0:
        raise TooEarly(
            f"item {progress.trial} of {step.name!r} is shown for {shown_ms} ms: advance in {wait_ms} ms",
            wait_ms,
        )
    return progress.next_trial(step.trials)


def check(step: ActiveTrainingStep) -> None:
    check_scenario(step.scenario)


KIND = StepKind(ActiveTrainingStep, view, ActiveTrainingView, advance=advance, check=check)
