"""A participant's hunt worker dies mid-hunt (a real SIGKILL of the worker process): the open page says the
hunt was interrupted, then offers it again (the demo's on_interrupt: repeat) with the reason, and the
repeated hunt runs on a worker started in its place; the cut episode ends `stopped` after its committed
steps."""

from __future__ import annotations

import os
import signal
import time

from testkit.study_flow import participant_client, walk_to_active


def _until(what, timeout_s: float = 120):
    deadline = time.monotonic() + timeout_s
    while not (value := what()):
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)
    return value


def test_the_page_says_the_hunt_was_interrupted_and_offers_it_again(browser, app_server, shots):
    store, hunts = app_server.app.state.store, app_server.app.state.hunts
    with participant_client(app_server.url) as client:
        walk_to_active(client, pid="E2E-worker")
        cookies = [
            {"name": k, "value": v, "url": app_server.url, "httpOnly": True, "sameSite": "Strict"}
            for k, v in client.cookies.items()
        ]
    [participant] = store.list_participants("demo")
    session = participant.progress["session_id"]

    def episodes() -> dict:
        return store.episode_end_reasons(session)

    context = browser.new_context(viewport={"width": 800, "height": 600})  # a small laptop
    try:
        context.add_cookies(cookies)
        page = context.new_page()
        page.goto(app_server.url + "/study/demo")
        page.click("#start-hunt", timeout=60_000)
        page.wait_for_selector("#view-hint", state="hidden", timeout=120_000)  # the view is on
        page.evaluate("window.sameDocument = true")
        _until(lambda: (logs := store.episode_logs(session)) and len(logs[0].steps) > 10)  # committed
        _, pid = hunts.worker_of(participant.id)
        os.kill(pid, signal.SIGKILL)
        page.wait_for_function(
            "document.body.innerText.includes('The hunt was interrupted')", timeout=30_000, polling=50
        )
        page.screenshot(path=str(shots / "study-worker-died.png"))
        page.wait_for_selector("#start-hunt", timeout=60_000)  # offered again, by the page itself
        assert page.evaluate("window.sameDocument === true")
        page.screenshot(path=str(shots / "study-after-worker-died.png"))
        assert episodes() == {0: "stopped"}
        page.click("#start-hunt")
        page.wait_for_selector("#view-hint", state="hidden", timeout=120_000)  # the hunt runs again
        assert hunts.worker_of(participant.id)[1] != pid
        page.keyboard.down("ArrowUp")
        _until(lambda: len(store.episode_logs(session)) == 2 and store.episode_logs(session)[1].steps)
        page.keyboard.up("ArrowUp")
        assert episodes() == {0: "stopped", 1: None}  # the repeat runs
    finally:
        context.close()
