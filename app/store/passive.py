"""The store's passive trials: one row per trial a participant answered (or left), and the passive log a
session's trials make (`Store.passive_log`, the one place it is built)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.store.base import StoreBase, dialect_insert, json_value
from app.store.models import ParticipantRow, PassiveTrialRow, SessionRow, utcnow
from app.store.people import set_participant
from app.store.records import NoPassiveLog, PassiveTrialRecord, UnknownSession
from sim.passive_log import PassiveLog, passive_header


class PassiveTrials(StoreBase):
    def add_passive_trial(
        self,
        session_id: str,
        trial: PassiveTrialRecord,
        *,
        issued_at: datetime | None = None,
        received_at: datetime | None = None,
    ) -> bool:
        """Store the trial; True if it is new, False if its id was stored before (then nothing changes).
        A known id in another session is a `ValueError`. `issued_at` / `received_at`: the server's clock
        when it issued the trial and when the answer came (the record's `server_ms` is their interval)."""
        with self._tx(write=True) as s:
            return _insert_trial(s, session_id, trial, issued_at, received_at)

    def add_passive_trial_with_progress(
        self,
        session_id: str,
        trial: PassiveTrialRecord,
        *,
        participant_id: str,
        progress: Any,
        finished: bool = False,
        issued_at: datetime | None = None,
        received_at: datetime | None = None,
        before: Sequence[tuple[PassiveTrialRecord, datetime | None, datetime | None]] = (),
    ) -> bool:
        """Store the trial and the participant's progress past it (and, `finished`, the participant and
        session finished) in one transaction: a crash stores both or neither, so a trial answered is never
        left current to be issued and answered again. True if the trial is new, as `add_passive_trial`.
        `before`: (trial, issued_at, received_at) stored first in the same transaction (a reload's
        interrupted row ahead of the timed-out row that ends its trial)."""
        progress = json_value(progress, "progress")
        with self._tx(write=True) as s:
            for earlier, earlier_issued, earlier_received in before:
                _insert_trial(s, session_id, earlier, earlier_issued, earlier_received)
            new = _insert_trial(s, session_id, trial, issued_at, received_at)
            set_participant(s, participant_id, progress=progress, finished=finished)
            if finished:
                row = self._session_row(s, session_id)
                row.finished_at = row.finished_at or utcnow()
            return new

    def passive_trials(self, session_id: str) -> list[PassiveTrialRecord]:
        """The session's trials by block, trial and time stored."""
        with self._tx() as s:
            self._session_row(s, session_id)
            return _trials(s, session_id)

    def passive_log(self, session_id: str) -> PassiveLog:
        """The session's passive trials as a passive log (`sim.passive_log`), read in one transaction: the
        header made from the session's meta (its cue table `passive_cues` and `prior`; the group: the
        meta's, else the participant's), the trials as `passive_trials` orders them. The study export
        and `treasurehunt fit passive session:ID` write it. A session whose meta holds no valid cue table
        (not a participant's), or a trial whose cue count is not the table's, raises `NoPassiveLog`."""
        with self._tx() as s:
            row = self._session_row(s, session_id)
            meta = row.meta or {}
            participant = s.get(ParticipantRow, row.participant_id) if row.participant_id else None
            trials = _trials(s, session_id)
        cues = meta.get("passive_cues")
        if not (isinstance(cues, list) and all(isinstance(c, Mapping) for c in cues)) or "prior" not in meta:
            raise NoPassiveLog(session_id, "its meta lacks 'passive_cues' or 'prior'")
        group = meta.get("group", participant.group if participant is not None else None)
        try:
            header = passive_header(
                cues,
                prior=meta["prior"],
                session=session_id,
                participant=row.participant_id,
                study=row.study_id,
                group=None if group is None else str(group),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise NoPassiveLog(session_id, str(exc)) from None
        n_cues = len(header["cues"])
        for t in trials:
            if len(t.left_cues) != n_cues:
                raise NoPassiveLog(
                    session_id, f"trial {t.id!r} has {len(t.left_cues)} cues, the header names {n_cues}"
                )
        return PassiveLog(header, tuple(trials), source=f"session {session_id}")


def _insert_trial(
    s: Session,
    session_id: str,
    trial: PassiveTrialRecord,
    issued_at: datetime | None,
    received_at: datetime | None,
) -> bool:
    """Insert the trial in the caller's transaction; False if its id was stored before (for this session)."""
    values = {
        "id": trial.id,
        "session_id": session_id,
        "phase": trial.phase,
        "block": trial.block,
        "trial": trial.trial,
        "left_cues": list(trial.left_cues),
        "right_cues": list(trial.right_cues),
        "correct_side": trial.correct_side,
        "response": trial.response,
        "rt_ms": trial.rt_ms,
        "deadline_ms": trial.deadline_ms,
        "timed_out": trial.timed_out,
        "feedback": trial.feedback,
        "interrupted": trial.interrupted,
        "created_at": utcnow(),
        "draw": trial.draw,
        "issued_at": issued_at,
        "received_at": received_at,
        "server_ms": trial.server_ms,
        "late": trial.late,
        "rt_flag": trial.rt_flag,
        "client_response": trial.client_response,
    }
    if not isinstance(session_id, str) or s.get(SessionRow, session_id) is None:
        raise UnknownSession(session_id)
    stmt = dialect_insert(s, PassiveTrialRow).values(**values).on_conflict_do_nothing(index_elements=["id"])
    # rowcount of an INSERT is kept only on request; 0 means the id was there
    if s.execute(stmt, execution_options={"preserve_rowcount": True}).rowcount == 1:
        return True
    owner = s.scalar(select(PassiveTrialRow.session_id).where(PassiveTrialRow.id == trial.id))
    if owner != session_id:
        raise ValueError(f"trial id {trial.id!r} is already stored for session {owner}")
    return False


def _trials(s: Session, session_id: str) -> list[PassiveTrialRecord]:
    stmt = (
        select(PassiveTrialRow)
        .where(PassiveTrialRow.session_id == session_id)
        .order_by(PassiveTrialRow.block, PassiveTrialRow.trial, PassiveTrialRow.created_at)
    )
    return [
        PassiveTrialRecord(
            id=r.id,
            phase=r.phase,
            block=r.block,
            trial=r.trial,
            left_cues=tuple(r.left_cues),
            right_cues=tuple(r.right_cues),
            correct_side=r.correct_side,
            response=r.response,
            rt_ms=r.rt_ms,
            deadline_ms=r.deadline_ms,
            timed_out=r.timed_out,
            feedback=r.feedback,
            interrupted=r.interrupted,
            draw=r.draw,
            server_ms=r.server_ms,
            late=r.late,
            rt_flag=r.rt_flag,
            client_response=r.client_response,
        )
        for r in s.scalars(stmt)
    ]
