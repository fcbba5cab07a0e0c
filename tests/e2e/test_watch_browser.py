"""/watch in a real browser: start three strategies, see the metrics change, pause, step, screenshot."""

from __future__ import annotations

import re
import time

from tests.e2e.constants import ADMIN_TOKEN


def cell(page, row: int, col: int) -> str:
    return page.locator(f"#metrics tbody tr:nth-child({row + 1}) td:nth-child({col + 1})").inner_text()


def t_of(page) -> float:
    return float(cell(page, 0, 1))


def no_viser_interface(frame) -> None:
    """Only viser's canvases show: not its panel (the relay's address, Save Canvas, Dev Settings) nor its
    notices ("Software WebGL rendering detected" is true here, and no news to an observer)."""
    for text in ("Save Canvas", "Dev Settings", "Software WebGL rendering detected"):
        shown = frame.get_by_text(text)
        assert all(not shown.nth(i).is_visible() for i in range(shown.count())), text
    assert frame.locator("canvas").first.is_visible()


def test_watch_three_strategies_pause_step_and_screenshot(browser, app_server, shots):
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(app_server.url + "/watch")
    page.wait_for_selector("#s-adaptive-switch")
    for name in ("adaptive-switch", "frontier", "wall-follow"):
        assert page.is_checked(f"#s-{name}")
    page.select_option("#scenario", "webots-a-15")
    page.fill("#condition", "fog")
    page.fill("#seed", "3")
    page.click("#start")
    page.wait_for_function("document.querySelectorAll('#metrics tbody tr').length === 3", timeout=90_000)
    labels = [cell(page, i, 0) for i in range(3)]
    assert labels == ["adaptive-switch", "frontier", "wall-follow"]

    page.click("[data-speed='16x']")
    first = t_of(page)
    page.wait_for_function(
        f"parseFloat(document.querySelector('#metrics tbody td:nth-child(2)').innerText) > {first + 2}",
        timeout=90_000,
    )
    d_values = [float(cell(page, i, 2)) for i in range(3)]
    assert all(d > 0 for d in d_values), d_values  # every robot has moved

    page.click("#pause")
    page.wait_for_function("document.querySelector('#state').innerText.startsWith('paused')", timeout=30_000)
    paused_t = t_of(page)
    time.sleep(0.5)
    assert t_of(page) == paused_t
    page.click("#step")
    page.wait_for_function(
        f"parseFloat(document.querySelector('#metrics tbody td:nth-child(2)').innerText) > {paused_t}",
        timeout=30_000,
    )
    assert abs(t_of(page) - (paused_t + 0.1)) < 1e-6

    # the 3D view: viser's client, through the relay, draws the worlds (software WebGL here: be patient)
    frame = page.frame_locator("#viewer")
    frame.locator("canvas").first.wait_for(timeout=90_000)
    page.wait_for_timeout(6000)
    no_viser_interface(frame)
    page.screenshot(path=str(shots / "watch.png"))
    assert not errors, errors


def test_admin_lists_the_watched_session(browser, app_server, shots):
    page = browser.new_page(viewport={"width": 1300, "height": 800})
    page.goto(app_server.url + "/watch")
    page.wait_for_selector("#s-adaptive-switch")
    page.select_option("#scenario", "lab-1")
    page.fill("#condition", "fog+time=5")
    page.click("#start")
    page.click("[data-speed='max']")
    page.wait_for_function(
        "document.querySelector('#state').innerText.startsWith('finished')", timeout=120_000
    )

    response = page.goto(app_server.url + "/admin")
    assert response.status == 401
    page.fill("#token", "wrong")
    page.click("button[type=submit]")
    assert "not the experimenter token" in page.content()
    page.fill("#token", ADMIN_TOKEN)
    page.click("button[type=submit]")
    # the run was anonymous (no token at /watch): listed only when asked for, apart from the lab's
    page.wait_for_selector("#sessions tbody")
    page.select_option("#source", "anonymous")
    page.click("#filters button[type=submit]")
    page.wait_for_selector("#sessions tbody a[data-id]", timeout=30_000)
    page.click("#sessions tbody a[data-id]")
    page.wait_for_selector("#detail table tbody tr")
    assert page.locator("#detail table tbody tr").count() == 3
    page.screenshot(path=str(shots / "admin.png"))


EIGHT = (
    "adaptive-switch", "area-coverage", "cells-explore", "forward-explore",
    "frontier", "prm-explore", "random-walk", "wall-follow",
)  # fmt: skip


def test_watch_eight_strategies_as_a_newcomer_sees_them(browser, app_server, shots):
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    errors: list[str] = []
    missing: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("response", lambda r: missing.append(r.url) if r.status == 404 else None)
    page.goto(app_server.url + "/watch")
    page.wait_for_selector("#s-adaptive-switch")
    for box in page.locator("#strategies input[type=checkbox]").all():
        if box.is_checked() != (box.get_attribute("value") in EIGHT):
            box.click()
    page.select_option("#scenario", "webots-a-15")
    page.fill("#condition", "none")
    page.fill("#seed", "1")
    page.click("#start")
    page.wait_for_function("document.querySelectorAll('#metrics tbody tr').length === 8", timeout=90_000)
    page.click("[data-speed='4x']")  # eight lanes at 16x would starve a loaded two-core machine
    page.wait_for_function(
        "parseFloat(document.querySelector('#metrics tbody td:nth-child(2)').innerText) > 10", timeout=120_000
    )
    # every lane its own colour (lanes 7 and 8 used to repeat lanes 1 and 2)
    swatches = page.eval_on_selector_all(
        "#metrics tbody i.swatch", "els => els.map(e => e.style.backgroundColor)"
    )
    assert len(swatches) == 8 and len(set(swatches)) == 8, swatches
    # the table stays left of the N_v plot, whatever its last column says
    table_right = page.eval_on_selector(".below > div:first-child", "e => e.getBoundingClientRect().right")
    plot_left = page.eval_on_selector("#plot", "e => e.getBoundingClientRect().left")
    assert table_right <= plot_left + 0.5, (table_right, plot_left)

    # follow a robot while paused: the run stays paused and the state says so; back to the overview
    page.click("#pause")
    page.wait_for_function("document.querySelector('#state').innerText.startsWith('paused')", timeout=30_000)
    page.select_option("#follow", "6")
    page.wait_for_function("document.querySelector('#follow').value === '6'", timeout=10_000)
    assert page.locator("#follow option").first.inner_text() == "overview"
    page.select_option("#follow", "")
    page.click("[data-speed='1x']")
    page.click("#pause")  # resume, slowly: the run must still be live when Stop is pressed

    frame = page.frame_locator("#viewer")
    frame.locator("canvas").first.wait_for(timeout=90_000)
    page.wait_for_timeout(6000)
    no_viser_interface(frame)
    page.screenshot(path=str(shots / "watch-8.png"))

    # the status socket drops (a busy machine, a proxy) and the new one hears nothing back yet: Stop, which
    # goes over HTTP with the run's token, stays available meanwhile
    page.route_web_socket(re.compile(r"/ws/runs/"), lambda ws: None)  # answered by nobody
    page.evaluate("view.socket.close()")
    page.wait_for_timeout(2000)  # the page reopens its socket after 0.5 s
    assert page.locator("#state").inner_text() == "reconnecting…"
    assert not page.locator("#stop").is_disabled()
    page.click("#stop")
    page.wait_for_function("document.querySelector('#state').innerText === 'stopped'", timeout=30_000)
    page.wait_for_timeout(2000)  # the run's socket closes after the stop: the state must stay "stopped"
    assert page.locator("#state").inner_text() == "stopped"
    run_id = page.url.split("run=")[1]
    assert page.request.get(f"{app_server.url}/api/runs/{run_id}").status == 404  # stopped for real
    assert not errors, errors
    assert not missing, missing  # /favicon.ico among them before


def test_watch_at_800x600_shows_the_worlds_and_none_of_viser_s_interface(browser, app_server, shots):
    page = browser.new_page(viewport={"width": 800, "height": 600})
    try:
        page.goto(app_server.url + "/watch")
        page.wait_for_selector("#s-adaptive-switch")
        page.select_option("#scenario", "lab-1")
        page.click("#start")
        page.wait_for_function("document.querySelectorAll('#metrics tbody tr').length === 3", timeout=90_000)
        frame = page.frame_locator("#viewer")
        frame.locator("canvas").first.wait_for(timeout=90_000)
        page.wait_for_timeout(4000)  # viser's notices come a moment after its canvas
        no_viser_interface(frame)
        page.screenshot(path=str(shots / "watch-800x600.png"))
        page.click("#stop")
    finally:
        page.close()


def test_the_form_follows_a_joined_run(browser, app_server):
    import httpx

    body = {
        "scenario": "lab-2",
        "condition": "fog+money",
        "seed": 2**100 + 7,
        "strategies": [{"name": "random-walk"}, {"name": "prm-explore"}],
    }
    run = httpx.post(app_server.url + "/api/runs", json=body, timeout=60).json()
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    try:
        page.goto(f"{app_server.url}/watch?run={run['run_id']}")
        page.wait_for_function(f"document.querySelector('#seed').value === '{2**100 + 7}'", timeout=60_000)
        assert page.input_value("#scenario") == "lab-2"
        assert page.input_value("#condition") == run["condition"]
        checked = page.eval_on_selector_all(
            "#strategies input[type=checkbox]", "els => els.filter(e => e.checked).map(e => e.value)"
        )
        assert sorted(checked) == [
            "prm-explore",
            "random-walk",
        ]  # N picked = N lanes (no default left ticked)
    finally:
        page.close()
        httpx.delete(
            f"{app_server.url}/api/runs/{run['run_id']}",
            headers={"X-Run-Token": run["control_token"]},
            timeout=30,
        )
