"""The participant's header in Chromium at 800×600 and 1366×768: the study's display name (the paper
protocol's own name states the hypothesis and never shows), one line however long the name (an ellipsis,
the full name on hover), the device warning in plain words (headless Chromium draws with SwiftShader), and
the paper's instructions saying the practice is timed. Screenshots of each."""

from __future__ import annotations

import httpx
import pytest

from app.study.protocol import load_protocol
from tests.e2e.constants import ADMIN_TOKEN
from tests.e2e.test_study_browser import wait_screen

LONG_NAME = "A study of how people look for things in rooms and on screens, in two short games and a survey"


def create(server, study_id: str, name: str | None = None) -> None:
    data = {"protocol": "paper", "study_id": study_id} | ({"name": name} if name else {})
    r = httpx.post(f"{server.url}/api/studies", data=data, headers={"Authorization": f"Bearer {ADMIN_TOKEN}"})
    assert r.status_code == 201, r.text


def header(page) -> dict:
    return page.evaluate(
        """() => { const h = document.querySelector('header'), b = document.getElementById('study-name');
                   const line = parseFloat(getComputedStyle(b).lineHeight)
                                || b.getBoundingClientRect().height;
                   return {text: b.innerText, title: b.title, height: h.getBoundingClientRect().height,
                           brand: b.getBoundingClientRect().height, line,
                           clipped: b.scrollWidth > b.clientWidth,
                           overflow: getComputedStyle(b).textOverflow}; }"""
    )


@pytest.mark.parametrize(("width", "height"), [(800, 600), (1366, 768)])
def test_the_header_is_the_study_s_display_name_on_one_line(browser, app_server, shots, width, height):
    paper = load_protocol("paper")
    create(app_server, "paper-study")
    create(app_server, "long-name", LONG_NAME)
    page = browser.new_page(viewport={"width": width, "height": height})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))

    page.goto(f"{app_server.url}/study/paper-study?pid=HEADER-1")
    wait_screen(page, "I agree")
    short = header(page)
    assert short["text"] == paper.display_name and paper.name not in page.inner_text("body")
    page.screenshot(path=str(shots / f"study-header-consent-{width}x{height}.png"))
    page.click("#agree")
    wait_screen(page, "Now press the space bar")
    page.keyboard.press("Space")
    page.wait_for_selector("#device-problems", timeout=30_000)
    problems = page.inner_text("#device-problems")
    assert "without a graphics card" in problems and "hardware acceleration" in problems
    assert "SwiftShader" not in problems and "ANGLE" not in problems  # no renderer string
    page.screenshot(path=str(shots / f"study-header-device-{width}x{height}.png"))
    page.click("#device-continue")
    wait_screen(page, "the practice too")
    assert header(page)["text"] == paper.display_name  # the views keep it
    page.screenshot(path=str(shots / f"study-header-instructions-{width}x{height}.png"))

    other = browser.new_page(viewport={"width": width, "height": height})
    other.goto(f"{app_server.url}/study/long-name?pid=HEADER-2")
    wait_screen(other, "I agree")
    long = header(other)
    assert long["text"] == LONG_NAME and long["title"] == LONG_NAME
    assert long["brand"] <= 1.5 * long["line"] and long["height"] == short["height"]  # one line
    assert long["overflow"] == "ellipsis" and long["clipped"] == (width == 800)
    other.screenshot(path=str(shots / f"study-header-long-name-{width}x{height}.png"))
    assert not errors, errors
