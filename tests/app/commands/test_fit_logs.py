"""`app.commands.fit.logs.load_fit_episodes`: which episodes a fit skips, with what reason, and the error
when nothing is left."""

from __future__ import annotations

import json

import pytest

from app.commands.fit.logs import load_fit_episodes, skip_reason
from sim.episode import Episode
from sim.log import MemoryLog, parse_rows
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.registry import make_strategy


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    memory = MemoryLog()
    run_episode(Episode(load_scenario("lab-1"), "fog", 1), make_strategy("script"), log=memory, max_steps=5)
    assert memory.rows[-1]["reason"] == "stopped"
    return memory.rows


def _as(rows, *, agent="script", end="keep", steps=True) -> list[dict]:
    header = {**rows[0], "agent": {"name": agent, "params": {}}}
    body = rows[1:-1] if steps else []
    tail = [rows[-1]] if end == "keep" else ([] if end is None else [{**rows[-1], "reason": end}])
    return [header, *body, *tail]


def test_skip_reasons(rows):
    def reason(**kw):
        return skip_reason(parse_rows(_as(rows, **kw)))

    assert reason() is None  # a robot stopped by its step limit is fitted
    assert reason(end="time_up", agent="keyboard") is None
    assert reason(agent="keyboard").startswith("stopped before its end (stopped")
    assert reason(agent="keyboard", end=None) == "no end row (still running, or cut off)"
    assert reason(end="crashed") == "cut by a crash of the server"
    assert reason(steps=False) == "no steps (ended stopped)"


def test_skipped_episodes_are_counted_and_nothing_left_is_an_error_naming_why(rows, tmp_path):
    path = tmp_path / "three.jsonl"
    episodes = [_as(rows), _as(rows, agent="keyboard"), _as(rows, steps=False)]
    path.write_text("".join(json.dumps(r) + "\n" for e in episodes for r in e))
    found = load_fit_episodes([path])
    assert len(found.used) == 1 and found.used[0].source == f"{path} (episode 1)"
    doc = found.skipped_document()
    assert (doc["n_episodes"], doc["n_used"], doc["n_skipped"]) == (3, 1, 2)
    assert [e["source"] for e in doc["episodes"]] == [f"{path} (episode 2)", f"{path} (episode 3)"]
    assert found.skipped_line().startswith("skipped 2 of 3 episodes: ")
    with pytest.raises(ValueError, match=r"every episode was skipped \(skipped 3 of 3 episodes: .*not fog"):
        load_fit_episodes([path], reject=lambda log: "not fog")
    one = tmp_path / "one.jsonl"
    one.write_text("".join(json.dumps(r) + "\n" for r in _as(rows, steps=False)))
    with pytest.raises(ValueError, match=r"one.jsonl: the episode was skipped \(no steps"):
        load_fit_episodes([one])


def test_skipped_episodes_keep_their_reason_not_their_steps(rows, tmp_path):
    path = tmp_path / "two.jsonl"
    path.write_text(
        "".join(json.dumps(r) + "\n" for e in (_as(rows), _as(rows, agent="keyboard")) for r in e)
    )
    found = load_fit_episodes([path])
    assert found.used[0].log is not None and found.used[0].log.steps
    ((skipped, reason),) = found.skipped
    assert skipped.log is None and reason.startswith("stopped before its end")


def test_more_episode_logs_than_the_fits_hold_at_once_is_an_error_naming_the_limit(
    rows, tmp_path, monkeypatch
):
    from app.commands.fit import logs as logs_module

    path = tmp_path / "one.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in _as(rows)))
    monkeypatch.setattr(logs_module, "MAX_EPISODE_LOG_BYTES", path.stat().st_size - 1)
    with pytest.raises(ValueError, match=r"read at most .* MB at once .* fit the participants in parts"):
        load_fit_episodes([path])
    monkeypatch.setattr(logs_module, "MAX_EPISODE_LOG_BYTES", path.stat().st_size)
    assert len(load_fit_episodes([path]).used) == 1
