"""A participant's place in their protocol: the typed record of the `progress` JSON the store keeps.

| key | type | what |
|---|---|---|
| `secret` | 32 hex digits | their 128-bit secret, the key of every hidden draw (app.study.draws) |
| `session_id` | str | their session (kind `participant`): passive trials and hunts are stored in it |
| `step`, `trial` | int | the current step of the protocol and trial (or item) within it |
| `attempt` | int | how often the current trial was interrupted and repeated |
| `issued` | str or null | the id of the passive trial shown and not yet answered |
| `issued_at_ms` | float (optional) | when the server issued it (epoch ms): the server's clock on the answer |
| `shown_at_ms` | float (optional) | when the current passive trial's first attempt was issued (epoch ms): |
|  |  | kept across its repeats, so a reload gains no time (app.study.steps.passive) |
| `episode` | int | the index of the next hunt's episode in the session |
| `running_episode` | int or null | the episode of the hunt running now |
| `running_worker` | str (optional) | the app process running it (settings.worker_id; "" for one process) |
| `at` | [step, trial, ms] (optional) | when (step, trial) became current: the pacing's clock |
| `notice` | str (optional) | why a hunt starts again, or one was skipped: `hunt_repeated`, `hunt_skipped` |
| `notice_cause` | str (optional) | what cut it, when the page should say: `restart` (the server restarted) |

Reading: every progress JSON a version of the runner wrote is read. An optional key may be absent or null
(both read as "none"); a row entered before the secret draws holds `seed` and no `secret` (`secret` is
then None, and the runner gives it one). Writing (`to_json`): the keys above, an optional key (and
`secret`) only when it has a value, so rows written now are read by the runners that came before.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

REQUIRED = ("session_id", "step", "trial", "attempt", "issued", "episode", "running_episode")
NOTICES = ("hunt_repeated", "hunt_skipped")
# a key of its own, not more notices: a runner that knows only NOTICES still reads the row (and says less)
NOTICE_CAUSES = ("restart",)


@dataclass(frozen=True)
class Progress:
    secret: str | None  # None only when read from a row entered before the secret draws
    session_id: str
    step: int
    trial: int
    attempt: int = 0
    issued: str | None = None
    issued_at_ms: float | None = None
    shown_at_ms: float | None = None
    episode: int = 0
    running_episode: int | None = None
    running_worker: str | None = None
    at: tuple[int, int, float] | None = None
    notice: Literal["hunt_repeated", "hunt_skipped"] | None = None
    notice_cause: Literal["restart"] | None = None

    @classmethod
    def from_json(cls, document: Mapping[str, Any]) -> Progress:
        """The record of a stored progress JSON (module docstring: Reading)."""
        missing = [k for k in REQUIRED if k not in document]
        if missing:
            raise ValueError(f"progress: missing {', '.join(missing)}")
        at = document.get("at")
        notice = document.get("notice")
        if notice is not None and notice not in NOTICES:
            raise ValueError(f"progress: notice must be one of {NOTICES}, got {notice!r:.40}")
        cause = document.get("notice_cause")
        if cause is not None and cause not in NOTICE_CAUSES:
            raise ValueError(f"progress: notice_cause must be one of {NOTICE_CAUSES}, got {cause!r:.40}")
        return cls(
            secret=document.get("secret"),
            session_id=document["session_id"],
            step=document["step"],
            trial=document["trial"],
            attempt=document["attempt"],
            issued=document["issued"],
            issued_at_ms=document.get("issued_at_ms"),
            shown_at_ms=document.get("shown_at_ms"),
            episode=document["episode"],
            running_episode=document["running_episode"],
            running_worker=document.get("running_worker"),
            at=None if not at else (at[0], at[1], at[2]),
            notice=notice,
            notice_cause=cause,
        )

    def to_json(self) -> dict[str, Any]:
        """The JSON the store keeps (module docstring: Writing)."""
        document: dict[str, Any] = {
            "session_id": self.session_id,
            "step": self.step,
            "trial": self.trial,
            "attempt": self.attempt,
            "issued": self.issued,
            "episode": self.episode,
            "running_episode": self.running_episode,
        }
        optional = {
            "secret": self.secret,
            "issued_at_ms": self.issued_at_ms,
            "shown_at_ms": self.shown_at_ms,
            "running_worker": self.running_worker,
            "at": None if self.at is None else list(self.at),
            "notice": self.notice,
            "notice_cause": self.notice_cause,
        }
        return document | {k: v for k, v in optional.items() if v is not None}

    # -- moving on ----------------------------------------------------------------------------------------

    def replace(self, **changes: Any) -> Progress:
        return dataclasses.replace(self, **changes)

    def next_step(self) -> Progress:
        return self.replace(step=self.step + 1, trial=0)

    def next_trial(self, n_trials: int) -> Progress:
        """The next trial of the current step (`n_trials` long), or the next step after its last."""
        moved = self.replace(
            trial=self.trial + 1, attempt=0, issued=None, issued_at_ms=None, shown_at_ms=None
        )
        return moved.next_step() if moved.trial >= n_trials else moved

    def interrupted(self, on_interrupt: Literal["repeat", "skip"], n_trials: int) -> Progress:
        """The current trial was cut (a reload, a crash): a fresh attempt at it (its first showing kept), or
        the next trial."""
        if on_interrupt == "repeat":
            return self.replace(attempt=self.attempt + 1, issued=None, issued_at_ms=None)
        return self.next_trial(n_trials)

    def stamped(self, now_ms: Callable[[], float]) -> Progress:
        """With `at` naming when the current (step, trial) became current: kept if it already does, else
        the clock `now_ms` is read."""
        if self.at is not None and self.at[:2] == (self.step, self.trial):
            return self
        return self.replace(at=(self.step, self.trial, now_ms()))

    def current_since_ms(self) -> float | None:
        """When the current (step, trial) became current, if the record knows."""
        return self.at[2] if self.at is not None and self.at[:2] == (self.step, self.trial) else None

    def trial_id(self) -> str:
        """The id of the current passive trial's current attempt (unique in the store)."""
        return f"{self.session_id}.{self.step}.{self.trial}.{self.attempt}"
