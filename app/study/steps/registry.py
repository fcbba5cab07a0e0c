"""The step kinds a protocol may hold, by kind: one module each (app/study/steps/<kind>.py), one line here.

The protocol's step union (app.study.protocol), the runner's dispatch (view, advance, resume, the page's
actions: app.study.runner) and the participant's routes (app.web.study) all read `KINDS`; the study page
loads the page modules `PAGE_MODULES` (static/js/steps/<name>.js). The order is the protocol union's (the
order a file's unknown kind is told the known ones in).
"""

from __future__ import annotations

from collections.abc import Iterable
from types import MappingProxyType
from typing import Annotated, Any, Union

from pydantic import Field

from app.study.steps import (
    active,
    active_training,
    attention,
    consent,
    debrief,
    device,
    done,
    instructions,
    passive,
)
from app.study.steps.base import Action, StepKind, literal_of

KINDS: MappingProxyType[str, StepKind[Any]] = MappingProxyType(
    {
        kind.kind: kind
        for kind in (
            consent.KIND,
            instructions.KIND,
            passive.KIND,
            active_training.KIND,
            active.KIND,
            device.KIND,
            attention.KIND,
            debrief.KIND,
        )
    }
)

# the models of a protocol's steps, told apart by `kind`
Step = Annotated[Union[tuple(k.model for k in KINDS.values())], Field(discriminator="kind")]  # noqa: UP007

# what the page is shown (GET .../view), told apart by `kind`: each kind's view, and the end
VIEW_MODELS = tuple(dict.fromkeys([*(k.view_model for k in KINDS.values()), done.DoneView]))
View = Annotated[Union[VIEW_MODELS], Field(discriminator="kind")]  # noqa: UP007

# the page's module of each view kind (static/js/steps/<name>.js), loaded by the study page
PAGE_MODULES = tuple(literal_of(m, "kind") for m in VIEW_MODELS)


def _by_path(kinds: Iterable[StepKind[Any]]) -> MappingProxyType[str, Action[Any]]:
    actions: dict[str, Action[Any]] = {}
    for kind in kinds:
        for action in kind.actions:
            if action.path in actions or action.path in RESERVED_PATHS:
                raise ValueError(f"step kind {kind.kind!r}: the path {action.path!r} is taken")
            actions[action.path] = action
    return MappingProxyType(actions)


# what the participant's routes answer themselves (app.web.study); a step's action needs a path of its own
RESERVED_PATHS = ("enter", "resume", "view", "advance", "fullscreen", "active/start")
# the requests the page sends at a step, by path (POST /api/study/{id}/{path})
ACTIONS = _by_path(KINDS.values())
