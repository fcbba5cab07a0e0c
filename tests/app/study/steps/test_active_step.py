"""Step `active`: where a hunt starts, parsed once per protocol against its scenario."""

from __future__ import annotations

import math

import pytest

from app.study.protocol import ProtocolError, load_protocol, parse_protocol
from app.study.steps import active
from app.study.steps.active import ActiveStep


def _step(start_region) -> ActiveStep:
    return ActiveStep(
        kind="active", name="hunt", conditions=[{"condition": "fog"}], start_region=start_region
    )


def test_a_hunt_starts_anywhere_in_the_free_workspace_in_a_given_region_or_at_the_scenarios_start():
    from sim.scenario import load_scenario

    anywhere = active.start_region(_step("anywhere"))
    assert (anywhere.theta_min_rad, anywhere.theta_max_rad) == (-math.pi, math.pi)
    assert active.start_region(_step("fixed")) == load_scenario("human-study").start_region
    box = active.start_region(_step({"box_m": [1, 1, 3, 2], "theta_deg": [0, 90]}))
    assert set(box.vertices_m) == {(1, 1), (3, 1), (3, 2), (1, 2)}
    assert (box.theta_min_rad, box.theta_max_rad) == (0.0, pytest.approx(math.pi / 2))


def test_the_region_is_parsed_once_per_protocol(monkeypatch):
    calls = []
    real = active.start_region
    monkeypatch.setattr(active, "start_region", lambda step: calls.append(step) or real(step))
    step = _step("anywhere")
    assert step.hunts_start_region == step.hunts_start_region and len(calls) == 1


def test_a_region_outside_the_scenarios_workspace_is_refused_at_load_naming_the_field():
    doc = load_protocol("demo").to_document()
    i = next(i for i, s in enumerate(doc["steps"]) if s["kind"] == "active")
    doc["steps"][i]["start_region"] = {"box_m": [100, 100, 101, 101]}
    with pytest.raises(ProtocolError, match=rf"^mine.json: steps\.{i}\.start_region: "):
        parse_protocol(doc, "mine.json")
