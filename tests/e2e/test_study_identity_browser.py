"""A participant in a real browser who agreed, then pressed Back and Forward, then came back by a link with
another pid: consent is never shown again, and the study holds one participant."""

from __future__ import annotations

import httpx

from tests.e2e.constants import ADMIN_TOKEN
from tests.e2e.test_study_browser import pass_device_check, wait_screen


def participants(server) -> list[dict]:
    r = httpx.get(
        server.url + "/api/studies/demo/participants", headers={"Authorization": f"Bearer {ADMIN_TOKEN}"}
    )
    assert r.status_code == 200, r.text
    return r.json()


def test_back_forward_and_another_pid_never_show_consent_again_to_someone_who_agreed(browser, app_server):
    page = browser.new_page(viewport={"width": 1100, "height": 680})
    page.goto(app_server.url + "/study/demo?PROLIFIC_PID=5F3A9C2B1D7E4A0012345678")
    wait_screen(page, "I agree")
    page.click("#agree")
    pass_device_check(page)
    wait_screen(page, "Press Space")
    page.goto(app_server.url + "/static/css/app.css")  # away, then Back and Forward
    page.go_back()
    wait_screen(page, "Press Space")
    assert page.query_selector("#agree") is None
    page.go_forward()
    page.go_back()
    wait_screen(page, "Press Space")
    assert page.query_selector("#agree") is None
    # the same browser with another pid (a re-roll): the same participant, where they were
    page.goto(app_server.url + "/study/demo?pid=SOMEONE-ELSE")
    wait_screen(page, "Press Space")
    assert page.query_selector("#agree") is None
    (only,) = participants(app_server)
    assert only["pid"] == "5F3A9C2B1D7E4A0012345678"  # as it came


def test_a_consent_page_restored_by_back_after_agreeing_elsewhere_asks_the_server_again(browser, app_server):
    context = browser.new_context(viewport={"width": 1100, "height": 680})
    first = context.new_page()
    first.goto(app_server.url + "/study/demo?pid=TWO-TABS")
    wait_screen(first, "I agree")  # consent on screen; the person agrees in another tab
    second = context.new_page()
    second.goto(app_server.url + "/study/demo?pid=TWO-TABS")
    second.click("#agree")
    pass_device_check(second)
    wait_screen(second, "Press Space")
    # Back/Forward restoring the first tab from the browser's memory (the back/forward cache) shows it as it
    # was: consent. This headless Chromium keeps no page there, so the test sends the event it would.
    # The server knows this person agreed: no consent again; the other tab runs the study, so this one
    # says so (one live page: tests/e2e/test_study_tabs_browser.py).
    first.evaluate("window.dispatchEvent(new PageTransitionEvent('pageshow', { persisted: true }))")
    wait_screen(first, "This study is open in another tab or window")
    assert first.query_selector("#agree") is None
    # and a Back that loads the page again asks the server too (its API answers are never cached)
    first.goto(app_server.url + "/static/css/app.css")
    first.go_back()
    wait_screen(first, "This study is open in another tab or window")
    assert first.query_selector("#agree") is None
    second.close()  # the other tab closes: this one runs the study where the person was, without asking
    first.reload()
    wait_screen(first, "Press Space")
    assert len(participants(app_server)) == 1
    context.close()
