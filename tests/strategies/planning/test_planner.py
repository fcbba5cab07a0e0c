"""The §Money planners as strategies: what they read, classify and skip; the faithful and exploring idle
behaviours; a target that can be seen but not reached; the greedy read-everything agent; parameters."""

from __future__ import annotations

import json
import math
from importlib import resources

import numpy as np
import pytest

from sim.episode import Episode
from sim.log import MemoryLog
from sim.runner import run_episode
from sim.scenario import load_scenario, parse_scenario
from strategies.params import load_params, save_params
from strategies.planning.planner import PlannerParams
from strategies.registry import make_strategy
from strategies.targets import TargetInteraction
from testkit.stuck import stuck_report

PLANNERS = ["prm", "cells", "prm-explore", "cells-explore"]


def _room_scenario():
    """10 m × 10 m, agent at (2, 2) facing (7, 7). Target `inside` sits in a closed room whose only
    opening is a 0.2 m slit on the line of sight — seen, never reached by a 0.25 m body. Two targets in
    the open, `far` out of sight at first."""
    data = json.loads((resources.files("sim") / "scenarios" / "human-study.json").read_text())
    walls = [
        ("bottom-a", [[5.0, 6.4], [6.35, 6.4], [6.35, 6.5], [5.0, 6.5]]),
        ("bottom-b", [[6.55, 6.4], [9.0, 6.4], [9.0, 6.5], [6.55, 6.5]]),
        ("left", [[5.0, 6.5], [5.1, 6.5], [5.1, 9.0], [5.0, 9.0]]),
        ("top", [[5.0, 9.0], [9.0, 9.0], [9.0, 9.1], [5.0, 9.1]]),
        ("right", [[8.9, 6.5], [9.0, 6.5], [9.0, 9.0], [8.9, 9.0]]),
    ]
    data["id"] = "room-test"
    data["workspace"]["obstacles"] = [{"id": i, "vertices_m": v} for i, v in walls]
    data["agent"]["start_pose"] = {"x_m": 2.0, "y_m": 2.0, "theta_deg": 45.0}
    data["targets"] = [
        {"id": "inside", "position_m": [7.0, 7.0]},
        {"id": "left", "position_m": [3.0, 6.0]},
        {"id": "right", "position_m": [6.0, 3.0]},
        {"id": "far", "position_m": [1.0, 9.0]},
    ]
    return parse_scenario(data, "<room-test>")


def _run(name, scenario, condition, *, known_map, steps, seed=1):
    strategy = make_strategy(name)
    log = MemoryLog()
    run_episode(Episode(scenario, condition, seed, known_map=known_map), strategy, log=log, max_steps=steps)
    return strategy, [r for r in log.rows if r["type"] == "step"]


def _distance(steps) -> float:
    xy = np.array([r["pose"][:2] for r in steps])
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


@pytest.mark.parametrize("known_map", [True, False])
@pytest.mark.parametrize("name", ["prm", "cells"])
def test_a_target_seen_through_a_slit_is_planned_around_and_the_others_are_read(name, known_map):
    strategy, steps = _run(name, _room_scenario(), "money=4", known_map=known_map, steps=900)
    assert "inside" in strategy.targets_  # detected …
    observed = [r["test"]["target"] for r in steps if r["test"] and r["test"]["kind"] == "observe"]
    assert "inside" not in observed  # … but never read: no pose of it can be reached
    assert {"left", "right"} <= set(observed)
    assert all(r["outcome"]["accepted"] for r in steps if r["outcome"])  # no refused decision
    assert steps[-1]["J"] <= 4
    assert not any(r["contact"] for r in steps)


@pytest.mark.parametrize("name", ["prm", "cells"])
def test_labels_are_the_posterior_argmax_and_reads_stay_within_the_budget(name):
    scenario = load_scenario("human-study")
    _, steps = _run(name, scenario, "money=12", known_map=True, steps=700)
    episode = Episode(scenario, "money=12", 1)
    posterior = TargetInteraction(episode.task).posterior
    revealed: dict[str, list[str]] = {}
    labels = 0
    for r in steps:
        test, out = r["test"], r["outcome"]
        if not test or not out["accepted"]:
            continue
        if test["kind"] == "observe":
            revealed.setdefault(test["target"], []).append(out["value"])
        else:
            p = posterior(tuple(revealed.get(test["target"], ())))
            assert out["label"] == scenario.model.class_variable.values[int(np.argmax(p))]
            labels += 1
    assert labels >= 4 and steps[-1]["J"] == 12  # the budget is used, and what is read is classified
    assert sum(map(len, revealed.values())) == 12


def _turned_rad(steps) -> float:
    theta = np.array([r["pose"][2] for r in steps])
    return float(np.abs((np.diff(theta) + np.pi) % (2 * np.pi) - np.pi).sum())


@pytest.mark.parametrize("name", ["prm", "cells"])
def test_with_nothing_detected_the_faithful_planner_turns_once_and_waits(name):
    scenario = _room_scenario()  # under fog (1 m) no target is in view from the start
    strategy, log = make_strategy(name), MemoryLog()
    run_episode(Episode(scenario, "fog", 1, known_map=False), strategy, log=log, max_steps=300)
    steps = [r for r in log.rows if r["type"] == "step"]
    assert not strategy.targets_
    modes = [r["mode"] for r in steps]
    assert set(modes) == {"plan-scan", "plan-wait"}
    first_wait = modes.index("plan-wait")
    assert set(modes[first_wait:]) == {"plan-wait"}  # one scan, then still for good
    assert _turned_rad(steps) == pytest.approx(2 * np.pi, abs=0.2)  # a full turn, not more
    assert _distance(steps) == pytest.approx(0.0, abs=1e-9)
    assert stuck_report(log.rows).problems(idle_by_design=True) == []  # turning once is not spinning


def test_with_nothing_detected_the_explorer_moves():
    scenario = _room_scenario()
    _, steps = _run("prm-explore", scenario, "fog", known_map=False, steps=200)
    assert "plan-explore" in {r["mode"] for r in steps}
    assert _distance(steps) > 2.0


@pytest.mark.parametrize("name", PLANNERS)
def test_a_planner_repeats_itself_under_a_seed(name):
    scenario = load_scenario("webots-a-7")
    _, a = _run(name, scenario, "money", known_map=False, steps=300, seed=4)
    _, b = _run(name, scenario, "money", known_map=False, steps=300, seed=4)
    assert a == b


def test_the_greedy_agent_reads_every_feature_until_the_money_runs_out():
    scenario = load_scenario("human-study")
    n = scenario.model.n_features
    for condition, budget in (("none", math.inf), ("money=5", 5)):
        _, steps = _run("greedy-read-all", scenario, condition, known_map=False, steps=600)
        reads: dict[str, int] = {}
        for r in steps:
            test, out = r["test"], r["outcome"]
            if test and out["accepted"] and test["kind"] == "observe":
                reads[test["target"]] = reads.get(test["target"], 0) + 1
            elif test and out["accepted"]:
                assert reads.get(test["target"], 0) == n or r["J"] == budget
        assert steps[-1]["J"] == min(budget, steps[-1]["J"]) and steps[-1]["J"] > 0


def test_parameters_load_from_json_and_bad_values_are_refused(tmp_path):
    params = PlannerParams(w_D=0.05, n_samples=200, replan_time_limit_s=0.2, observe_radius_fracs=(0.5,))
    path = tmp_path / "prm.json"
    save_params("prm", params, path)
    assert load_params("prm", PlannerParams, path) == params
    strategy = make_strategy("cells", params_file=None, params={"w_J": 0.0, "k_neighbors": 4})
    assert strategy.params["w_J"] == 0.0 and strategy.params["k_neighbors"] == 4
    with pytest.raises(ValueError, match=r"n_samples must be >= 1, got 0"):
        PlannerParams(n_samples=0)
    with pytest.raises(ValueError, match=r"w_D must be >= 0, got -1"):
        PlannerParams(w_D=-1.0)
    with pytest.raises(ValueError, match=r"observe_radius_fracs .*\(1.5,\)"):
        PlannerParams(observe_radius_fracs=(1.5,))


def _enclosure_scenario():
    """8 m × 6 m; in the east half a 3 m × 3 m enclosure whose only opening is a 0.2 m slit facing the
    start: its target `t1` is seen through the slit and never reached, the frontier inside it neither."""
    from tests.sim.conftest import make_scenario

    def rect(x0, y0, x1, y1):
        return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]

    walls = [
        rect(4.5, 1.5, 7.5, 1.6),
        rect(4.5, 4.4, 7.5, 4.5),
        rect(7.4, 1.6, 7.5, 4.4),
        rect(4.5, 1.6, 4.6, 2.9),
        rect(4.5, 3.1, 4.6, 4.4),
    ]
    return make_scenario(
        width=8.0, height=6.0, targets=((6.0, 3.0), (1.5, 5.0)), obstacles=walls, start=(1.0, 3.0, 0.0)
    )


@pytest.mark.parametrize("condition", ["none", "fog"])
def test_the_explorer_does_not_stand_or_spin_with_a_target_left(condition):
    """prm-explore used to stand at a gap it could see through, or turn in place once no frontier was
    left, for the rest of the run with a target unclassified (here: 259 s of 300 from t = 41 s in the
    clear, 166 s under fog). A frontier goal it makes no progress toward is banned; with no frontier
    left it classifies what it has detected (t1, unreachable) or wanders."""
    from testkit.stuck import NO_PROGRESS_S

    log = MemoryLog()
    run_episode(
        Episode(_enclosure_scenario(), condition, 0), make_strategy("prm-explore"), log=log, max_steps=3000
    )
    report = stuck_report(log.rows)
    assert report.longest_no_progress_s < NO_PROGRESS_S, report.problems()
    steps = [r for r in log.rows if r["type"] == "step"]
    if condition == "none":  # both seen in the clear: both classified, the unreachable one at its prior
        assert report.classified == 2 and log.rows[-1]["reason"] == "all_classified"
    else:  # t1 is never within the fogged 1 m: the map is done, and it wanders to look again
        assert any(r["mode"] == "plan-wander" for r in steps)


def test_with_no_frontier_left_the_explorer_searches_only_every_explore_replan_steps(monkeypatch):
    """A closed room, its target behind a wall (never seen): the map is soon complete. The old explorer then
    searched the whole grid for a frontier at every step (and turned in place); now it looks again only
    every `explore_replan_steps`, and wanders meanwhile."""
    from strategies.occupancy import OccupancyGrid
    from tests.sim.conftest import make_scenario

    calls = []
    search = OccupancyGrid.nearest_frontier

    def counted(self, *args, **kwargs):
        found = search(self, *args, **kwargs)
        calls.append(found is None)
        return found

    monkeypatch.setattr(OccupancyGrid, "nearest_frontier", counted)
    wall = [[(3.0, 0.0), (3.1, 0.0), (3.1, 3.0), (3.0, 3.0)]]  # no door: the target's side is shut off
    scenario = make_scenario(
        width=6.0, height=3.0, targets=((4.5, 1.5),), obstacles=wall, start=(1.0, 1.0, 0.0)
    )
    _strategy, steps = _run("prm-explore", scenario, "fog", known_map=False, steps=1200)
    assert any(r["mode"] == "plan-wander" for r in steps)
    first_none = calls.index(True)  # the map is complete from here
    after = len(calls) - first_none
    idle = sum(r["mode"] in ("plan-explore", "plan-wander") for r in steps)
    assert after <= idle / PlannerParams().explore_replan_steps + 5


def test_the_explorers_incremental_free_space_plans_as_a_fresh_one_does(monkeypatch):
    """prm-explore re-plans on `GridFreeSpace`, which carries the last union over (for its wall time).
    With every build made afresh instead, the episode must be the same, row for row."""
    from strategies.planning import roadmap as rm
    from testkit.stuck import PILLAR_WORLDS, pillar_scenario

    scenario = pillar_scenario(PILLAR_WORLDS[0])
    builds = []
    build = rm.GridFreeSpace.build

    def counted(self, states):
        builds.append(self._last is not None)
        return build(self, states)

    monkeypatch.setattr(rm.GridFreeSpace, "build", counted)
    _, incremental = _run("prm-explore", scenario, "none", known_map=False, steps=1500)
    assert sum(builds) >= 5  # it did carry builds over

    def fresh(self, states):
        self._occ = self._obstacles = self._last = None
        return build(self, states)

    monkeypatch.setattr(rm.GridFreeSpace, "build", fresh)
    _, fresh_steps = _run("prm-explore", scenario, "none", known_map=False, steps=1500)
    assert incremental == fresh_steps
