"""What a crash leaves open, closed at the next start, and imports refused by content hash, on SQLite and
PostgreSQL."""

from __future__ import annotations

import itertools
import subprocess
import sys
import time
from unittest import mock

import pytest

from app.live.participants import Hunt
from app.store import DuplicateImport, Store
from app.study import runner as runner_module
from app.study.protocol import load_protocol
from app.study.runner import StudyRunner
from app.study.steps.active import RESTART_NOTICES
from app.web.factory import recover_after_crash
from sim.log import MemoryLog
from tests.app.store.helpers import run_lab1


def _to_active(runner: StudyRunner, p) -> None:
    """The demo protocol from its first instructions to the active step, answering everything. The server
    paces the active-training examples: here the runner's clock moves a minute each time it is read."""
    ticks = itertools.count(time.time() * 1000 + 60_000, 60_000)
    with mock.patch.object(runner_module, "_now_ms", lambda: next(ticks)):
        while True:
            view = runner.view(p)
            if view["kind"] == "instructions":
                runner.advance(p, view["step"])
            elif view["kind"] == "passive":
                trial = runner.next_passive(p)
                runner.answer_passive(
                    p, {"id": trial["id"], "response": "left", "rt_ms": 300.0, "timed_out": False}
                )
            elif view["kind"] == "active_training":
                runner.advance(p, view["step"], view["trial"])
            elif view["kind"] == "device":
                report = {"renderer": "ANGLE (test GPU)", "width_px": 1280, "height_px": 800, "fps": 60.0}
                runner.device(p, view["step"], report | {"key": " "})
            elif view["kind"] == "attention":
                runner.attention(p, view["step"], 0)
            else:
                assert view["kind"] == "active"
                return


def _crashed_hunt(db_url: str, worker: str = "") -> tuple[str, str, int]:
    """A participant's hunt of 5 committed steps in a store that then goes away without ending it."""
    store = Store(db_url)
    demo = load_protocol("demo")
    if "demo" not in [s.id for s in store.list_studies()]:
        store.create_study(demo.name, demo.to_document(), study_id="demo")
    runner = StudyRunner(store, worker_id=worker)
    p, _ = runner.enter("demo", f"P-{worker}", True)
    _to_active(runner, p)
    spec = runner.active_trial(p)
    hunt = Hunt(spec, store)
    for _ in range(5):
        hunt.step()
    hunt.sink.flush()
    store.close()  # commits pending rows but writes no end row: as after a kill, nothing ended the hunt
    return p.id, spec.session_id, 5


def test_a_hunt_cut_by_a_crash_ends_crashed_and_is_repeated(db_url):
    participant, session, steps = _crashed_hunt(db_url)
    other, other_session, _ = _crashed_hunt(db_url, worker="w2")  # another process's: still running there
    with Store(db_url) as store:
        runner = StudyRunner(store)
        with pytest.raises(ValueError, match="already has an episode 0"):
            store.episode_sink(session, 0)  # what POST /active/start ran into
        assert runner.recover_after_crash() == [(participant, 0)]
        assert store.episode_end_reasons(session) == {0: "crashed"}
        [log] = store.episode_logs(session)
        assert log.end == {"type": "end", "k": steps, "t_s": log.steps[-1]["t_s"], "reason": "crashed"}
        progress = store.get_participant(participant).progress
        assert (progress["running_episode"], progress["episode"], progress["trial"]) == (None, 1, 0)
        assert progress["attempt"] == 1  # the demo's on_interrupt: repeat
        assert runner.recover_after_crash() == []  # once only
        # the start page says why the hunt starts again (it said nothing: notice None), after a reload too
        p = store.get_participant(participant)
        assert runner.view(p)["notice"] == RESTART_NOTICES["hunt_repeated"]
        runner.resume(p)
        assert runner.view(p)["notice"] == RESTART_NOTICES["hunt_repeated"]
        spec = runner.active_trial(store.get_participant(participant))
        assert (spec.episode_index, spec.trial, spec.attempt) == (1, 0, 1)  # the repeat: its header says so
        assert runner.view(p)["notice"] is None  # said once: the new hunt runs
        store.episode_sink(session, 1).close()  # the new episode can be stored
        # the other worker's hunt is untouched
        assert store.episode_end_reasons(other_session) == {0: None}
        assert store.get_participant(other).progress["running_episode"] == 0


def test_a_crash_cut_watch_session_is_ended_and_finished_by_its_own_worker_only(db_url):
    memory = MemoryLog()
    run_lab1(memory, max_steps=10)
    with Store(db_url) as store:
        mine = store.create_session("watch", "mine", {"worker": ""})
        theirs = store.create_session("watch", "theirs", {"worker": "w2"})
        for sid in (mine, theirs):
            sink = store.episode_sink(sid, 0)
            for row in memory.rows[:-1]:  # no end row
                sink.write(row)
            sink.flush()
        runner = StudyRunner(store)
        recover_after_crash(store, runner, "")
        assert store.episode_end_reasons(mine) == {0: "crashed"}
        assert store.episode_end_reasons(theirs) == {0: None}
        finished = {s.id: s.finished_at is not None for s in store.list_sessions(kind="watch")}
        assert finished == {mine: True, theirs: False}


def test_the_same_file_twice_is_refused_by_its_bytes(store, episode_file, tmp_path):
    [first] = store.import_jsonl(episode_file)
    copy = tmp_path / "renamed.jsonl"
    copy.write_bytes(episode_file.read_bytes())
    with pytest.raises(DuplicateImport, match=f"imported before, as session {first}") as caught:
        store.import_jsonl(copy)
    assert caught.value.session_id == first
    assert [s.id for s in store.list_sessions()] == [first]
    other = tmp_path / "changed.jsonl"
    other.write_bytes(episode_file.read_bytes() + b"\n")  # other bytes (the same log): a new session
    [second] = store.import_jsonl(other)
    [third] = store.import_jsonl(copy, allow_duplicate=True)
    assert {s.id for s in store.list_sessions()} == {first, second, third}


def test_the_cli_refuses_a_second_import_and_names_the_first(db_url, episode_file):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, text=True)

    first = cli("import", str(episode_file), "--database-url", db_url)
    assert first.returncode == 0, first.stderr
    again = cli("import", str(episode_file), "--database-url", db_url)
    assert again.returncode == 2 and f"as session {first.stdout.strip()}" in again.stderr
    forced = cli("import", str(episode_file), "--allow-duplicate", "--database-url", db_url)
    assert forced.returncode == 0 and forced.stdout.strip() != first.stdout.strip()
