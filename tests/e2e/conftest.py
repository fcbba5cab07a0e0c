"""Browser tests: Playwright driving Debian's Chromium (never Playwright's own browser download).

Without /usr/bin/chromium these tests are skipped, unless TREASUREHUNT_REQUIRE_BROWSER=1 (as in CI),
when they fail. Screenshots go to TREASUREHUNT_SCREENSHOT_DIR when it is set (docs/ takes them from
there), else to the test's temporary directory.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from app.web.settings import Settings
from testkit.chromium import CHROMIUM, CHROMIUM_ARGS
from testkit.server import LiveServer
from tests.e2e.constants import ADMIN_TOKEN


@pytest.fixture(scope="session")
def browser():
    if not CHROMIUM.exists():
        if os.environ.get("TREASUREHUNT_REQUIRE_BROWSER") == "1":
            pytest.fail(
                "TREASUREHUNT_REQUIRE_BROWSER=1 but /usr/bin/chromium is missing (apt-get install chromium)"
            )
        pytest.skip("no /usr/bin/chromium (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def app_server(tmp_path):
    server = LiveServer(Settings(data_dir=tmp_path / "data", admin_token=ADMIN_TOKEN)).start()
    yield server
    server.stop()


@pytest.fixture
def local_app_server(tmp_path):
    """The app with the hunts in its own process (`hunt_workers=0`): tests that steer by a hunt's truth."""
    settings = Settings(data_dir=tmp_path / "data", admin_token=ADMIN_TOKEN, hunt_workers=0)
    server = LiveServer(settings).start()
    yield server
    server.stop()


@pytest.fixture
def shots(tmp_path) -> Path:
    out = Path(os.environ.get("TREASUREHUNT_SCREENSHOT_DIR") or tmp_path / "shots")
    out.mkdir(parents=True, exist_ok=True)
    return out
