"""The study export's JSON Lines logs (app/exports/jsonl.py): a session's stored log cut into its episodes,
each one's lines byte for byte."""

from __future__ import annotations

import json

from app.exports.jsonl import episode_lines, row_type, write_lines, write_passive
from sim.log import read_log
from sim.passive_log import read_passive_log


def test_a_sessions_log_is_cut_at_each_header_into_its_episodes(store, two_episode_file, tmp_path):
    [session] = store.import_jsonl(two_episode_file)
    episodes = episode_lines(store, session)
    stored = two_episode_file.read_text(encoding="utf-8").split("\n")[:-1]
    assert [line for e in episodes for line in e.lines] == stored  # nothing dropped, nothing added
    assert len(episodes) == 2
    for e, log in zip(episodes, store.episode_logs(session), strict=True):
        assert e.header == log.header and json.loads(e.lines[0]) == log.header
        assert [json.loads(line) for line in e.steps] == log.steps
        assert e.end_reason == (log.end or {}).get("reason")
        write_lines(tmp_path / "e.jsonl", e.lines)
        assert read_log(tmp_path / "e.jsonl").rows == [json.loads(line) for line in e.lines]
    assert (tmp_path / "e.jsonl").read_bytes() == ("\n".join(episodes[1].lines) + "\n").encode()


def test_an_episode_without_its_end_row_has_no_end_reason(store, episode_rows):
    session = store.create_session("participant", "cut")
    sink = store.episode_sink(session, 0)
    for row in episode_rows[:4]:  # header and three steps: as a crash leaves it
        sink.write(row)
    sink.close()
    [episode] = episode_lines(store, session)
    assert episode.end_reason is None and len(episode.steps) == 3 and len(episode.lines) == 4
    assert episode_lines(store, store.create_session("participant", "empty")) == []


def test_row_type_parses_only_the_lines_that_may_be_of_the_kind():
    assert row_type('{"type":"header","schema":"x"}', "header") == "header"
    assert row_type('{"type":"step","k":0}', "header") is None  # not parsed: no "header" in it
    assert row_type('{"type":"step","mode":"header"}', "header") == "step"
    assert row_type('["header"]', "header") is None


def test_a_passive_log_is_written_as_the_store_gives_it(store, tmp_path):
    cues = [{"name": "colour", "values": ["blue", "orange"], "validity": 0.8}]
    session = store.create_session(
        "participant", "p", meta={"passive_cues": cues, "prior": 0.5, "group": "g"}
    )
    log = store.passive_log(session)
    write_passive(tmp_path / "p.jsonl", log)
    assert read_passive_log(tmp_path / "p.jsonl").header == log.header
