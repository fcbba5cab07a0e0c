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

from app.store.models import DecisionRow, EpisodeRow, PassiveTrialRow, SessionRow, StepRow

YIELD_PER = 2000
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
