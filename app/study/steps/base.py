"""What a step kind is made of, and what its code is given.

A step kind is one module, `app/study/steps/<kind>.py`, whose `KIND` (a `StepKind`) is listed in
`app/study/steps/registry.py`; the page's side is `static/js/steps/<view kind>.js`. Its parts:

| part | what |
|---|---|
| `model` | the protocol's model of the step (a `StepModel` with `kind: Literal["<kind>"]`): the file format |
| `view(ctx, step)` | what the page shows at the step: only what the participant may see |
| `view_model` | the response model of that view; its `kind` names the page's module |
| `actions` | what the page may send at the step: `POST /api/study/{id}/{path}`, each with its request |
|  | model, its handler and its response model (app.web.study adds one route per action) |
| `advance(ctx, step, trial)` | the page is done with the step or its item `trial` (`POST .../advance`) |
| `resume(ctx, step, stop_hunt)` | the page (re)loaded at the step: what it cut is kept, repeated or skipped |
|  | (a `Handled`, or None: nothing changes) |
| `check(step)` | checks at load beyond the model (a shipped scenario, a start region): `StepProblem` |

Handlers run under the participant's lock (app.study.runner) with a `StepContext` and return a `Handled`:
the new progress (the runner stores it; None: nothing changed), the response, and a trial row the runner
stores in the progress's own transaction.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import datetime
from typing import TYPE_CHECKING, Any, Generic, Literal, Protocol, TypeVar

from pydantic import BaseModel, ConfigDict, Field

from app.study.errors import NotCurrent
from app.study.progress import Progress

if TYPE_CHECKING:
    from app.store import Participant, Store
    from sim.passive_log import PassiveTrialRecord


class Model(BaseModel):
    """The protocol file's models: frozen, and a field they do not know is an error."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class StepModel(Model):
    kind: str


class In(BaseModel):
    """A request body the page sends: a field it should not send is an error."""

    model_config = ConfigDict(extra="forbid")


class Out(BaseModel):
    """A response to the page (documented in the OpenAPI schema, checked when it is sent)."""

    model_config = ConfigDict(extra="forbid")


class ViewOut(Out):
    """What every view holds: where the participant is in the protocol."""

    study: str
    step: int
    n_steps: int
    pilot: bool


class AdvanceIn(In):
    step: int = Field(ge=0)
    trial: int | None = Field(default=None, ge=0)


class GroupRules(Protocol):
    @property
    def passive_test_deadline_ms(self) -> int: ...


class StudyRules(Protocol):
    """What a step's code reads of the protocol it is part of (app.study.protocol.Protocol is one)."""

    @property
    def steps(self) -> tuple[StepModel, ...]: ...

    @property
    def network_allowance_ms(self) -> int: ...

    @property
    def on_interrupt(self) -> Literal["repeat", "skip"]: ...

    def group(self, name: str) -> GroupRules: ...


S = TypeVar("S", bound=StepModel)


@dataclass(frozen=True)
class StepContext:
    """One request's participant, their protocol and progress, the store and the server's clock."""

    participant: Participant
    protocol: StudyRules
    progress: Progress
    store: Store
    # the wall clock, epoch ms: a trial's issue and its answer's receipt may be stamped by two processes
    now_ms: Callable[[], float]
    worker_id: str = ""  # this process's name (settings.worker_id): whose hunts it runs
    received_ms: float | None = None  # when a timed action's request reached the runner (`Action.timed`)

    def current(self, model: type[S]) -> S:
        """The current step if it is a `model` one, else `NotCurrent`."""
        i, steps = self.progress.step, self.protocol.steps
        if i >= len(steps) or not isinstance(steps[i], model):
            raise NotCurrent(
                f"the participant is not at a {model.__name__.removesuffix('Step').lower()} step"
            )
        return steps[i]

    def at(self, step_index: int, model: type[S]) -> S:
        """The current step, which the page names `step_index`, if it is a `model` one."""
        step = self.current(model)
        if step_index != self.progress.step:
            raise NotCurrent(f"step {step_index} is not the current step")
        return step


@dataclass(frozen=True)
class TrialRow:
    """A passive trial to store with the progress that moves past it, in one transaction (the store's
    `add_passive_trial_with_progress`): a crash between two writes would leave it stored and still
    current, to be issued and answered again."""

    session_id: str
    record: PassiveTrialRecord
    issued_at: datetime | None = None
    received_at: datetime | None = None


@dataclass(frozen=True)
class Handled:
    """What a handler did: the participant's new progress (None: unchanged), its response, and the trial
    rows stored with that progress, in order, in its transaction (`TrialRow`; they need a progress)."""

    progress: Progress | None = None
    response: Mapping[str, Any] | None = None
    rows: tuple[TrialRow, ...] = ()


B = TypeVar("B", bound=In | None)


@dataclass(frozen=True)
class Action(Generic[B]):
    """A request the page sends at a step of this kind: `POST /api/study/{id}/{path}`."""

    path: str
    handle: Callable[[StepContext, B], Handled]  # (context, the request or None) -> Handled
    body: type[B] | None = None  # the request model; None: the request has no body
    response: type[BaseModel] | None = None  # the response model; None: the participant's view afterwards
    with_view: bool = False  # the response also holds the view afterwards, as `view`
    timed: bool = False  # the handler reads when the request arrived (`StepContext.received_ms`)
    summary: str = ""


class StepProblem(ValueError):
    """A step the model accepts but the server cannot run (`field` names the step's field)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


StopHunt = Callable[[str], bool]  # stop the participant's running hunt; True if one was running


@dataclass(frozen=True)
class StepKind(Generic[S]):
    model: type[S]
    view: Callable[[StepContext, S], dict[str, Any]]
    view_model: type[ViewOut]
    actions: tuple[Action[Any], ...] = ()
    advance: Callable[[StepContext, S, int | None], Progress] | None = None
    resume: Callable[[StepContext, S, StopHunt | None], Handled | None] | None = None
    check: Callable[[S], None] | None = None

    @property
    def kind(self) -> str:
        return literal_of(self.model, "kind")


def literal_of(model: type[BaseModel], field: str) -> str:
    """The one value a model's `Literal` field takes (a step's `kind`)."""
    (value,) = model.model_fields[field].annotation.__args__  # type: ignore[union-attr]
    return value


def check_scenario(name: str) -> None:
    """A step's scenario is a shipped one's name or alias (never a path: a protocol comes from a browser
    and runs on the server), and it loads."""
    from sim.scenario import load_scenario, shipped_scenarios

    shipped = shipped_scenarios()
    names = {*shipped, *(a for info in shipped.values() for a in info["aliases"])}
    if name not in names:
        raise StepProblem(
            "scenario", f"unknown scenario {name[:64]!r}; shipped scenarios are {sorted(names)}"
        )
    try:
        load_scenario(name)
    except ValueError as exc:
        raise StepProblem("scenario", str(exc)) from None
