"""The demo study end to end in a real browser, with key presses: consent, passive trials with and without a
deadline miss, a reload in the middle of the passive block, active training, a hunt with movement, a reload
in the hunt, then a reveal and a classification. Then the store holds every trial once, with positive
response times, and both hunts' trajectories and decisions. Screenshots of each page."""

from __future__ import annotations

import math
import time
from collections import Counter

from playwright.sync_api import TimeoutError as PlaywrightTimeout

from tests.e2e.constants import ADMIN_TOKEN


def wait_screen(page, text: str, timeout_ms: int = 30_000) -> None:
    try:
        page.wait_for_function(
            "t => document.body.innerText.includes(t)", arg=text, timeout=timeout_ms, polling=100
        )
    except PlaywrightTimeout:
        raise AssertionError(
            f"{text!r} not on screen; the page shows: {page.inner_text('body')[:600]!r}"
        ) from None


def next_onset(page, last: list[str]) -> None:
    """Wait until a trial other than the last one is on screen (the page marks the stimuli's canvas)."""
    handle = page.wait_for_function(
        """last => { const c = document.querySelector('#stimuli');
                     return c && c.dataset.trial && c.dataset.trial !== last ? c.dataset.trial : null; }""",
        arg=last[0] if last else "",
        timeout=60_000,
        polling=20,
    )
    last[:] = [handle.json_value()]


def answer_passive(page, key: str | None, last: list[str]) -> None:
    """Wait for the next trial's stimuli, then press `key` (None: let the deadline pass)."""
    next_onset(page, last)
    if key is None:
        page.wait_for_function(
            "() => document.querySelector('#feedback').innerText.includes('Too slow')",
            timeout=5000,
            polling=50,
        )
    else:
        page.keyboard.press(key)


def pass_device_check(page) -> None:
    """The device step: a second of frames, the space bar; headless Chromium's software WebGL is a
    problem the demo warns about (its policy), so go on anyway."""
    wait_screen(page, "Now press the space bar")
    page.keyboard.press("Space")
    page.wait_for_selector("#device-continue", timeout=30_000)
    page.click("#device-continue")


def test_the_demo_study_in_a_browser(browser, local_app_server, shots):
    page = browser.new_page(viewport={"width": 1100, "height": 680})
    # this test steers in the window it sets: the hunt's fullscreen is left to test_online_study.py
    page.add_init_script("Element.prototype.requestFullscreen = function () { return Promise.resolve(); };")
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(local_app_server.url + "/study/demo?pid=E2E-1")
    wait_screen(page, "I agree")
    page.screenshot(path=str(shots / "study-consent.png"))
    page.click("#agree")
    pass_device_check(page)
    wait_screen(page, "Press Space")
    page.screenshot(path=str(shots / "study-instructions.png"))
    page.keyboard.press("Space")

    # passive training (6 trials, feedback): answer two, miss one, reload in the middle of the fourth
    wait_screen(page, "Practice")
    last: list[str] = []
    answer_passive(page, "f", last)
    page.wait_for_function("() => document.querySelector('#feedback').innerText !== ''", timeout=5000)
    page.screenshot(path=str(shots / "study-passive-feedback.png"))
    next_onset(page, last)
    page.context.set_offline(True)  # the network fails as this answer is sent: it waits in IndexedDB
    page.keyboard.press("j")
    page.wait_for_function(
        "() => document.querySelector('#pending').innerText.includes('retrying')", timeout=10_000, polling=50
    )
    page.context.set_offline(False)  # ... and is delivered once the network is back
    answer_passive(page, None, last)
    next_onset(page, last)
    page.screenshot(path=str(shots / "study-passive-trial.png"))
    page.reload()  # the trial on screen is interrupted: stored as such and repeated
    wait_screen(page, "Practice")
    last.clear()  # the repeated trial has a new id anyway
    for key in "fjf":
        answer_passive(page, key, last)
    # passive test (6 trials, the group's deadline, no feedback): one miss
    wait_screen(page, "Pick the treasure")
    answer_passive(page, None, last)
    for key in "jfjfj":
        answer_passive(page, key, last)
    page.click("#option-2")  # the attention check

    wait_screen(page, "Press Space")
    page.keyboard.press("Space")
    wait_screen(page, "What treasure looks like")
    wait_screen(page, "example 2 of 3", 20_000)
    page.screenshot(path=str(shots / "study-active-training.png"))
    wait_screen(page, "Hunt 1 of 1", 30_000)
    page.screenshot(path=str(shots / "study-hunt-start.png"))

    store = local_app_server.app.state.store
    participant = store.list_participants("demo")[0]
    hub = local_app_server.app.state.hunts.local_hub

    def hold(key: str, seconds: float) -> None:
        # The page's own keydown/keyup handlers, timed inside the page: under software WebGL each
        # Playwright call can take a good part of a second, which would spoil the steering.
        page.evaluate(
            """([key, ms]) => new Promise((done) => {
                 document.dispatchEvent(new KeyboardEvent('keydown', {key, bubbles: true}));
                 setTimeout(() => { document.dispatchEvent(new KeyboardEvent('keyup', {key, bubbles: true}));
                                    done(); }, ms); })""",
            [key, int(seconds * 1000)],
        )

    def drive_to_nearest_target() -> None:
        """Turn toward the target nearest the avatar (each hunt starts at a drawn pose), walk up to it
        (test-side truth). Under software WebGL a key-up can reach the page late, so each move is
        corrected by what the last one did."""
        hunt = hub.hunt(participant.id)
        agent = hunt.episode.scenario.agent
        x0, y0, _ = hunt.pose
        goal = min(hunt.episode.scenario.targets, key=lambda t: math.hypot(t.x_m - x0, t.y_m - y0))
        lag_s = 0.0  # how long a hold lasts beyond what was asked, as measured
        for _ in range(30):
            x, y, theta = hunt.pose
            error = math.atan2(goal.y_m - y, goal.x_m - x) - theta
            error = math.atan2(math.sin(error), math.cos(error))
            distance = math.hypot(goal.x_m - x, goal.y_m - y) - 0.6
            if abs(error) > 0.3:
                asked = max(abs(error) / agent.max_turn_rate_radps - lag_s, 0.03)
                hold("ArrowLeft" if error > 0 else "ArrowRight", asked)
                time.sleep(0.4)  # the steps after the key-up land
                turned = abs(math.atan2(math.sin(hunt.pose[2] - theta), math.cos(hunt.pose[2] - theta)))
                lag_s = max(0.0, 0.5 * lag_s + 0.5 * (turned / agent.max_turn_rate_radps - asked))
            elif distance > 0.25:
                hold("ArrowUp", max(distance / agent.max_speed_mps - lag_s, 0.03))
                time.sleep(0.4)
            else:
                return
        raise AssertionError(f"did not reach {goal} from {hunt.pose}")

    page.set_viewport_size({"width": 720, "height": 450})  # software WebGL: fewer pixels, a livelier page
    page.keyboard.press("Space")
    page.wait_for_function("() => document.querySelector('#view-hint').hidden", timeout=60_000, polling=100)
    page.keyboard.down("ArrowLeft")  # real key presses move the avatar; then a reload mid-hunt
    time.sleep(0.5)
    page.keyboard.up("ArrowLeft")
    page.keyboard.down("ArrowUp")
    time.sleep(0.8)
    page.keyboard.up("ArrowUp")
    page.reload()
    wait_screen(page, "Hunt 1 of 1")  # the interrupted hunt is repeated (the demo's on_interrupt) ...
    wait_screen(page, "It starts again from the beginning")  # ... and the page says so
    page.keyboard.press("Space")
    page.wait_for_function("() => document.querySelector('#view-hint').hidden", timeout=60_000, polling=100)
    # Software WebGL in this same-origin iframe shares the page's main thread and starves its key
    # handlers (a key-up lands up to a second late on a busy machine): hide the view while steering.
    page.evaluate("() => { document.getElementById('view').style.display = 'none'; }")
    for attempt in range(3):  # a late key-up can carry the avatar past the target: drive again
        drive_to_nearest_target()
        try:
            page.wait_for_function(
                "() => !document.querySelector('#reveal').disabled", timeout=5000, polling=100
            )
            break
        except PlaywrightTimeout:
            if attempt == 2:
                raise
    page.keyboard.press("r")
    page.wait_for_function(
        "() => /sphere|cube/.test(document.querySelector('#hud-target').innerText)",
        timeout=10_000,
        polling=100,
    )
    page.set_viewport_size({"width": 1100, "height": 680})
    page.evaluate("() => { document.getElementById('view').style.display = ''; }")
    time.sleep(3)  # the view redraws
    page.screenshot(path=str(shots / "study-hunt.png"))
    page.keyboard.press("t")
    page.wait_for_function(
        "() => document.querySelector('#hud-target').innerText.includes('you said')",
        timeout=10_000,
        polling=100,
    )
    wait_screen(page, "What the demo was about", 60_000)
    page.click("#continue")  # the debrief
    wait_screen(page, "That was the demo", 30_000)
    page.screenshot(path=str(shots / "study-done.png"))
    assert not errors, errors

    # the store: every passive trial once, positive RTs, interrupted ones marked; both hunts' logs
    session_id = store.get_participant(participant.id).progress["session_id"]
    trials = store.passive_trials(session_id)
    answered = [t for t in trials if not t.interrupted]
    assert len(answered) == 12 and sum(t.interrupted for t in trials) == 1
    assert Counter((t.block, t.trial) for t in answered).most_common(1)[0][1] == 1  # none doubled
    assert [t.timed_out for t in answered].count(True) == 2
    assert all(t.rt_ms > 0 for t in answered if not t.timed_out)
    assert {t.deadline_ms for t in answered if t.phase == "test"} == {750}  # the first participant: moderate
    first, second = store.episode_logs(session_id)
    assert first.end["reason"] == "stopped" and second.end["reason"] == "time_up"
    moved = [
        s for s in first.steps if s["action"]["v_applied_mps"] > 0 or s["action"]["w_applied_radps"] != 0
    ]
    assert moved, "the first hunt has no movement"
    kinds = [s["test"]["kind"] for s in second.steps if s["outcome"] and s["outcome"]["accepted"]]
    assert kinds[:1] == ["observe"] and "classify" in kinds
    assert store.get_participant(participant.id).finished_at is not None

    # the experimenter sees the study and this participant's progress
    admin = browser.new_page(viewport={"width": 1280, "height": 800})
    admin.goto(local_app_server.url + "/admin")
    admin.fill("input[name=token]", ADMIN_TOKEN)
    admin.click("button[type=submit]")
    admin.wait_for_selector("#studies a[data-study='demo']")
    admin.click("#studies a[data-study='demo']")
    admin.wait_for_selector("#study-detail td")
    assert "E2E-1" in admin.inner_text("#study-detail")
    admin.screenshot(path=str(shots / "study-admin.png"))
