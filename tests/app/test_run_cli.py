"""The CLI run for real, as a subprocess, the way a researcher would."""

import json
import subprocess
import sys

import pytest


def cli(*args, check=True):
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, check=False
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_run_writes_a_log_that_replays_to_the_same_metrics(tmp_path):
    log = tmp_path / "some.jsonl"
    first = cli(
        "run",
        "--scenario",
        "webots-a",
        "--condition",
        "fog",
        "--seed",
        "1",
        "--strategy",
        "script",
        "--log",
        str(log),
        "--json",
        "--max-steps",
        "600",
    )
    metrics = json.loads(first.stdout)
    assert (
        metrics["scenario"] == "webots-a-15"
        and metrics["steps"] == 600
        and metrics["end_reason"] == "stopped"
    )
    replay_log = tmp_path / "replay.jsonl"
    second = cli(
        "run",
        "--scenario",
        "webots-a",
        "--condition",
        "fog",
        "--seed",
        "1",
        "--strategy",
        "replay",
        "--replay",
        str(log),
        "--log",
        str(replay_log),
        "--json",
        "--max-steps",
        "600",
    )
    again = json.loads(second.stdout)
    assert {k: v for k, v in again.items() if k != "strategy"} == {
        k: v for k, v in metrics.items() if k != "strategy"
    }
    a = log.read_text().splitlines()[1:]
    b = replay_log.read_text().splitlines()[1:]
    assert a == b


def test_run_prints_a_table():
    out = cli("run", "--scenario", "lab-1", "--strategy", "script", "--max-steps", "50").stdout
    lines = dict(line.split(None, 1) for line in out.splitlines())
    assert lines["scenario"] == "lab-1" and lines["steps"] == "50" and "eta_v" in lines


@pytest.mark.parametrize(
    "args,message",
    [
        (["run", "--scenario", "webots-z", "--strategy", "script"], "unknown scenario 'webots-z'"),
        (
            ["run", "--scenario", "lab-1", "--strategy", "script", "--condition", "smog"],
            "unknown condition term 'smog'",
        ),
        (["run", "--scenario", "lab-1", "--strategy", "teleport"], "unknown strategy 'teleport'"),
        (["run", "--scenario", "lab-1", "--strategy", "replay"], "strategy 'replay' needs a log"),
        (
            ["run", "--scenario", "lab-1", "--strategy", "replay", "--replay", "missing.jsonl"],
            "missing.jsonl",
        ),
    ],
)
def test_bad_input_gives_a_clear_error(args, message):
    proc = cli(*args, check=False)
    assert proc.returncode == 2
    assert proc.stderr.startswith("treasurehunt: error: ") and message in proc.stderr
    assert "Traceback" not in proc.stderr


def test_scenario_list_show_generate(tmp_path):
    listing = cli("scenario", "list").stdout
    assert "webots-a-15" in listing and "(also: webots-a)" in listing and "lab-3" in listing
    shown = cli("scenario", "show", "matlab-2", "--png", str(tmp_path / "m2.png")).stdout
    assert "20 m × 20 m" in shown and "observable   all targets" in shown
    assert (tmp_path / "m2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    full = json.loads(cli("scenario", "show", "lab-1", "--json").stdout)
    assert full["format"] == "treasurehunt-scenario/1" and len(full["targets"]) == 6
    out = tmp_path / "gen.json"
    cli(
        "scenario",
        "generate",
        "--seed",
        "7",
        "--targets",
        "9",
        "--rows",
        "1",
        "--cols",
        "2",
        "--out",
        str(out),
    )
    data = json.loads(out.read_text())
    assert data["id"] == "rooms-s7-r9" and len(data["targets"]) == 9
    shown = cli("scenario", "show", str(out)).stdout
    assert "targets      9" in shown
    again = cli("scenario", "generate", "--seed", "7", "--targets", "9", "--rows", "1", "--cols", "2").stdout
    assert json.loads(again) == data  # seeded: the same world again
    other = json.loads(
        cli("scenario", "generate", "--seed", "8", "--targets", "9", "--rows", "1", "--cols", "2").stdout
    )
    assert other["workspace"] != data["workspace"] or other["targets"] != data["targets"]
    proc = cli("scenario", "generate", "--seed", "1", "--targets", "0", check=False)
    assert proc.returncode == 2 and "--targets must be from 1 to 100, got 0" in proc.stderr


@pytest.mark.parametrize("family,width_m,height_m", [("corridor", 40.0, 11.0), ("maze", 18.0, 18.0)])
def test_scenario_generate_families(family, width_m, height_m, tmp_path, capsys):
    from app.cli import main

    out = tmp_path / f"{family}.json"
    argv = ["scenario", "generate", "--family", family, "--seed", "4", "--targets", "12"]
    assert main([*argv, "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["id"] == f"{family}-s4-r12" and len(data["targets"]) == 12
    assert (data["workspace"]["width_m"], data["workspace"]["height_m"]) == (width_m, height_m)
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out) == data  # seeded: the same world again
    # the rooms family's shape options are refused with the others, not silently ignored
    assert main([*argv, "--rows", "2", "--height", "20"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (
        f"treasurehunt: error: --rows, --height: only for --family rooms; the {family} family has fixed "
        "dimensions"
    )


def test_scenario_generate_family_is_checked():
    proc = cli("scenario", "generate", "--family", "cave", "--seed", "1", "--targets", "3", check=False)
    assert proc.returncode == 2 and "invalid choice: 'cave'" in proc.stderr and "Traceback" not in proc.stderr
    rooms = json.loads(
        cli("scenario", "generate", "--family", "rooms", "--seed", "7", "--targets", "5").stdout
    )
    assert rooms == json.loads(cli("scenario", "generate", "--seed", "7", "--targets", "5").stdout)


def test_output_files_go_into_folders_created_for_them(tmp_path):
    from app.cli import main

    log = tmp_path / "new" / "deeper" / "a.jsonl"
    png = tmp_path / "figs" / "lab2.png"
    generated = tmp_path / "worlds" / "mine.json"
    argv = ["run", "--scenario", "lab-1", "--strategy", "wall-follow", "--max-steps", "5", "--log", str(log)]
    assert main(argv) == 0
    assert main(["scenario", "show", "lab-2", "--png", str(png)]) == 0
    assert main(["scenario", "generate", "--seed", "3", "--targets", "4", "--out", str(generated)]) == 0
    assert log.stat().st_size > 0 and png.stat().st_size > 0 and generated.stat().st_size > 0
    (tmp_path / "file").write_text("x")
    assert (
        main(
            ["run", "--scenario", "lab-1", "--strategy", "wall-follow", "--log", str(tmp_path / "file" / "a")]
        )
        == 2
    )
