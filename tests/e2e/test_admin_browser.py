"""/admin in Chromium at the two sizes a researcher uses (800×600 and 1366×768): no sideways overflow with a
study's participants and a session's hunts open, and a 128-bit seed shown whole, as the store keeps it, and
selected whole in one click (copied by the user); /watch reruns it from those digits."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.cli import main
from app.store import Store, database_url_for
from sim.episode import Episode
from sim.log import MemoryLog
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.registry import make_strategy
from tests.app.results.helpers import build_study
from tests.e2e.constants import ADMIN_TOKEN

SEED = 2**127 + 123456789012345678901234567  # a participant hunt's seed: beyond a double's 53 bits


def _fill(store: Store) -> str:
    """Twelve participants of the demo study, one of them with a short real hunt under SEED."""
    sessions = []
    for i in range(12):
        participant = store.create_participant("demo", external_pid=f"PROLIFIC-WIDE-{i:04d}", group="750ms")
        meta = {"group": "750ms"}
        sessions.append(
            store.create_session(
                "participant", f"visit {i}", meta=meta, study_id="demo", participant_id=participant
            )
        )
    memory = MemoryLog()
    episode = Episode(load_scenario("lab-1"), "fog", SEED)
    run_episode(episode, make_strategy("adaptive-switch"), log=memory, max_steps=40)
    sink = store.episode_sink(sessions[0], 0)
    for row in memory.rows:
        sink.write(row)
    sink.close()
    return sessions[0]


def _no_sideways_overflow(page) -> None:
    width = page.evaluate("document.documentElement.scrollWidth")
    inner = page.evaluate("window.innerWidth")
    assert width <= inner, f"the page is {width} px wide in a {inner} px window"


@pytest.mark.parametrize(("width", "height"), [(800, 600), (1366, 768)])
def test_admin_fits_the_window_and_shows_a_128_bit_seed_whole(browser, app_server, shots, width, height):
    session = _fill(app_server.app.state.store)
    context = browser.new_context(viewport={"width": width, "height": height})
    page = context.new_page()
    try:
        page.goto(app_server.url + "/admin")
        page.fill("#token", ADMIN_TOKEN)
        page.click("button[type=submit]")
        page.wait_for_selector("#studies a[data-study='demo']")
        _no_sideways_overflow(page)
        page.click("#studies a[data-study='demo']")
        page.wait_for_selector("#study-detail tbody tr:nth-child(12)")
        _no_sideways_overflow(page)
        page.select_option("#kind", "participant")
        page.click("#filters button[type=submit]")
        page.wait_for_selector(f"#sessions a[data-id='{session}']")
        page.click(f"#sessions a[data-id='{session}']")
        seed = page.wait_for_selector("#detail code.seed")
        assert seed.inner_text() == str(SEED)  # every digit, not 1.7014118346046923e+38
        _no_sideways_overflow(page)
        seed.click()  # one click selects the whole seed (user-select: all), ready to copy
        assert page.evaluate("String(window.getSelection())") == str(SEED)
        page.screenshot(path=str(shots / f"admin-{width}x{height}.png"), full_page=True)
    finally:
        context.close()


def test_watch_reruns_a_128_bit_seed_from_its_digits(browser, app_server, shots):
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    try:
        page.goto(app_server.url + "/watch")
        page.wait_for_selector("#s-adaptive-switch")
        page.select_option("#scenario", "lab-1")
        page.fill("#condition", "fog+time=2")
        page.fill("#seed", str(SEED))
        page.click("#start")
        page.click("[data-speed='max']")
        page.wait_for_function(
            "document.querySelector('#state').innerText.startsWith('finished')", timeout=120_000
        )
        assert page.inner_text("#run-seed") == str(SEED)
        page.screenshot(path=str(shots / "watch-128-bit-seed.png"))
    finally:
        page.close()


@pytest.mark.parametrize(("width", "height"), [(800, 600), (1366, 768)])
def test_a_study_s_results_show_its_plots_and_a_panel_click_replays_that_hunt(
    browser, app_server, shots, width, height
):
    built = build_study(app_server.app.state.store, n=6)
    context = browser.new_context(viewport={"width": width, "height": height})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.goto(app_server.url + "/admin")
        page.fill("#token", ADMIN_TOKEN)
        page.click("button[type=submit]")
        page.click(f"#studies button[data-results='{built.study}']")
        page.wait_for_selector("#results figure.plot img")
        page.wait_for_function(
            "[...document.querySelectorAll('#results figure.plot img')]"
            ".every((i) => i.complete && i.naturalWidth > 0)",
            timeout=60_000,
        )
        names = page.eval_on_selector_all("#results img[data-plot]", "els => els.map(e => e.dataset.plot)")
        assert names == [
            "accuracy",
            "rt",
            "hunts",
            "trajectories-none",
            "trajectories-money",
            "trajectories-fog",
        ]
        stats = page.inner_text("#results .stats")
        assert "6\nincluded" in stats and "1\nexcluded" in stats and "1\ninterrupted" in stats
        _no_sideways_overflow(page)
        page.screenshot(path=str(shots / f"results-{width}x{height}.png"), full_page=True)
        # each plot's downloads are there
        links = page.eval_on_selector_all("#results figure.plot a[download]", "els => els.map(e => e.href)")
        assert len(links) == 3 * len(names) and any(h.endswith("/trajectories-fog.svg") for h in links)
        # the first panel of the fog trajectories is the first participant's: a click replays their hunt
        fog = page.locator("#results img[data-plot='trajectories-fog']")
        fog.scroll_into_view_if_needed()
        box = fog.bounding_box()
        assert box is not None
        areas = page.evaluate(
            f"fetch('/api/studies/{built.study}/results/trajectories-fog.areas').then(r => r.json())"
        )
        first = areas["areas"][0]
        scale = box["width"] / areas["width_px"]
        page.mouse.click(
            box["x"] + (first["x0"] + first["x1"]) / 2 * scale,
            box["y"] + (first["y0"] + first["y1"]) / 2 * scale,
        )
        page.wait_for_url("**/watch?run=*", timeout=30_000)
        assert first["participant_id"] == built.participants[0]
        assert not errors, errors
    finally:
        context.close()


def _open_results(page, server, study: str) -> list[str]:
    """Sign in on /admin and open the study's results and fits; the page's errors, collected from now."""
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(server.url + "/admin")
    page.fill("#token", ADMIN_TOKEN)
    page.click("button[type=submit]")
    page.click(f"#studies button[data-results='{study}']")
    page.wait_for_selector("#fit-form")
    return errors


def _fit(page, analysis: str, participants: list[str] | None = None, timeout_ms: int = 120_000) -> None:
    """Start a fit from the form and wait until the newest job (listed first) is done."""
    if participants is not None:
        page.check("#fits input[value=some]")
        page.select_option("#fit-people", participants)
    page.select_option("#fit-analysis", analysis)
    page.click("#fit-form button[type=submit]")
    page.wait_for_function(
        "document.querySelector('#fit-jobs tbody tr td.state')?.innerText.startsWith('done')",
        timeout=timeout_ms,
    )


@pytest.mark.parametrize(("width", "height"), [(800, 600), (1366, 768)])
def test_a_fit_run_from_the_results_page_shows_its_progress_and_findings_and_gives_the_clis_json(
    browser, app_server, shots, tmp_path, width, height
):
    built = build_study(app_server.app.state.store, n=4)
    context = browser.new_context(viewport={"width": width, "height": height}, accept_downloads=True)
    page = context.new_page()
    try:
        errors = _open_results(page, app_server, built.study)
        _fit(page, "money")  # every included participant
        progress = page.inner_text("#fit-jobs tbody tr:first-child")
        assert "reading logs" in progress and "decision points" in progress and "fit + bootstrap" in progress
        assert "per participant (decision points): 4 of 4 done" in progress
        # one chosen participant, the lag fit (the newest job is listed first)
        page.check("#fits input[value=some]")
        page.select_option("#fit-people", [built.participants[1]])
        page.select_option("#fit-analysis", "lag")
        page.click("#fit-form button[type=submit]")
        page.wait_for_function(
            "document.querySelectorAll('#fit-jobs tbody tr[data-job]').length === 2"
            " && document.querySelector('#fit-jobs tbody tr td.state').innerText.startsWith('done')",
            timeout=120_000,
        )
        assert "PROLIFIC-RESULTS-001" in page.inner_text("#fit-jobs tbody tr:first-child")
        page.click("#fit-jobs tbody tr:first-child button[data-act=show]")
        page.wait_for_selector("#fit-result table")
        found = page.inner_text("#fit-result")
        assert "pooled, per condition" in found and "What the data cannot tell" in found
        per = page.locator("#fit-result h3:text('per participant') + div tbody tr")
        assert per.count() == 1 and "PROLIFIC-RESULTS-001" in per.inner_text()
        _no_sideways_overflow(page)
        page.locator("#fits").screenshot(path=str(shots / f"fits-{width}x{height}.png"))
        # the money job's JSON, downloaded from the page, is what `treasurehunt fit money` writes
        with page.expect_download() as download:
            page.click("#fit-jobs tbody tr:nth-child(2) a[download]")
        got = Path(download.value.path()).read_bytes()
        out = tmp_path / "cli" / "fit.json"
        url = database_url_for(app_server.app.state.settings.data_dir)
        assert main(["fit", "money", f"study:{built.study}", "--database-url", url, "--out", str(out)]) == 0
        assert got == out.read_bytes()
        assert not errors, errors
    finally:
        context.close()


def test_a_participants_fitted_robot_starts_beside_their_hunt_in_one_click(browser, app_server, shots):
    built = build_study(app_server.app.state.store, n=4)
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    try:
        errors = _open_results(page, app_server, built.study)
        _fit(page, "fog", [built.participants[2]])
        page.click("#fit-jobs tbody tr:first-child button[data-act=show]")
        page.click(f"#fit-result button[data-beside='{built.participants[2]}']")
        page.wait_for_url("**/watch?run=*", timeout=30_000)
        page.wait_for_function("document.querySelectorAll('#metrics tbody tr').length === 6", timeout=60_000)
        lanes = page.eval_on_selector_all(
            "#metrics tbody tr td:first-child", "els => els.map(e => e.innerText)"
        )
        assert lanes[0] == "keyboard (replay)"  # their own hunt: the keys they pressed, replayed
        assert lanes[1].startswith("adaptive-switch (fitted to PROLIFIC-RESULTS-002")
        assert lanes[2].startswith("forward-explore (fitted to PROLIFIC-RESULTS-002")
        assert lanes[3:] == ["adaptive-switch", "forward-explore", "frontier"]
        page.click("[data-speed='max']")
        page.wait_for_function(
            "document.querySelector('#state').innerText.startsWith('finished')", timeout=120_000
        )
        page.screenshot(path=str(shots / "fitted-robot-beside-their-hunt.png"))
        assert not errors, errors
    finally:
        page.close()


def test_robots_on_the_participants_worlds_are_drawn_in_the_hunts_plot(browser, app_server, shots):
    built = build_study(app_server.app.state.store, n=4)
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    try:
        errors = _open_results(page, app_server, built.study)
        hunts = "#results figure:has(img[data-plot='hunts'])"
        assert "run the robots job" in page.inner_text(f"{hunts} figcaption")
        _fit(page, "robots")
        page.click("#results-close")
        page.click(f"#studies button[data-results='{built.study}']")
        caption = page.locator(f"{hunts} figcaption")
        caption.wait_for()
        assert "robots on the same worlds from the robots job" in caption.inner_text()
        assert "(12 hunts)" in caption.inner_text()
        page.wait_for_function("document.querySelector(\"img[data-plot='hunts']\").naturalWidth > 0")
        page.locator(hunts).screenshot(path=str(shots / "hunts-robots.png"))
        page.click("#fit-jobs tbody tr:first-child button[data-act=show]")
        page.wait_for_selector("#fit-result table")
        found = page.inner_text("#fit-result")
        assert "per participant's hunt: theirs beside each robot's on that world" in found
        assert not errors, errors
    finally:
        page.close()


def test_a_passive_fit_from_the_page_on_a_study_scripted_participants_played(
    browser, local_app_server, shots, tmp_path
):
    """Two scripted participants play a shortened demo study through the server (passive task, hunt); the
    experimenter fits the passive task from the page: progress per participant, findings, the CLI's JSON."""
    import json as json_module

    import app.study
    from testkit.study_flow import participant_client, play_hunt, walk_to_active

    server = local_app_server
    demo = json_module.loads((Path(app.study.__file__).parent / "protocols" / "demo.json").read_text("utf-8"))
    demo["id"] = "scripted"
    (active,) = [s for s in demo["steps"] if s["kind"] == "active"]
    active["conditions"] = [{"condition": "fog", "horizon_s": 4}]
    headers = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
    with participant_client(server.url) as admin:
        files = {"file": ("demo.json", json_module.dumps(demo).encode())}
        r = admin.post("/api/studies", headers=headers, data={"study_id": "scripted"}, files=files)
        assert r.status_code == 201, r.text
    store = server.app.state.store
    for pid in ("S1", "S2"):
        with participant_client(server.url) as client:
            walk_to_active(client, "scripted", pid)
            play_hunt(server, client, "scripted", store.participant_by_pid("scripted", pid).id)
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    try:
        errors = _open_results(page, server, "scripted")
        _fit(page, "passive", timeout_ms=180_000)
        assert "per participant (fit passive): 2 of 2 done" in page.inner_text(
            "#fit-jobs tbody tr:first-child"
        )
        page.click("#fit-jobs tbody tr:first-child button[data-act=show]")
        page.wait_for_selector("#fit-result table")
        found = page.inner_text("#fit-result")
        assert "pooled, per level" in found and "S1 (" in found and "S2 (" in found
        page.locator("#fits").screenshot(path=str(shots / "fits-passive-scripted.png"))
        with page.expect_download() as download:
            page.click("#fit-jobs tbody tr:first-child a[download]")
        got = Path(download.value.path()).read_bytes()
        out = tmp_path / "cli" / "fit.json"
        url = database_url_for(server.app.state.settings.data_dir)
        assert main(["fit", "passive", "study:scripted", "--database-url", url, "--out", str(out)]) == 0
        assert got == out.read_bytes()
        assert not errors, errors
    finally:
        page.close()
