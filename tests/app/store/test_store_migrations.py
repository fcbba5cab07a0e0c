"""The schema migrations: up from nothing, down to nothing, the models' schema, on both backends."""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import create_engine, inspect, text
from sqlalchemy.pool import NullPool

from app.store import DatabaseVersionError, Store, database_url_for, migrate
from app.store.engine import make_engine
from app.store.models import Base

TABLES = {
    "studies",
    "participants",
    "sessions",
    "episodes",
    "step_rows",
    "decisions",
    "passive_trials",
    "participant_events",
    "app_config",
    "fit_jobs",
}


def tables(url: str) -> set[str]:
    engine = create_engine(url, poolclass=NullPool)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_upgrade_to_head_creates_every_table_and_downgrade_to_base_drops_them(db_url):
    assert tables(db_url) == set()
    migrate.upgrade(db_url, "head")
    assert tables(db_url) == TABLES | {"alembic_version"}
    assert migrate.current_revision(db_url) == migrate.head_revision()
    migrate.downgrade(db_url, "base")
    assert tables(db_url) - {"alembic_version"} == set()
    assert migrate.current_revision(db_url) is None


def test_the_migrated_schema_is_the_models_schema(db_url):
    migrate.upgrade(db_url)
    engine = make_engine(db_url)
    try:
        with engine.connect() as conn:
            context = MigrationContext.configure(conn, opts={"compare_type": True})
            assert compare_metadata(context, Base.metadata) == []
    finally:
        engine.dispose()


def test_opening_a_store_migrates_and_reopening_keeps_the_data(db_url):
    with Store(db_url) as store:
        session_id = store.create_session("run", "kept")
    assert migrate.current_revision(db_url) == migrate.head_revision()
    with Store(db_url) as store:
        assert [s.id for s in store.list_sessions()] == [session_id]


def test_a_database_from_a_newer_version_is_refused_and_left_alone(db_url):
    migrate.upgrade(db_url)
    engine = create_engine(db_url, poolclass=NullPool)
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = 'f00d'"))
    engine.dispose()
    with pytest.raises(DatabaseVersionError, match="f00d"):
        Store(db_url)
    assert migrate.current_revision(db_url) == "f00d"


def test_sqlite_connections_use_wal_foreign_keys_and_a_busy_timeout(tmp_path):
    engine = make_engine(database_url_for(tmp_path))
    try:
        with engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
            assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() > 0
    finally:
        engine.dispose()


def test_database_url_for_prefers_the_explicit_url_then_the_environment_then_the_data_dir(
    tmp_path, monkeypatch
):
    monkeypatch.delenv("TREASUREHUNT_DATABASE_URL", raising=False)
    assert database_url_for(tmp_path / "d", "sqlite:///x.db") == "sqlite:///x.db"
    url = database_url_for(tmp_path / "new" / "dir")
    assert (tmp_path / "new" / "dir").is_dir()
    assert url == f"sqlite:///{tmp_path / 'new' / 'dir' / 'treasurehunt.sqlite3'}"
    monkeypatch.setenv("TREASUREHUNT_DATABASE_URL", "postgresql+psycopg://u@h/db")
    assert database_url_for(tmp_path / "d") == "postgresql+psycopg://u@h/db"
    assert database_url_for(None, "sqlite:///y.db") == "sqlite:///y.db"
    monkeypatch.delenv("TREASUREHUNT_DATABASE_URL")
    monkeypatch.chdir(tmp_path)
    assert database_url_for() == f"sqlite:///{tmp_path / 'treasurehunt-data' / 'treasurehunt.sqlite3'}"
    assert (tmp_path / "treasurehunt-data").is_dir()
