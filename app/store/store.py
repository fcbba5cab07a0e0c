"""`Store(url)`: sessions, their episodes' event logs, passive trials, studies and settings, in one database.

| part | where |
|---|---|
| opening, closing, one transaction per call | `app.store.base.StoreBase` |
| sessions, episode logs (sinks, imports, `export_jsonl`, what a crash left open), the tables' rows | here |
| for the exports (`tables`), settings | |
| passive trials and a session's passive log | `app.store.passive.PassiveTrials` |
| studies, participants, their events | `app.store.people.StudiesAndParticipants` |
| fit jobs (a study's fits run by the web app) | `app.store.fit_jobs.FitJobs` |

Opening a store migrates its database to the newest schema (`app.store.migrate`). Every method runs in a
transaction of its own (an import: one per file) on a connection of its own, so any thread may call any
method (the web app calls them from worker threads, never from the event loop); an in-memory SQLite
database, having one connection, takes them one at a time. Unknown ids raise a `KeyError` subclass
(`UnknownSession`, ...) naming the id; bad input raises `ValueError`.

Event-log rows are kept as text, exactly: the header's and end row's on the episode, each step's in
`step_rows` (beside the columns the listings and analyses filter on). `export_jsonl` writes every stored
line followed by "\\n": for an imported file that is the file itself, byte for byte, when each of its lines
ends with "\\n" (the last one too) and none is blank; blank lines are dropped, a missing final newline is
added. For an episode written through `episode_sink` it is what `sim.log.JsonlWriter` writes.
"""

from __future__ import annotations

import json
import secrets
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager, nullcontext
from datetime import datetime
from pathlib import Path
from typing import IO, Any

from sqlalchemy import Text, cast, func, insert, select
from sqlalchemy.orm import Session

from app.store.base import dialect_insert, json_value
from app.store.fit_jobs import FitJobs
from app.store.models import (
    SESSION_KINDS,
    SESSION_SOURCES,
    ConfigRow,
    DecisionRow,
    EpisodeRow,
    ParticipantRow,
    SessionRow,
    StepRow,
    StudyRow,
    utcnow,
)
from app.store.passive import PassiveTrials
from app.store.people import StudiesAndParticipants
from app.store.records import (
    DuplicateImport,
    EpisodeSummary,
    SessionDetail,
    SessionSummary,
    UnknownParticipant,
    UnknownStudy,
)
from app.store.rows import read_jsonl
from app.store.sink import EpisodeSink
from app.store.table_rows import TableRows
from sim.log import EpisodeLog, dumps, end_row, parse_rows
from sim.metrics import metrics_from_log

_YIELD_PER = 2000  # rows fetched at a time when streaming a log out


class Store(PassiveTrials, StudiesAndParticipants, FitJobs):
    # -- sessions ----------------------------------------------------------------------------------------

    def create_session(
        self,
        kind: str,
        label: str,
        meta: Mapping[str, Any] | None = None,
        study_id: str | None = None,
        participant_id: str | None = None,
        source: str = "lab",
    ) -> str:
        """A new session's id (32 hex digits). A participant's session belongs to the participant's study;
        `source` says who made it (`SESSION_SOURCES`)."""
        if kind not in SESSION_KINDS:
            raise ValueError(f"session kind must be one of {', '.join(SESSION_KINDS)}; got {kind!r}")
        if source not in SESSION_SOURCES:
            raise ValueError(f"session source must be one of {', '.join(SESSION_SOURCES)}; got {source!r}")
        if not isinstance(label, str):
            raise ValueError(f"label must be a string, got {label!r:.40}")
        meta = json_value(dict(meta or {}), "meta")
        session_id = secrets.token_hex(16)
        with self._tx(write=True) as s:
            if participant_id is not None:
                participant = s.get(ParticipantRow, participant_id)
                if participant is None:
                    raise UnknownParticipant(participant_id)
                if study_id is not None and study_id != participant.study_id:
                    raise ValueError(
                        f"participant {participant_id!r} is in study {participant.study_id!r}, "
                        f"not {study_id!r}"
                    )
                study_id = participant.study_id
            if study_id is not None and s.get(StudyRow, study_id) is None:
                raise UnknownStudy(study_id)
            s.add(
                SessionRow(
                    id=session_id,
                    kind=kind,
                    source=source,
                    label=label,
                    meta=meta,
                    study_id=study_id,
                    participant_id=participant_id,
                )
            )
        return session_id

    def finish_session(self, session_id: str) -> None:
        """Mark the session finished (now); a finished session keeps its first finish time."""
        with self._tx(write=True) as s:
            row = self._session_row(s, session_id)
            if row.finished_at is None:
                row.finished_at = utcnow()

    def list_sessions(
        self,
        kind: str | None = None,
        study_id: str | None = None,
        label_contains: str | None = None,
        since: datetime | None = None,
        until: datetime | None = None,
        limit: int = 100,
        offset: int = 0,
        source: str | None = None,
    ) -> list[SessionSummary]:
        """Newest first. `since` is inclusive, `until` exclusive (naive datetimes are UTC); the label match
        ignores case; `source` None lists every source."""
        if kind is not None and kind not in SESSION_KINDS:
            raise ValueError(f"session kind must be one of {', '.join(SESSION_KINDS)}; got {kind!r}")
        if source is not None and source not in SESSION_SOURCES:
            raise ValueError(f"session source must be one of {', '.join(SESSION_SOURCES)}; got {source!r}")
        if limit < 0 or offset < 0:
            raise ValueError(f"limit and offset must be >= 0, got {limit} and {offset}")
        stmt = select(SessionRow)
        if kind is not None:
            stmt = stmt.where(SessionRow.kind == kind)
        if study_id is not None:
            stmt = stmt.where(SessionRow.study_id == study_id)
        if source is not None:
            stmt = stmt.where(SessionRow.source == source)
        if label_contains:
            stmt = stmt.where(SessionRow.label.icontains(label_contains, autoescape=True))
        if since is not None:
            stmt = stmt.where(SessionRow.created_at >= since)
        if until is not None:
            stmt = stmt.where(SessionRow.created_at < until)
        stmt = stmt.order_by(SessionRow.created_at.desc(), SessionRow.id.desc()).limit(limit).offset(offset)
        with self._tx() as s:
            rows = list(s.scalars(stmt))
            return self._summaries(s, rows)

    def session_detail(self, session_id: str) -> SessionDetail:
        """The session's summary and its episodes, each with the metrics of its log so far."""
        with self._tx() as s:
            row = self._session_row(s, session_id)
            summary = self._summaries(s, [row])[0]
            episodes = tuple(
                EpisodeSummary(
                    index=ep.index,
                    scenario_id=ep.scenario_id,
                    condition=ep.condition,
                    seed=ep.seed,
                    agent_name=ep.agent_name,
                    steps=ep.steps,
                    end_reason=ep.end_reason,
                    metrics=metrics_from_log(self._episode_log(s, ep)),
                )
                for ep in self._episode_rows(s, session_id)
            )
        return SessionDetail(summary, episodes)

    def _summaries(self, s: Session, rows: Sequence[SessionRow]) -> list[SessionSummary]:
        episodes: dict[str, list[tuple[int, str, str]]] = {row.id: [] for row in rows}
        if rows:
            stmt = (
                select(EpisodeRow.session_id, EpisodeRow.steps, EpisodeRow.agent_name, EpisodeRow.scenario_id)
                .where(EpisodeRow.session_id.in_(list(episodes)))
                .order_by(EpisodeRow.session_id, EpisodeRow.index)
            )
            for session_id, steps, agent, scenario in s.execute(stmt):
                episodes[session_id].append((steps, agent, scenario))
        return [
            SessionSummary(
                id=row.id,
                kind=row.kind,
                source=row.source,
                label=row.label,
                created_at=row.created_at,
                finished_at=row.finished_at,
                meta=row.meta,
                study_id=row.study_id,
                participant_id=row.participant_id,
                n_episodes=len(eps := episodes[row.id]),
                n_steps=sum(steps for steps, _, _ in eps),
                agents=tuple(dict.fromkeys(agent for _, agent, _ in eps)),
                scenario_ids=tuple(dict.fromkeys(scenario for _, _, scenario in eps)),
            )
            for row in rows
        ]

    # -- episode logs --------------------------------------------------------------------------------------

    def episode_sink(self, session_id: str, index: int) -> EpisodeSink:
        """A sink for episode `index` (0-based) of the session; close it when the episode is over."""
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            raise ValueError(f"episode index must be an int >= 0, got {index!r}")
        with self._tx() as s:
            self._session_row(s, session_id)
            taken = s.scalar(
                select(func.count())
                .select_from(EpisodeRow)
                .where(EpisodeRow.session_id == session_id, EpisodeRow.index == index)
            )
        if taken:
            raise ValueError(f"session {session_id} already has an episode {index}")
        return EpisodeSink(self._write_tx, self._flusher, session_id, index)

    def import_jsonl(self, *paths: str | Path, allow_duplicate: bool = False) -> list[str]:
        """Import each JSON Lines log file as one session of kind "import" (label: the file's name), its
        episodes in file order; returns the new session ids in order.

        Each file is one transaction: a bad file (unreadable, binary, empty, not JSON, not a log) raises a
        `ValueError` naming the file and line, and stores nothing of that file; the files before it stay.
        A file whose bytes (SHA-256) an import session holds already raises `DuplicateImport` naming that
        session, unless `allow_duplicate`.
        """
        ids = []
        for path in paths:
            logfile = read_jsonl(path)
            meta = {"source": str(logfile.path.resolve()), "bytes": logfile.size, "sha256": logfile.sha256}
            session_id = secrets.token_hex(16)
            with self._tx(write=True) as s:
                if not allow_duplicate and (before := self._imported(s, logfile.sha256)) is not None:
                    raise DuplicateImport(
                        f"{logfile.path.name}: these bytes (sha256 {logfile.sha256[:12]}…) were imported "
                        f"before, as session {before}; nothing stored again",
                        before,
                    )
                s.add(
                    SessionRow(
                        id=session_id,
                        kind="import",
                        label=logfile.path.name,
                        meta=meta,
                        created_at=(now := utcnow()),
                        finished_at=now,
                    )
                )
                s.flush()  # the session row before its episodes' (no relationship() tells the ORM)
                for index, ep in enumerate(logfile.episodes):
                    row = EpisodeRow(
                        session_id=session_id,
                        index=index,
                        header_row=ep.header_text,
                        steps=len(ep.steps),
                        end_reason=ep.log.end.get("reason") if ep.log.end is not None else None,
                        end_row=ep.end_text,
                        **ep.columns,
                    )
                    s.add(row)
                    s.flush()
                    if ep.steps:
                        s.execute(
                            insert(StepRow),
                            [
                                {"episode_id": row.id, "row": text, **columns}
                                for text, columns in zip(ep.step_texts, ep.steps, strict=True)
                            ],
                        )
                    if ep.decisions:
                        s.execute(insert(DecisionRow), [{"episode_id": row.id, **d} for d in ep.decisions])
            ids.append(session_id)
        return ids

    def _imported(self, s: Session, sha256: str) -> str | None:
        """The import session holding a file of this SHA-256, or None. `meta` is compact JSON text, so
        the digest's key and value appear exactly so in it; the match is then checked on the parsed meta."""
        needle = json.dumps({"sha256": sha256}, separators=(",", ":"))[1:-1]
        stmt = (
            select(SessionRow)
            .where(SessionRow.kind == "import", cast(SessionRow.meta, Text).contains(needle, autoescape=True))
            .order_by(SessionRow.created_at)
        )
        for row in s.scalars(stmt):
            if (row.meta or {}).get("sha256") == sha256:
                return row.id
        return None

    # -- what a crash left open ----------------------------------------------------------------------------

    def open_episodes(self, session_id: str) -> list[int]:
        """The indices of the session's episodes that have no end row (running, or cut by a crash)."""
        with self._tx() as s:
            self._session_row(s, session_id)
            stmt = (
                select(EpisodeRow.index)
                .where(EpisodeRow.session_id == session_id, EpisodeRow.end_row.is_(None))
                .order_by(EpisodeRow.index)
            )
            return list(s.scalars(stmt))

    def end_open_episodes(
        self, session_id: str, reason: str, indices: Sequence[int] | None = None
    ) -> list[int]:
        """Give each episode of the session that has no end row (of `indices`, default all) an end row
        with `reason`, after its last committed step (k = its step count, t_s = that step's); returns
        the indices ended. Only for episodes no sink is writing any more (after a crash)."""
        ended = []
        with self._tx(write=True) as s:
            self._session_row(s, session_id)
            stmt = select(EpisodeRow).where(EpisodeRow.session_id == session_id, EpisodeRow.end_row.is_(None))
            for ep in s.scalars(stmt.order_by(EpisodeRow.index)):
                if indices is not None and ep.index not in indices:
                    continue
                last = s.execute(
                    select(StepRow.k, StepRow.t_s)
                    .where(StepRow.episode_id == ep.id)
                    .order_by(StepRow.k.desc())
                    .limit(1)
                ).first()
                k, t_s = (last[0] + 1, last[1]) if last is not None else (0, 0.0)
                ep.end_row = dumps(end_row(k, t_s, reason))
                ep.end_reason = reason
                ended.append(ep.index)
        return ended

    def episode_end_reasons(self, session_id: str) -> dict[int, str | None]:
        """Each stored episode's index and end reason (None: no end row)."""
        with self._tx() as s:
            self._session_row(s, session_id)
            stmt = select(EpisodeRow.index, EpisodeRow.end_reason).where(EpisodeRow.session_id == session_id)
            return {index: reason for index, reason in s.execute(stmt)}

    def unfinished_sessions(self, kind: str) -> list[SessionSummary]:
        """Sessions of `kind` without a finish time, oldest first."""
        if kind not in SESSION_KINDS:
            raise ValueError(f"session kind must be one of {', '.join(SESSION_KINDS)}; got {kind!r}")
        stmt = (
            select(SessionRow)
            .where(SessionRow.kind == kind, SessionRow.finished_at.is_(None))
            .order_by(SessionRow.created_at, SessionRow.id)
        )
        with self._tx() as s:
            return self._summaries(s, list(s.scalars(stmt)))

    def export_jsonl(self, session_id: str, out: str | Path | IO[str]) -> int:
        """Write the session's log lines (see the module's docstring for the byte-for-byte rule) to a path
        or a text stream; returns the number of episodes. An unknown session raises before `out` is
        opened."""
        with self._tx() as s:
            self._session_row(s, session_id)
            episodes = self._episode_rows(s, session_id)
            with (
                open(out, "w", encoding="utf-8", newline="")
                if isinstance(out, str | Path)
                else nullcontext(out) as f
            ):
                for ep in episodes:
                    f.write(ep.header_row + "\n")
                    for text in self._step_texts(s, ep.id):
                        f.write(text + "\n")
                    if ep.end_row is not None:
                        f.write(ep.end_row + "\n")
            return len(episodes)

    def episode_logs(self, session_id: str) -> list[EpisodeLog]:
        """The session's episodes, parsed (for replay and fitting)."""
        with self._tx() as s:
            self._session_row(s, session_id)
            return [self._episode_log(s, ep) for ep in self._episode_rows(s, session_id)]

    def _episode_rows(self, s: Session, session_id: str) -> list[EpisodeRow]:
        stmt = select(EpisodeRow).where(EpisodeRow.session_id == session_id).order_by(EpisodeRow.index)
        return list(s.scalars(stmt))

    def _step_texts(self, s: Session, episode_id: int) -> Iterator[str]:
        stmt = select(StepRow.row).where(StepRow.episode_id == episode_id).order_by(StepRow.k)
        return iter(s.scalars(stmt.execution_options(yield_per=_YIELD_PER)))

    def _episode_log(self, s: Session, ep: EpisodeRow) -> EpisodeLog:
        rows = [json.loads(ep.header_row), *(json.loads(t) for t in self._step_texts(s, ep.id))]
        if ep.end_row is not None:
            rows.append(json.loads(ep.end_row))
        return parse_rows(rows, f"session {ep.session_id} episode {ep.index}")

    @contextmanager
    def tables(self, session_ids: Sequence[str] | None = None) -> Iterator[TableRows]:
        """The rows of every table for the given sessions (default: all), in one read transaction, for
        the exports (`app.exports.tables`); an unknown session raises before any row is read."""
        with self._tx() as s:
            if session_ids is not None:
                session_ids = list(session_ids)
                for session_id in session_ids:
                    self._session_row(s, session_id)
            yield TableRows(s, session_ids)

    # -- settings ------------------------------------------------------------------------------------------

    def get_config(self, key: str) -> str | None:
        with self._tx() as s:
            row = s.get(ConfigRow, key)
            return None if row is None else row.value

    def set_config(self, key: str, value: str) -> None:
        if not isinstance(value, str):
            raise ValueError(f"config value must be a string, got {type(value).__name__}")
        with self._tx(write=True) as s:
            stmt = dialect_insert(s, ConfigRow).values(key=key, value=value)
            s.execute(stmt.on_conflict_do_update(index_elements=["key"], set_={"value": value}))
