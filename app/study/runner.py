"""The study runner: takes one participant through a protocol, one step and one trial at a time.

| call | what |
|---|---|
| `enter(study_id, pid, consent)` | after consent only: a participant (group by the protocol's |
|   | assignment), their session (kind `participant`), a session token (256 random bits; only |
|   | its SHA-256 is stored) |
| `participant_for_token(token)` | who holds that token, or None |
| `resume(p)` | called when the page (re)loads: a passive trial shown and not answered is stored as |
|   | interrupted; a running active trial is stopped (its log ends `stopped`); both are then repeated |
|   | or skipped as the protocol's `on_interrupt` says |
| `view(p)` | what the page shows now (no hidden truth: a passive trial's correct side, a target's class, |
|   | the seed never appear) |
| `next_passive(p)` | the current passive trial, issued (asking again returns the same one) |
| `answer_passive(p, answer)` | store the answer (idempotent by trial id), move on; feedback in training |
| `advance(p, step, trial)` | the page finished an instructions page or an active-training item |
| `active_trial(p)` / `active_done(p, episode_index, interrupted)` | the current hunt's spec / its end |
| `recover_after_crash()` | at start: the hunts a crash of this process cut end `crashed` and are |
|   | repeated or skipped as `on_interrupt` says |

Progress (the participant's `progress` JSON) is written after every change, so a reload or a server restart
resumes at the current trial.

Hidden draws: at entry each participant gets a 128-bit secret (`secrets.token_bytes(16)`, in `progress`,
never sent to the page). Every draw (a passive trial's stimuli, the sides of a passive block, the training
items, the hunts' order, a hunt's world: classes, features, recognition noise, start pose) has a key of its
own, `draw_key(secret, label)` = BLAKE2b-128 keyed with the secret over the draw's label
(`passive/{step}/{trial}/{attempt}/{redraw}`, `hunt/{step}/{trial}/{attempt}`, ...); the draw's numpy
generator is seeded with `SeedSequence(int(key, 16))`. A passive trial stores its key (`draw`); a hunt's
episode seed is the key as an integer (128 bits), so its log header and the store reproduce the world. A
key tells nothing of the secret or of any other key, so a participant who could invert a whole generator
from what they see would still learn nothing about the next trial.

The server's clock: a passive trial is stamped when it is issued and when its answer arrives
(`server_ms`); an answer that comes later than the trial's deadline plus the protocol's
`network_allowance_ms` is stored as timed out (`late`, the page's answer kept as `client_response`), and a
page's `rt_ms` that does not fit the server's interval is flagged (`rt_flag`). An interrupted passive trial
is repeated with a fresh pair of the same design cell (the treasure's side in its block). An
active-training item cannot be passed before it has been shown for its features' and class's times
(`TooEarly`, naming the wait).

Participation: a second entry with a recruitment id (`pid`) already in the study resumes that participant
(a new token; the old browser's is void) or is refused (`Refused`), as the protocol's `on_repeat_pid`
says; it is never a new participant. A participant who finished, was excluded or deleted is refused.
The balanced assignment counts, per group, the participants who finished or whose progress changed within
the protocol's `assignment_timeout_s`, leaving out excluded and deleted ones.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import random
import re
import secrets
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.study.protocol import (
    ActiveStep,
    ActiveTrainingStep,
    AttentionStep,
    ConsentStep,
    DebriefStep,
    DeviceStep,
    InstructionsStep,
    PassiveStep,
    Protocol,
    parse_protocol,
)
from sim.passive_log import PassiveTrialRecord

NOTICES = {
    "hunt_repeated": "Your last hunt was interrupted (the page reloaded, the connection broke or the "
    "server restarted). It starts again from the beginning, in a new room; what you did before is kept.",
    "hunt_skipped": "Your last hunt was interrupted (the page reloaded, the connection broke or the "
    "server restarted). What you did is kept, and the study goes on with the next part.",
}
CRASH_END_REASON = "crashed"  # the end reason of an episode the server's crash cut (recover_after_crash)
CONDITION_LABELS = {
    "none": "No pressure: take the time you need.",
    "money": "Money: each feature you reveal costs one coin.",
    "fog": "Fog: you see only what is near you.",
}


RECRUITMENT_PARAMS = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")  # what Prolific appends to the study URL
# renderers that draw without a GPU (WEBGL_debug_renderer_info's UNMASKED_RENDERER_WEBGL)
SOFTWARE_RENDERER = re.compile(
    r"swiftshader|llvmpipe|softpipe|software|basic render|offscreen", re.IGNORECASE
)
HUMAN_CLASS_LABELS = {"treasure": "Treasure", "not-treasure": "Not a treasure"}


def human_label(value: str) -> str:
    """A class value as a participant reads it (`not-treasure` -> `Not a treasure`)."""
    return HUMAN_CLASS_LABELS.get(value) or value.replace("-", " ").replace("_", " ").capitalize()


def duration_text(seconds: float) -> str:
    """`30 seconds`, `1 minute`, `2 minutes 30 seconds`: what a hunt's start tells the participant."""
    total = max(0, round(seconds))
    minutes, rest = divmod(total, 60)
    parts = []
    if minutes:
        parts.append(f"{minutes} minute{'s' if minutes != 1 else ''}")
    if rest or not minutes:
        parts.append(f"{rest} second{'s' if rest != 1 else ''}")
    return " ".join(parts)


class StudyClosed(Exception):
    """The study is not open (or does not exist) for new participants."""


class NotCurrent(ValueError):
    """The page sent something for a step or trial that is not the participant's current one."""


class TooEarly(ValueError):
    """The page moved on before the server's minimum time for the current item had passed."""

    def __init__(self, message: str, wait_ms: int) -> None:
        super().__init__(message)
        self.wait_ms = wait_ms


class Refused(Exception):
    """This entry cannot go on (a recruitment id that has taken part, an excluded participant)."""


SECRET_BYTES = 16  # each participant's secret: 128 bits


def new_secret() -> str:
    """A participant's secret: 128 bits from the operating system's CSPRNG, as 32 hex digits."""
    return secrets.token_bytes(SECRET_BYTES).hex()


def draw_key(secret_hex: str, label: str) -> str:
    """The 128-bit key (32 hex digits) of one hidden draw: BLAKE2b keyed with the participant's secret
    over the draw's label (module docstring: Hidden draws)."""
    return hashlib.blake2b(label.encode("utf-8"), key=bytes.fromhex(secret_hex), digest_size=16).hexdigest()


def _rng(key_hex: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(int(key_hex, 16)))


def _now_ms() -> float:
    # wall clock: issue and receipt may be stamped by different app processes on one database
    return time.time() * 1000.0


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class ActiveTrialSpec:
    """What the hunt needs to start the participant's current active trial (server side only)."""

    participant_id: str
    session_id: str
    step: int
    trial: int
    episode_index: int
    scenario: str
    condition: str  # "none" | "money" | "fog" (with the budget: "money=30")
    horizon_s: float | None
    seed: int  # 128 bits: the hunt's draw key as an integer
    display_name: str
    start_region: Any = None  # sim.world.StartRegion the start pose is drawn from, or None: the scenario's


def _seed(progress: Mapping[str, Any], *parts: int | str) -> int:
    """A 128-bit seed for the draw named by `parts` (its key as an integer)."""
    return int(draw_key(progress["secret"], "/".join(str(x) for x in parts)), 16)


class StudyRunner:
    def __init__(self, store: Any, *, worker_id: str = "") -> None:
        self._store = store
        self._worker_id = worker_id  # this process's name (settings.worker_id): whose hunts it may recover
        self._protocols: dict[str, Protocol] = {}
        self._start_regions: dict[ActiveStep, Any] = {}  # parsing a region against its scenario: ~50 ms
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

    def _lock(self, participant_id: str) -> threading.Lock:
        with self._locks_guard:
            return self._locks.setdefault(participant_id, threading.Lock())

    def participant_for_token(self, token: str | None) -> Any:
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
    ) -> tuple[Any, str]:
        """`pilot`: the experimenter's preview (the web layer checks the token): it may enter a closed
        study, counts for no group's balance, and its data is left out of exports by default.
        `recruitment`: the recruitment service's parameters (`RECRUITMENT_PARAMS`), kept with the
        participant; Prolific's PROLIFIC_PID is the external pid when no pid is given."""
        from app.store import UnknownStudy

        recruitment = {k: v for k, v in (recruitment or {}).items() if v}
        unknown = sorted(set(recruitment) - set(RECRUITMENT_PARAMS))
        if unknown:
            raise ValueError(f"recruitment parameters must be among {RECRUITMENT_PARAMS}, got {unknown}")
        if any(not isinstance(v, str) or len(v) > 200 for v in recruitment.values()):
            raise ValueError("each recruitment parameter must be a string of at most 200 characters")
        external_pid = external_pid or recruitment.get("PROLIFIC_PID")
        if consent is not True:
            raise ValueError("consent is required to take part: nothing is stored without it")
        if external_pid is not None and (
            not isinstance(external_pid, str) or len(external_pid) > 200 or "\x00" in external_pid
        ):
            raise ValueError("pid must be a string of at most 200 characters, without NUL")
        try:
            study = self._store.get_study(study_id)
        except UnknownStudy:
            raise StudyClosed(f"there is no study {study_id!r}") from None
        if not study.is_open and not pilot:
            raise StudyClosed(f"the study {study.name!r} is closed")
        protocol = self.protocol(study_id)
        with self._lock(f"study:{study_id}"):  # balanced assignment counts, then enrols, in one go
            if external_pid and not pilot:  # a preview never takes over a participant's run
                known = self._store.participant_by_pid(study_id, external_pid)
                if known is not None:
                    return self._reenter(known, protocol)
            group = self._assign_group(study_id, protocol)
            from datetime import UTC, datetime

            participant_id = self._store.create_participant(
                study_id,
                external_pid=external_pid or None,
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
        progress = {
            "secret": new_secret(),
            "session_id": session_id,
            "step": 1,  # steps.0 is the consent just given
            "trial": 0,
            "attempt": 0,
            "issued": None,
            "episode": 0,
            "running_episode": None,
            "at": [1, 0, _now_ms()],  # (step, trial) and when it became current: the pacing's clock
        }
        self._store.update_participant(participant_id, progress=progress, token_hash=token_hash(token))
        return self._store.get_participant(participant_id), token

    def _reenter(self, known: Any, protocol: Protocol) -> tuple[Any, str]:
        """The recruitment id has entered before (module docstring: Participation)."""
        if known.finished_at is not None:
            raise Refused("This participant ID has already completed the study. Thank you for taking part.")
        if known.excluded or protocol.on_repeat_pid == "refuse":
            raise Refused(
                "This participant ID has already started the study, in another browser or on another "
                "device. Please continue there; if you cannot, contact the experimenter."
            )
        token = secrets.token_urlsafe(32)  # the old browser's token stops working
        self._store.update_participant(known.id, token_hash=token_hash(token))
        return self._store.get_participant(known.id), token

    def _assign_group(self, study_id: str, protocol: Protocol) -> str:
        names = [g.name for g in protocol.groups]
        if protocol.assignment == "random":
            return random.SystemRandom().choice(names)
        counts = dict.fromkeys(names, 0)
        from datetime import UTC, datetime, timedelta

        active_since = datetime.now(UTC) - timedelta(seconds=protocol.assignment_timeout_s)
        for p in self._store.list_participants(study_id):
            if p.group not in counts or p.excluded or p.deleted or p.pilot:
                continue
            if p.finished_at is not None or (p.last_seen_at or p.created_at) >= active_since:
                counts[p.group] += 1
        return min(names, key=lambda n: (counts[n], names.index(n)))

    # -- where the participant is ---------------------------------------------------------------------------

    def _fresh(self, participant: Any) -> tuple[Any, Protocol, dict[str, Any]]:
        p = self._store.get_participant(participant.id)
        if p.deleted:
            raise Refused("this participant's data have been deleted")
        progress = dict(p.progress)
        if "secret" not in progress:  # entered before the secret draws: a secret now, kept from here on
            progress.pop("seed", None)
            progress["secret"] = new_secret()
            self._store.update_participant(p.id, progress=progress)
        return p, self.protocol(p.study_id), progress

    def _save(self, p: Any, protocol: Protocol, progress: dict[str, Any]) -> None:
        at = progress.get("at")
        if not at or at[:2] != [progress["step"], progress["trial"]]:
            progress["at"] = [progress["step"], progress["trial"], _now_ms()]
        finished = progress["step"] >= len(protocol.steps)
        self._store.update_participant(p.id, progress=progress, finished=finished)
        if finished:
            self._store.finish_session(progress["session_id"])

    def _next_trial(self, protocol: Protocol, progress: dict[str, Any], n_trials: int) -> None:
        progress["trial"] += 1
        progress["attempt"] = 0
        progress["issued"] = None
        progress["issued_at_ms"] = None
        if progress["trial"] >= n_trials:
            progress["step"] += 1
            progress["trial"] = 0

    def resume(self, participant: Any, *, stop_active: Any = None) -> None:
        """The page (re)loaded. `stop_active(participant_id) -> bool` stops a running hunt of this
        participant (True if one was running); its episode is then counted as interrupted."""
        with self._lock(participant.id):
            p, protocol, progress = self._fresh(participant)
            if progress["step"] >= len(protocol.steps):
                return
            step = protocol.steps[progress["step"]]
            if isinstance(step, PassiveStep) and progress["issued"] is not None:
                key, trial = self._passive_draw(p, protocol, progress)
                record = _record(
                    progress["issued"],
                    step,
                    trial,
                    None,
                    None,
                    False,
                    self._block_base(protocol, progress["step"]),
                    interrupted=True,
                )
                self._store.add_passive_trial(
                    progress["session_id"],
                    dataclasses.replace(record, draw=key),
                    issued_at=_utc(progress.get("issued_at_ms")),
                )
                self._interrupted(protocol, progress, self._n_trials(step))
                self._save(p, protocol, progress)
            elif isinstance(step, ActiveStep) and progress["running_episode"] is not None:
                stopped_here = bool(stop_active(p.id)) if stop_active is not None else False
                if not stopped_here:
                    # not running in this process: the process that ran it died (another instance
                    # behind the proxy, or this one before a restart): end its log where it was cut
                    index = progress["running_episode"]
                    self._store.end_open_episodes(progress["session_id"], CRASH_END_REASON, [index])
                self._interrupt_active(p, protocol, progress, step)

    def _interrupt_active(
        self, p: Any, protocol: Protocol, progress: dict[str, Any], step: ActiveStep
    ) -> None:
        """The running hunt was cut (its log already ends): count it, then `on_interrupt` (caller locks)."""
        progress["running_episode"] = None
        progress.pop("running_worker", None)
        progress["episode"] += 1
        self._interrupted(protocol, progress, len(step.conditions))
        # the next hunt's start page says why it starts again (or why one was skipped)
        progress["notice"] = "hunt_repeated" if protocol.on_interrupt == "repeat" else "hunt_skipped"
        self._save(p, protocol, progress)

    def hunt_lost(self, participant_id: str, episode_index: int) -> None:
        """The process running the participant's hunt of `episode_index` died and its log was ended
        (`stopped`): the protocol's `on_interrupt` applies, as after a reload."""
        with self._lock(participant_id):
            p, protocol, progress = self._fresh(self._store.get_participant(participant_id))
            if progress["running_episode"] != episode_index:
                return  # already counted (a reload, or its own end)
            step = self._current(protocol, progress, ActiveStep)
            self._interrupt_active(p, protocol, progress, step)

    def _interrupted(self, protocol: Protocol, progress: dict[str, Any], n_trials: int) -> None:
        if protocol.on_interrupt == "repeat":
            progress["attempt"] += 1
            progress["issued"] = None
            progress["issued_at_ms"] = None
        else:
            self._next_trial(protocol, progress, n_trials)

    @staticmethod
    def _n_trials(step: PassiveStep) -> int:
        return step.blocks * step.trials

    def view(self, participant: Any) -> dict[str, Any]:
        p, protocol, progress = self._fresh(participant)
        i = progress["step"]
        base = {"study": protocol.name, "step": i, "n_steps": len(protocol.steps), "pilot": p.pilot}
        if i >= len(protocol.steps):
            return base | {"kind": "done", "text": protocol.end_text, **self._completion(p, protocol)}
        step = protocol.steps[i]
        j = progress["trial"]
        if isinstance(step, ConsentStep | InstructionsStep):
            return base | {"kind": "instructions", "title": step.title, "text": step.text}
        if isinstance(step, DeviceStep):
            return base | {
                "kind": "device",
                "title": step.title,
                "text": step.text,
                "policy": step.policy,
                "min_width_px": step.min_width_px,
                "min_height_px": step.min_height_px,
                "min_fps": step.min_fps,
            }
        if isinstance(step, AttentionStep):  # the right option stays on the server
            return base | {
                "kind": "attention",
                "name": step.name,
                "title": step.title,
                "question": step.question,
                "options": list(step.options),
            }
        if isinstance(step, DebriefStep):
            return base | {
                "kind": "debrief",
                "title": step.title,
                "text": step.text,
                "comments": step.comments,
            }
        if isinstance(step, PassiveStep):
            return base | {
                "kind": "passive",
                "name": step.name,
                "phase": step.phase,
                "feedback": step.feedback,
                "trial": j,
                "n_trials": self._n_trials(step),
                "deadline_ms": self._deadline_ms(protocol, p, step),
                "cues": _cue_display(),
            }
        if isinstance(step, ActiveTrainingStep):
            return base | {
                "kind": "active_training",
                "name": step.name,
                "trial": j,
                "n_trials": step.trials,
                "feature_ms": step.feature_ms,
                "class_ms": step.class_ms,
                "items": self._training_items(progress, i, step)[j:],
            }
        assert isinstance(step, ActiveStep)
        spec = self._active_spec(p, protocol, progress, step)
        from sim.scenario import load_scenario

        scenario = load_scenario(step.scenario)
        trial = step.conditions[self._order(progress, i, step)[j]]
        return base | {
            "kind": "active",
            "name": step.name,
            "trial": j,
            "n_trials": len(step.conditions),
            "condition": trial.condition,
            "condition_text": CONDITION_LABELS[trial.condition],
            "display_name": step.display_name,
            "horizon_s": spec.horizon_s if spec.horizon_s is not None else scenario.limits.horizon_s,
            "budget": (trial.budget if trial.budget is not None else scenario.limits.budget)
            if trial.condition == "money"
            else None,
            "class_values": list(scenario.model.class_variable.values),
            "class_labels": [human_label(v) for v in scenario.model.class_variable.values],
            "feature_names": [f.name for f in scenario.model.features],
            "running": progress["running_episode"] is not None,
            "duration_text": duration_text(
                spec.horizon_s if spec.horizon_s is not None else scenario.limits.horizon_s
            ),
            "fullscreen": step.fullscreen,
            "notice": NOTICES.get(progress.get("notice")),
        }

    # -- the passive task ----------------------------------------------------------------------------------

    def _deadline_ms(self, protocol: Protocol, p: Any, step: PassiveStep) -> int:
        if step.deadline_ms == "group":
            return protocol.group(p.group).passive_test_deadline_ms
        return step.deadline_ms

    def _block_base(self, protocol: Protocol, step_index: int) -> int:
        return sum(s.blocks for s in protocol.steps[:step_index] if isinstance(s, PassiveStep))

    def _passive_draw(self, p: Any, protocol: Protocol, progress: Mapping[str, Any]) -> tuple[str, Any]:
        """The current passive trial and its draw key. Its design cell (the treasure's side, balanced in
        each block) is drawn per block; its pair per attempt, and a repeat's pair differs from the
        attempt before (redrawn under the next key until it does)."""
        from strategies.stimuli import CueValidityTable, block_sides, draw_trial

        secret, i, j = progress["secret"], progress["step"], progress["trial"]
        step = protocol.steps[i]
        block, k = divmod(j, step.trials)
        side_left = bool(block_sides(step.trials, _rng(draw_key(secret, f"passive-sides/{i}/{block}")))[k])
        table = CueValidityTable()
        before = None
        for attempt in range(progress["attempt"] + 1):
            for redraw in range(1000):
                key = draw_key(secret, f"passive/{i}/{j}/{attempt}/{redraw}")
                trial = draw_trial(
                    table,
                    phase=step.phase,
                    block=block + 1,  # numbered from 1 within the step, as generate_trials does
                    trial=k,
                    left_is_treasure=side_left,
                    deadline_ms=self._deadline_ms(protocol, p, step),
                    feedback=step.feedback,
                    rng=_rng(key),
                )
                if (trial.left, trial.right) != before:
                    break
            before = (trial.left, trial.right)
        return key, trial

    def _passive_trial(self, p: Any, protocol: Protocol, progress: Mapping[str, Any]) -> Any:
        return self._passive_draw(p, protocol, progress)[1]

    def _trial_id(self, progress: Mapping[str, Any]) -> str:
        return f"{progress['session_id']}.{progress['step']}.{progress['trial']}.{progress['attempt']}"

    def next_passive(self, participant: Any) -> dict[str, Any]:
        with self._lock(participant.id):
            p, protocol, progress = self._fresh(participant)
            step = self._current(protocol, progress, PassiveStep)
            trial = self._passive_trial(p, protocol, progress)
            if progress["issued"] is None:
                progress["issued"] = self._trial_id(progress)
                progress["issued_at_ms"] = _now_ms()  # the server's clock runs from here
                self._save(p, protocol, progress)
            return {
                "id": progress["issued"],
                "trial": progress["trial"],
                "n_trials": self._n_trials(step),
                "left": list(trial.left),
                "right": list(trial.right),
                "deadline_ms": self._deadline_ms(protocol, p, step),
                "feedback": step.feedback,
            }

    def answer_passive(self, participant: Any, answer: Mapping[str, Any]) -> dict[str, Any]:
        """Store an answer {id, response, rt_ms, timed_out}. The current trial's answer moves the
        participant on; an answer stored before is acknowledged again (`duplicate`) and changes nothing.
        The server's interval decides whether it was in time (module docstring: The server's clock)."""
        trial_id = answer["id"]
        received_ms = _now_ms()
        with self._lock(participant.id):
            p, protocol, progress = self._fresh(participant)
            if trial_id != progress.get("issued"):
                stored = {t.id: t for t in self._store.passive_trials(progress["session_id"])}
                if trial_id in stored:
                    return {"stored": False, "duplicate": True, **_feedback(stored[trial_id])}
                raise NotCurrent(f"trial {trial_id!r} is not the current trial")
            step = self._current(protocol, progress, PassiveStep)
            key, trial = self._passive_draw(p, protocol, progress)
            client_timed_out = bool(answer["timed_out"])
            client_response = None if client_timed_out else answer["response"]
            if not client_timed_out and client_response not in ("left", "right"):
                raise ValueError("response must be 'left' or 'right' unless the trial timed out")
            rt_ms = answer.get("rt_ms")
            issued_ms = progress.get("issued_at_ms")
            server_ms = None if issued_ms is None else round(max(received_ms - issued_ms, 0.0), 1)
            allowance_ms = protocol.network_allowance_ms
            late = (
                not client_timed_out
                and server_ms is not None
                and server_ms > trial.deadline_ms + allowance_ms
            )
            timed_out = client_timed_out or late
            block_base = self._block_base(protocol, progress["step"])
            record = _record(
                trial_id, step, trial, None if timed_out else client_response, rt_ms, timed_out, block_base
            )
            record = dataclasses.replace(
                record,
                draw=key,
                server_ms=server_ms,
                late=late,
                rt_flag=_rt_flag(rt_ms, server_ms, allowance_ms),
                client_response=client_response if late else None,
            )
            self._store.add_passive_trial(
                progress["session_id"], record, issued_at=_utc(issued_ms), received_at=_utc(received_ms)
            )
            self._next_trial(protocol, progress, self._n_trials(step))
            self._save(p, protocol, progress)
            return {"stored": True, "duplicate": False, "timed_out": timed_out, **_feedback(record)}

    def _current(self, protocol: Protocol, progress: Mapping[str, Any], kind: type) -> Any:
        i = progress["step"]
        if i >= len(protocol.steps) or not isinstance(protocol.steps[i], kind):
            raise NotCurrent(f"the participant is not at a {kind.__name__.removesuffix('Step').lower()} step")
        return protocol.steps[i]

    # -- instructions and active training ----------------------------------------------------------------

    def advance(self, participant: Any, step_index: int, trial: int | None = None) -> None:
        """The page is done with instructions `step_index`, or with item `trial` of an active-training step.
        Anything else (a step already passed, say after a double click) is a `NotCurrent`."""
        with self._lock(participant.id):
            p, protocol, progress = self._fresh(participant)
            if step_index != progress["step"] or step_index >= len(protocol.steps):
                raise NotCurrent(f"step {step_index} is not the current step")
            step = protocol.steps[step_index]
            if isinstance(step, ConsentStep | InstructionsStep):
                progress["step"] += 1
                progress["trial"] = 0
            elif isinstance(step, ActiveTrainingStep):
                if trial != progress["trial"]:
                    raise NotCurrent(f"item {trial} is not the current item")
                self._paced(progress, step)
                self._next_trial(protocol, progress, step.trials)
            else:
                raise NotCurrent(f"step {step_index} is a {step.kind} step: it advances by its trials")
            self._save(p, protocol, progress)

    @staticmethod
    def _paced(progress: Mapping[str, Any], step: ActiveTrainingStep) -> None:
        """Refuse to pass a training item before it has been shown for its features' and class's times,
        counted from when it became current on the server."""
        from sim.scenario import load_scenario

        shown_ms = len(load_scenario(step.scenario).model.features) * step.feature_ms + step.class_ms
        at = progress.get("at") or []
        since_ms = at[2] if at[:2] == [progress["step"], progress["trial"]] else _now_ms()
        wait_ms = math.ceil(since_ms + shown_ms - _now_ms())
        if wait_ms > 0:
            raise TooEarly(
                f"item {progress['trial']} of {step.name!r} is shown for {shown_ms} ms: "
                f"advance in {wait_ms} ms",
                wait_ms,
            )

    def _training_items(
        self, progress: Mapping[str, Any], step_index: int, step: ActiveTrainingStep
    ) -> list[dict[str, Any]]:
        from sim.scenario import load_scenario

        model = load_scenario(step.scenario).model
        classes, features = model.compiled.sample(
            step.trials, np.random.default_rng(_seed(progress, 2, step_index))
        )
        return [
            {
                "features": [
                    {"name": f.name, "value": f.values[int(v)]}
                    for f, v in zip(model.features, row, strict=True)
                ],
                "class": model.class_variable.values[int(c)],
            }
            for c, row in zip(classes, features, strict=True)
        ]

    # -- the active task -------------------------------------------------------------------------------

    def _order(self, progress: Mapping[str, Any], step_index: int, step: ActiveStep) -> list[int]:
        order = list(range(len(step.conditions)))
        if step.order == "shuffled":
            np.random.default_rng(_seed(progress, 3, step_index)).shuffle(order)
        return order

    def _active_spec(
        self, p: Any, protocol: Protocol, progress: Mapping[str, Any], step: ActiveStep
    ) -> ActiveTrialSpec:
        i, j = progress["step"], progress["trial"]
        trial = step.conditions[self._order(progress, i, step)[j]]
        condition = trial.condition
        if condition == "money" and trial.budget is not None:
            condition = f"money={trial.budget}"
        return ActiveTrialSpec(
            participant_id=p.id,
            session_id=progress["session_id"],
            step=i,
            trial=j,
            episode_index=progress["episode"],
            scenario=step.scenario,
            condition=condition,
            horizon_s=trial.horizon_s,
            seed=_seed(progress, "hunt", i, j, progress["attempt"]),
            display_name=step.display_name,
            start_region=self._start_region(step),
        )

    def _start_region(self, step: ActiveStep) -> Any:
        if step not in self._start_regions:
            self._start_regions[step] = start_region(step)
        return self._start_regions[step]

    def active_trial(self, participant: Any) -> ActiveTrialSpec:
        """The current hunt, marked running (a reload before its end interrupts it)."""
        with self._lock(participant.id):
            p, protocol, progress = self._fresh(participant)
            step = self._current(protocol, progress, ActiveStep)
            spec = self._active_spec(p, protocol, progress, step)
            if progress["running_episode"] is None:
                progress["running_episode"] = progress["episode"]
                progress.pop("notice", None)
                progress["running_worker"] = self._worker_id  # the process whose restart recovers it
                self._save(p, protocol, progress)
            return spec

    def recover_after_crash(self) -> list[tuple[str, int]]:
        """At start, before any request: the hunts this process (its worker id) was running when it died.
        The episode a crash cut gets an end row `crashed` after its last committed step; the participant
        then repeats or skips that trial as the protocol's `on_interrupt` says (an episode whose own end
        row was committed before the crash counts as done). Returns (participant id, episode index) of
        each hunt recovered. Hunts of other processes (another worker id) are left alone."""
        recovered = []
        for study in self._store.list_studies():
            for listed in self._store.list_participants(study.id):
                running = (listed.progress or {}).get("running_episode")
                if running is None or (listed.progress or {}).get("running_worker", "") != self._worker_id:
                    continue
                with self._lock(listed.id):
                    p, protocol, progress = self._fresh(listed)
                    index = progress["running_episode"]
                    if index is None:
                        continue
                    session_id = progress["session_id"]
                    self._store.end_open_episodes(session_id, CRASH_END_REASON, [index])
                    reason = self._store.episode_end_reasons(session_id).get(index)
                    progress["running_episode"] = None
                    progress.pop("running_worker", None)
                    progress["episode"] = max(progress["episode"], index) + 1
                    i = progress["step"]
                    step = protocol.steps[i] if i < len(protocol.steps) else None
                    if isinstance(step, ActiveStep):
                        if reason is not None and reason not in (CRASH_END_REASON, "stopped"):
                            self._next_trial(protocol, progress, len(step.conditions))  # it had ended
                        else:
                            self._interrupted(protocol, progress, len(step.conditions))
                    self._save(p, protocol, progress)
                    recovered.append((p.id, index))
        return recovered

    def active_done(self, participant_id: str, episode_index: int) -> None:
        """The hunt of `episode_index` ended (time up or all classified): move to the next trial."""
        with self._lock(participant_id):
            p = self._store.get_participant(participant_id)
            if p.deleted:
                return  # withdrawn while the hunt ended: nothing of them is kept
            protocol = self.protocol(p.study_id)
            progress = dict(p.progress)
            if progress["running_episode"] != episode_index:
                return  # already counted (interrupted by a reload)
            step = self._current(protocol, progress, ActiveStep)
            progress["running_episode"] = None
            progress["episode"] += 1
            self._next_trial(protocol, progress, len(step.conditions))
            self._save(p, protocol, progress)

    # -- device check, attention checks, debrief, fullscreen, completion ---------------------------------

    def device(self, participant: Any, step_index: int, report: Mapping[str, Any]) -> dict[str, Any]:
        """Judge and store a device report {renderer, vendor, width_px, height_px, fps, key} of the device
        step `step_index`. The server reads the renderer itself (software or not). Returns the verdict
        (`pass`, `warn`, `allow`: moved on; `refuse`: still at the step) and the problems found."""
        with self._lock(participant.id):
            p, protocol, progress = self._fresh(participant)
            step = self._at(protocol, progress, step_index, DeviceStep)
            renderer = str(report.get("renderer") or "")
            software = not renderer or bool(SOFTWARE_RENDERER.search(renderer))
            problems = []
            if not report.get("key"):
                problems.append("no key press reached the page")
            if software and step.software_webgl == "problem":
                problems.append(
                    f"the 3D view is drawn without a graphics card ({renderer or 'no WebGL renderer'})"
                )
            if report["width_px"] < step.min_width_px or report["height_px"] < step.min_height_px:
                problems.append(
                    f"the window is {report['width_px']}×{report['height_px']} px; the study needs at least "
                    f"{step.min_width_px}×{step.min_height_px}"
                )
            if report["fps"] < step.min_fps:
                problems.append(
                    f"the page draws {report['fps']:.0f} frames a second; the study needs {step.min_fps:.0f}"
                )
            verdict = "pass" if not problems else step.policy
            self._store.add_participant_event(
                p.id,
                "device",
                {**dict(report), "software": software, "problems": problems, "verdict": verdict},
                step=step_index,
            )
            if verdict != "refuse":
                progress["step"] += 1
                progress["trial"] = 0
                self._save(p, protocol, progress)
            return {"verdict": verdict, "problems": problems}

    def attention(self, participant: Any, step_index: int, option: int) -> None:
        """Store and score the answer (an option's index) to the attention check `step_index`; move on."""
        with self._lock(participant.id):
            p, protocol, progress = self._fresh(participant)
            step = self._at(protocol, progress, step_index, AttentionStep)
            if not 0 <= option < len(step.options):
                raise ValueError(f"option must be 0..{len(step.options) - 1}, got {option}")
            self._store.add_participant_event(
                p.id,
                "attention",
                {
                    "name": step.name,
                    "option": option,
                    "answer": step.options[option],
                    "correct": option == step.answer,
                },
                step=step_index,
            )
            progress["step"] += 1
            progress["trial"] = 0
            self._save(p, protocol, progress)

    def debrief(self, participant: Any, step_index: int, comment: str | None) -> None:
        """The participant read the debrief `step_index` (and left `comment`, stored when given)."""
        with self._lock(participant.id):
            p, protocol, progress = self._fresh(participant)
            step = self._at(protocol, progress, step_index, DebriefStep)
            if comment and step.comments:
                self._store.add_participant_event(p.id, "debrief", {"comment": comment}, step=step_index)
            progress["step"] += 1
            progress["trial"] = 0
            self._save(p, protocol, progress)

    def fullscreen(self, participant: Any, state: str, hunt_t_s: float | None = None) -> None:
        """Store a fullscreen change the page saw (`enter`, `exit`, `refused`), stamped by the server,
        with the hunt's own clock when a hunt is running."""
        p, _, progress = self._fresh(participant)
        data: dict[str, Any] = {"state": state, "trial": progress["trial"], "episode": progress["episode"]}
        if hunt_t_s is not None:
            data["hunt_t_s"] = round(hunt_t_s, 3)
        self._store.add_participant_event(p.id, "fullscreen", data, step=progress["step"])

    def _at(self, protocol: Protocol, progress: Mapping[str, Any], step_index: int, kind: type) -> Any:
        step = self._current(protocol, progress, kind)
        if step_index != progress["step"]:
            raise NotCurrent(f"step {step_index} is not the current step")
        return step

    def _completion(self, p: Any, protocol: Protocol) -> dict[str, Any]:
        """The completion code and the redirect URL filled with the participant's own parameters."""
        from urllib.parse import quote

        completion = protocol.completion
        if completion is None:
            return {"completion_code": None, "redirect_url": None}
        values = {k: (p.recruitment or {}).get(k, "") for k in RECRUITMENT_PARAMS}
        values |= {"code": completion.code or "", "pid": p.external_pid or ""}
        url = completion.redirect_url
        if url is not None:
            url = re.sub(r"\{(\w+)\}", lambda m: quote(values.get(m.group(1), m.group(0)), safe=""), url)
        return {"completion_code": completion.code, "redirect_url": url}


def start_region(step: ActiveStep) -> Any:
    """The `sim.world.StartRegion` a hunt of this step draws its start pose from (with the hunt's key,
    the episode's fourth seed stream), or None for the scenario's own start (`"start_region": "fixed"`)."""
    from sim.scenario import load_scenario, parse_scenario, scenario_json, with_random_start

    scenario = load_scenario(step.scenario)
    if step.start_region == "fixed":
        return scenario.start_region
    if step.start_region == "anywhere":
        return with_random_start(scenario).start_region
    doc = scenario_json(scenario)
    doc["agent"]["start_region"] = step.start_region.model_dump(mode="json", exclude_none=True)
    return parse_scenario(doc, f"{step.scenario} (the protocol's start region)").start_region


def _utc(epoch_ms: float | None) -> Any:
    from datetime import UTC, datetime

    return None if epoch_ms is None else datetime.fromtimestamp(epoch_ms / 1000.0, UTC)


def _rt_flag(rt_ms: float | None, server_ms: float | None, allowance_ms: int) -> str | None:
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


def _cue_display() -> list[dict[str, Any]]:
    from strategies.stimuli import DEFAULT_CUES

    return [{"name": c.name, "values": list(c.values)} for c in DEFAULT_CUES]


def _record(
    trial_id: str,
    step: PassiveStep,
    trial: Any,
    response: str | None,
    rt_ms: float | None,
    timed_out: bool,
    block_base: int,
    *,
    interrupted: bool = False,
) -> PassiveTrialRecord:
    # generate_trials numbers a step's blocks from 1; the protocol numbers them across its steps
    return trial.record(
        trial_id,
        response,
        rt_ms,
        timed_out,
        phase=step.phase,
        block=block_base + trial.block - 1,
        feedback=step.feedback,
        interrupted=interrupted,
    )


def _feedback(record: PassiveTrialRecord) -> dict[str, Any]:
    """Win/lose, in training only: in a test block the page learns nothing about the correct side."""
    if not record.feedback or record.response is None:
        return {"correct": None}
    return {"correct": record.response == record.correct_side}
