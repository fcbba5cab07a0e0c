"""Helpers of the store tests (the fixtures are in conftest.py)."""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator

import pytest
from sqlalchemy import create_engine
from sqlalchemy.engine import make_url
from sqlalchemy.pool import NullPool

from sim.episode import Episode
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.registry import make_strategy

PG_ENV = "TREASUREHUNT_TEST_POSTGRES_URL"


class Tee:
    """Hands each row to several sinks."""

    def __init__(self, *sinks) -> None:
        self.sinks = sinks

    def write(self, row) -> None:
        for sink in self.sinks:
            sink.write(row)


def run_lab1(log, seed: int = 1, max_steps: int = 300) -> None:
    episode = Episode(load_scenario("lab-1"), "fog", seed)
    run_episode(episode, make_strategy("adaptive-switch"), log=log, max_steps=max_steps)


def postgres_admin_url(what: str) -> str:
    """The PostgreSQL URL the tests may create databases with; skips (or, when TREASUREHUNT_REQUIRE_POSTGRES
    is 1, fails) without one."""
    url = os.environ.get(PG_ENV)
    if not url:
        if os.environ.get("TREASUREHUNT_REQUIRE_POSTGRES") == "1":
            pytest.fail(f"TREASUREHUNT_REQUIRE_POSTGRES=1 but {PG_ENV} is not set")
        pytest.skip(f"set {PG_ENV} to run {what} on PostgreSQL too")
    return url


def fresh_postgres_database(admin_url: str) -> Iterator[str]:
    url = make_url(admin_url)
    name = f"th_store_test_{secrets.token_hex(6)}"
    admin = create_engine(url, isolation_level="AUTOCOMMIT", poolclass=NullPool)
    try:
        with admin.connect() as conn:
            conn.exec_driver_sql(f'CREATE DATABASE "{name}"')
        yield url.set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as conn:
            conn.exec_driver_sql(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.dispose()


def count_rows(url: str, table: str, where: str = "") -> int:
    """Rows of `table` as a second, independent connection sees them."""
    engine = create_engine(url, poolclass=NullPool)
    try:
        with engine.connect() as conn:
            return conn.exec_driver_sql(f"SELECT count(*) FROM {table} {where}").scalar_one()
    finally:
        engine.dispose()
