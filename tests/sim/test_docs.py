"""The complete example in docs/scenarios.md is a valid scenario and runs."""

import json
import re
from pathlib import Path

from sim.episode import Episode
from sim.reachability import reachability_report
from sim.scenario import parse_scenario

DOC = Path(__file__).resolve().parents[2] / "docs" / "scenarios.md"


def test_documented_example_is_valid_and_runs():
    block = re.search(r"```json\n(.*?)```", DOC.read_text(), re.S).group(1)
    sc = parse_scenario(json.loads(block), "docs/scenarios.md")
    assert sc.id == "two-rooms" and sc.n_targets == 4
    assert reachability_report(sc) == []
    assert sc.model.cpts["texture"].parents == ("class", "shape")
    ep = Episode(sc, "fog+money", 3)
    ep.reset()
    assert ep.truth[2].class_index == 0
    assert ep.truth[3].feature_indices[:2] == (1, 1)
