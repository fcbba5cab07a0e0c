"""The participant's 3D view in Chromium (software WebGL, as on laptops without a GPU driver) at 800×600,
1366×768 and 1920×1080 under every condition: none of viser's own interface (control panel, share button,
notifications such as "Software WebGL rendering detected") shows over the view, and a screenshot of each.

    TREASUREHUNT_SCREENSHOT_DIR=docs/figures/app \
        .venv/bin/python -m pytest -q tests/e2e/test_hunt_view_browser.py

writes the set in docs/app.md (`hunt-<condition>-<width>x<height>.png`): none at the start, time pushing
against the wall ahead (the contact shows), money and fog after walking up to the nearest object and
revealing features of it (and under fog, turned until that object is at the view's edge: the page points
to it, `hunt-fog-reach-at-the-edge-800x600.png`). Without TREASUREHUNT_SCREENSHOT_DIR (CI) the check runs
under none and fog at 800×600 and 1366×768 only: each hunt costs minutes of software WebGL on two cores.
"""

from __future__ import annotations

import json
import math
import os
import time

import httpx
from playwright.sync_api import TimeoutError as PlaywrightTimeout

from tests.e2e.constants import ADMIN_TOKEN

FULL_SET = bool(os.environ.get("TREASUREHUNT_SCREENSHOT_DIR"))
CONDITIONS = ("none", "time", "money", "fog") if FULL_SET else ("none", "fog")
SIZES = ((800, 600), (1366, 768), (1920, 1080)) if FULL_SET else ((800, 600), (1366, 768))
# a study's time pressure is a short horizon (the protocol has no `time` condition)
TRIALS = {
    "none": {"condition": "none", "horizon_s": 600},
    "time": {"condition": "none", "horizon_s": 300},
    "money": {"condition": "money", "budget": 30},
    "fog": {"condition": "fog"},
}
PROTOCOL = {
    "format": "treasurehunt-protocol/1",
    "id": "views",
    "name": "The hunt at every window size",
    "groups": [{"name": "only", "passive_test_deadline_ms": 750}],
    "on_interrupt": "skip",  # a reload ends the hunt on screen: the next condition follows
    "steps": [
        {"kind": "consent", "text": "Screenshots of the hunt."},
        {
            "kind": "active",
            "name": "hunts",
            "scenario": "human-study",
            "order": "fixed",
            "conditions": [TRIALS[c] for c in CONDITIONS],
            # the scripted walks steer from the scenario's start (a drawn start can put a wall between)
            "start_region": "fixed",
        },
    ],
}
# Words of viser's own interface (panel, share, notifications, dev settings): none may be visible.
VISER_WORDS = (
    "Software WebGL",
    "WebGL",
    "Save Canvas",
    "Reset View",
    "Dev Settings",
    "Share",
    "Scene",
    "ws://",
)


# In every frame, before its scripts: the wall-clock times (ms since the epoch) of WebGL draw calls, at
# most one per 20 ms, kept on the top window. The view's iframe is the only frame that draws; the test
# finds its first frame of the hunt's scene on its own (the page's report of it is the page's code).
DRAWS_SCRIPT = """(() => {
  for (const name of ["WebGLRenderingContext", "WebGL2RenderingContext"]) {
    const proto = window[name] && window[name].prototype;
    if (!proto) continue;
    for (const fn of ["drawArrays", "drawElements", "drawArraysInstanced", "drawElementsInstanced"]) {
      const original = proto[fn];
      if (typeof original !== "function") continue;
      proto[fn] = function (...args) {
        try {
          const top = window.top, now = Date.now(), draws = (top.__drawsMs = top.__drawsMs || []);
          if (draws.length < 5000 && (!draws.length || now - draws[draws.length - 1] >= 20)) draws.push(now);
        } catch (e) {}
        return original.apply(this, args);
      };
    }
  }
})();"""
SCENE_TRAVEL_S = 0.1  # the scene leaves the server at the view's attachment and crosses the relay first


def time_left_at_first_draw(page, hunt) -> float:
    """The hunt's time left when its view first drew the hunt's scene: the first draw call more than
    SCENE_TRAVEL_S after the server attached the view (viser's client draws its empty scene before),
    the hunt's clocks mapped onto the browser's."""
    assert hunt.clock_started_at is not None and hunt.attached_at is not None, "the clock never started"
    to_wall_s = time.time() - time.monotonic()
    attached_s = hunt.attached_at + to_wall_s
    draws_s = [ms / 1000.0 for ms in page.evaluate("() => window.__drawsMs || []")]
    first_s = min((t for t in draws_s if t > attached_s + SCENE_TRAVEL_S), default=None)
    assert first_s is not None, "the view never drew after it was attached"
    return hunt.episode.resolved.horizon_s - max(first_s - (hunt.clock_started_at + to_wall_s), 0.0)


def visible_text_in_view(page) -> str:
    """All text a person could read inside the view's frame (innerText skips what is not rendered)."""
    frame = page.query_selector("#view").content_frame()
    return frame.evaluate("() => document.body.innerText")


def hold(page, key: str, ms: int) -> None:
    page.evaluate(
        """([key, ms]) => new Promise((done) => {
             document.dispatchEvent(new KeyboardEvent('keydown', {key, bubbles: true}));
             setTimeout(() => { document.dispatchEvent(new KeyboardEvent('keyup', {key, bubbles: true}));
                                done(); }, ms); })""",
        [key, ms],
    )


def walk_up_to(page, hunt, xy, stop_m: float, walk: bool = True) -> None:
    """Turn toward `xy` and walk until `stop_m` from it (test-side truth), correcting after each move."""
    agent = hunt.episode.scenario.agent
    for _ in range(30):
        x, y, theta = hunt.pose
        error = math.atan2(xy[1] - y, xy[0] - x) - theta
        error = math.atan2(math.sin(error), math.cos(error))
        distance = math.hypot(xy[0] - x, xy[1] - y) - stop_m if walk else 0.0
        if abs(error) > 0.15:
            key, seconds = (
                ("ArrowLeft" if error > 0 else "ArrowRight"),
                abs(error) / agent.max_turn_rate_radps,
            )
        elif distance > 0.1:
            key, seconds = "ArrowUp", distance / agent.max_speed_mps
        else:
            return
        hold(page, key, max(int(seconds * 800), 40))  # short of it: a late key-up carries on
        time.sleep(0.5)  # the steps after the key-up land
    raise AssertionError(f"did not reach {xy} from {hunt.pose}")


def reveal(page, n: int) -> None:
    for i in range(n):
        page.keyboard.press("r")
        page.wait_for_function(
            "n => document.querySelectorAll('#hud-target .feature b:not(:empty)').length && "
            "[...document.querySelectorAll('#hud-target .feature b')].filter(b => b.textContent !== '?')"
            ".length >= n",
            arg=i + 1,
            timeout=20_000,
            polling=100,
        )


def test_the_hunt_view_shows_nothing_of_viser_at_any_size(browser, local_app_server, shots):
    r = httpx.post(
        local_app_server.url + "/api/studies",
        headers={"Authorization": f"Bearer {ADMIN_TOKEN}"},
        data={"study_id": "views"},
        files={"file": ("views.json", json.dumps(PROTOCOL).encode())},
    )
    assert r.status_code == 201, r.text
    page = browser.new_page(viewport={"width": 800, "height": 600})
    page.add_init_script(DRAWS_SCRIPT)  # in the view's iframe too
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(local_app_server.url + "/study/views?pid=V1")
    page.wait_for_selector("#agree")
    page.click("#agree")
    hub = local_app_server.app.state.hunts.local_hub
    for i, condition in enumerate(CONDITIONS):
        page.set_viewport_size({"width": 800, "height": 600})
        page.wait_for_function(
            "t => document.body.innerText.includes(t)",
            arg=f"Hunt {i + 1} of {len(CONDITIONS)}",
            timeout=30_000,
            polling=100,
        )
        page.keyboard.press("Space")
        page.wait_for_function(
            "() => document.querySelector('#view-hint').hidden", timeout=60_000, polling=100
        )
        participant = local_app_server.app.state.store.list_participants("views")[0]
        hunt = hub.hunt(participant.id)
        # the clock starts when the view has drawn: the whole time is left at the first frame (±1 s)
        left_s = time_left_at_first_draw(page, hunt)
        assert left_s >= hunt.episode.resolved.horizon_s - 1.0, (left_s, hunt.clock)
        print(f"{condition}: {left_s:.2f} s left at the first frame; clock {hunt.clock}")
        if condition in ("money", "fog"):  # an object in reach, some of its features read
            x, y, _ = hunt.pose
            goal = min(hunt.episode.scenario.targets, key=lambda t: math.hypot(t.x_m - x, t.y_m - y))
            stop_m = 1.2 if condition == "money" else 0.75
            for attempt in range(3):  # a late key-up can leave it short or carry it past: walk again
                walk_up_to(page, hunt, (goal.x_m, goal.y_m), stop_m - 0.2 * attempt)
                try:
                    page.wait_for_function(
                        "() => !document.querySelector('#reveal').disabled", timeout=8000, polling=100
                    )
                    break
                except PlaywrightTimeout:
                    assert attempt < 2, f"{goal} never came in reach from {hunt.pose}"
            reveal(page, 3 if condition == "money" else 2)
        if condition == "time":  # face the room's wall at x = 0, walk into it, keep pushing: contact shows
            walk_up_to(page, hunt, (-10.0, hunt.pose[1]), 0.0, walk=False)
            page.evaluate(
                "() => document.dispatchEvent(new KeyboardEvent('keydown', {key: 'ArrowUp', bubbles: true}))"
            )
            page.wait_for_function(
                "() => !document.querySelector('#contact').hidden", timeout=60_000, polling=100
            )
        time.sleep(4)  # software WebGL compiles its shaders and draws the scene
        for width, height in SIZES:
            page.set_viewport_size({"width": width, "height": height})
            time.sleep(1.5)
            page.screenshot(path=str(shots / f"hunt-{condition}-{width}x{height}.png"), timeout=120_000)
            text = visible_text_in_view(page)
            assert not any(w.lower() in text.lower() for w in VISER_WORDS), (width, height, text)
            assert text.strip() == "", f"text over the view at {width}×{height}: {text!r}"
        if condition == "fog":  # turn away until the object is at the view's edge (S_I is ±30°, a 4:3
            # view ±27.5°), still in reach: the page points to it
            # A tap turns a step or two (9° each; more when a loaded machine delivers the key-up late)
            # and the arrow's window is ~10° wide: tap right while the object is in reach, left once it
            # is out, until the arrow shows.
            page.set_viewport_size({"width": 800, "height": 600})
            for _ in range(40):
                out = page.evaluate("() => document.querySelector('#reveal').disabled")
                hold(page, "ArrowLeft" if out else "ArrowRight", 50)
                time.sleep(0.5)
                if page.is_visible("#reach-marker"):
                    break
            assert page.is_visible("#reach-marker"), "the object at the view's edge was never pointed to"
            assert page.inner_text("#reach-marker").startswith("◀ ") and "in reach" in page.inner_text(
                "#reach-marker"
            )
            page.screenshot(path=str(shots / "hunt-fog-reach-at-the-edge-800x600.png"), timeout=120_000)
        if condition == "time":
            assert page.is_visible("#contact")
            page.evaluate(
                "() => document.dispatchEvent(new KeyboardEvent('keyup', {key: 'ArrowUp', bubbles: true}))"
            )
        page.reload()  # on_interrupt "skip": the next condition
    assert not errors, errors
