"""The command tests take the store tests' fixtures (`db_url`: SQLite, and PostgreSQL when
TREASUREHUNT_TEST_POSTGRES_URL is set)."""

from tests.app.store.conftest import db_url  # noqa: F401 - fixture
