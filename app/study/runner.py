"""The study runner: takes one participant through a protocol, one step and one trial at a time.

| call | what |
|---|---|
| `enter(study_id, pid, consent)` | after consent only: a participant (group by the protocol's |
|   | assignment), their session (kind `participant`), a session token (256 random bits; only |
|   | its SHA-256 is stored) |
| `participant_for_token(token)` | who holds that token, or None |
| `resume(p)` | called when the page (re)loads: the current step's kind keeps what the reload cut (a |
|   | passive trial shown and not answered, a running hunt) and repeats or skips it, as the |
|   | protocol's `on_interrupt` says |
| `view(p)` | what the page shows now (no hidden truth: a passive trial's correct side, a target's class, |
|   | the secret never appear): the current step's kind's view, or the end |
| `act(p, action, body)` | a request the page sends at a step (`registry.ACTIONS`), handled by its kind; |
|   | `next_passive`, `answer_passive`, `device`, `attention`, `debrief` are these |
| `advance(p, step, trial)` | the page is done with a step (instructions) or an item of it (training) |
| `active_trial(p)`, `active_done(id, i)`, `hunt_lost(id, i)` | the current hunt's spec, its end, its |
|   | process's death (app.study.steps.active) |
| `recover_after_crash()` | at start: the hunts a crash of this process cut end `crashed` and are |
|   | repeated or skipped as `on_interrupt` says |
| `fullscreen(p, state)` | a fullscreen change the page saw, stored with the server's time |

What a step kind does is its module's (app/study/steps/<kind>.py, listed in app.study.steps.registry);
the runner finds the participant, holds their lock, hands the kind a `StepContext` and stores the progress
it returns (app.study.progress), after every change, so that a reload or a server restart resumes at the
current trial; a passive trial's row is stored in the same transaction as the progress past it, so that
a crash never leaves an answered trial current (to be answered twice). Hidden draws: app.study.draws.
The server's clock (`_now_ms`, wall time: issue and receipt may be stamped by different app processes on
one database) is read here and handed to the kinds.

Participation (one person, one record): an entry is someone already enrolled when the browser holds a
session of theirs (`token`, whatever pid it brings: a new pid from the same browser is no new person), or
else when its recruitment id is one the study has seen. The recruitment id is Prolific's `PROLIFIC_PID`
when it came, else the `pid`, compared normalised (`app.store.normalise_pid`: NFKC, zero-width characters
removed, whitespace stripped, case-folded). The same browser always resumes; a recruitment id from another
browser resumes (a new token; the old browser's is void) or is refused (`Refused`), as the protocol's
`on_repeat_pid` says. A participant who finished or was excluded is refused. Either way it is never a new
participant, and the attempt is stored as their `reentry` event: how it was known, whether the pid and
PROLIFIC_PID it brought were none, the same, a variant or another id (never the ids: events are
exported), and what happened.
Pages (one live page per participant): each load of the study's page draws a page id (128 random bits,
hex) and sends it with every request. The participant's `live_page` is the one page the server serves:
`claim_page` at a load makes it the live one when no page holds it, it is this page's, or it is the page
this tab showed before (a reload: the page says which); otherwise the load is refused (`OpenElsewhere`,
stored as a `page` event) until the person clicks to continue there (`takeover`, stored too). Every other
request of a page that is not the live one is refused (`check_page`), so a trial is only ever issued to and
answered from the page the person chose; a closing page gives it up (`release_page`). A client that never
sends a page id (a script) is the page None.
The balanced assignment counts, per group, the participants who finished or whose progress changed within
the protocol's `assignment_timeout_s`, leaving out excluded and deleted ones: an entry abandoned at its
first step stops counting once that time has passed.
"""

from __future__ import annotations

import hashlib
import random
import re
import secrets
import threading
import time
from collections.abc import Mapping
from datetime import UTC, datetime, timedelta
from typing import Any, Literal

from app.store import Participant, Store, UnknownStudy, normalise_pid
from app.study.draws import new_secret
from app.study.errors import InvalidInput, NotCurrent, OpenElsewhere, Refused, StudyClosed
from app.study.progress import Progress
from app.study.protocol import Protocol, parse_protocol
from app.study.steps import active, attention, debrief, device, done, passive
from app.study.steps.active import CRASH_END_REASON, ActiveTrialSpec
from app.study.steps.base import Action, Handled, In, StepContext, StopHunt, TrialRow
from app.study.steps.done import RECRUITMENT_PARAMS
from app.study.steps.registry import KINDS

__all__ = ["CRASH_END_REASON", "ActiveTrialSpec", "NotCurrent", "Refused", "StudyClosed", "StudyRunner"]


PAGE_ID = re.compile(r"^[0-9a-f]{32}$")  # a page load's id: 128 random bits, hex (module docstring: Pages)
OPEN_ELSEWHERE = (
    "This study is open in another tab or window. Continue there, or continue here: the other one stops."
)
COMPLETION_ALPHABET = "ABCDEFGHJKLMNPQRSTUVWXYZ23456789"  # no 0/O, 1/I: the code is typed by hand
COMPLETION_CODE_CHARS = 10  # 50 bits: no one guesses another's


def _now_ms() -> float:
    return time.time() * 1000.0


def _compared(brought: str | None, own: str | None) -> Literal["none", "same", "variant", "other"]:
    """A recruitment id a re-entry brought, next to the participant's own: `none` brought, the `same`,
    a `variant` of it (the same once normalised: upper-cased, padded), or an `other`."""
    if normalise_pid(brought) is None:
        return "none"
    if brought == own:
        return "same"
    if normalise_pid(brought) == normalise_pid(own):
        return "variant"
    return "other"


def _completion_code(prefix: str | None) -> str:
    """A participant's own completion code: `prefix-` (the protocol's `code`, if any) and random letters."""
    drawn = "".join(secrets.choice(COMPLETION_ALPHABET) for _ in range(COMPLETION_CODE_CHARS))
    return f"{prefix}-{drawn}" if prefix else drawn


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


class StudyRunner:
    def __init__(self, store: Store, *, worker_id: str = "") -> None:
        self._store = store
        self._worker_id = worker_id  # this process's name (settings.worker_id): whose hunts it may recover
        self._protocols: dict[str, Protocol] = {}
        self._names: dict[str, str] = {}  # study id -> its name (a study is never renamed)
        self._locks: dict[str, threading.Lock] = {}
        self._locks_guard = threading.Lock()

    # -- protocol and participants -------------------------------------------------------------------------

    def protocol(self, study_id: str) -> Protocol:
        cached = self._protocols.get(study_id)
        if cached is None:
            study = self._store.get_study(study_id)
            cached = parse_protocol(study.protocol, f"study {study_id}")
            self._protocols[study_id] = cached
        return cached

    def study_name(self, study_id: str) -> str:
        """The study's name: what its participants read in the page's header (never the protocol's name,
        which may state the hypothesis)."""
        cached = self._names.get(study_id)
        if cached is None:
            cached = self._names[study_id] = self._store.get_study(study_id).name
        return cached

    def _lock(self, participant_id: str) -> threading.Lock:
        with self._locks_guard:
            return self._locks.setdefault(participant_id, threading.Lock())

    def participant_for_token(self, token: str | None) -> Participant | None:
        if not token or len(token) > 200:
            return None
        return self._store.participant_by_token_hash(token_hash(token))

    def enter(
        self,
        study_id: str,
        external_pid: str | None,
        consent: bool,
        *,
        pilot: bool = False,
        recruitment: Mapping[str, str] | None = None,
        token: str | None = None,
    ) -> tuple[Participant, str]:
        """`pilot`: the experimenter's preview (the web layer checks the token): it may enter a closed
        study, counts for no group's balance, and its data is left out of exports by default.
        `recruitment`: the recruitment service's parameters (`RECRUITMENT_PARAMS`), kept with the
        participant as they came; Prolific's PROLIFIC_PID, when present, is the recruitment id (the `pid`
        only when it is absent: a pid beside it re-rolls nothing). `token`: the session this browser
        already holds, if any (module docstring: Participation)."""
        recruitment = {k: v for k, v in (recruitment or {}).items() if v}
        unknown = sorted(set(recruitment) - set(RECRUITMENT_PARAMS))
        if unknown:
            raise InvalidInput(f"recruitment parameters must be among {RECRUITMENT_PARAMS}, got {unknown}")
        if any(not isinstance(v, str) or len(v) > 200 for v in recruitment.values()):
            raise InvalidInput("each recruitment parameter must be a string of at most 200 characters")
        if consent is not True:
            raise InvalidInput("consent is required to take part: nothing is stored without it")
        if external_pid is not None and (
            not isinstance(external_pid, str) or len(external_pid) > 200 or "\x00" in external_pid
        ):
            raise InvalidInput("pid must be a string of at most 200 characters, without NUL")
        if any("\x00" in v for v in recruitment.values()):
            raise InvalidInput("recruitment parameters must not hold NUL")
        brought = {"pid": external_pid, "PROLIFIC_PID": recruitment.get("PROLIFIC_PID")}  # as they came
        # the recruitment id as it came (PROLIFIC_PID first), and the identity it stands for
        given = next((v for v in (recruitment.get("PROLIFIC_PID"), external_pid) if normalise_pid(v)), None)
        identity = normalise_pid(given)
        if identity is not None and len(identity) > 200:  # NFKC may lengthen a string
            raise InvalidInput("pid must be at most 200 characters once normalised")
        try:
            study = self._store.get_study(study_id)
        except UnknownStudy:
            raise StudyClosed(f"there is no study {study_id!r}") from None
        if not study.is_open and not pilot:
            raise StudyClosed(f"the study {study.name!r} is closed")
        protocol = self.protocol(study_id)
        with self._lock(f"study:{study_id}"):  # balanced assignment counts, then enrols, in one go
            # the same browser first: a pid it brings now, new or another's, makes no new person (a preview's
            # session resumes only a preview, and a participant's never becomes one)
            held = self.participant_for_token(token)
            if held is not None and held.study_id == study_id and held.pilot == pilot:
                return self._reenter(held, protocol, "browser", brought)
            if identity and not pilot:  # a preview never takes over a participant's run
                known = self._store.participant_by_pid(study_id, identity)
                if known is not None:
                    return self._reenter(known, protocol, "recruitment id", brought)
            group = self._assign_group(study_id, protocol)
            participant_id = self._store.create_participant(
                study_id,
                # as it came (the experimenter's list, a redirect's {pid}); compared normalised
                external_pid=given,
                group=group,
                consented_at=datetime.now(UTC),
                pilot=pilot,
                recruitment=recruitment or None,
            )
        from strategies.stimuli import DEFAULT_CUES

        session_id = self._store.create_session(
            "participant",
            f"{protocol.id} {group}",
            meta={
                "protocol": protocol.id,
                "group": group,
                "passive_cues": [
                    {"name": c.name, "values": list(c.values), "validity": c.validity} for c in DEFAULT_CUES
                ],
                "prior": 0.5,
            },
            participant_id=participant_id,
        )
        token = secrets.token_urlsafe(32)
        progress = Progress(secret=new_secret(), session_id=session_id, step=1, trial=0)  # steps.0: consent
        progress = progress.stamped(_now_ms)  # when (step, trial) became current: the pacing's clock
        self._store.update_participant(
            participant_id, progress=progress.to_json(), token_hash=token_hash(token)
        )
        return self._store.get_participant(participant_id), token

    def _reenter(
        self,
        known: Participant,
        protocol: Protocol,
        by: Literal["browser", "recruitment id"],
        brought: Mapping[str, str | None],
    ) -> tuple[Participant, str]:
        """An entry of someone enrolled (module docstring: Participation), stored as a `reentry` event:
        found `by` the browser's session or the recruitment id, what it `brought`, and the outcome."""
        refusal = None
        if known.finished_at is not None:
            refusal = "You have already completed the study. Thank you for taking part."
            if by == "recruitment id":
                refusal = "This participant ID has already completed the study. Thank you for taking part."
        elif known.excluded or (by == "recruitment id" and protocol.on_repeat_pid == "refuse"):
            # the same browser is never told to continue elsewhere: it is where the person is
            refusal = (
                "This participant ID has already started the study, in another browser or on another "
                "device. Please continue there; if you cannot, contact the experimenter."
            )
            if by == "browser":
                refusal = (
                    "You cannot take part in this study again. If this is wrong, contact the experimenter."
                )
        step = Progress.from_json(known.progress).step if known.progress is not None else None
        # what it brought, compared with their id: never the ids themselves, which the export must not hold
        compared = {name: _compared(value, known.external_pid) for name, value in brought.items()}
        event = {"by": by, **compared, "outcome": "refused" if refusal else "resumed"}
        self._store.add_participant_event(known.id, "reentry", event, step=step)
        if refusal is not None:
            raise Refused(refusal)
        token = secrets.token_urlsafe(32)  # another browser's token stops working
        self._store.update_participant(known.id, token_hash=token_hash(token))
        return self._store.get_participant(known.id), token

    def _assign_group(self, study_id: str, protocol: Protocol) -> str:
        names = [g.name for g in protocol.groups]
        if protocol.assignment == "random":
            return random.SystemRandom().choice(names)
        counts = dict.fromkeys(names, 0)
        active_since = datetime.now(UTC) - timedelta(seconds=protocol.assignment_timeout_s)
        for p in self._store.list_participants(study_id):
            if p.group not in counts or p.excluded or p.deleted or p.pilot:
                continue
            if p.finished_at is not None or (p.last_seen_at or p.created_at) >= active_since:
                counts[p.group] += 1
        return min(names, key=lambda n: (counts[n], names.index(n)))

    # -- where the participant is ---------------------------------------------------------------------------

    def _context(self, participant: Participant, received_ms: float | None = None) -> StepContext:
        """The participant as stored now, with their protocol and progress (caller locks when it writes)."""
        p = self._store.get_participant(participant.id)
        if p.deleted:
            raise Refused("this participant's data have been deleted")
        progress = Progress.from_json(p.progress)
        if progress.secret is None:  # entered before the secret draws: a secret now, kept from here on
            progress = progress.replace(secret=new_secret())
            self._store.update_participant(p.id, progress=progress.to_json())
        return self._bound(p, progress, received_ms)

    def _bound(self, p: Participant, progress: Progress, received_ms: float | None = None) -> StepContext:
        protocol = self.protocol(p.study_id)
        return StepContext(p, protocol, progress, self._store, _now_ms, self._worker_id, received_ms)

    def _save(self, ctx: StepContext, progress: Progress, rows: tuple[TrialRow, ...] = ()) -> None:
        """Store the progress, and with it, in its transaction, the trial rows a step's kind handed back."""
        progress = progress.stamped(_now_ms)
        finished = progress.step >= len(ctx.protocol.steps)
        if rows:
            *before, row = rows
            self._store.add_passive_trial_with_progress(
                row.session_id,
                row.record,
                participant_id=ctx.participant.id,
                progress=progress.to_json(),
                finished=finished,
                issued_at=row.issued_at,
                received_at=row.received_at,
                before=[(r.record, r.issued_at, r.received_at) for r in before],
            )
            return
        self._store.update_participant(ctx.participant.id, progress=progress.to_json(), finished=finished)
        if finished:
            self._store.finish_session(progress.session_id)

    def resume(self, participant: Participant, *, stop_active: StopHunt | None = None) -> None:
        """The page (re)loaded. `stop_active(participant_id) -> bool` stops a running hunt of this
        participant (True if one was running); its episode is then counted as interrupted."""
        with self._lock(participant.id):
            ctx = self._context(participant)
            if ctx.progress.step >= len(ctx.protocol.steps):
                return
            step = ctx.protocol.steps[ctx.progress.step]
            resume = KINDS[step.kind].resume
            handled = resume(ctx, step, stop_active) if resume is not None else None
            if handled is not None and handled.progress is not None:
                self._save(ctx, handled.progress, handled.rows)

    # -- the live page (module docstring: Pages) ------------------------------------------------------------

    def claim_page(
        self,
        participant: Participant,
        page: str | None,
        *,
        previous: str | None = None,
        takeover: bool = False,
    ) -> None:
        """The page `page` loaded (None: a client without page ids); `previous`: the page this tab showed
        before it (a reload); `takeover`: the person chose to continue here. Raises `OpenElsewhere` when
        another page holds the study and this one may not take it."""
        for name, value in (("page", page), ("previous", previous)):
            if value is not None and not PAGE_ID.fullmatch(value):
                raise InvalidInput(f"{name} must be 32 hexadecimal digits (a page's id), got {value[:40]!r}")
        live = self._store.get_participant(participant.id).live_page
        step = Progress.from_json(participant.progress).step if participant.progress is not None else None
        allowed = {live} if takeover else {None, page, previous}
        if self._store.set_live_page(participant.id, page, if_live=allowed):
            if live not in (None, page, previous):  # the person chose this page over a live one
                self._store.add_participant_event(participant.id, "page", {"outcome": "took over"}, step=step)
            return
        self._store.add_participant_event(participant.id, "page", {"outcome": "refused"}, step=step)
        raise OpenElsewhere(OPEN_ELSEWHERE)

    @staticmethod
    def check_page(participant: Participant, page: str | None) -> None:
        """Refuse (`OpenElsewhere`) a request of a page that is not the participant's live one."""
        if (page or None) != participant.live_page:
            raise OpenElsewhere(OPEN_ELSEWHERE)

    def release_page(self, participant: Participant, page: str) -> bool:
        """The page `page` closed: no page holds the study now, if it was the live one (True then)."""
        return PAGE_ID.fullmatch(page) is not None and self._store.set_live_page(
            participant.id, None, if_live={page}
        )

    def view(self, participant: Participant) -> dict[str, Any]:
        ctx = self._context(participant)
        protocol, i = ctx.protocol, ctx.progress.step
        base = {
            "study": self.study_name(ctx.participant.study_id),
            "step": i,
            "n_steps": len(protocol.steps),
            "pilot": ctx.participant.pilot,
        }
        if i >= len(protocol.steps):
            completion = protocol.completion
            code, url = (completion.code, completion.redirect_url) if completion else (None, None)
            if completion is not None and completion.per_participant:
                code = ctx.participant.completion_code or self._store.set_completion_code(
                    ctx.participant.id, _completion_code(completion.code)
                )
            return base | done.view(ctx.participant, protocol.end_text, code, url)
        step = protocol.steps[i]
        return base | KINDS[step.kind].view(ctx, step)

    # -- what the page sends ----------------------------------------------------------------------------

    def act(self, participant: Participant, action: Action[Any], body: In | None) -> dict[str, Any]:
        """A request the page sent at its current step, handled by the step's kind: its response, or the
        participant's view afterwards (app.study.steps.base, `Action`)."""
        received_ms = _now_ms() if action.timed else None  # before waiting for the lock
        with self._lock(participant.id):
            ctx = self._context(participant, received_ms)
            handled: Handled = action.handle(ctx, body)
            if handled.progress is not None:
                self._save(ctx, handled.progress, handled.rows)
            if action.response is not None and not action.with_view:
                return dict(handled.response or {})
            view = self.view(participant)
        return view if action.response is None else dict(handled.response or {}) | {"view": view}

    def advance(self, participant: Participant, step_index: int, trial: int | None = None) -> None:
        """The page is done with step `step_index`, or with item `trial` of it, as the step's kind says
        (instructions, active training). Anything else (a step already passed, say after a double click)
        is a `NotCurrent`."""
        with self._lock(participant.id):
            ctx = self._context(participant)
            if step_index != ctx.progress.step or step_index >= len(ctx.protocol.steps):
                raise NotCurrent(f"step {step_index} is not the current step")
            step = ctx.protocol.steps[step_index]
            advance = KINDS[step.kind].advance
            if advance is None:
                raise NotCurrent(f"step {step_index} is a {step.kind} step: it advances by its trials")
            self._save(ctx, advance(ctx, step, trial))

    def next_passive(self, participant: Participant) -> dict[str, Any]:
        return self.act(participant, passive.KIND.actions[0], None)

    def answer_passive(self, participant: Participant, answer: Mapping[str, Any]) -> dict[str, Any]:
        """Store an answer {id, response, rt_ms, timed_out} (app.study.steps.passive)."""
        return self.act(participant, passive.KIND.actions[1], passive.AnswerIn.model_validate(answer))

    def device(self, participant: Participant, step_index: int, report: Mapping[str, Any]) -> dict[str, Any]:
        """Judge and store a device report {renderer, vendor, width_px, height_px, fps, key} of the device
        step `step_index`: the verdict and the problems found (app.study.steps.device)."""
        body = device.DeviceIn.model_validate({**report, "step": step_index})
        result = self.act(participant, device.KIND.actions[0], body)
        return {"verdict": result["verdict"], "problems": result["problems"]}

    def attention(self, participant: Participant, step_index: int, option: int) -> None:
        """Store and score the answer (an option's index) to the attention check `step_index`; move on."""
        self.act(
            participant, attention.KIND.actions[0], attention.AttentionIn(step=step_index, option=option)
        )

    def debrief(self, participant: Participant, step_index: int, comment: str | None) -> None:
        """The participant read the debrief `step_index` (and left `comment`, stored when given)."""
        self.act(participant, debrief.KIND.actions[0], debrief.DebriefIn(step=step_index, comment=comment))

    def fullscreen(
        self,
        participant: Participant,
        state: Literal["enter", "exit", "refused"],
        hunt_t_s: float | None = None,
    ) -> None:
        """Store a fullscreen change the page saw (`enter`, `exit`, `refused`), stamped by the server,
        with the hunt's own clock when a hunt is running."""
        ctx = self._context(participant)
        data: dict[str, Any] = {"state": state, "trial": ctx.progress.trial, "episode": ctx.progress.episode}
        if hunt_t_s is not None:
            data["hunt_t_s"] = round(hunt_t_s, 3)
        self._store.add_participant_event(ctx.participant.id, "fullscreen", data, step=ctx.progress.step)

    # -- the hunts (app.study.steps.active) ---------------------------------------------------------------

    def active_trial(self, participant: Participant) -> ActiveTrialSpec:
        """The current hunt, marked running (a reload before its end interrupts it)."""
        with self._lock(participant.id):
            ctx = self._context(participant)
            running, spec = active.start(ctx)
            if running is not None:
                self._save(ctx, running)
            return spec

    def active_done(self, participant_id: str, episode_index: int) -> None:
        """The hunt of `episode_index` ended (time up or all classified): move to the next trial."""
        with self._lock(participant_id):
            p = self._store.get_participant(participant_id)
            if p.deleted:
                return  # withdrawn while the hunt ended: nothing of them is kept
            ctx = self._bound(p, Progress.from_json(p.progress))
            progress = active.ended(ctx, episode_index)
            if progress is not None:
                self._save(ctx, progress)

    def hunt_lost(self, participant_id: str, episode_index: int) -> None:
        """The process running the participant's hunt of `episode_index` died and its log was ended
        (`stopped`): the protocol's `on_interrupt` applies, as after a reload."""
        with self._lock(participant_id):
            ctx = self._context(self._store.get_participant(participant_id))
            progress = active.lost(ctx, episode_index)
            if progress is not None:
                self._save(ctx, progress)

    def recover_after_crash(self) -> list[tuple[str, int]]:
        """At start, before any request: the hunts this process (its worker id) was running when it died.
        The episode a crash cut gets an end row `crashed` after its last committed step; the participant
        then repeats or skips that trial as the protocol's `on_interrupt` says (an episode whose own end
        row was committed before the crash counts as done). Returns (participant id, episode index) of
        each hunt recovered. Hunts of other processes (another worker id) are left alone."""
        recovered = []
        for study in self._store.list_studies():
            for listed in self._store.list_participants(study.id):
                stored = listed.progress or {}
                if (
                    stored.get("running_episode") is None
                    or stored.get("running_worker", "") != self._worker_id
                ):
                    continue
                with self._lock(listed.id):
                    ctx = self._context(listed)
                    index = ctx.progress.running_episode
                    progress = active.recover(ctx)
                    if progress is None or index is None:
                        continue
                    self._save(ctx, progress)
                    recovered.append((ctx.participant.id, index))
        return recovered
