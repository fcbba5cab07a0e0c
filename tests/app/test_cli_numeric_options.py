"""No numeric option of `run`, `bench` or `scenario generate` gives a traceback: NaN, infinity, negative,
huge and non-numeric values are refused with one line naming the option (exit 2), or succeed where that is
documented (huge seeds, step limits, chunk sizes; --jobs is capped; a fog radius or a budget beyond the
world). In process (fast) for every case, and as real subprocesses for a few.
"""

import subprocess
import sys

import pytest

from app.cli import main

VALUES = ("nan", "inf", "-5", "1e308", "99999999999999999999999", "abc")
HUGE_INT = "99999999999999999999999"

RUN = ["run", "--scenario", "lab-1", "--strategy", "script", "--max-steps", "5"]
BENCH = ["bench", "--scenarios", "lab-1", "--strategies", "script", "--seeds", "1", "--max-steps", "5"]
BENCH += ["--no-figures", "--jobs", "1"]
GENERATE = ["scenario", "generate", "--seed", "1", "--targets", "3"]

# (command, option) -> the values that succeed; every other value must exit 2.
SUCCEEDS = {
    ("run", "--seed"): {HUGE_INT},
    ("run", "--max-steps"): {HUGE_INT},
    ("run", "money="): {HUGE_INT},
    ("run", "fog="): {"1e308", HUGE_INT},
    ("bench", "--seed-start"): {HUGE_INT},
    ("bench", "--jobs"): {HUGE_INT},  # capped at the episodes and the cores, said on stderr
    ("bench", "--chunk-size"): {HUGE_INT},
    ("bench", "--max-steps"): {HUGE_INT},
    ("bench", "money="): {HUGE_INT},
    ("bench", "fog="): {"1e308", HUGE_INT},
    ("generate", "--seed"): {HUGE_INT},
}


def cases():
    for command, options in (
        ("run", ("--seed", "--max-steps", "time=", "money=", "fog=")),
        (
            "bench",
            ("--seeds", "--seed-start", "--jobs", "--chunk-size", "--max-steps", "time=", "money=", "fog="),
        ),
        ("generate", ("--seed", "--targets", "--rows", "--cols", "--width", "--height")),
    ):
        for option in options:
            for value in VALUES:
                yield command, option, value


def argv_for(command, option, value, tmp_path):
    # A 3 s horizon keeps the episodes short even when the step limit is huge.
    condition = f"{option}{value}" if option.endswith("=") else "time=3"
    if command == "run":
        argv = [*RUN, "--condition", condition]
    elif command == "bench":
        argv = [*BENCH, "--conditions", condition, "--out", str(tmp_path / "out")]
    else:
        argv = [*GENERATE, "--out", str(tmp_path / "world.json")]
    if not option.endswith("="):
        argv.append(f"{option}={value}")  # the = form, so that argparse reads "-5" and "-inf" as values
    return argv


def check(code, err, command, option, value):
    assert "Traceback" not in err, err
    if value in SUCCEEDS.get((command, option), ()):
        assert code == 0, err
        return
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("treasurehunt") and "error:" in lines[0], err
    named = f"'{option}{value}" if option.endswith("=") else option
    assert named in lines[0], err


@pytest.mark.parametrize(("command", "option", "value"), list(cases()))
def test_numeric_option_never_gives_a_traceback(command, option, value, tmp_path, capsys):
    argv = argv_for(command, option, value, tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    err = capsys.readouterr().err
    check(code, err, command, option, value)


@pytest.mark.parametrize(
    ("command", "option", "value"),
    [("run", "time=", "1e308"), ("generate", "--width", "nan"), ("generate", "--height", "-inf")],
)
def test_as_a_subprocess(command, option, value, tmp_path):
    argv = argv_for(command, option, value, tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", *argv], capture_output=True, text=True, check=False
    )
    check(proc.returncode, proc.stderr, command, option, value)
    assert proc.stdout == ""


def test_the_messages_say_what_is_allowed(tmp_path, capsys):
    expected = {
        ("run", "time=", "1e308"): "the horizon in seconds must be > 0 and <= 86400",
        ("run", "fog=", "nan"): "the fog radius in metres is not a number; it must be > 0",
        ("generate", "--width", "-5"): "--width must be > 0 and at most 200 m, got -5",
        ("generate", "--width", "inf"): "--width must be > 0 and at most 200 m, got inf",
        ("generate", "--seed", "-5"): "--seed must be a non-negative integer, got -5",
        ("bench", "--seeds", HUGE_INT): f"--seeds must be from 1 to 100000, got {HUGE_INT}",
    }
    for (command, option, value), message in expected.items():
        assert main(argv_for(command, option, value, tmp_path)) == 2
        assert message in capsys.readouterr().err


def test_a_parameter_files_range_error_names_the_file(tmp_path, capsys):
    path = tmp_path / "fitted.json"
    path.write_text('{"strategy": "adaptive-switch", "params": {"K": -1}}')
    argv = ["run", "--scenario", "lab-1", "--strategy", "adaptive-switch", "--max-steps", "5"]
    assert main([*argv, "--params", str(path)]) == 2
    assert (
        f"treasurehunt: error: {path}: AdaptiveSwitchParams.K must be >= 1, got -1" in capsys.readouterr().err
    )
    path.write_bytes(b"\xff\xfe\x00 not text")
    assert main([*argv, "--params", str(path)]) == 2
    assert f"treasurehunt: error: {path}: not UTF-8 text" in capsys.readouterr().err
