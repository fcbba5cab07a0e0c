"""A study's logs for analysis, each labelled by its participant, group and condition: what `treasurehunt fit
... study:ID` fits (and a web job may), from the store (`study_logs`) or from a study export's folder
(`export_logs`), with the same participants and the same labels either way.

Which participants: those the study export writes (`app.exports.study`): not deleted (a withdrawal), not
excluded by the experimenter, not pilots (the experimenter's previews) unless `include_pilot`; only their
sessions count. `StudyLogs.left_out` says how many were left out and why.

What is returned, in memory, in the order the export writes them (sessions oldest first, episodes by index):
- `episodes`: every episode of those sessions, its stored lines byte for byte (what `Store.export_jsonl`
  writes, what `sim.log.read_log` reads) with its `Label` (study, participant, session, group, the
  episode's index and condition) and end reason. Nothing is left out here, not even an episode without
  steps: which episodes a fit can use is the fit's to say (`app.commands.fit.logs`), and it counts what it
  skips.
- `passive`: each session's passive log (`Store.passive_log`; its header names the participant and group).
  A session with passive trials but no passive log (no cue table) is in `notes`.

Fits read no database: the command layer turns a `study:ID` into these logs and writes them as the files the
fits read (`app.commands.fit.command`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.exports.jsonl import episode_lines
from app.store import Store
from app.store.records import NoPassiveLog, Participant, SessionSummary, UnknownStudy
from app.study.protocol import DEFAULT_MAX_HUNT_LAG_S
from sim.passive_log import PassiveLog

EXPORT_MANIFEST = "manifest.json"


@dataclass(frozen=True)
class Label:
    """Whose an episode (or a passive log) is. `episode` and `condition` are None for a passive log; the
    condition is the episode's condition name (the log header's)."""

    study: str | None
    participant: str | None
    session: str | None
    group: str | None
    episode: int | None = None
    condition: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "study": self.study,
            "participant": self.participant,
            "session": self.session,
            "group": self.group,
            "episode": self.episode,
            "condition": self.condition,
        }

    def describe(self) -> str:
        parts = [f"participant {self.participant}", f"group {self.group}"]
        if self.episode is not None:
            parts.append(f"episode {self.episode} ({self.condition})")
        return ", ".join(parts)


@dataclass(frozen=True)
class LabelledEpisode:
    label: Label
    lines: tuple[str, ...]  # header row first, end row last when there is one
    end_reason: str | None  # None: no end row
    n_steps: int


@dataclass(frozen=True)
class LabelledPassive:
    label: Label
    log: PassiveLog


@dataclass(frozen=True)
class StudyLogs:
    study: str
    participants: int  # included participants (see the module docstring)
    episodes: tuple[LabelledEpisode, ...]
    passive: tuple[LabelledPassive, ...]
    left_out: Mapping[str, int]  # excluded, deleted, pilot: participants left out
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class StudyPeople:
    """A study's participants as an export sees them: `listed` (not deleted; pilots only when asked for),
    of whom `excluded` are left out of every data file."""

    listed: tuple[Participant, ...]
    excluded: tuple[Participant, ...]
    n_deleted: int
    n_pilots_left_out: int

    @property
    def included(self) -> tuple[Participant, ...]:
        out = {p.id for p in self.excluded}
        return tuple(p for p in self.listed if p.id not in out)


def study_people(everyone: list[Participant], *, include_pilot: bool = False) -> StudyPeople:
    listed = tuple(p for p in everyone if not p.deleted and (include_pilot or not p.pilot))
    return StudyPeople(
        listed=listed,
        excluded=tuple(p for p in listed if p.excluded),
        n_deleted=sum(1 for p in everyone if p.deleted),
        n_pilots_left_out=sum(1 for p in everyone if p.pilot and not p.deleted and not include_pilot),
    )


def max_hunt_lag_s(protocol: Any) -> float:
    """The protocol's `max_hunt_lag_s` (its default when the stored document predates it): a hunt whose
    steps fell further behind real time is flagged slowed (app.study.protocol)."""
    value = protocol.get("max_hunt_lag_s") if isinstance(protocol, Mapping) else None
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
    return float(value) if ok else DEFAULT_MAX_HUNT_LAG_S


def study_sessions(store: Store, study_id: str) -> list[SessionSummary]:
    """Every session of the study, oldest first, each once (paged: a study may have many)."""
    page, offset, sessions = 500, 0, []
    while True:
        batch = store.list_sessions(study_id=study_id, limit=page, offset=offset)
        sessions.extend(batch)
        if len(batch) < page:
            break
        offset += page
    # a session created while paging shifts the pages: the same session may come twice
    unique = {s.id: s for s in reversed(sessions)}
    return list(unique.values())


def session_group(session: SessionSummary, participant: Participant) -> str | None:
    """The group a session ran under: the session's own (its meta), else the participant's."""
    group = session.meta.get("group", participant.group)
    return None if group is None else str(group)


def study_logs(
    store: Store, study_id: str, *, include_pilot: bool = False, participants: Sequence[str] | None = None
) -> StudyLogs:
    """The included participants' episode and passive logs, labelled (see the module docstring); with
    `participants`, only theirs, each of whom must be included (ValueError naming who is not). An unknown
    study raises `UnknownStudy` (a KeyError naming it)."""
    if not any(s.id == study_id for s in store.list_studies()):
        raise UnknownStudy(study_id)
    people = study_people(store.list_participants(study_id), include_pilot=include_pilot)
    by_id = {p.id: p for p in people.included}
    if participants is not None:
        missing = [p for p in participants if p not in by_id]
        if missing:
            raise ValueError(
                f"study {study_id}: not among its included participants (excluded, withdrawn, a pilot "
                f"without --include-pilot, or not in the study): {', '.join(missing)}"
            )
        not_selected = len(by_id) - len(set(participants))
        by_id = {p: by_id[p] for p in participants}
    episodes: list[LabelledEpisode] = []
    passive: list[LabelledPassive] = []
    notes: list[str] = []
    for session in study_sessions(store, study_id):
        participant = by_id.get(session.participant_id or "")
        if participant is not None:
            _add_session(store, session, participant, episodes, passive, notes)
    return StudyLogs(
        study=study_id,
        participants=len(by_id),
        episodes=tuple(episodes),
        passive=tuple(passive),
        left_out={
            "excluded": len(people.excluded),
            "deleted": people.n_deleted,
            "pilot": people.n_pilots_left_out,
            **({} if participants is None else {"not_selected": not_selected}),
        },
        notes=tuple(notes),
    )


def session_logs(store: Store, session_id: str) -> StudyLogs | None:
    """One participant's session (`session:ID`), labelled as `study_logs` labels it, whoever the participant
    is (excluded or pilot: the session was asked for by its id); None for a session that is no
    participant's (a robot run, an import). An unknown session raises `UnknownSession`."""
    summary = store.session_detail(session_id).summary
    if summary.participant_id is None or summary.study_id is None:
        return None
    participant = store.get_participant(summary.participant_id)
    episodes: list[LabelledEpisode] = []
    passive: list[LabelledPassive] = []
    notes: list[str] = []
    _add_session(store, summary, participant, episodes, passive, notes)
    return StudyLogs(summary.study_id, 1, tuple(episodes), tuple(passive), {}, tuple(notes))


def _add_session(
    store: Store,
    session: SessionSummary,
    participant: Participant,
    episodes: list[LabelledEpisode],
    passive: list[LabelledPassive],
    notes: list[str],
) -> None:
    """Append the session's labelled episode and passive logs."""
    study_id = participant.study_id
    group = session_group(session, participant)
    label = Label(study_id, participant.id, session.id, group)
    try:
        log = store.passive_log(session.id)
        if log.trials:
            passive.append(LabelledPassive(label, log))
    except NoPassiveLog as exc:
        if store.passive_trials(session.id):
            notes.append(f"session {session.id}: passive trials but no passive log ({exc.reason})")
    stored = episode_lines(store, session.id)
    if not stored:
        return
    # the stored episodes' indices (session_detail would parse every step for metrics: a third of a fit's
    # reading time on a 100-participant study)
    indices = sorted(store.episode_end_reasons(session.id))[: len(stored)]
    if len(indices) != len(stored):
        raise RuntimeError(f"session {session.id}: {len(stored)} episode logs, {len(indices)} episodes")
    for index, ep in zip(indices, stored, strict=True):
        condition = (ep.header.get("condition") or {}).get("name")
        episodes.append(
            LabelledEpisode(
                Label(study_id, participant.id, session.id, group, index, _text(condition)),
                tuple(ep.lines),
                ep.end_reason,
                len(ep.steps),
            )
        )


@dataclass(frozen=True)
class ExportFile:
    """A log file of a study export with its label."""

    path: Path
    label: Label


@dataclass(frozen=True)
class ExportLogs:
    study: str
    participants: int
    episodes: tuple[ExportFile, ...]
    passive: tuple[ExportFile, ...]
    left_out: Mapping[str, int]


def is_study_export(path: Path) -> bool:
    return path.is_dir() and (path / EXPORT_MANIFEST).is_file()


def export_logs(folder: str | Path) -> ExportLogs:
    """The episode and passive log files of a study export's folder (`treasurehunt export --study`), each
    labelled from its manifest. The export already left out the excluded, deleted and pilot participants.
    A folder without a readable manifest, or a manifest that names a missing file, is a ValueError."""
    root = Path(folder)
    path = root / EXPORT_MANIFEST
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        study = str(manifest["study"]["id"])
        sessions = manifest["sessions"]
        counts = manifest.get("counts", {})
    except FileNotFoundError:
        raise ValueError(f"{root}: no {EXPORT_MANIFEST}: not a study export folder") from None
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a study export manifest ({exc})") from None
    episodes, passive, participants = [], [], set()
    for session in sessions:
        base = Label(study, session.get("participant"), session.get("id"), _text(session.get("group")))
        participants.add(base.participant)
        if session.get("passive_file"):
            passive.append(ExportFile(_member(root, session["passive_file"]), base))
        for ep in session.get("episodes", []):
            label = Label(
                base.study, base.participant, base.session, base.group, ep.get("index"), ep.get("condition")
            )
            episodes.append(ExportFile(_member(root, ep["file"]), label))
    return ExportLogs(
        study=study,
        participants=len(participants),
        episodes=tuple(episodes),
        passive=tuple(passive),
        left_out={
            "excluded": int(counts.get("excluded_participants", 0)),
            "deleted": int(counts.get("deleted_participants", 0)),
            "pilot": int(counts.get("pilot_participants_left_out", 0)),
        },
    )


def _member(root: Path, rel: str) -> Path:
    path = root / rel
    if not path.is_file():
        raise ValueError(f"{root}: the manifest lists {rel}, which is not in the folder")
    return path


def _text(value: Any) -> str | None:
    return None if value is None else str(value)
