"""`treasurehunt run --strategy replay`: partial, header-only, empty, binary and missing logs, the log's
seed, and the options `run` refuses (--max-steps < 1, --replay with another strategy)."""

import json
import subprocess
import sys

import pytest

from app.cli import main
from sim.log import read_log

RUN = ["run", "--scenario", "lab-1", "--condition", "fog"]


@pytest.fixture(scope="module")
def full_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("logs") / "full.jsonl"
    assert main([*RUN, "--strategy", "script", "--seed", "3", "--max-steps", "40", "--log", str(path)]) == 0
    return path


def test_a_log_killed_mid_episode_replays_to_its_last_step_and_says_so(full_log, tmp_path, capsys):
    capsys.readouterr()
    partial = tmp_path / "partial.jsonl"
    lines = full_log.read_text().splitlines(keepends=True)
    partial.write_text("".join(lines[:26]))  # header and 25 steps, no end row: the run was killed
    again = tmp_path / "again.jsonl"
    code = main([*RUN, "--strategy", "replay", "--replay", str(partial), "--log", str(again), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    metrics = json.loads(out)
    assert metrics["steps"] == 25 and metrics["end_reason"] == "stopped" and metrics["seed"] == 3
    assert f"the source log {partial} was incomplete" in err
    assert "played its 25 steps" in err and "Traceback" not in err
    replayed = read_log(again)
    assert replayed.end["reason"] == "stopped" and len(replayed.steps) == 25
    original = read_log(full_log)
    assert [r["pose"] for r in replayed.steps] == [r["pose"] for r in original.steps[:25]]


def test_a_complete_log_replays_under_its_own_seed_without_a_warning(full_log, capsys):
    capsys.readouterr()
    assert main([*RUN, "--strategy", "replay", "--replay", str(full_log), "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["seed"] == 3 and json.loads(out)["steps"] == 40
    assert "incomplete" not in err


def test_a_different_seed_is_refused_naming_both(full_log, capsys):
    capsys.readouterr()
    assert main([*RUN, "--strategy", "replay", "--replay", str(full_log), "--seed", "4"]) == 2
    err = capsys.readouterr().err
    assert f"--seed 4 differs from the seed of the log {full_log} (3)" in err, err
    assert main([*RUN, "--strategy", "replay", "--replay", str(full_log), "--seed", "3", "--json"]) == 0


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("header", "header-only log (the run stopped before its first step)"),
        (b"", "empty log (the run wrote nothing)"),
        (b"\x89PNG\r\n\x1a\n\xff\xfe\x00binary", "not UTF-8 text"),
        (None, "no such log file"),
    ],
)
def test_unplayable_logs_are_refused_naming_the_file(full_log, tmp_path, capsys, content, message):
    path = tmp_path / "source.jsonl"
    if content == "header":
        path.write_text(full_log.read_text().splitlines(keepends=True)[0])
    elif content is not None:
        path.write_bytes(content)
    capsys.readouterr()
    assert main([*RUN, "--strategy", "replay", "--replay", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"treasurehunt: error: --replay {path}: {message}"), err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("value", ["0", "-3"])
def test_run_refuses_max_steps_below_one(value, capsys):
    assert main([*RUN, "--strategy", "script", "--max-steps", value]) == 2
    assert f"--max-steps must be >= 1, got {value}" in capsys.readouterr().err


def test_run_refuses_replay_with_another_strategy(full_log):
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", *RUN, "--strategy", "script", "--replay", str(full_log)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr == (
        f"treasurehunt: error: --replay {full_log} is for --strategy replay, not --strategy 'script'\n"
    )
    assert proc.stdout == ""


def test_a_study_hunt_replays_from_its_drawn_start_and_under_its_horizon(tmp_path, capsys):
    import dataclasses

    from sim.episode import Episode
    from sim.log import JsonlWriter
    from sim.runner import run_episode
    from sim.scenario import load_scenario, with_random_start
    from strategies.registry import make_strategy

    # as app.live.participants.Hunt builds a study hunt: the protocol's start region, the trial's horizon
    shipped = load_scenario("human-study")
    hunt = dataclasses.replace(
        shipped,
        start_region=with_random_start(shipped).start_region,
        limits=dataclasses.replace(shipped.limits, horizon_s=2.0),
    )
    logged = tmp_path / "hunt.jsonl"
    with JsonlWriter(logged) as writer:
        run_episode(Episode(hunt, "fog", 5), make_strategy("script"), log=writer)
    again = tmp_path / "again.jsonl"
    argv = ["run", "--scenario", "human-study", "--condition", "fog", "--strategy", "replay"]
    capsys.readouterr()
    assert main([*argv, "--replay", str(logged), "--log", str(again)]) == 0, capsys.readouterr().err
    original, replayed = read_log(logged), read_log(again)
    assert original.header["start_pose"] != list(shipped.start_pose)
    assert replayed.header["start_pose"] == original.header["start_pose"]
    assert [r["pose"] for r in replayed.steps] == [r["pose"] for r in original.steps]
    assert replayed.end["reason"] == "time_up" and len(replayed.steps) == 20
