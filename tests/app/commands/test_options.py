"""app.commands.options: what each validator accepts and refuses, and that argparse answers a refused value
in one line naming the option (exit 2)."""

import argparse
import math

import pytest

from app.cli import main
from app.commands import options


@pytest.mark.parametrize(
    ("validator", "accepted", "refused"),
    [
        (options.positive_int, {"1": 1, "7": 7, "9" * 23: int("9" * 23)}, ["0", "-1", "1.5"]),
        (options.nonnegative_int, {"0": 0, "3": 3}, ["-1", "x", "", "nan"]),
        (options.positive_ints, {"20,80": [20, 80], "5": [5], "3,,4": [3, 4]}, ["0,2", "", ",", "a,1"]),
        (options.comma_separated, {"a, b,,c ": ["a", "b", "c"], "": []}, []),
        (options.open_unit_interval, {"0.5": 0.5, "1e-4": 1e-4}, ["0", "1", "1.5", "nan", "-0.1", "x"]),
        (options.number_at_least(0.2, "metres"), {"0.2": 0.2, "3": 3.0}, ["0.1", "inf", "nan", "x"]),
        (options.cue_validities, {"0.8,0.7": (0.8, 0.7), "0.5": (0.5,)}, ["1", "0.4", "0.8,zero", "nan", ""]),
    ],
)
def test_each_validator_accepts_its_range_and_refuses_the_rest(validator, accepted, refused):
    for text, value in accepted.items():
        assert validator(text) == value
    for text in refused:
        with pytest.raises(argparse.ArgumentTypeError):
            validator(text)


def test_positive_refuses_zero_and_nonnegative_accepts_it():
    with pytest.raises(argparse.ArgumentTypeError, match="must be >= 1, got '0'"):
        options.positive_int("0")
    assert options.nonnegative_int("0") == 0
    with pytest.raises(argparse.ArgumentTypeError, match="must be >= 0, got '-1'"):
        options.nonnegative_int("-1")
    with pytest.raises(argparse.ArgumentTypeError, match="must be an integer, got 'two'"):
        options.nonnegative_int("two")


def test_the_messages_say_what_is_allowed():
    with pytest.raises(argparse.ArgumentTypeError, match=r"must be a finite number >= 0\.2, got 'inf'"):
        options.number_at_least(0.2, "metres")("inf")
    with pytest.raises(argparse.ArgumentTypeError, match="must be a number of metres, got 'far'"):
        options.number_at_least(0.2, "metres")("far")
    with pytest.raises(argparse.ArgumentTypeError, match=r"validities must be in \[0\.5, 1\)"):
        options.cue_validities("0.9,1.0")
    with pytest.raises(argparse.ArgumentTypeError, match="expected integers >= 1"):
        options.positive_ints("0")
    assert math.isclose(options.open_unit_interval("0.999"), 0.999)


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["fit", "money", "x.jsonl", "--out", "o.json", "--bootstrap", "-1"], "argument --bootstrap"),
        (["fit", "money", "x.jsonl", "--out", "o.json", "--seed", "-1"], "argument --seed"),
        (["fit", "money", "x.jsonl", "--out", "o.json", "--reach-m", "0.1"], "argument --reach-m"),
        (["fit", "lag", "x.jsonl", "--out", "o.json", "--seed", "-1"], "argument --seed"),
        (["fit", "fog", "x.jsonl", "--out", "o.json", "--k-grid", "0,2"], "argument --k-grid"),
        (["fit", "fog", "x.jsonl", "--out", "o.json", "--lapse", "1.5"], "argument --lapse"),
        (["fit", "recover", "fog", "--out", "o", "--jobs", "0"], "argument --jobs"),
        (["fit", "recover", "passive", "--out", "o", "--seed", "-2"], "argument --seed"),
        (["fit", "recover", "passive", "--out", "o", "--validities", "0.8,zero"], "argument --validities"),
    ],
)
def test_a_refused_value_is_one_line_naming_the_option(argv, named, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err and "error:" in err, err
