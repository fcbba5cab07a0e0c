"""An open hunt page recovers by itself when a killed server is back: a real `kill -9` of
`treasurehunt serve`, the same Chromium page (no reload) offering the interrupted hunt again, and the hunt
starting again. Before, the page showed "Time is up / Saving…" for ever (POST /active/start was a 500)."""

from __future__ import annotations

import time

from app.store import Store, database_url_for
from testkit.served import Served
from testkit.study_flow import participant_client, walk_to_active
from tests.e2e.constants import ADMIN_TOKEN


def _episodes(served: Served, pid: str) -> list:
    with Store(database_url_for(served.data_dir)) as store:
        [p] = [p for p in store.list_participants("demo") if p.external_pid == pid]
        return list(store.session_detail(p.progress["session_id"]).episodes)


def _until(what, timeout_s: float = 120):
    deadline = time.monotonic() + timeout_s
    while not (value := what()):
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.2)
    return value


def test_an_open_hunt_page_recovers_by_itself_after_a_kill_9(browser, tmp_path, shots):
    served = Served(tmp_path / "data", ADMIN_TOKEN).start()
    context = None
    try:
        with participant_client(served.url) as client:
            walk_to_active(client, pid="E2E-crash")
            cookies = [
                {"name": k, "value": v, "url": served.url, "httpOnly": True, "sameSite": "Strict"}
                for k, v in client.cookies.items()
            ]
        context = browser.new_context(viewport={"width": 1200, "height": 800})
        context.add_cookies(cookies)
        page = context.new_page()
        page.goto(served.url + "/study/demo")
        page.click("#start-hunt", timeout=60_000)
        page.wait_for_selector(
            "#view-hint", state="hidden", timeout=120_000
        )  # the view is on: the clock runs
        page.evaluate("window.sameDocument = true")  # gone if the page is reloaded
        _until(lambda: [e for e in _episodes(served, "E2E-crash") if e.steps > 0])  # steps committed
        served.kill()
        page.wait_for_function(
            "document.getElementById('hud-message').textContent.includes('Connection lost')", timeout=30_000
        )
        served.start()
        page.wait_for_selector("#start-hunt", timeout=120_000)  # the interrupted hunt is offered again
        assert page.evaluate("window.sameDocument === true")  # by the page itself, no reload
        assert "Time is up" not in page.inner_text("#screen")
        page.screenshot(path=str(shots / "study-after-crash.png"))
        [cut] = _episodes(served, "E2E-crash")
        assert (cut.index, cut.end_reason) == (0, "crashed") and cut.steps > 0
        page.click("#start-hunt")
        page.wait_for_selector("#view-hint", state="hidden", timeout=120_000)  # the hunt runs again
        page.keyboard.down("ArrowUp")
        again = _until(lambda: [e for e in _episodes(served, "E2E-crash") if e.index == 1 and e.steps > 0])
        page.keyboard.up("ArrowUp")
        assert again[0].end_reason is None  # running
    finally:
        if context is not None:
            context.close()
        served.stop()
