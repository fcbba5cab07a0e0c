"""What every part of `Store` (app.store.store) stands on: the engine, one transaction per call, the
session row by id, and the helpers that check JSON and spell an upsert.

`StoreBase.__init__` opens (and migrates) the database; `_tx()` is a read transaction on a connection of
its own, `_tx(write=True)` a write transaction (SQLite: BEGIN IMMEDIATE); an in-memory SQLite database,
having one connection, takes them one at a time. The parts of the store's API (`app.store.passive`,
`app.store.people`) subclass it, and `Store` joins them.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext
from typing import Any, Self

from sqlalchemy import Insert
from sqlalchemy import exc as sa_exc
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from app.store import migrate
from app.store.engine import WRITE, is_memory_sqlite, make_engine
from app.store.models import SessionRow
from app.store.records import UnknownSession
from app.store.sink import Flusher


def json_value(value: Any, what: str) -> Any:
    """`value` as JSON would give it back; a value JSON cannot hold is a ValueError naming `what`."""
    try:
        return json.loads(json.dumps(value, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be JSON: {exc}") from None


def dialect_insert(s: Session, model: type) -> Insert:
    """An INSERT of `model` in the session's dialect (ON CONFLICT is spelled the same on both backends,
    but each dialect has its own insert())."""
    name = s.get_bind().dialect.name
    if name == "postgresql":
        return postgresql.insert(model)
    if name == "sqlite":
        return sqlite.insert(model)
    raise ValueError(f"the store runs on SQLite and PostgreSQL, not {name}")


class StoreBase:
    def __init__(self, url: str, *, flush_after_s: float = 1.0) -> None:
        self._flusher = Flusher(flush_after_s)  # started by the first sink
        try:
            u = make_url(url)
        except sa_exc.ArgumentError:
            raise ValueError(
                f"not a database URL: {url!r}; expected sqlite:///PATH or postgresql+psycopg://USER@HOST/DB"
            ) from None
        self.url = u.render_as_string(hide_password=True)
        if u.get_backend_name() not in ("sqlite", "postgresql"):
            raise ValueError(
                f"database URL {self.url}: the store runs on SQLite and PostgreSQL, not "
                f"{u.get_backend_name()!r}; expected sqlite:///PATH or postgresql+psycopg://USER@HOST/DB"
            )
        try:
            self._engine = make_engine(u)
        except (sa_exc.NoSuchModuleError, sa_exc.ArgumentError) as exc:
            raise ValueError(
                f"database URL {self.url}: {exc}; expected sqlite:///PATH or "
                "postgresql+psycopg://USER@HOST/DB"
            ) from None
        # an in-memory SQLite database is one shared connection: one transaction at a time
        self._serial = threading.RLock() if is_memory_sqlite(u) else None
        self._reader = sessionmaker(self._engine, expire_on_commit=False)
        self._writer = sessionmaker(self._engine.execution_options(**WRITE), expire_on_commit=False)
        self._closed = False
        try:
            migrate.upgrade(self._engine)
        except sa_exc.OperationalError as exc:
            self._engine.dispose()
            first = str(exc.orig if exc.orig is not None else exc).strip().splitlines()[0]
            raise ValueError(f"cannot open the database at {self.url}: {first}") from None
        except BaseException:
            self._engine.dispose()
            raise

    # -- lifetime ----------------------------------------------------------------------------------------

    def close(self) -> None:
        """Commit every open sink's pending rows, stop the flusher, close the connections."""
        if self._closed:
            return
        try:
            for sink in self._flusher.open_sinks():
                sink.close()
        finally:
            self._flusher.stop()
            self._closed = True
            self._engine.dispose()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def _tx(self, write: bool = False) -> Iterator[Session]:
        if self._closed:
            raise RuntimeError("the store is closed")
        lock = self._serial if self._serial is not None else nullcontext()
        maker = self._writer if write else self._reader
        with lock, maker.begin() as session:
            yield session

    def _write_tx(self) -> AbstractContextManager[Session]:
        return self._tx(write=True)

    def _session_row(self, s: Session, session_id: str) -> SessionRow:
        row = s.get(SessionRow, session_id) if isinstance(session_id, str) else None
        if row is None:
            raise UnknownSession(session_id)
        return row
