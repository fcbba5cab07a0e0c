"""Schema migrations: Alembic, configured in code, its scripts shipped in `app/store/migrations`.

`upgrade(engine_or_url, revision="head")` and `downgrade(engine_or_url, revision)` run in one transaction
holding the write lock (SQLite: BEGIN IMMEDIATE; PostgreSQL: an advisory lock), so two processes opening a
fresh database at once migrate it once. A database at a revision this software does not know (written by a
newer version) raises `DatabaseVersionError` and is left as it is.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from alembic.util import CommandError
from sqlalchemy import Engine, text
from sqlalchemy.engine import URL

from app.store.engine import WRITE, make_engine

MIGRATIONS = Path(__file__).with_name("migrations")
_PG_LOCK_KEY = 0x7472_6561_7375_7265  # b"treasure": a constant no other user of the database takes


class DatabaseVersionError(ValueError):
    """The database's schema revision is unknown to this version of the software."""


def alembic_config() -> Config:
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("path_separator", "os")
    return cfg


def head_revision() -> str:
    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert head is not None
    return head


def current_revision(target: Engine | str | URL) -> str | None:
    engine, owned = _engine(target)
    try:
        with engine.connect() as conn:
            return MigrationContext.configure(conn).get_current_revision()
    finally:
        if owned:
            engine.dispose()


def upgrade(target: Engine | str | URL, revision: str = "head") -> None:
    _run(target, command.upgrade, revision)


def downgrade(target: Engine | str | URL, revision: str) -> None:
    _run(target, command.downgrade, revision)


def _engine(target: Engine | str | URL) -> tuple[Engine, bool]:
    return (target, False) if isinstance(target, Engine) else (make_engine(target), True)


def _run(target: Engine | str | URL, step: Callable[[Config, str], None], revision: str) -> None:
    engine, owned = _engine(target)
    try:
        with engine.execution_options(**WRITE).begin() as conn:
            if conn.dialect.name == "postgresql":
                conn.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": _PG_LOCK_KEY})
            cfg = alembic_config()
            cfg.attributes["connection"] = conn
            try:
                step(cfg, revision)
            except CommandError as exc:
                where = engine.url.render_as_string(hide_password=True)
                raise DatabaseVersionError(
                    f"{where}: cannot migrate to {revision!r}: {exc} "
                    "(was the database written by a newer version of treasurehunt?)"
                ) from None
    finally:
        if owned:
            engine.dispose()
