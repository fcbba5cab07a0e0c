"""Alembic's environment for the store's migrations.

`app.store.migrate` runs it on a connection it has already opened, inside that connection's transaction
(`config.attributes["connection"]`). From the `alembic` command line (`alembic -c app/store/alembic.ini ...`)
it opens its own engine on `sqlalchemy.url`, or on `TREASUREHUNT_DATABASE_URL` when that is empty.
"""

from __future__ import annotations

import os

from alembic import context
from sqlalchemy.engine import Connection

from app.store.engine import make_engine
from app.store.models import Base

config = context.config


def _run(connection: Connection) -> None:
    context.configure(
        connection=connection,
        target_metadata=Base.metadata,
        # SQLite alters a table by copying it: later migrations need batch mode there
        render_as_batch=connection.dialect.name == "sqlite",
    )
    with context.begin_transaction():
        context.run_migrations()


def _url() -> str:
    url = config.get_main_option("sqlalchemy.url") or os.environ.get("TREASUREHUNT_DATABASE_URL")
    if not url:
        raise RuntimeError("no database: set sqlalchemy.url or TREASUREHUNT_DATABASE_URL")
    return url


if context.is_offline_mode():
    context.configure(url=_url(), target_metadata=Base.metadata, literal_binds=True)
    with context.begin_transaction():
        context.run_migrations()
elif (given := config.attributes.get("connection")) is not None:
    _run(given)
else:
    engine = make_engine(_url())
    try:
        with engine.connect() as conn:
            _run(conn)
    finally:
        engine.dispose()
