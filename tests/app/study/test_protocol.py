import json

import pytest

from app.study.protocol import ProtocolError, load_protocol, parse_protocol, parse_protocol_text


def demo() -> dict:
    return load_protocol("demo").to_document()


def test_the_shipped_protocols_follow_the_paper_and_the_demo_is_short():
    paper = load_protocol("paper")
    passive = [s for s in paper.steps if s.kind == "passive"]
    assert [(s.phase, s.blocks, s.trials, s.feedback) for s in passive] == [
        ("training", 1, 240, True),
        ("test", 2, 120, False),
    ]
    assert {g.name: g.passive_test_deadline_ms for g in paper.groups} == {
        "none": 2000,
        "moderate": 750,
        "intense": 500,
    }
    (training,) = [s for s in paper.steps if s.kind == "active_training"]
    assert training.trials == 100
    (active,) = [s for s in paper.steps if s.kind == "active"]
    assert [(t.condition, t.horizon_s) for t in active.conditions] == [
        ("none", 600),
        ("money", 600),
        ("fog", 600),
    ]
    assert active.conditions[1].budget == 30 and active.scenario == "human-study" and not active.feedback
    d = load_protocol("demo")
    seconds = sum(s.trials * 2 * s.blocks for s in d.steps if s.kind == "passive")
    seconds += sum(t.horizon_s for s in d.steps if s.kind == "active" for t in s.conditions)
    assert seconds <= 120


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["steps"].pop(0), "steps.0 must be the consent step"),
        (lambda d: d["steps"][3].update(trials=0), "steps.3.trials"),
        (lambda d: d["steps"][3].update(deadline_ms=-5), "deadline_ms"),
        (lambda d: d["steps"][3].update(colour="red"), "steps.3.colour"),
        (lambda d: d["steps"][8]["conditions"][0].update(condition="rain"), "steps.8.conditions.0.condition"),
        (lambda d: d["steps"][8]["conditions"][0].update(budget=3), "budget is set only for a money trial"),
        (
            lambda d: d["steps"][8].update(scenario="atlantis"),
            "steps.8.scenario: unknown scenario 'atlantis'",
        ),
        (lambda d: d.update(groups=[]), "groups"),
        (lambda d: d.update(assignment="alphabetical"), "assignment"),
        (
            lambda d: d.update(max_interruptions=-1),
            "max_interruptions: Input should be greater than or equal to 0",
        ),
        (lambda d: d.update(max_interruptions="many"), "max_interruptions: Input should be a valid integer"),
        (lambda d: d["groups"].append(dict(d["groups"][0])), "group names must differ"),
    ],
)
def test_a_bad_protocol_is_refused_naming_the_field(change, message):
    doc = demo()
    change(doc)
    with pytest.raises(ProtocolError, match=message) as info:
        parse_protocol(doc, "mine.json")
    assert str(info.value).startswith("mine.json: ")


def test_the_interruptions_before_the_export_warns_default_to_three():
    assert load_protocol("paper").max_interruptions == load_protocol("demo").max_interruptions == 3
    assert parse_protocol(demo() | {"max_interruptions": 0}).max_interruptions == 0


def test_yaml_is_read_too_and_unknown_files_say_what_is_shipped(tmp_path):
    import yaml

    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(demo()))
    assert load_protocol(path).id == "demo"
    assert parse_protocol_text(json.dumps(demo())).id == "demo"
    with pytest.raises(ProtocolError, match="shipped protocols: paper, demo"):
        load_protocol(tmp_path / "nope.json")
