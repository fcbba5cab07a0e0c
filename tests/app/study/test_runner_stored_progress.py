"""What the runner stores and answers is what it stored and answered before its split into step kinds and a
typed progress record: a scripted walk of four participants (tests/app/study/runner_walk.py) gives, call for
call, the progress rows, responses, passive trials and events recorded from the runner as it was
(`data/walk_before_the_split.txt`), on SQLite and on PostgreSQL. The differences allowed: a progress key
whose value is null may now be left out (`issued_at_ms`), which every runner reads the same, and the newer
optional key `shown_at_ms` (a passive trial's first showing), which runners before it ignore, and the hunt
spec's newer `attempt` (its log header's `study_trial`, which the export reads). Re-recorded
since, on purpose: the repeat of the interrupted passive trial (the `next` answer of line 21 and its row
in line 324) now shows the first attempt's pair, with what is left of its deadline; the demo's
instructions (lines 5, 122, 222, 320) now say that the practice is timed too; and the hunt a crash cut now
says so on its start page (a `notice` with `notice_cause` restart in the recovered progress, that notice's
text in the view after it: before, the page gave no reason)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.store import Store
from app.study import runner as runner_module
from app.study.protocol import load_protocol
from app.study.runner import StudyRunner
from app.study.steps.active import RESTART_NOTICES
from tests.app.store.helpers import fresh_postgres_database, postgres_admin_url
from tests.app.study.runner_walk import walk

RECORDED = Path(__file__).parent / "data" / "walk_before_the_split.txt"


@pytest.fixture(params=["sqlite", "postgresql"])
def store(request, tmp_path):
    if request.param == "sqlite":
        with Store(f"sqlite:///{tmp_path / 's.sqlite3'}") as s:
            yield s
        return
    for url in fresh_postgres_database(postgres_admin_url("the runner's stored progress")):
        with Store(url) as s:
            yield s


def _without_nulls(line: str) -> str:
    what, _, value = line.partition(" ")
    # the newer `attempt` (the hunt's header names it; tests/app/store/test_store_recovery.py checks it)
    if what == "spec":
        spec = {k: v for k, v in json.loads(value).items() if k != "attempt"}
        return f"{what} {json.dumps(spec, sort_keys=True)}"
    if what != "progress":
        return line
    document = {
        k: v
        for k, v in json.loads(value).items()
        if (v is not None or k in ("issued", "running_episode")) and k != "shown_at_ms"
    }
    return f"{what} {json.dumps(document, sort_keys=True)}"


def _without_restart_notice(line: str) -> tuple[str, bool]:
    """The line as the runner before wrote it if it is the recovery's progress or the view after it
    (module docstring), and whether it was."""
    what, _, value = line.partition(" ")
    document = json.loads(value) if what in ("progress", "view") else None
    if what == "progress" and document.get("notice_cause") == "restart":
        del document["notice"], document["notice_cause"]
    elif what == "view" and document.get("notice") == RESTART_NOTICES["hunt_repeated"]:
        document["notice"] = None
    else:
        return line, False
    return f"{what} {json.dumps(document, sort_keys=True)}", True


def test_the_walk_stores_and_answers_what_the_runner_did_before(store):
    recorded = RECORDED.read_text(encoding="utf-8").splitlines()
    now = walk(store, runner_module)
    assert len(now) == len(recorded)
    told = []
    for i, (line, before) in enumerate(zip(now, recorded, strict=True)):
        line, restart = _without_restart_notice(line)
        told += [i + 1] if restart else []
        assert _without_nulls(line) == _without_nulls(before), f"line {i + 1} of {RECORDED.name}"
    assert len(told) == 2 and recorded[told[0]].startswith("recovered")  # the progress, then the view


def test_rows_as_the_runner_before_stored_them_resume(store):
    demo = load_protocol("demo")
    store.create_study(demo.name, demo.to_document(), study_id="demo")
    runner = StudyRunner(store)
    p, _ = runner.enter("demo", "P-1", True)
    session = p.progress["session_id"]
    passive = next(i for i, s in enumerate(demo.steps) if s.kind == "passive")
    active = next(i for i, s in enumerate(demo.steps) if s.kind == "active")
    # a passive trial on screen when the page reloaded (`issued_at_ms` as it stored it)
    shown = {"secret": "5a" * 16, "session_id": session, "step": passive, "trial": 1, "attempt": 0}
    shown |= {"issued": f"{session}.{passive}.1.0", "issued_at_ms": 1.8e12, "episode": 0}
    shown |= {"running_episode": None, "at": [passive, 1, 1.8e12]}
    store.update_participant(p.id, progress=shown)
    runner.resume(p)
    (cut,) = store.passive_trials(session)
    assert cut.id == shown["issued"] and cut.interrupted and cut.response is None
    after = store.get_participant(p.id).progress
    assert (after["trial"], after["attempt"], after["issued"], after["secret"]) == (1, 1, None, "5a" * 16)
    assert runner.next_passive(p)["id"] == f"{session}.{passive}.1.1"
    # a hunt running in one process (worker "") when it died, as stored then: recovered at the next start
    running = {"secret": "5a" * 16, "session_id": session, "step": active, "trial": 0, "attempt": 0}
    running |= {
        "issued": None,
        "issued_at_ms": None,
        "episode": 0,
        "running_episode": 0,
        "running_worker": "",
    }
    running |= {"at": [active, 0, 1.8e12]}
    store.update_participant(p.id, progress=running)
    assert StudyRunner(store).recover_after_crash() == [(p.id, 0)]
    after = store.get_participant(p.id).progress
    assert (after["running_episode"], after["episode"], after["attempt"]) == (None, 1, 1)
    assert "running_worker" not in after and runner.view(p)["kind"] == "active"
