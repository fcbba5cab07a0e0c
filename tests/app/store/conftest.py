"""Fixtures for the store tests.

Every test that takes `db_url` (or `store`) runs on SQLite in its tmp_path and, when
TREASUREHUNT_TEST_POSTGRES_URL is set, on a PostgreSQL database created for that test and dropped after it.
With TREASUREHUNT_REQUIRE_POSTGRES=1 and no URL the PostgreSQL runs fail instead of skipping.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from app.store import Store
from sim.log import JsonlWriter, MemoryLog
from tests.app.store.helpers import fresh_postgres_database, postgres_admin_url, run_lab1


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request, tmp_path) -> Iterator[str]:
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'store.sqlite3'}"
        return
    yield from fresh_postgres_database(postgres_admin_url("the store tests"))


@pytest.fixture
def store(db_url) -> Iterator[Store]:
    with Store(db_url) as s:
        yield s


@pytest.fixture(scope="session")
def episode_rows() -> list[dict]:
    """The rows of one short real episode (lab-1, fog, seed 1, adaptive-switch, 300 steps)."""
    memory = MemoryLog()
    run_lab1(memory)
    return memory.rows


@pytest.fixture(scope="session")
def episode_file(tmp_path_factory, episode_rows) -> Path:
    """`episode_rows` as JsonlWriter writes them."""
    path = tmp_path_factory.mktemp("logs") / "lab1-fog-1.jsonl"
    with JsonlWriter(path) as writer:
        for row in episode_rows:
            writer.write(row)
    return path


@pytest.fixture(scope="session")
def two_episode_file(tmp_path_factory, episode_file) -> Path:
    """Two episodes back to back: `episode_file`'s, then a shorter one with seed 2."""
    path = tmp_path_factory.mktemp("logs") / "two-episodes.jsonl"
    with open(path, "w", encoding="utf-8") as f:
        f.write(episode_file.read_text(encoding="utf-8"))
        with JsonlWriter(f) as writer:
            run_lab1(writer, seed=2, max_steps=120)
    return path
