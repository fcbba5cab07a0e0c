"""`treasurehunt bench` never loses work: the output folder is checked first, every finished episode is
journalled as its chunk ends, `--resume` runs only what is missing (refusing a different plan), and --jobs
is capped at what can be used.
"""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from app import batch
from app.cli import main

BASE = ["bench", "--scenarios", "lab-1", "--strategies", "script", "--conditions", "fog,none"]
BASE += ["--seeds", "3", "--max-steps", "30", "--no-figures", "--jobs", "1"]


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def without_wall_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def test_an_unwritable_out_is_refused_before_the_first_episode(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "somefile"
    blocker.write_text("a file, not a folder")

    def no_episode(*args, **kwargs):
        raise AssertionError("an episode ran before the output folder was checked")

    monkeypatch.setattr(batch, "run_job", no_episode)
    assert main([*BASE, "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert f"--out {blocker / 'sub'}: cannot write the results there" in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_ctrl_c_keeps_every_finished_episode_and_resume_runs_only_the_rest(tmp_path, monkeypatch, capsys):
    reference = tmp_path / "reference"
    assert main([*BASE, "--out", str(reference)]) == 0
    capsys.readouterr()

    out = tmp_path / "out"
    original = batch.run_chunk
    calls = []

    def interrupted_after_two(chunk, settings):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append([job.index for job in chunk])
        return original(chunk, settings)

    monkeypatch.setattr(batch, "run_chunk", interrupted_after_two)
    assert main([*BASE, "--chunk-size", "1", "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert f"2 of 6 episodes are kept in {out / batch.JOURNAL}" in err, err
    assert f"--resume {out}" in err
    _plan, done = batch.read_journal(out / batch.JOURNAL)
    assert [r.index for r in done] == [0, 1]

    ran = []

    def counting(chunk, settings):
        ran.extend(job.index for job in chunk)
        return original(chunk, settings)

    monkeypatch.setattr(batch, "run_chunk", counting)
    # No plan options: they are taken from the journal; another chunk size does not change the rows.
    assert main(["bench", "--resume", str(out), "--chunk-size", "4", "--jobs", "1"]) == 0
    assert sorted(ran) == [2, 3, 4, 5]
    assert "2 of 6 episodes are done, running the other 4" in capsys.readouterr().err
    assert without_wall_time(read_csv(out / "runs.csv")) == without_wall_time(
        read_csv(reference / "runs.csv")
    )
    assert (out / "summary.csv").exists() and json.loads((out / "bench.json").read_text())["resumed"] == 2

    # Resuming a finished batch runs nothing; the journal line of a killed write is skipped and re-run.
    with open(out / batch.JOURNAL, "a", encoding="utf-8") as f:
        f.write('{"type":"episode","index":')
    ran.clear()
    assert main(["bench", "--resume", str(out)]) == 0
    assert ran == []


def test_resume_refuses_other_options_naming_each_difference(tmp_path, capsys):
    out = tmp_path / "out"
    assert main([*BASE, "--out", str(out)]) == 0
    capsys.readouterr()
    argv = [a if a != "3" else "4" for a in BASE]  # --seeds 4
    argv[argv.index("--max-steps") + 1] = "31"
    assert main([*argv, "--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--resume {out}: the options differ from the recorded batch's" in err
    assert "--seeds/--seed-start: [0, 1, 2, 3] now, [0, 1, 2] recorded" in err
    assert "--max-steps: 31 now, 30 recorded" in err
    assert "--strategies" not in err


def test_resume_of_a_folder_without_a_journal_is_refused(tmp_path, capsys):
    assert main(["bench", "--resume", str(tmp_path)]) == 2
    assert f"--resume {tmp_path}: no bench journal (episodes.jsonl) there" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "started", "message"),
    [
        (["--jobs", "1000"], 2, "--jobs 1000 capped at 2 (2 cores available); --force-jobs starts 1000"),
        (
            ["--jobs", "1000", "--seeds", "1"],
            1,
            "--jobs 1000 capped at 1 (1 episodes to run); --force-jobs starts 1000",
        ),
        (["--jobs", "3", "--force-jobs"], 3, None),
        (["--jobs", "2"], 2, None),
    ],
)
def test_jobs_are_capped_at_the_episodes_and_the_cores_unless_forced(
    tmp_path, monkeypatch, capsys, extra, started, message
):
    seen = {}

    def fake_execute(chunks, settings, *, jobs, dask, on_chunk):
        seen["jobs"] = jobs
        results = [batch.run_job(job, settings) for chunk in chunks for job in chunk]
        on_chunk(results)
        return results

    monkeypatch.setattr(batch, "available_cores", lambda: 2)
    monkeypatch.setattr(batch, "execute", fake_execute)
    argv = [a for a in BASE if a not in ("--jobs", "1")] + ["--max-steps", "5"]
    if "--seeds" in extra:
        argv[argv.index("--seeds") + 1] = "1"
        argv[argv.index("--conditions") + 1] = "fog"
        extra = extra[:2]
    assert main([*argv, *extra, "--out", str(tmp_path)]) == 0
    assert seen["jobs"] == started
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "capped" in line]
    if message is None:
        assert lines == []
    else:
        assert lines == [f"treasurehunt: {message}"], err


def test_a_killed_batch_keeps_its_finished_episodes_and_resumes_to_the_same_rows(tmp_path):
    argv = [a for a in BASE if a != "--no-figures"]
    argv[argv.index("--seeds") + 1] = "6"
    argv[argv.index("--max-steps") + 1] = "400"
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", *argv, "--chunk-size", "1", "--no-figures", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    journal = out / batch.JOURNAL
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.read_text().count('"type":"episode"') >= 2:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    _, done = batch.read_journal(journal)
    assert 2 <= len(done) < 12, "the batch finished before it could be killed"
    assert not (out / "runs.csv").exists()

    assert main(["bench", "--resume", str(out)]) == 0
    reference = tmp_path / "reference"
    assert main([*argv, "--no-figures", "--out", str(reference)]) == 0
    assert without_wall_time(read_csv(out / "runs.csv")) == without_wall_time(
        read_csv(reference / "runs.csv")
    )
    assert json.loads((out / "bench.json").read_text())["resumed"] == len(done)
