"""A bad log file is refused with its name and line, and nothing of it is stored."""

from __future__ import annotations

import json
import re

import pytest

from sim.log import LogFormatError
from tests.app.store.helpers import count_rows


def lines_of(path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines()


def write(path, lines) -> None:
    path.write_text("".join(line + "\n" for line in lines), encoding="utf-8")


def _invalid_json(lines):
    return [*lines[:2], '{"type": "step", "k": 1,', *lines[3:]], 3, "invalid JSON"


def _missing_header(lines):
    return lines[1:], 1, "expected a header row"


def _wrong_schema(lines):
    header = json.loads(lines[0]) | {"schema": "someone-else/9"}
    return [json.dumps(header), *lines[1:]], 1, "unsupported schema"


def _skipped_step(lines):
    return [*lines[:5], *lines[6:]], 6, "expected step k=4, got k=5"


def _step_without_j(lines):
    row = json.loads(lines[7])
    del row["J"]
    return [*lines[:7], json.dumps(row), *lines[8:]], 8, "lacks 'J'"


def _not_an_object(lines):
    return [*lines[:3], "[1, 2]", *lines[4:]], 4, "must be a JSON object"


def _nan(lines):
    return [*lines[:3], re.sub(r'"t_s":[^,]*', '"t_s":NaN', lines[3]), *lines[4:]], 4, "NaN is not JSON"


@pytest.mark.parametrize(
    "damage",
    [_invalid_json, _missing_header, _wrong_schema, _skipped_step, _step_without_j, _not_an_object, _nan],
)
def test_a_damaged_file_names_file_and_line_and_stores_nothing(store, db_url, episode_file, tmp_path, damage):
    lines, line, what = damage(lines_of(episode_file))
    path = tmp_path / "damaged.jsonl"
    write(path, lines)
    with pytest.raises(LogFormatError, match=rf"damaged\.jsonl: line {line}: .*{what}"):
        store.import_jsonl(path)
    assert store.list_sessions() == []
    assert count_rows(db_url, "episodes") == count_rows(db_url, "step_rows") == 0


def test_a_bad_second_episode_is_reported_at_its_line_in_the_file(store, db_url, two_episode_file, tmp_path):
    lines = lines_of(two_episode_file)
    second = 302  # episode 1 is a header, 300 steps and an end row
    assert json.loads(lines[second])["type"] == "header"
    del lines[second + 3]  # its step k=2: the next line says k=3
    path = tmp_path / "second-bad.jsonl"
    write(path, lines)
    with pytest.raises(LogFormatError, match=rf"second-bad\.jsonl: line {second + 4}: expected step k=2"):
        store.import_jsonl(path)
    assert count_rows(db_url, "sessions") == 0


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", r"empty\.jsonl: no rows"),
        (b"\n  \n", r"empty\.jsonl: no rows"),
        (b'{"type": "header"}\n\x89PNG\r\n\x1a\n\x00\x00', r"empty\.jsonl: line 4: a NUL byte"),
        (b"\xff\xfe{}\n", r"empty\.jsonl: line 1: not UTF-8"),
    ],
    ids=["empty", "blank", "binary", "not-utf8"],
)
def test_an_empty_or_binary_file_is_refused(store, tmp_path, content, message):
    path = tmp_path / "empty.jsonl"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=message):
        store.import_jsonl(path)
    assert store.list_sessions() == []


def test_a_missing_file_is_refused_by_name(store, tmp_path):
    with pytest.raises(ValueError, match=r"no-such\.jsonl: cannot read: No such file"):
        store.import_jsonl(tmp_path / "no-such.jsonl")


def test_the_files_before_a_bad_one_stay_imported(store, episode_file, tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text("not json\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"bad\.jsonl: line 1"):
        store.import_jsonl(episode_file, bad, episode_file)
    assert [s.label for s in store.list_sessions()] == [episode_file.name]
