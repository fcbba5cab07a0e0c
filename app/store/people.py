"""The store's studies, their participants and what the participants did besides the tasks (events):
enrolment, progress, exclusion, withdrawal (their data deleted, the record of it kept)."""

from __future__ import annotations

import secrets
from collections.abc import Collection, Mapping
from datetime import datetime
from typing import Any

from sqlalchemy import delete, or_, select, update
from sqlalchemy.orm import Session

from app.store.base import StoreBase, json_value
from app.store.models import EVENT_KINDS, ParticipantEventRow, ParticipantRow, SessionRow, StudyRow, utcnow
from app.store.records import (
    Participant,
    ParticipantEvent,
    Study,
    UnknownParticipant,
    UnknownStudy,
    normalise_pid,
)


class StudiesAndParticipants(StoreBase):
    def create_study(
        self, name: str, protocol: Any = None, *, is_open: bool = True, study_id: str | None = None
    ) -> str:
        """A new study's id (`study_id`, or 16 hex digits); `protocol` is any JSON value."""
        study_id = study_id or secrets.token_hex(8)
        with self._tx(write=True) as s:
            if s.get(StudyRow, study_id) is not None:
                raise ValueError(f"study {study_id!r} exists")
            s.add(
                StudyRow(
                    id=study_id,
                    name=name,
                    protocol=json_value(protocol if protocol is not None else {}, "protocol"),
                    is_open=bool(is_open),
                )
            )
        return study_id

    def list_studies(self) -> list[Study]:
        """Newest first."""
        with self._tx() as s:
            stmt = select(StudyRow).order_by(StudyRow.created_at.desc(), StudyRow.id)
            return [Study(r.id, r.name, r.protocol, r.is_open, r.created_at) for r in s.scalars(stmt)]

    def create_participant(
        self,
        study_id: str,
        *,
        external_pid: str | None = None,
        group: str | None = None,
        consented_at: datetime | None = None,
        participant_id: str | None = None,
        pilot: bool = False,
        recruitment: Mapping[str, str] | None = None,
    ) -> str:
        """A new participant's id (`participant_id`, or 32 hex digits) in the study; `pilot` marks the
        experimenter's preview, `recruitment` keeps the recruitment service's parameters; both are kept as
        they came (the experimenter's list and a redirect's `{pid}` show them so), and `participant_by_pid`
        compares them normalised."""
        recruitment = None if recruitment is None else json_value(dict(recruitment), "recruitment")
        participant_id = participant_id or secrets.token_hex(16)
        with self._tx(write=True) as s:
            if s.get(StudyRow, study_id) is None:
                raise UnknownStudy(study_id)
            if s.get(ParticipantRow, participant_id) is not None:
                raise ValueError(f"participant {participant_id!r} exists")
            s.add(
                ParticipantRow(
                    id=participant_id,
                    study_id=study_id,
                    external_pid=external_pid,
                    group=group,
                    consented_at=consented_at,
                    pilot=bool(pilot),
                    recruitment=recruitment,
                )
            )
        return participant_id

    def list_participants(self, study_id: str) -> list[Participant]:
        """The study's participants in the order they enrolled."""
        with self._tx() as s:
            if s.get(StudyRow, study_id) is None:
                raise UnknownStudy(study_id)
            stmt = (
                select(ParticipantRow)
                .where(ParticipantRow.study_id == study_id)
                .order_by(ParticipantRow.created_at, ParticipantRow.id)
            )
            return [_participant(r) for r in s.scalars(stmt)]

    def get_study(self, study_id: str) -> Study:
        with self._tx() as s:
            r = s.get(StudyRow, study_id)
            if r is None:
                raise UnknownStudy(study_id)
            return Study(r.id, r.name, r.protocol, r.is_open, r.created_at)

    def set_study_open(self, study_id: str, is_open: bool) -> None:
        with self._tx(write=True) as s:
            r = s.get(StudyRow, study_id)
            if r is None:
                raise UnknownStudy(study_id)
            r.is_open = bool(is_open)

    def get_participant(self, participant_id: str) -> Participant:
        with self._tx() as s:
            r = s.get(ParticipantRow, participant_id)
            if r is None:
                raise UnknownParticipant(participant_id)
            return _participant(r)

    def participant_by_token_hash(self, token_hash: str) -> Participant | None:
        """The participant whose session token hashes to `token_hash`, or None."""
        with self._tx() as s:
            r = s.scalar(select(ParticipantRow).where(ParticipantRow.token_hash == token_hash))
            return None if r is None else _participant(r)

    def update_participant(
        self,
        participant_id: str,
        *,
        progress: Any = None,
        token_hash: str | None = None,
        finished: bool = False,
    ) -> None:
        """Set the participant's progress (a JSON value) and/or token hash; `finished` stamps finished_at
        (once). Arguments left at None are not changed. A new progress stamps `last_seen_at`."""
        progress = None if progress is None else json_value(progress, "progress")
        with self._tx(write=True) as s:
            set_participant(s, participant_id, progress=progress, token_hash=token_hash, finished=finished)

    def participant_by_pid(self, study_id: str, external_pid: str | None) -> Participant | None:
        """The study's first participant (deleted ones aside) who entered with this recruitment id, the
        two compared normalised (`normalise_pid`: " P-1" finds "p-1", and records stored before ids were
        compared so are found too); None for an id that normalises to nothing."""
        wanted = normalise_pid(external_pid)
        if wanted is None:
            return None
        with self._tx() as s:
            # in Python, not SQL: NFKC and case-folding are Unicode's, which no backend's lower() matches
            stmt = (
                select(ParticipantRow.id, ParticipantRow.external_pid)
                .where(
                    ParticipantRow.study_id == study_id,
                    ParticipantRow.external_pid.is_not(None),
                    ParticipantRow.deleted_at.is_(None),
                )
                .order_by(ParticipantRow.created_at, ParticipantRow.id)
            )
            for participant_id, pid in s.execute(stmt):
                if normalise_pid(pid) == wanted:
                    return _participant(s.get_one(ParticipantRow, participant_id))
            return None

    def set_live_page(
        self, participant_id: str, page: str | None, *, if_live: Collection[str | None]
    ) -> bool:
        """Make `page` the participant's live page if the live one is among `if_live` (None: no page holds
        it), in one conditional UPDATE: of two pages claiming at once, one wins. True if it was set."""
        held = [p for p in if_live if p is not None]
        condition = ParticipantRow.live_page.in_(held)
        if None in if_live:
            condition = or_(condition, ParticipantRow.live_page.is_(None))
        with self._tx(write=True) as s:
            stmt = update(ParticipantRow).where(ParticipantRow.id == participant_id, condition)
            return s.execute(stmt.values(live_page=page)).rowcount == 1

    def set_completion_code(self, participant_id: str, code: str) -> str:
        """Give the participant `code` as their completion code unless they have one: the one they hold."""
        with self._tx(write=True) as s:
            r = s.get(ParticipantRow, participant_id)
            if r is None:
                raise UnknownParticipant(participant_id)
            if r.completion_code is None:
                r.completion_code = code
            return r.completion_code

    def exclude_participant(self, participant_id: str, *, by: str, reason: str) -> Participant:
        """Mark the participant excluded from analysis (now, by whom, why); their data stay. Excluding
        again keeps the first record."""
        by, reason = _who_why(by, reason)
        with self._tx(write=True) as s:
            r = s.get(ParticipantRow, participant_id)
            if r is None:
                raise UnknownParticipant(participant_id)
            if r.excluded_at is None:
                r.excluded_at, r.excluded_by, r.excluded_reason = utcnow(), by, reason
            return _participant(r)

    def delete_participant_data(self, participant_id: str, *, by: str, reason: str) -> Participant:
        """A withdrawal: delete the participant's sessions with everything in them (episodes, steps,
        decisions, passive trials), the observer runs that replayed them, their events (device checks,
        attention answers, debrief notes), and their recruitment id and parameters, group,
        token and progress. The row stays as the record: when, by whom, why (and when they consented)."""
        by, reason = _who_why(by, reason)
        with self._tx(write=True) as s:
            r = s.get(ParticipantRow, participant_id)
            if r is None:
                raise UnknownParticipant(participant_id)
            if r.deleted_at is not None:
                return _participant(r)
            sessions = list(
                s.scalars(select(SessionRow.id).where(SessionRow.participant_id == participant_id))
            )
            replays = [
                row.id
                for row in s.scalars(select(SessionRow).where(SessionRow.kind == "watch"))
                if isinstance(row.meta, dict) and row.meta.get("replay_of") in sessions
            ]
            # episodes, steps, decisions and passive trials go by the foreign keys' ON DELETE CASCADE
            if sessions or replays:
                s.execute(delete(SessionRow).where(SessionRow.id.in_(sessions + replays)))
            # their device checks, attention answers and debrief notes too, and the recruitment service's ids
            s.execute(delete(ParticipantEventRow).where(ParticipantEventRow.participant_id == participant_id))
            r.external_pid = r.group = r.token_hash = r.progress = r.recruitment = None
            r.last_seen_at = r.live_page = None
            r.deleted_at, r.deleted_by, r.deleted_reason = utcnow(), by, reason
            return _participant(r)

    def add_participant_event(
        self, participant_id: str, kind: str, data: Mapping[str, Any], *, step: int | None = None
    ) -> ParticipantEvent:
        """Store one event of the participant (`EVENT_KINDS`), stamped now by the server's clock."""
        if kind not in EVENT_KINDS:
            raise ValueError(f"event kind must be one of {EVENT_KINDS}, got {kind!r}")
        data = json_value(dict(data), "event data")
        with self._tx(write=True) as s:
            if s.get(ParticipantRow, participant_id) is None:
                raise UnknownParticipant(participant_id)
            row = ParticipantEventRow(participant_id=participant_id, kind=kind, step=step, data=data)
            s.add(row)
            s.flush()
            return _event(row)

    def participant_events(
        self, *, participant_id: str | None = None, study_id: str | None = None, kind: str | None = None
    ) -> list[ParticipantEvent]:
        """Events of one participant or of every participant of a study, oldest first."""
        with self._tx() as s:
            stmt = select(ParticipantEventRow)
            if participant_id is not None:
                stmt = stmt.where(ParticipantEventRow.participant_id == participant_id)
            if study_id is not None:
                stmt = stmt.join(ParticipantRow).where(ParticipantRow.study_id == study_id)
            if kind is not None:
                stmt = stmt.where(ParticipantEventRow.kind == kind)
            stmt = stmt.order_by(ParticipantEventRow.created_at, ParticipantEventRow.id)
            return [_event(r) for r in s.scalars(stmt)]


def set_participant(
    s: Session, participant_id: str, *, progress: Any, token_hash: str | None = None, finished: bool = False
) -> None:
    """`update_participant`'s writes, in the caller's transaction (`progress`: checked JSON or None)."""
    r = s.get(ParticipantRow, participant_id)
    if r is None:
        raise UnknownParticipant(participant_id)
    if progress is not None:
        r.progress = progress
        r.last_seen_at = utcnow()
    if token_hash is not None:
        r.token_hash = token_hash
    if finished and r.finished_at is None:
        r.finished_at = utcnow()


def _participant(r: ParticipantRow) -> Participant:
    return Participant(
        r.id,
        r.study_id,
        r.external_pid,
        r.group,
        r.created_at,
        r.consented_at,
        r.progress,
        r.finished_at,
        last_seen_at=r.last_seen_at,
        excluded_at=r.excluded_at,
        excluded_by=r.excluded_by,
        excluded_reason=r.excluded_reason,
        deleted_at=r.deleted_at,
        deleted_by=r.deleted_by,
        deleted_reason=r.deleted_reason,
        pilot=bool(r.pilot),
        recruitment=r.recruitment,
        live_page=r.live_page,
        completion_code=r.completion_code,
    )


def _who_why(by: str, reason: str) -> tuple[str, str]:
    # the experimenter token is shared: the request names the person acting
    for name, value in (("by", by), ("reason", reason)):
        if not isinstance(value, str) or not value.strip() or len(value) > 500:
            raise ValueError(
                f"{name} must be a non-empty string of at most 500 characters, got {value!r:.40}"
            )
    return by.strip(), reason.strip()


def _event(r: ParticipantEventRow) -> ParticipantEvent:
    return ParticipantEvent(r.id, r.participant_id, r.kind, r.step, r.data, r.created_at)
