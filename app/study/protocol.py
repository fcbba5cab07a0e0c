"""Study protocols: what a participant goes through, as a JSON (or YAML) file, checked when it is loaded.

    {"format": "treasurehunt-protocol/1", "id": "paper", "name": "...", "display_name": "...",
     "groups": [{"name": "moderate", "passive_test_deadline_ms": 750}, ...],
     "assignment": "balanced" | "random",       # how a new participant gets a group
     "assignment_timeout_s": 3600,               # balanced: who counts (below)
     "on_repeat_pid": "resume" | "refuse",       # a recruitment id that entered before, entering again
     "network_allowance_ms": 250,                # passive answers later than deadline + this: timed out
     "on_interrupt": "repeat" | "skip",          # a trial left by a reload is kept (marked) and then ...
     "max_interruptions": 3,                     # the export warns about a participant with more
     "max_hunt_lag_s": 1.0,                      # ... and flags a hunt that fell this far behind real time
     "steps": [
       {"kind": "consent", "title": "...", "text": "..."},                 # always the first step
       {"kind": "instructions", "title": "...", "text": "..."},
       {"kind": "passive", "name": "...", "phase": "training" | "test", "blocks": 1, "trials": 240,
        "deadline_ms": 2000 | "group", "feedback": true},
       {"kind": "active_training", "name": "...", "scenario": "human-study", "trials": 100,
        "feature_ms": 700, "class_ms": 1200},
       {"kind": "active", "name": "...", "scenario": "human-study", "order": "fixed" | "shuffled",
        "conditions": [{"condition": "none", "horizon_s": 600}, {"condition": "money", "budget": 30},
                       {"condition": "fog"}], "feedback": false,
        "start_region": "anywhere" | "fixed" | {"box_m": [x0, y0, x1, y1], "theta_deg": [-180, 180]}}],
     "end_text": "...",
     "completion": {"code": "C1A2B3", "redirect_url": "https://app.prolific.com/submissions/complete?cc={code}",
                    "per_participant": false}}

More step kinds: `device`, `attention`, `debrief`. Each kind is a module, `app/study/steps/<kind>.py`, that
holds its fields, what the page is shown at it and what the page may send (app.study.steps.base), listed in
`app/study/steps/registry.py`; the page's side is `static/js/steps/<kind>.js`. `completion.redirect_url`:
app.study.steps.done. `completion.per_participant`: each participant who finishes is shown a code of their
own (`code`, then "-" and 10 random letters and digits, ~50 bits: a code cannot be guessed or shared), the
same at every reload, stored with them and listed in the export's participants.csv (`completion_code`) to
check submissions against; a service that takes one code for all (Prolific's redirect) needs it off.
A step's `scenario` is a shipped scenario's name or alias (never a path: a protocol comes from a browser
and runs on the server). Any error is a `ProtocolError` naming the file and the field
(`steps.3.trials: ...`), never quoting the file's content.

`name` is the experimenter's (the protocol's own title, which may state the hypothesis): participants never
see it. `display_name` is what they see: a study made from the protocol is named with it unless the
experimenter names the study (`POST /api/studies` `name`), and the study's name heads the participant's
page (default "Online study").
`assignment_timeout_s`: the balanced assignment counts, per group, the participants
who finished or whose progress changed within this many seconds (excluded and deleted ones never).
`on_repeat_pid`: a second entry with a recruitment id the study has seen resumes that participant (the
first browser's session ends) or is refused with a message; a finished or excluded one is always refused.
`network_allowance_ms`: the server's interval from issuing a passive trial to receiving its answer may
exceed the deadline by this much (the network both ways, the drawing) before the answer counts as timed out.
`max_interruptions`: the study export (app.exports.study) warns about each participant with more
interruptions than this (passive trials left unanswered by a reload, hunts cut before their end). A reload
gains nothing (app.study.steps.passive), but many of them mean a flaky connection or a participant probing
the task: the warning asks the experimenter to look. The default, 3, lets a participant's connection fail
once or twice in a session without a warning.
`max_hunt_lag_s`: a hunt whose steps fell more than this far behind real time (each step row's `lag_s`: an
overloaded server runs a hunt slower than real time, and the participant moves slower than they should)
is flagged `slowed` in the export (the hunts table, the manifest's warnings) and on the results page. The
default, 1 s: a server keeping up lags by under a frame (33 ms); 1 s is a hunt stretched by a second.
"""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, model_validator

from app.study.steps.base import Model, StepProblem
from app.study.steps.done import PLACEHOLDERS
from app.study.steps.registry import KINDS, Step

FORMAT = "treasurehunt-protocol/1"
SHIPPED = ("paper", "demo")  # protocol files in app/study/protocols/
STEP_KINDS = tuple(KINDS)
DEFAULT_DISPLAY_NAME = "Online study"
DEFAULT_MAX_INTERRUPTIONS = 3  # a connection may fail once or twice in a session without a warning
DEFAULT_MAX_HUNT_LAG_S = 1.0  # a server keeping up lags by under a frame; this is a hunt a second slow


class ProtocolError(ValueError):
    pass


class Group(Model):
    name: str = Field(pattern=r"^[a-z][a-z0-9-]{0,31}$")
    passive_test_deadline_ms: int = Field(gt=0, le=60_000)


class Completion(Model):
    code: str | None = Field(default=None, pattern=r"^[A-Za-z0-9_-]{1,64}$")
    per_participant: bool = False  # each participant their own code: `code` (if any), "-", 10 random letters
    redirect_url: str | None = Field(default=None, max_length=2000)

    @model_validator(mode="after")
    def _url(self) -> Completion:
        url = self.redirect_url
        if url is not None and not (
            url.startswith(("https://", "http://")) or (url.startswith("/") and not url.startswith("//"))
        ):
            raise ValueError(f"redirect_url must be an http(s) URL or a path on this server, got {url!r}")
        unknown = sorted(set(re.findall(r"\{(\w*)\}", url or "")) - set(PLACEHOLDERS))
        if unknown:
            raise ValueError(f"redirect_url placeholders must be among {list(PLACEHOLDERS)}, got {unknown}")
        return self


class Protocol(Model):
    format: Literal["treasurehunt-protocol/1"]
    id: str = Field(pattern=r"^[a-z0-9][a-z0-9-]{0,63}$")
    name: str = Field(min_length=1, max_length=200)
    # what participants read in the page's header; never the name above, which may state the hypothesis
    display_name: str = Field(default=DEFAULT_DISPLAY_NAME, min_length=1, max_length=80)
    groups: tuple[Group, ...] = Field(min_length=1, max_length=20)
    assignment: Literal["balanced", "random"] = "balanced"
    assignment_timeout_s: int = Field(default=3600, gt=0, le=30 * 86_400)
    on_repeat_pid: Literal["resume", "refuse"] = "resume"
    network_allowance_ms: int = Field(default=250, ge=0, le=10_000)
    on_interrupt: Literal["repeat", "skip"] = "repeat"
    max_interruptions: int = Field(default=DEFAULT_MAX_INTERRUPTIONS, ge=0, le=10_000)
    max_hunt_lag_s: float = Field(default=DEFAULT_MAX_HUNT_LAG_S, gt=0, le=3600)
    steps: tuple[Step, ...] = Field(min_length=2, max_length=50)
    end_text: str = "Thank you: the study is complete."
    completion: Completion | None = None

    @model_validator(mode="after")
    def _structure(self) -> Protocol:
        if self.steps[0].kind != "consent":
            raise ValueError("steps.0 must be the consent step: nothing is stored before consent")
        if any(s.kind == "consent" for s in self.steps[1:]):
            raise ValueError("only steps.0 may be a consent step")
        names = [g.name for g in self.groups]
        if len(set(names)) != len(names):
            raise ValueError(f"group names must differ, got {names}")
        steps = [s.name for s in self.steps if hasattr(s, "name")]
        if len(set(steps)) != len(steps):
            raise ValueError(f"step names must differ, got {steps}")
        return self

    def group(self, name: str) -> Group:
        for g in self.groups:
            if g.name == name:
                return g
        raise ProtocolError(f"protocol {self.id!r} has no group {name!r}")

    def to_document(self) -> dict[str, Any]:
        return self.model_dump(mode="json")


def _where(loc: tuple[int | str, ...]) -> str:
    # pydantic puts the union member's tag in the path (steps.2.passive.trials): keep the index and field
    return ".".join(str(p) for p in loc if p not in STEP_KINDS)


def parse_protocol(document: Any, source: str = "<protocol>") -> Protocol:
    """A checked `Protocol` from a parsed JSON/YAML document; errors name the source and each bad field."""
    if not isinstance(document, dict):
        raise ProtocolError(f"{source}: a protocol must be a JSON object, got {type(document).__name__}")
    if document.get("format") != FORMAT:
        raise ProtocolError(f"{source}: format must be {FORMAT!r}, got {document.get('format')!r:.40}")
    try:
        protocol = Protocol.model_validate(document)
    except ValidationError as exc:
        problems = [f"{_where(e['loc']) or '(top)'}: {e['msg']}" for e in exc.errors()[:5]]
        raise ProtocolError(f"{source}: " + "; ".join(problems)) from None
    _check_steps(protocol, source)
    return protocol


def _check_steps(protocol: Protocol, source: str) -> None:
    """What each kind checks beyond its model (a shipped scenario, a start region), step by step."""
    for i, step in enumerate(protocol.steps):
        check = KINDS[step.kind].check
        if check is None:
            continue
        try:
            check(step)
        except StepProblem as exc:
            raise ProtocolError(f"{source}: steps.{i}.{exc.field}: {exc}") from None


def parse_protocol_text(text: str, source: str = "<protocol>") -> Protocol:
    """JSON, or YAML when PyYAML is installed and the text is not JSON."""
    too_deep = ProtocolError(f"{source}: nested too deeply (a protocol is a few levels deep)")
    try:
        document = json.loads(text)
    except RecursionError:
        raise too_deep from None
    except json.JSONDecodeError as exc:
        try:
            import yaml
        except ImportError:
            raise ProtocolError(f"{source}: not JSON ({exc.msg}, line {exc.lineno})") from None
        try:
            document = yaml.safe_load(text)
        except RecursionError:
            raise too_deep from None
        except yaml.YAMLError as yexc:
            raise ProtocolError(f"{source}: neither JSON nor YAML ({_yaml_problem(yexc)})") from None
    try:
        return parse_protocol(document, source)
    except RecursionError:
        raise too_deep from None


def _yaml_problem(exc: Exception) -> str:
    # PyYAML's message quotes the offending lines; say only what and where
    problem = getattr(exc, "problem", None) or type(exc).__name__
    mark = getattr(exc, "problem_mark", None)
    return f"{problem}, line {mark.line + 1} column {mark.column + 1}" if mark is not None else problem


def load_protocol(name_or_path: str | Path) -> Protocol:
    """A shipped protocol by name (`paper`, `demo`) or a protocol file by path (the web app passes only
    shipped names: `app.web.study`)."""
    text_name = str(name_or_path)
    if text_name in SHIPPED:
        text = resources.files("app.study").joinpath("protocols", f"{text_name}.json").read_text("utf-8")
        return parse_protocol_text(text, f"{text_name}.json")
    path = Path(text_name)
    if not path.is_file():
        raise ProtocolError(f"{text_name}: no such protocol file (shipped protocols: {', '.join(SHIPPED)})")
    return parse_protocol_text(path.read_text(encoding="utf-8"), str(path))
