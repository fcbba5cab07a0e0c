"""The trials of parsed passive logs grouped per participant × pressure level, checked for what a fit needs.

A trial is training when its ``phase`` is "training" (those have feedback); groups are keyed by the
header's participant (else session, else the file) and the trial's ``deadline_ms`` (the level). Missed
trials (timed out or interrupted: no response) are counted, and kept out of every likelihood.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from sim.passive_log import PassiveLog
from strategies.fit.passive.model import PairModel
from strategies.stimuli import TEST_DEADLINES_MS

PHASES = ("training", "test")
LEVEL_BY_DEADLINE_MS = {float(ms): name for name, ms in TEST_DEADLINES_MS.items()}


def level_name(deadline_ms: float | None) -> str:
    """ "none" / "moderate" / "intense" for the paper's deadlines, else e.g. "600 ms"; "no deadline"."""
    if deadline_ms is None:
        return "no deadline"
    return LEVEL_BY_DEADLINE_MS.get(float(deadline_ms), f"{float(deadline_ms):g} ms")


@dataclass(frozen=True)
class TrialGroup:
    """One participant's answered trials at one deadline: pattern index and response (+1 left, -1 right)."""

    participant: str
    level: str
    deadline_ms: float | None
    patterns: np.ndarray  # (N,) pattern index per answered trial
    responses: np.ndarray  # (N,) +1 left, -1 right
    n_trials: int  # answered + missed
    n_timed_out: int
    n_interrupted: int
    sources: tuple[str, ...] = ()
    n_duplicates: int = 0  # copies of trials already counted (same participant and trial id), left out
    rts_ms: np.ndarray | None = None  # (N,) response time per answered trial [ms], NaN when not logged
    censored_patterns: np.ndarray | None = None  # pattern of each timed-out trial (RT beyond the deadline)

    @property
    def n_answered(self) -> int:
        return int(self.patterns.shape[0])

    def counts(self, n_patterns: int) -> tuple[np.ndarray, np.ndarray]:
        """(left answers, right answers) per pattern."""
        left = np.bincount(self.patterns[self.responses > 0], minlength=n_patterns)
        right = np.bincount(self.patterns[self.responses < 0], minlength=n_patterns)
        return left.astype(float), right.astype(float)


def _participant(log: PassiveLog) -> str:
    h = log.header
    for key in ("participant", "session"):
        if h.get(key):
            return str(h[key])
    return log.source or "participant"


LATE_TOLERANCE_MS = 50.0  # an answer this far past its deadline is a clock's rounding; beyond, a timeout


def check_trial(t) -> str | None:
    """What makes a passive trial unusable for the fit (None: nothing): a phase other than "training" or
    "test", a deadline that is not positive, a response on a trial marked timed out or interrupted, no
    response on a trial marked neither (it would drop out of every count), an answer whose response time is
    past its deadline (a late answer is a timeout: the study stores it so), identical left and right cues
    (no side is right)."""
    if t.phase not in PHASES:
        return f"phase {t.phase!r} is not one of {list(PHASES)!r}"
    if t.deadline_ms is not None and not t.deadline_ms > 0:
        return f"deadline_ms must be > 0, got {t.deadline_ms!r}"
    if t.response is not None and t.timed_out:
        return f"response {t.response!r} on a trial marked timed_out: true"
    if t.response is not None and t.interrupted:
        return f"response {t.response!r} on a trial marked interrupted: true"
    if t.response is None and not t.timed_out and not t.interrupted:
        return "no response on a trial marked neither timed_out nor interrupted: say which it was"
    limit_ms = None if t.deadline_ms is None else t.deadline_ms + LATE_TOLERANCE_MS
    if t.response is not None and t.rt_ms is not None and limit_ms is not None and t.rt_ms > limit_ms:
        late = f"answered with rt_ms {t.rt_ms!r} past its deadline of {t.deadline_ms!r} ms"
        return late + ": a late answer times out"
    if tuple(t.left_cues) == tuple(t.right_cues):
        return f"left and right cues are identical ({list(t.left_cues)!r}): no side is the right answer"
    return None


def group_trials(
    logs: Iterable[PassiveLog], *, include_training: bool = False, merge: bool = False
) -> tuple[PairModel, tuple[TrialGroup, ...]]:
    """The logs' cue table and their trials grouped by participant (header participant, else session,
    else the file) × deadline. Only ``phase == "test"`` trials unless ``include_training``. All logs must
    share one cue table; no trial to fit at all is a ValueError, and so is a trial `check_trial` refuses.
    A trial is counted once per participant and trial id, however often it is given (the same log twice,
    or a row repeated in one file: ``n_duplicates`` counts the copies left out); one id with two
    different contents is a ValueError. One participant id in logs of two different sessions is a ValueError
    (two people relabelled alike, or one person's two visits) unless ``merge``: then they are one."""
    logs = list(logs)
    if not logs:
        raise ValueError("no passive logs given")
    model = PairModel.from_header(logs[0].header, logs[0].source or "<log>")
    acc: dict[tuple[str, float | None], dict] = {}
    seen: dict[tuple[str, str], tuple] = {}  # (participant, trial id) -> (record, source)
    sessions: dict[str, tuple] = {}  # participant -> (the session of their first log, its source)
    for log in logs:
        other = PairModel.from_header(log.header, log.source or "<log>")
        if other != model:
            raise ValueError(
                f"{log.source}: cue table {list(zip(other.names, other.validities, strict=True))!r} differs "
                f"from {logs[0].source}'s {list(zip(model.names, model.validities, strict=True))!r}; fit one "
                "cue table at a time"
            )
        who = _participant(log)
        session = log.header.get("session")
        before = sessions.setdefault(who, (session, log.source))
        if not merge and session is not None and before[0] is not None and before[0] != session:
            raise ValueError(
                f"participant {who!r} is in two sessions, {before[0]!r} ({before[1] or '<log>'}) and "
                f"{session!r} ({log.source or '<log>'}): two people with one id, or one person's two visits? "
                "give --merge to fit them as one participant"
            )
        for t in log.trials:
            problem = check_trial(t)
            if problem is not None:
                raise ValueError(f"{log.source or '<log>'}: trial {t.id!r}: {problem}")
            first = seen.get((who, t.id))
            if first is None:
                seen[(who, t.id)] = (t, log.source)
            elif first[0] != t:
                raise ValueError(
                    f"participant {who!r}: trial id {t.id!r} is given twice with different contents "
                    f"({first[1] or '<log>'} and {log.source or '<log>'})"
                )
            if t.phase == "training" and not include_training:
                continue
            g = acc.setdefault(
                (who, t.deadline_ms),
                {
                    "patterns": [],
                    "responses": [],
                    "rts": [],
                    "censored": [],
                    "n": 0,
                    "timed_out": 0,
                    "interrupted": 0,
                    "dup": 0,
                    "src": set(),
                },
            )
            if first is not None:
                g["dup"] += 1
                continue
            g["n"] += 1
            g["src"].add(log.source)
            if t.response is None:
                g["timed_out"] += t.timed_out and not t.interrupted
                g["interrupted"] += t.interrupted
                if t.timed_out and not t.interrupted:  # its response time exceeded the deadline
                    g["censored"].append(model.pattern_index(t.left_cues, t.right_cues))
                continue
            g["patterns"].append(model.pattern_index(t.left_cues, t.right_cues))
            g["responses"].append(1 if t.response == "left" else -1)
            g["rts"].append(math.nan if t.rt_ms is None else float(t.rt_ms))
    groups = tuple(
        TrialGroup(
            participant=who,
            level=level_name(ms),
            deadline_ms=ms,
            patterns=np.array(g["patterns"], dtype=np.intp),
            responses=np.array(g["responses"], dtype=np.int8),
            n_trials=g["n"],
            n_timed_out=int(g["timed_out"]),
            n_interrupted=int(g["interrupted"]),
            sources=tuple(sorted(g["src"])),
            n_duplicates=int(g["dup"]),
            rts_ms=np.array(g["rts"], dtype=float),
            censored_patterns=np.array(g["censored"], dtype=np.intp),
        )
        for (who, ms), g in sorted(acc.items(), key=lambda kv: (kv[0][0], -(kv[0][1] or math.inf)))
    )
    if not any(g.n_answered for g in groups):
        phase = "" if include_training else "test "
        where = ", ".join(log.source or "<log>" for log in logs[:3]) + (" ..." if len(logs) > 3 else "")
        raise ValueError(
            f"{where}: no answered {phase}trials to fit ({sum(g.n_trials for g in groups)} {phase}trials, "
            f"{sum(g.n_trials for g in groups)} missed)"
            + ("" if include_training else "; --include-training also fits the training phase")
        )
    return model, groups
