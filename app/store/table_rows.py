"""The rows of every table, streamed for the exports (`Store.tables`; the CSV files: `app.exports.tables`).

Each method runs its query when called, inside the transaction `Store.tables` opened, and yields the rows
in the exports' order: sessions oldest first (then by id), then episode index, then k; passive trials by
block, trial and time stored. Logs and trials are fetched `YIELD_PER` rows at a time. The rows are the
store's own (`app.store.models`), to be read, not changed, while the transaction is open.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

from sqlalchemy import Select, select
from sqlalchemy.orm import Session

from app.store.models import DecisionRow, EpisodeRow, ParticipantRow, PassiveTrialRow, SessionRow, StepRow

YIELD_PER = 2000
_IN_CHUNK = 500  # ids in one IN (...) list
_SESSION_ORDER = (SessionRow.created_at, SessionRow.id)
_EPISODE_ORDER = (*_SESSION_ORDER, EpisodeRow.index)


class TableRows:
    """The tables' rows of the given sessions (None: all), in one read transaction."""

    def __init__(self, s: Session, session_ids: Sequence[str] | None) -> None:
        self._s = s
        self._session_ids = None if session_ids is None else list(session_ids)

    def _in_sessions(self, stmt: Select[Any], column: Any) -> Select[Any]:
        return stmt if self._session_ids is None else stmt.where(column.in_(self._session_ids))

    def sessions(self) -> Iterator[SessionRow]:
        stmt = self._in_sessions(select(SessionRow).order_by(*_SESSION_ORDER), SessionRow.id)
        return iter(self._s.scalars(stmt))

    def session_people(self) -> dict[str, tuple[str | None, str | None]]:
        """Session id -> (its participant's id, the group it ran under: the session's own, from its meta,
        else its participant's), for the tables that name them beside the session."""
        stmt = self._in_sessions(
            select(SessionRow.id, SessionRow.participant_id, SessionRow.meta, ParticipantRow.group).outerjoin(
                ParticipantRow, SessionRow.participant_id == ParticipantRow.id
            ),
            SessionRow.id,
        )
        out: dict[str, tuple[str | None, str | None]] = {}
        for session_id, participant_id, meta, participant_group in self._s.execute(stmt):
            group = meta.get("group", participant_group) if isinstance(meta, dict) else participant_group
            out[session_id] = (participant_id, None if group is None else str(group))
        return out

    def episodes(self) -> Iterator[EpisodeRow]:
        stmt = self._in_sessions(
            select(EpisodeRow)
            .join(SessionRow, EpisodeRow.session_id == SessionRow.id)
            .order_by(*_EPISODE_ORDER),
            EpisodeRow.session_id,
        )
        return iter(self._s.scalars(stmt.execution_options(yield_per=YIELD_PER)))

    def steps(self) -> Iterator[tuple[str, int, str]]:
        """(session id, episode index, the step row's stored text)."""
        stmt = self._in_sessions(
            select(EpisodeRow.session_id, EpisodeRow.index, StepRow.row)
            .join(EpisodeRow, StepRow.episode_id == EpisodeRow.id)
            .join(SessionRow, EpisodeRow.session_id == SessionRow.id)
            .order_by(*_EPISODE_ORDER, StepRow.k),
            EpisodeRow.session_id,
        )
        return iter(self._s.execute(stmt.execution_options(yield_per=YIELD_PER)))

    def step_texts(self, episode_ids: Sequence[int]) -> Iterator[tuple[int, str]]:
        """(episode row id, the step row's stored text) of these episodes, by episode then k."""
        ids = sorted(set(episode_ids))
        for at in range(0, len(ids), _IN_CHUNK):
            stmt = (
                select(StepRow.episode_id, StepRow.row)
                .where(StepRow.episode_id.in_(ids[at : at + _IN_CHUNK]))
                .order_by(StepRow.episode_id, StepRow.k)
            )
            yield from self._s.execute(stmt.execution_options(yield_per=YIELD_PER))

    def decisions(self) -> Iterator[tuple[str, int, DecisionRow]]:
        """(session id, episode index, the decision)."""
        stmt = self._in_sessions(
            select(EpisodeRow.session_id, EpisodeRow.index, DecisionRow)
            .join(EpisodeRow, DecisionRow.episode_id == EpisodeRow.id)
            .join(SessionRow, EpisodeRow.session_id == SessionRow.id)
            .order_by(*_EPISODE_ORDER, DecisionRow.k),
            EpisodeRow.session_id,
        )
        return iter(self._s.execute(stmt.execution_options(yield_per=YIELD_PER)))

    def passive_trials(self) -> Iterator[PassiveTrialRow]:
        stmt = self._in_sessions(
            select(PassiveTrialRow)
            .join(SessionRow, PassiveTrialRow.session_id == SessionRow.id)
            .order_by(
                *_SESSION_ORDER, PassiveTrialRow.block, PassiveTrialRow.trial, PassiveTrialRow.created_at
            ),
            PassiveTrialRow.session_id,
        )
        return iter(self._s.scalars(stmt.execution_options(yield_per=YIELD_PER)))
