import pytest

from sim.conditions import Condition
from sim.scenario import load_scenario


@pytest.mark.parametrize(
    "text,name,flags",
    [
        ("none", "none", (False, False, False)),
        ("fog", "fog", (False, False, True)),
        ("FOG+money", "money+fog", (False, True, True)),
        ("time+money+fog", "time+money+fog", (True, True, True)),
        ("time=120+money=10", "time=120+money=10", (True, True, False)),
    ],
)
def test_parse(text, name, flags):
    c = Condition.parse(text)
    assert (c.time, c.money, c.fog) == flags
    assert c.name == name
    assert Condition.parse(c.name) == c


def test_resolve_uses_the_scenario_unless_overridden():
    sc = load_scenario("human-study")
    assert Condition.parse("none").resolve(sc).horizon_s == 600.0
    assert Condition.parse("none").resolve(sc).budget is None
    assert Condition.parse("time").resolve(sc).horizon_s == 300.0
    assert Condition.parse("money").resolve(sc).budget == 30
    assert Condition.parse("money=5+fog=0.7").resolve(sc).budget == 5
    assert Condition.parse("fog=0.7").resolve(sc).fog_radius_m == 0.7
    assert Condition.parse("fog").resolve(sc).fog_radius_m == 1.0


@pytest.mark.parametrize(
    "text,match",
    [
        ("smog", r"unknown condition term 'smog' in 'smog'; expected none, time, money, fog"),
        ("fog+fog", r"condition term 'fog' given twice"),
        ("money=lots", r"condition term 'money=lots': the budget must be an integer"),
        ("time=-3", r"condition term 'time=-3': the horizon in seconds must be > 0"),
        ("", r"condition must be 'none' or terms like 'fog\+money', got ''"),
    ],
)
def test_bad_conditions(text, match):
    with pytest.raises(ValueError, match=match):
        Condition.parse(text)


@pytest.mark.parametrize(
    "text",
    ["fog=1e308", "money=99999999999999999999999", "fog=0.123456789+money=3", "time=86400", "time=1e-7"],
)
def test_the_name_parses_back_to_the_same_condition(text):
    condition = Condition.parse(text)
    assert len(condition.name.split("+")) == len(text.split("+"))
    assert Condition.parse(condition.name) == condition


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("fog=nan", r"'fog=nan': the fog radius in metres is not a number; it must be > 0"),
        ("fog=inf", r"'fog=inf': the fog radius in metres must be finite and > 0"),
        ("time=1e308", r"'time=1e308': the horizon in seconds must be > 0 and <= 86400"),
        ("money=1.5", r"'money=1.5': the budget must be an integer >= 0"),
    ],
)
def test_bad_values_say_what_is_allowed(text, message):
    with pytest.raises(ValueError, match=message):
        Condition.parse(text)
