"""The experiment data store: SQLite or PostgreSQL through SQLAlchemy 2, its schema migrated by Alembic.

`Store(database_url_for(data_dir, database_url))` opens (and migrates) the database; see `app.store.store`
for the API, `docs/store.md` for the schema, the batching of live logs and the export rules.
"""

from app.store.engine import database_url_for
from app.store.fit_jobs import FitJob, UnknownFitJob
from app.store.migrate import DatabaseVersionError
from app.store.records import (
    DuplicateImport,
    EpisodeSummary,
    NoPassiveLog,
    Participant,
    ParticipantEvent,
    PassiveTrialRecord,
    SessionDetail,
    SessionSummary,
    Study,
    UnknownParticipant,
    UnknownRecord,
    UnknownSession,
    UnknownStudy,
    normalise_pid,
)
from app.store.sink import EpisodeSink
from app.store.store import Store

__all__ = [
    "DatabaseVersionError",
    "DuplicateImport",
    "EpisodeSink",
    "EpisodeSummary",
    "FitJob",
    "NoPassiveLog",
    "Participant",
    "ParticipantEvent",
    "PassiveTrialRecord",
    "SessionDetail",
    "SessionSummary",
    "Store",
    "Study",
    "UnknownFitJob",
    "UnknownParticipant",
    "UnknownRecord",
    "UnknownSession",
    "UnknownStudy",
    "database_url_for",
    "normalise_pid",
]
