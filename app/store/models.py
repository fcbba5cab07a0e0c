"""The store's tables as SQLAlchemy 2 declarative models; the schema itself is made by the migrations.

| table | one row per | notes |
|---|---|---|
| studies | study | `protocol` is JSON text |
| participants | person enrolled in a study | `external_pid`: what a recruitment service passes; |
| | | `token_hash`: SHA-256 of their session token; `progress`: place in the protocol; |
| | | `excluded_*` / `deleted_*`: when, by whom and why the experimenter excluded them or |
| | | deleted their data (the row stays, emptied, as the record of a withdrawal) |
| | | `pilot`: the experimenter's preview; `recruitment`: the service's parameters |
| sessions | watch run, import, batch run or participant visit | `kind`: one of `SESSION_KINDS`; |
| | | `source`: `lab`, or `anonymous` for a /watch run started without the token |
| episodes | episode of a session | `index` orders them (0-based, unique per session) |
| step_rows | step row of an episode's log | `row` is the exact JSON Lines text |
| decisions | step row whose `outcome` is not None | derived from the step row |
| passive_trials | passive-task trial | `id` is the client's idempotency key; `issued_at`/`received_at`: |
| | | the server's clock; `draw`: the 128-bit key its stimuli came from |
| participant_events | device check, fullscreen change, attention answer, debrief note, re-entry, | |
| | second page | server-stamped |
| app_config | setting | e.g. the experimenter token's hash |

Datetimes are timezone-aware UTC in Python on every backend; JSON columns are TEXT holding compact JSON.
An episode's `seed` is any integer below 2^128 (a participant's hunt is drawn from 128 secret bits): NUMERIC
on PostgreSQL; on SQLite the column stays BIGINT and a seed beyond 64 bits is kept as the text `0x…`.
`app/store/migrations/versions/` must describe exactly these models (a test compares them).
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from decimal import Decimal
from typing import Any

from sqlalchemy import (
    BigInteger,
    Boolean,
    CheckConstraint,
    DateTime,
    Double,
    ForeignKey,
    ForeignKeyConstraint,
    Index,
    Integer,
    MetaData,
    Numeric,
    String,
    Text,
    UniqueConstraint,
    false,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column
from sqlalchemy.types import TypeDecorator

from sim import passive_log

SESSION_KINDS = ("watch", "import", "run", "participant")
# who made a session: the lab (the experimenter, the CLI, a study's participants), or anyone at /watch
# without the experimenter token; the sessions list shows the lab's unless asked (docs/app.md, Security)
SESSION_SOURCES = ("lab", "anonymous")
DECISION_KINDS = ("observe", "classify")
# participant_events.kind; `reentry`: an entry (consent agreed again) that found the person already enrolled;
# `page`: the study opened in a second tab or browser while another held it, and whether it took over
EVENT_KINDS = ("device", "fullscreen", "attention", "debrief", "reentry", "page")
SIDES = passive_log.SIDES
# fit_jobs: the analyses a job runs (`treasurehunt fit ANALYSIS`) and a job's states (app.store.fit_jobs)
FIT_ANALYSES = ("passive", "money", "lag", "fog", "robots")  # robots: `treasurehunt compare`, not a fit
FIT_JOB_STATES = ("queued", "running", "done", "failed", "cancelled", "interrupted")

# Named constraints, so that a later migration can drop or alter them on every backend.
NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_N_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    return datetime.now(UTC)


class UtcDateTime(TypeDecorator[datetime]):
    """An aware UTC datetime on every backend (SQLite keeps naive text; naive input is taken as UTC)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        value = value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)
        return value if dialect.name == "postgresql" else value.replace(tzinfo=None)

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class WideInt(TypeDecorator[int]):
    """A non-negative integer below 2^128 (a seed): NUMERIC(39, 0) on PostgreSQL; on SQLite, BIGINT, with a
    value beyond 64 bits stored as the text `0x…` (SQLite would turn its decimal text into a lossy REAL)."""

    impl = BigInteger
    cache_ok = True
    LIMIT = 2**128

    def load_dialect_impl(self, dialect: Dialect) -> Any:
        if dialect.name == "postgresql":
            return dialect.type_descriptor(Numeric(39, 0))
        return dialect.type_descriptor(BigInteger())

    def process_bind_param(self, value: int | None, dialect: Dialect) -> Any:
        if value is None:
            return None
        value = int(value)
        if not -(2**63) <= value < self.LIMIT:
            raise ValueError(f"seed {value} is outside -2^63 .. 2^128")
        if dialect.name == "postgresql":
            return Decimal(value)
        return value if value < 2**63 else hex(value)

    def process_result_value(self, value: Any, dialect: Dialect) -> int | None:
        if value is None:
            return None
        return int(value, 16) if isinstance(value, str) else int(value)


class JsonText(TypeDecorator[Any]):
    """A JSON value kept as compact TEXT (the same bytes on SQLite and PostgreSQL)."""

    impl = Text
    cache_ok = True

    def process_bind_param(self, value: Any, dialect: Dialect) -> str | None:
        return None if value is None else json.dumps(value, separators=(",", ":"), allow_nan=False)

    def process_result_value(self, value: str | None, dialect: Dialect) -> Any:
        return None if value is None else json.loads(value)


def _in(column: str, values: tuple[str, ...]) -> str:
    return f"{column} IN ({', '.join(repr(v) for v in values)})"


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class StudyRow(Base):
    __tablename__ = "studies"

    id: Mapped[str] = mapped_column(String, primary_key=True)
    name: Mapped[str] = mapped_column(Text)
    protocol: Mapped[Any] = mapped_column(JsonText, nullable=False)
    is_open: Mapped[bool] = mapped_column(Boolean)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow)


class ParticipantRow(Base):
    __tablename__ = "participants"
    __table_args__ = (Index("ix_participants_study_id_external_pid", "study_id", "external_pid"),)

    id: Mapped[str] = mapped_column(String, primary_key=True)
    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    external_pid: Mapped[str | None] = mapped_column(Text)
    group: Mapped[str | None] = mapped_column(String)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow)
    consented_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    token_hash: Mapped[str | None] = mapped_column(String(64), unique=True)  # SHA-256 of the session token
    progress: Mapped[Any] = mapped_column(JsonText, nullable=True)  # the study runner's place in the protocol
    finished_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    last_seen_at: Mapped[datetime | None] = mapped_column(UtcDateTime)  # the last stored change of progress
    excluded_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    excluded_by: Mapped[str | None] = mapped_column(Text)
    excluded_reason: Mapped[str | None] = mapped_column(Text)
    deleted_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    deleted_by: Mapped[str | None] = mapped_column(Text)
    deleted_reason: Mapped[str | None] = mapped_column(Text)
    pilot: Mapped[bool] = mapped_column(
        Boolean, default=False, server_default=false()
    )  # the experimenter's preview
    recruitment: Mapped[Any] = mapped_column(
        JsonText, nullable=True
    )  # e.g. Prolific's PROLIFIC_PID, STUDY_ID, SESSION_ID
    # the one page (a tab's load) that may run the study now: its random id, or None (app.study.runner, Pages)
    live_page: Mapped[str | None] = mapped_column(String(32))
    completion_code: Mapped[str | None] = mapped_column(String(80))  # their own, when the protocol asks


class ParticipantEventRow(Base):
    __tablename__ = "participant_events"
    __table_args__ = (
        CheckConstraint(_in("kind", EVENT_KINDS), name="kind"),
        Index("ix_participant_events_participant_id_created_at", "participant_id", "created_at"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    participant_id: Mapped[str] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(16))
    step: Mapped[int | None] = mapped_column(Integer)  # the protocol step it happened at
    data: Mapped[Any] = mapped_column(JsonText, nullable=False)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow)  # the server's clock


class SessionRow(Base):
    __tablename__ = "sessions"
    __table_args__ = (
        CheckConstraint(_in("kind", SESSION_KINDS), name="kind"),
        CheckConstraint(_in("source", SESSION_SOURCES), name="source"),
        # list_sessions: newest first, optionally of one kind or one study
        Index("ix_sessions_created_at", "created_at"),
        Index("ix_sessions_kind_created_at", "kind", "created_at"),
        Index("ix_sessions_study_id_created_at", "study_id", "created_at"),
        Index("ix_sessions_participant_id", "participant_id"),
    )

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    kind: Mapped[str] = mapped_column(String(16))
    source: Mapped[str] = mapped_column(String(16), default="lab", server_default="lab")
    label: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    meta: Mapped[Any] = mapped_column(JsonText, nullable=False)
    study_id: Mapped[str | None] = mapped_column(ForeignKey("studies.id"))
    participant_id: Mapped[str | None] = mapped_column(ForeignKey("participants.id"))


class EpisodeRow(Base):
    __tablename__ = "episodes"
    __table_args__ = (UniqueConstraint("session_id", "index"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    session_id: Mapped[str] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)
    scenario_id: Mapped[str] = mapped_column(String)
    condition: Mapped[str] = mapped_column(String)
    seed: Mapped[int] = mapped_column(WideInt)
    agent_name: Mapped[str] = mapped_column(String)
    header_row: Mapped[str] = mapped_column(Text)  # the header's exact text: its JSON and its bytes
    end_reason: Mapped[str | None] = mapped_column(String)
    end_row: Mapped[str | None] = mapped_column(Text)
    steps: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow)


class StepRow(Base):
    __tablename__ = "step_rows"

    episode_id: Mapped[int] = mapped_column(ForeignKey("episodes.id", ondelete="CASCADE"), primary_key=True)
    k: Mapped[int] = mapped_column(Integer, primary_key=True)
    t_s: Mapped[float] = mapped_column(Double)
    mode: Mapped[str | None] = mapped_column(String)
    J: Mapped[int] = mapped_column(Integer)
    B: Mapped[float] = mapped_column(Double)
    row: Mapped[str] = mapped_column(Text)


class DecisionRow(Base):
    __tablename__ = "decisions"
    __table_args__ = (
        ForeignKeyConstraint(
            ["episode_id", "k"], ["step_rows.episode_id", "step_rows.k"], ondelete="CASCADE"
        ),
        CheckConstraint(_in("kind", DECISION_KINDS), name="kind"),
    )

    episode_id: Mapped[int] = mapped_column(Integer, primary_key=True)
    k: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[str] = mapped_column(String(16))
    target: Mapped[str] = mapped_column(String)
    accepted: Mapped[bool] = mapped_column(Boolean)
    code: Mapped[str | None] = mapped_column(String)
    feature: Mapped[str | None] = mapped_column(String)
    value: Mapped[str | None] = mapped_column(String)
    label: Mapped[str | None] = mapped_column(String)
    correct: Mapped[bool | None] = mapped_column(Boolean)
    info_bits: Mapped[float] = mapped_column(Double)


class PassiveTrialRow(Base):
    __tablename__ = "passive_trials"
    __table_args__ = (
        CheckConstraint(_in("correct_side", SIDES), name="correct_side"),
        CheckConstraint(f"response IS NULL OR {_in('response', SIDES)}", name="response"),
        Index("ix_passive_trials_session_id_block_trial", "session_id", "block", "trial"),
    )

    id: Mapped[str] = mapped_column(String(128), primary_key=True)
    session_id: Mapped[str] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    phase: Mapped[str] = mapped_column(String)
    block: Mapped[int] = mapped_column(Integer)
    trial: Mapped[int] = mapped_column(Integer)
    left_cues: Mapped[Any] = mapped_column(JsonText, nullable=False)
    right_cues: Mapped[Any] = mapped_column(JsonText, nullable=False)
    correct_side: Mapped[str] = mapped_column(String(8))
    response: Mapped[str | None] = mapped_column(String(8))
    rt_ms: Mapped[float | None] = mapped_column(Double)
    deadline_ms: Mapped[float | None] = mapped_column(Double)
    timed_out: Mapped[bool] = mapped_column(Boolean)
    feedback: Mapped[bool] = mapped_column(Boolean)
    interrupted: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow)
    draw: Mapped[str | None] = mapped_column(String(32))
    issued_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    received_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    server_ms: Mapped[float | None] = mapped_column(Double)
    late: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    rt_flag: Mapped[str | None] = mapped_column(String(32))
    client_response: Mapped[str | None] = mapped_column(String(8))


class ConfigRow(Base):
    __tablename__ = "app_config"

    key: Mapped[str] = mapped_column(String, primary_key=True)
    value: Mapped[str] = mapped_column(Text)


class FitJobRow(Base):
    """A fit of a study's data run by the web app (`app.results.jobs`): what to fit, where it stands, what
    the fit wrote (each file's text, exactly as `treasurehunt fit` writes it)."""

    __tablename__ = "fit_jobs"
    __table_args__ = (
        CheckConstraint(_in("analysis", FIT_ANALYSES), name="analysis"),
        CheckConstraint(_in("state", FIT_JOB_STATES), name="state"),
        Index("ix_fit_jobs_study_id_created_at", "study_id", "created_at"),
    )

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    study_id: Mapped[str] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    analysis: Mapped[str] = mapped_column(String(16))
    participants: Mapped[Any] = mapped_column(JsonText, nullable=True)  # ids; null: every included one
    include_pilot: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    state: Mapped[str] = mapped_column(String(16))
    runner: Mapped[str | None] = mapped_column(String(64))  # the server process running it (worker id)
    attempts: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    progress: Mapped[Any] = mapped_column(JsonText, nullable=True)  # the fit's stages, as it reported them
    files: Mapped[Any] = mapped_column(JsonText, nullable=True)  # {file name: text} of a finished fit
    error: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
