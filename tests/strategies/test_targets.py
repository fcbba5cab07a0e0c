import math

import pytest

from sim.episode import Episode
from sim.interface import Action, Classify, Observe
from strategies.targets import InteractParams, Pursuit, TargetInteraction, unclassified
from tests.sim.conftest import make_scenario


def episode(condition="none", **kwargs):
    kwargs.setdefault("targets", ((2.0, 1.0), (4.0, 3.0)))
    ep = Episode(make_scenario(**kwargs), condition, 3)
    return ep, ep.reset()


def test_interaction_observes_until_confident_then_classifies_by_the_posterior():
    ep, obs = episode()
    pi = TargetInteraction(ep.task, InteractParams(stop_confidence=0.999))
    target = pi.candidate(obs)
    assert target.id == "t1"
    decisions = []
    while True:
        d = pi.decide(obs, pi.candidate(obs))
        decisions.append(d)
        obs = ep.step(Action(0.0, 0.0, d)).observation
        if isinstance(d, Classify):
            break
    assert [type(d) for d in decisions] == [Observe, Observe, Observe, Classify]  # 0.999 is never reached
    p = pi.posterior(obs.revealed["t1"])
    assert decisions[-1].label == ep.scenario.model.class_variable.values[int(p.argmax())]
    assert pi.candidate(obs) is None  # classified targets are done


def test_interaction_stops_early_when_confident_or_out_of_budget():
    ep, obs = episode()
    assert isinstance(
        TargetInteraction(ep.task, InteractParams(stop_confidence=0.5)).decide(obs, obs.visible[0]), Classify
    )  # the prior 0.5 is already enough
    ep2, obs2 = episode("money=1")
    pi = TargetInteraction(ep2.task, InteractParams(stop_confidence=1.0))
    obs2 = ep2.step(Action(0, 0, pi.decide(obs2, obs2.visible[0]))).observation
    assert obs2.budget_left == 0
    assert isinstance(pi.decide(obs2, obs2.visible[0]), Classify)
    capped = TargetInteraction(ep.task, InteractParams(stop_confidence=1.0, max_features_per_target=1))
    obs = ep.step(Action(0, 0, capped.decide(obs, obs.visible[0]))).observation
    assert isinstance(capped.decide(obs, obs.visible[0]), Classify)


def test_pursuit_brings_a_target_into_the_active_view():
    ep, obs = episode(targets=((4.5, 3.0),), start=(1.0, 1.0, 0.0))
    pursuit = Pursuit(ep.task)
    for _ in range(200):
        todo = unclassified(obs)
        assert todo, "the target should stay in view while pursued"
        if todo[0].in_active:
            break
        v, w = pursuit.motion(todo[0])
        obs = ep.step(Action(v, w)).observation
    assert obs.visible[0].in_active
    assert obs.visible[0].range_m <= ep.task.active.radius_m
    assert abs(obs.visible[0].bearing_rad) <= math.radians(30)


def test_pursuit_turns_in_place_when_close_but_off_axis():
    ep, _ = episode()
    pursuit = Pursuit(ep.task)
    from sim.interface import VisibleTarget

    v, w = pursuit.motion(VisibleTarget("t", 0.5, 1.2, False))
    assert v == 0.0 and w == pytest.approx(ep.task.agent.max_turn_rate_radps)


@pytest.mark.parametrize("strategy", ["adaptive-switch", "wall-follow", "frontier"])
def test_money_changes_the_heuristics_only_where_the_budget_binds(strategy):
    """Money leaves N_v unchanged for the heuristics (issue 27's sweep: only J differed). That is the
    model: π_I stops reading at its confidence or when the budget is spent, and classifying costs nothing,
    so a budget changes what is read, never whether a target is classified. With a budget the run never
    reaches, the episode is the clear one step for step; with a tight one, reading stops at R and every
    later target is classified without a feature read, from the posterior it has."""
    from sim.log import MemoryLog
    from sim.runner import run_episode
    from sim.scenario import load_scenario
    from strategies.registry import make_strategy

    def steps(condition):
        log = MemoryLog()
        run_episode(Episode(load_scenario("webots-a-7"), condition, 3), make_strategy(strategy), log=log)
        return [r for r in log.rows if r["type"] == "step"]

    clear, loose = steps("none"), steps("money=1000")
    assert [(r["pose"], r["test"], r["outcome"]) for r in clear] == [
        (r["pose"], r["test"], r["outcome"]) for r in loose
    ]
    tight = steps("money=2")
    reads = [r for r in tight if r["test"] and r["test"]["kind"] == "observe" and r["outcome"]["accepted"]]
    assert len(reads) == 2 and tight[-1]["J"] == 2
    after = [r for r in tight if r["k"] > reads[-1]["k"] and r["test"]]
    assert after and all(r["test"]["kind"] == "classify" for r in after)
