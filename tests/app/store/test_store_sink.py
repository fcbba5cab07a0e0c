"""The live sink commits in batches: within a second while rows arrive or stop, at once at an end row and
at close, and never loses or reorders a row when the flusher and the writer run together."""

from __future__ import annotations

import io
import threading
import time

import pytest

from app.store import Store, UnknownSession
from sim.log import dumps
from tests.app.store.helpers import count_rows

MARGIN_S = 2.0  # shared CI machines stall; the bound under test is 1 s


def wait_for(predicate, timeout_s: float) -> float:
    """Seconds until predicate() held; fails after timeout_s."""
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout_s:
            pytest.fail(f"not within {timeout_s} s")
        time.sleep(0.02)
    return time.monotonic() - start


def test_rows_are_committed_within_a_second_without_an_end_row(store, db_url, episode_rows):
    session_id = store.create_session("watch", "paused")
    sink = store.episode_sink(session_id, 0)
    for row in episode_rows[:11]:  # header and ten steps, then the run pauses
        sink.write(row)
    written = time.monotonic()
    assert count_rows(db_url, "step_rows") < 10  # batched: not a commit per row
    wait_for(lambda: count_rows(db_url, "step_rows") == 10, 1.0 + MARGIN_S)
    assert time.monotonic() - written >= 0.5  # held back rather than committed at once
    assert count_rows(db_url, "episodes", "WHERE end_row IS NULL AND steps = 10") == 1
    sink.close()


def test_an_end_row_is_committed_at_once(store, db_url, episode_rows):
    session_id = store.create_session("run", "ended")
    sink = store.episode_sink(session_id, 0)
    for row in episode_rows:
        sink.write(row)
    # no waiting: write(end) returned after its commit
    assert count_rows(db_url, "step_rows") == len(episode_rows) - 2
    assert count_rows(db_url, "episodes", "WHERE end_reason = 'stopped'") == 1
    sink.close()


def test_close_commits_what_is_pending(store, db_url, episode_rows):
    session_id = store.create_session("run", "closed")
    sink = store.episode_sink(session_id, 0)
    for row in episode_rows[:-1]:
        sink.write(row)
    sink.close()
    sink.close()  # twice is harmless
    assert count_rows(db_url, "step_rows") == len(episode_rows) - 2
    with pytest.raises(ValueError, match="closed"):
        sink.write(episode_rows[-1])


def test_closing_the_store_commits_its_open_sinks(db_url, episode_rows):
    with Store(db_url) as store:
        sink = store.episode_sink(store.create_session("run", "s"), 0)
        for row in episode_rows[:50]:
            sink.write(row)
    assert count_rows(db_url, "step_rows") == 49


def test_writing_while_the_flusher_commits_keeps_every_row_in_order(db_url, episode_rows):
    # a fast flusher, so that it commits many times while the rows are written
    with Store(db_url, flush_after_s=0.02) as store:
        session_id = store.create_session("run", "busy")
        sink = store.episode_sink(session_id, 0)

        def write_all() -> None:
            for i, row in enumerate(episode_rows):
                sink.write(row)
                if i % 20 == 0:
                    time.sleep(0.01)

        writer = threading.Thread(target=write_all)
        writer.start()
        writer.join()
        sink.close()
        out = io.StringIO()
        store.export_jsonl(session_id, out)
    assert out.getvalue() == "".join(dumps(row) + "\n" for row in episode_rows)


def test_the_sink_takes_only_a_log_of_one_episode(store, db_url, episode_rows):
    header, first, second = episode_rows[:3]
    session_id = store.create_session("run", "bad rows")
    sink = store.episode_sink(session_id, 0)
    with pytest.raises(ValueError, match="first row must be a header"):
        sink.write(first)
    sink.write(header)
    with pytest.raises(ValueError, match="expected step k=0"):
        sink.write(second)
    with pytest.raises(ValueError, match="lacks 'J'"):
        sink.write({k: v for k, v in first.items() if k != "J"})
    sink.write(first)
    with pytest.raises(ValueError, match="second header"):
        sink.write(header)
    sink.write(episode_rows[-1])
    with pytest.raises(ValueError, match="after the end row"):
        sink.write(second)
    sink.close()
    assert count_rows(db_url, "step_rows") == 1


def test_episode_sink_needs_a_known_session_and_a_free_index(store, episode_rows):
    with pytest.raises(UnknownSession, match="nosuchsession"):
        store.episode_sink("nosuchsession", 0)
    session_id = store.create_session("run", "s")
    with store.episode_sink(session_id, 0) as sink:
        sink.write(episode_rows[0])
    with pytest.raises(ValueError, match="already has an episode 0"):
        store.episode_sink(session_id, 0)
    with pytest.raises(ValueError, match="index"):
        store.episode_sink(session_id, -1)
