"""The exports' tests take the store tests' fixtures: `db_url` and `store` (SQLite, and PostgreSQL when
TREASUREHUNT_TEST_POSTGRES_URL is set), and the real episode logs."""

from tests.app.store.conftest import (  # noqa: F401 - fixtures
    db_url,
    episode_file,
    episode_rows,
    store,
    two_episode_file,
)
