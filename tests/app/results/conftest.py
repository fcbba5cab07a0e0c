"""The results tests take the store tests' fixtures (`db_url`, `store`: SQLite, and PostgreSQL when
TREASUREHUNT_TEST_POSTGRES_URL is set) and build a small study of their own (`tests.app.results.helpers`)."""

from tests.app.store.conftest import db_url, store  # noqa: F401 - fixtures
