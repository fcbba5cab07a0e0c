"""Fixtures of the web-app tests: an app on a temporary SQLite store, in a TestClient or on a real port."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from app.web.factory import create_app
from app.web.settings import Settings
from testkit.server import LiveServer
from tests.app.store.helpers import fresh_postgres_database, postgres_admin_url

ADMIN_TOKEN = "test-experimenter-token-0123456789"


@pytest.fixture
def settings(tmp_path) -> Settings:
    return Settings(data_dir=tmp_path / "data", admin_token=ADMIN_TOKEN, max_runs=3)


@pytest.fixture
def client(settings):
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture(params=["sqlite", "postgresql"])
def any_db_client(request, settings):
    """The app on SQLite, and on a fresh PostgreSQL database when TREASUREHUNT_TEST_POSTGRES_URL is set."""
    if request.param == "sqlite":
        with TestClient(create_app(settings)) as c:
            yield c
        return
    for url in fresh_postgres_database(postgres_admin_url("the web app")):
        with TestClient(create_app(settings.model_copy(update={"database_url": url}))) as c:
            yield c


@pytest.fixture
def admin_token() -> str:
    return ADMIN_TOKEN


@pytest.fixture
def admin_headers() -> dict[str, str]:
    return {"Authorization": f"Bearer {ADMIN_TOKEN}"}


@pytest.fixture
def live_server(settings):
    """The app on a real port; participants' hunts in worker processes (the default: one per core)."""
    server = LiveServer(settings).start()
    yield server
    server.stop()


@pytest.fixture
def local_server(settings):
    """The app on a real port with the hunts in its own process (`hunt_workers=0`), for tests that read a
    hunt's truth to steer it (`server.app.state.hunts.local_hub.hunt(participant_id)`)."""
    server = LiveServer(settings.model_copy(update={"hunt_workers": 0})).start()
    yield server
    server.stop()
