"""What the store hands out and takes in: frozen records, and the errors for ids it does not know.

A passive trial is `sim.passive_log.PassiveTrialRecord` (one schema for the browser task, the store and
the fitting code); it checks its fields when it is made, so a bad trial is refused before the database.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sim.metrics import Metrics
from sim.passive_log import PassiveTrialRecord

__all__ = ["PassiveTrialRecord"]  # re-exported by app.store


class UnknownRecord(KeyError):
    """No such id in the store; `str()` is the message (a bare KeyError would quote it)."""

    what = "record"

    def __init__(self, record_id: str) -> None:
        super().__init__(f"unknown {self.what} {record_id!r}")
        self.record_id = record_id

    def __str__(self) -> str:
        return str(self.args[0])


class DuplicateImport(ValueError):
    """The file's bytes (SHA-256) were imported before; `session_id` is the session they are in."""

    def __init__(self, message: str, session_id: str) -> None:
        super().__init__(message)
        self.session_id = session_id


class NoPassiveLog(ValueError):
    """The session's passive trials make no passive log: `reason` says why (its meta has no valid cue
    table, or a trial's cues do not fit it); its trials are still in the store."""

    def __init__(self, session_id: str, reason: str) -> None:
        super().__init__(f"session {session_id} has no passive log: {reason}")
        self.session_id = session_id
        self.reason = reason


class UnknownSession(UnknownRecord):
    what = "session"


class UnknownStudy(UnknownRecord):
    what = "study"


class UnknownParticipant(UnknownRecord):
    what = "participant"


@dataclass(frozen=True)
class SessionSummary:
    id: str
    kind: str
    source: str  # "lab" or "anonymous" (a /watch run started without the experimenter token)
    label: str
    created_at: datetime
    finished_at: datetime | None
    meta: dict[str, Any]
    study_id: str | None
    participant_id: str | None
    n_episodes: int
    n_steps: int
    agents: tuple[str, ...]  # distinct agent names, in episode order
    scenario_ids: tuple[str, ...]  # distinct scenario ids, in episode order


@dataclass(frozen=True)
class EpisodeSummary:
    index: int
    scenario_id: str
    condition: str
    seed: int
    agent_name: str
    steps: int
    end_reason: str | None  # None while the episode is running, or when its log had no end row
    metrics: Metrics


@dataclass(frozen=True)
class SessionDetail:
    summary: SessionSummary
    episodes: tuple[EpisodeSummary, ...]


@dataclass(frozen=True)
class Study:
    id: str
    name: str
    protocol: Any
    is_open: bool
    created_at: datetime


def normalise_pid(pid: str | None) -> str | None:
    """A recruitment id as the study's identity of a person: Unicode NFKC (a full-width "Ｐ" is "P"),
    format characters (zero-width spaces and joiners) removed, surrounding whitespace stripped, case-folded
    ("5F3A " and "5f3a" are one person); None when nothing is left. Recruitment services' ids (Prolific's
    24 hex digits, SONA's numbers) carry no meaning in case or padding, so folding them merges no two
    people, while leaving them apart lets one person enter as several."""
    if pid is None:
        return None
    text = "".join(c for c in unicodedata.normalize("NFKC", pid) if unicodedata.category(c) != "Cf")
    return text.strip().casefold() or None


@dataclass(frozen=True)
class Participant:
    id: str
    study_id: str
    external_pid: str | None
    group: str | None
    created_at: datetime
    consented_at: datetime | None
    progress: Any = None
    finished_at: datetime | None = None
    last_seen_at: datetime | None = None  # the last stored change of progress
    excluded_at: datetime | None = None  # excluded by the experimenter: when, by whom, why
    excluded_by: str | None = None
    excluded_reason: str | None = None
    deleted_at: datetime | None = None  # data deleted (a withdrawal): the row is all that is left
    deleted_by: str | None = None
    deleted_reason: str | None = None
    pilot: bool = False
    recruitment: Any = None  # {"PROLIFIC_PID": ..., "STUDY_ID": ..., "SESSION_ID": ...}: never exported
    live_page: str | None = None  # the one page that may run the study now (app.study.runner, Pages)
    completion_code: str | None = None  # their own, when the protocol asks for one each

    @property
    def excluded(self) -> bool:
        return self.excluded_at is not None

    @property
    def deleted(self) -> bool:
        return self.deleted_at is not None


@dataclass(frozen=True)
class ParticipantEvent:
    id: int
    participant_id: str
    kind: str  # app.store.models.EVENT_KINDS
    step: int | None
    data: Any
    created_at: datetime  # stamped by the server
