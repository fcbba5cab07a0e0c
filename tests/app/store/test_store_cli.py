"""`treasurehunt import` and `export` as a researcher runs them: subprocesses, exit codes, one-line errors."""

from __future__ import annotations

import os
import subprocess
import sys

from app.store import Store


def cli(*args: str) -> subprocess.CompletedProcess[bytes]:
    env = {
        k: v for k, v in os.environ.items() if k not in ("TREASUREHUNT_DATABASE_URL", "TREASUREHUNT_DEBUG")
    }
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, env=env, check=False)


def assert_one_line_error(proc, *fragments: str) -> str:
    err = proc.stderr.decode()
    assert proc.returncode == 2, err
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("treasurehunt: error: "), err
    for fragment in fragments:
        assert fragment in err, err
    return err


def test_import_prints_session_ids_and_export_writes_the_files_back(
    db_url, episode_file, two_episode_file, tmp_path
):
    proc = cli("import", str(episode_file), str(two_episode_file), "--database-url", db_url)
    assert proc.returncode == 0, proc.stderr.decode()
    ids = proc.stdout.decode().split()
    assert len(ids) == 2 and all(len(i) == 32 for i in ids)
    out = tmp_path / "back.jsonl"
    proc = cli("export", ids[1], "--out", str(out), "--database-url", db_url, "--csv", str(tmp_path / "csv"))
    assert proc.returncode == 0, proc.stderr.decode()
    assert out.read_bytes() == two_episode_file.read_bytes()
    assert sorted(p.name for p in (tmp_path / "csv").iterdir()) == [
        "decisions.csv",
        "episodes.csv",
        "passive_trials.csv",
        "sessions.csv",
        "steps.csv",
    ]


def test_a_data_dir_holds_the_database_and_export_can_write_to_stdout(episode_file, tmp_path):
    data = tmp_path / "data"
    proc = cli("import", str(episode_file), "--data-dir", str(data))
    assert proc.returncode == 0, proc.stderr.decode()
    assert (data / "treasurehunt.sqlite3").is_file()
    proc = cli("export", proc.stdout.decode().strip(), "--out", "-", "--data-dir", str(data))
    assert proc.returncode == 0 and proc.stdout == episode_file.read_bytes()


def test_a_bad_file_stops_the_import_and_says_what_was_imported(db_url, episode_file, tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"type": "header"\n', encoding="utf-8")
    proc = cli("import", str(episode_file), str(bad), str(episode_file), "--database-url", db_url)
    assert_one_line_error(
        proc,
        "bad.jsonl: line 1: invalid JSON",
        f"(nothing of it stored; imported before it: {episode_file}; not tried: {episode_file})",
    )
    [session_id] = proc.stdout.decode().split()
    with Store(db_url) as store:
        assert [s.id for s in store.list_sessions()] == [session_id]


def test_a_missing_file_is_a_one_line_error(tmp_path):
    proc = cli("import", str(tmp_path / "missing.jsonl"), "--data-dir", str(tmp_path / "data"))
    assert_one_line_error(proc, "missing.jsonl: cannot read", "nothing of it stored")
    assert proc.stdout == b""


def test_exporting_an_unknown_session_is_a_one_line_error(db_url, tmp_path):
    out = tmp_path / "out.jsonl"
    proc = cli("export", "deadbeef", "--out", str(out), "--database-url", db_url)
    assert_one_line_error(proc, "unknown session 'deadbeef'")
    assert not out.exists()
