"""Where the store lives (`database_url_for`) and how its engine connects (`make_engine`).

`database_url_for(data_dir, database_url)`: an explicit URL wins, then the environment's
`TREASUREHUNT_DATABASE_URL`, else SQLite at `<data dir>/treasurehunt.sqlite3` (data dir default
`./treasurehunt-data`, created when missing).

SQLite connections run in WAL mode (readers never wait for the writer), with foreign keys on and a busy
timeout; SQLAlchemy, not the sqlite3 module, emits BEGIN, and a write transaction (`engine.execution_options
(**WRITE)`) takes the write lock up front with BEGIN IMMEDIATE, so two writers wait for each other instead
of failing on a read-to-write upgrade. Connections may be used from any thread (one per operation).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import URL, Connection, make_url
from sqlalchemy.pool import StaticPool

DEFAULT_DATA_DIR = Path("treasurehunt-data")
SQLITE_FILE = "treasurehunt.sqlite3"
ENV_URL = "TREASUREHUNT_DATABASE_URL"
WRITE = {"treasurehunt_write": True}  # execution option: this connection will write
BUSY_TIMEOUT_MS = 30_000


def database_url_for(data_dir: Path | str | None = None, database_url: str | None = None) -> str:
    if database_url:
        return database_url
    if env := os.environ.get(ENV_URL):
        return env
    directory = Path(DEFAULT_DATA_DIR if data_dir is None else data_dir)
    directory.mkdir(parents=True, exist_ok=True)
    return URL.create("sqlite", database=str(directory.resolve() / SQLITE_FILE)).render_as_string()


def is_memory_sqlite(url: URL) -> bool:
    return url.get_backend_name() == "sqlite" and (
        url.database in (None, "", ":memory:") or url.query.get("mode") == "memory"
    )


def make_engine(url: str | URL) -> Engine:
    u = make_url(url)
    if u.get_backend_name() != "sqlite":
        return create_engine(u, pool_pre_ping=True)
    kwargs: dict[str, Any] = {"connect_args": {"check_same_thread": False}}
    if is_memory_sqlite(u):
        kwargs["poolclass"] = StaticPool  # one connection, or every thread would get its own empty database
    engine = create_engine(u, **kwargs)
    event.listen(engine, "connect", _sqlite_connect)
    event.listen(engine, "begin", _sqlite_begin)
    return engine


def _sqlite_connect(dbapi_connection: Any, _record: Any) -> None:
    dbapi_connection.isolation_level = None  # the driver emits no BEGIN of its own: _sqlite_begin does
    cursor = dbapi_connection.cursor()
    try:
        cursor.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
        cursor.execute("PRAGMA foreign_keys = ON")
        cursor.execute("PRAGMA journal_mode = WAL")
    finally:
        cursor.close()


def _sqlite_begin(conn: Connection) -> None:
    write = conn.get_execution_options().get("treasurehunt_write", False)
    conn.exec_driver_sql("BEGIN IMMEDIATE" if write else "BEGIN")
