"""A participant with the study open in two tabs of one browser, in Chromium: the second tab says the study
is open elsewhere and runs no trial; after "Continue here" it runs them and the first tab says so and runs
none; a tab nobody can see is issued no trial; a reload carries on without asking. Screenshots of both."""

from __future__ import annotations

import time

from tests.e2e.test_study_browser import answer_passive, pass_device_check, wait_screen

ISSUED = "() => { const c = document.querySelector('#stimuli'); return c && c.dataset.trial || null; }"


def issued_trials(server) -> tuple[int, str | None]:
    """The trials stored, and the one issued and not answered: what the server has handed out."""
    store = server.app.state.store
    (p,) = store.list_participants("demo")
    return len(store.passive_trials(p.progress["session_id"])), p.progress.get("issued")


def hide(page, hidden: bool) -> None:
    """What the browser does when the tab goes to the background (headless tabs are always 'visible')."""
    state = "hidden" if hidden else "visible"
    page.evaluate(
        """state => {
             Object.defineProperty(document, 'visibilityState', { configurable: true, get: () => state });
             document.dispatchEvent(new Event('visibilitychange')); }""",
        state,
    )


def test_two_tabs_one_live_page(browser, app_server, shots):
    context = browser.new_context(viewport={"width": 1100, "height": 680})
    first = context.new_page()
    first.goto(app_server.url + "/study/demo?pid=TWO-TABS-LIVE")
    wait_screen(first, "I agree")
    first.click("#agree")
    pass_device_check(first)
    wait_screen(first, "Press Space")
    first.keyboard.press("Space")
    last: list[str] = []
    answer_passive(first, "f", last)

    # the same study in a second tab: told it is open elsewhere, no trial on screen
    second = context.new_page()
    second.goto(app_server.url + "/study/demo")
    wait_screen(second, "This study is open in another tab or window")
    second.screenshot(path=str(shots / "study-second-tab.png"))
    assert second.query_selector("#stimuli") is None and second.query_selector("#agree") is None
    answer_passive(first, "j", last)  # the first tab goes on

    # "Continue here": the second tab runs the trials, the first says where the study is
    second.click("#continue-here")
    answer_passive(second, "f", last)
    wait_screen(first, "This study is open in another tab or window", timeout_ms=10_000)
    assert first.query_selector("#stimuli") is None
    first.screenshot(path=str(shots / "study-first-tab-after-takeover.png"))

    # the live tab goes to the background: no trial is issued while nobody can see it
    answer_passive(second, "j", last)
    hide(second, True)
    time.sleep(0.3)  # a trial issued before the switch ends by its deadline (2 s)
    second.wait_for_function(f"!({ISSUED})()", timeout=5000, polling=50)
    time.sleep(1.5)  # its answer stored
    before = issued_trials(app_server)
    time.sleep(3)
    assert issued_trials(app_server) == before and second.evaluate(ISSUED) is None
    hide(second, False)
    answer_passive(second, "f", last)  # back in front: the trials go on

    # a reload of the live tab carries on without a click; the first tab is still refused
    second.reload()
    answer_passive(second, "j", last)
    assert first.query_selector("#stimuli") is None
    context.close()
