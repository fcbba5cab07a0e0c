"""Logs in and out of the store: import then export gives the file back byte for byte, a live sink gives
what JsonlWriter writes, and the metrics come out as `metrics_from_log` computes them from the file."""

from __future__ import annotations

import io
import json

from sim.log import JsonlWriter, read_log
from sim.metrics import metrics_from_log
from tests.app.store.helpers import Tee, run_lab1


def exported(store, session_id) -> bytes:
    out = io.StringIO()
    store.export_jsonl(session_id, out)
    return out.getvalue().encode("utf-8")


def test_an_imported_file_exports_byte_for_byte(store, episode_file, tmp_path):
    [session_id] = store.import_jsonl(episode_file)
    out = tmp_path / "out.jsonl"
    assert store.export_jsonl(session_id, out) == 1
    assert out.read_bytes() == episode_file.read_bytes()
    assert exported(store, session_id) == episode_file.read_bytes()


def test_an_episode_written_live_exports_as_jsonlwriter_writes_it(store, tmp_path):
    session_id = store.create_session("watch", "live", {"scenario": "lab-1", "condition": "fog", "seed": 1})
    path = tmp_path / "writer.jsonl"
    with JsonlWriter(path) as writer, store.episode_sink(session_id, 0) as sink:
        run_lab1(Tee(writer, sink))
    store.finish_session(session_id)
    assert exported(store, session_id) == path.read_bytes()
    detail = store.session_detail(session_id)
    assert detail.summary.finished_at is not None
    assert detail.summary.meta == {"scenario": "lab-1", "condition": "fog", "seed": 1}
    assert detail.episodes[0].metrics == metrics_from_log(read_log(path))


def test_a_file_of_two_episodes_is_one_session_of_two_episodes(store, two_episode_file, episode_file):
    [session_id] = store.import_jsonl(two_episode_file)
    assert exported(store, session_id) == two_episode_file.read_bytes()
    logs = store.episode_logs(session_id)
    assert [log.header["seed"] for log in logs] == [1, 2]
    assert logs[0] == read_log(episode_file)
    assert [len(log.steps) for log in logs] == [300, 120]
    detail = store.session_detail(session_id)
    summary = detail.summary
    assert (summary.kind, summary.label, summary.n_episodes, summary.n_steps) == (
        "import",
        "two-episodes.jsonl",
        2,
        420,
    )
    assert summary.agents == ("adaptive-switch",) and summary.scenario_ids == ("lab-1",)
    assert summary.meta["source"] == str(two_episode_file.resolve())
    assert [(e.index, e.seed, e.steps, e.end_reason) for e in detail.episodes] == [
        (0, 1, 300, "stopped"),
        (1, 2, 120, "stopped"),
    ]
    assert detail.episodes[1].metrics == metrics_from_log(logs[1])


def test_session_detail_has_the_metrics_of_the_file(store, episode_file):
    [session_id] = store.import_jsonl(episode_file)
    [episode] = store.session_detail(session_id).episodes
    assert episode.metrics == metrics_from_log(read_log(episode_file))
    assert (episode.scenario_id, episode.condition, episode.seed, episode.agent_name) == (
        "lab-1",
        "fog",
        1,
        "adaptive-switch",
    )


def test_a_file_not_written_by_dumps_still_comes_back_byte_for_byte(store, episode_file, tmp_path):
    # other spacing, key order and CRLF line ends: the store keeps each line's text, not its parse
    rows = read_log(episode_file).rows
    lines = [json.dumps(dict(reversed(list(row.items()))), indent=None) for row in rows]
    path = tmp_path / "other.jsonl"
    path.write_bytes("".join(line + "\r\n" for line in lines).encode("utf-8"))
    [session_id] = store.import_jsonl(path)
    assert exported(store, session_id) == path.read_bytes()
    assert store.episode_logs(session_id)[0] == read_log(episode_file)


def test_blank_lines_are_dropped_and_a_missing_final_newline_is_added(store, episode_file, tmp_path):
    text = episode_file.read_text(encoding="utf-8")
    lines = text.splitlines()
    path = tmp_path / "loose.jsonl"
    path.write_text("\n" + lines[0] + "\n  \n" + "\n".join(lines[1:]), encoding="utf-8")
    [session_id] = store.import_jsonl(path)
    assert exported(store, session_id) == episode_file.read_bytes()


def test_episode_logs_are_the_parsed_rows(store, episode_file):
    [session_id] = store.import_jsonl(episode_file)
    [log] = store.episode_logs(session_id)
    assert log == read_log(episode_file)
