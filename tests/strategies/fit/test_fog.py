"""strategies.fit.fog and the likelihoods it reads from the strategies: the heuristics' class probabilities
against the frequencies of their own sampled motions, the latent heuristic against the robot's mode labels,
K and the model recovered on short episodes, and the refusals."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from sim.episode import Episode
from sim.interface import Action
from sim.log import MemoryLog, parse_rows
from sim.runner import run_episode
from sim.scenario import load_scenario, with_random_start
from strategies.adaptive import AdaptiveSwitch, AdaptiveSwitchParams
from strategies.exploration import (
    FORWARD,
    MOTION_CLASSES,
    SPIN_LEFT,
    STILL,
    AreaCoverage,
    ForwardExploreParams,
    ForwardMotion,
    ForwardParams,
    RandomWalk,
    RandomWalkParams,
    WallFollow,
    forward_explore_strategy,
    motion_class,
)
from strategies.fit import fog
from tests.sim.conftest import make_scenario

ROOM = dict(width=5.0, height=4.0, targets=((4.8, 3.8),), obstacles=[])


def test_motion_classes_read_v_and_w_against_the_body_limits():
    assert motion_class(0.0, 0.0, 0.5, 1.5) == STILL
    assert motion_class(0.0, 0.5, 0.5, 1.5) == SPIN_LEFT
    assert motion_class(0.45, 0.1, 0.5, 1.5) == FORWARD  # a steering correction is still "forward"
    assert MOTION_CLASSES[motion_class(0.45, -1.0, 0.5, 1.5)] == "arc-right"
    assert MOTION_CLASSES[motion_class(-0.09, -1.5, 0.5, 1.5)] == "spin-right"  # the wall follower's back-off


def _calibration(make, steps=60, runs=150):
    """Sampled motions (the heuristic's own `motion`) against the class probabilities a second instance
    gives from the same observations: per class, the mean predicted probability and the frequency."""
    predicted = np.zeros(len(MOTION_CLASSES))
    seen = np.zeros(len(MOTION_CLASSES))
    for run in range(runs):
        ep = Episode(make_scenario(**ROOM, start=(2.5, 2.0, 0.0)), "fog", run)
        obs = ep.reset()
        actor, scorer = make(ep.task, np.random.default_rng(run)), make(ep.task, np.random.default_rng(0))
        actor.restart(obs)
        scorer.restart(obs)
        limits = (ep.task.agent.max_speed_mps, ep.task.agent.max_turn_rate_radps)
        for _ in range(steps):
            v, w = actor.motion(obs)
            c = motion_class(v, w, *limits)
            q = scorer.class_probabilities(obs)
            assert q.sum() == pytest.approx(1.0)
            predicted += q
            seen[c] += 1
            scorer.observe_class(obs, c)
            obs = ep.step(Action(v, w)).observation
    return predicted / predicted.sum(), seen / seen.sum()


@pytest.mark.parametrize(
    "make",
    [
        lambda task, rng: RandomWalk(task, RandomWalkParams(mean_leg_s=1.5), rng=rng),
        lambda task, rng: ForwardMotion(task, ForwardParams(turn_probability=0.08), rng=rng),
    ],
    ids=["random-walk", "forward"],
)
def test_class_probabilities_match_the_frequencies_of_the_heuristics_own_motions(make):
    predicted, seen = _calibration(make)
    assert seen[STILL] > 0.02 and seen[FORWARD] > 0.2  # the run has turns, stops and legs to check
    np.testing.assert_allclose(predicted, seen, atol=0.015)


def test_a_deterministic_heuristic_scores_one_for_its_own_motion_and_zero_otherwise():
    ep = Episode(make_scenario(**ROOM, start=(1.0, 0.5, 0.0)), "fog", 0)
    obs = ep.reset()
    for cls in (WallFollow, AreaCoverage):
        actor, scorer = cls(ep.task), cls(ep.task)
        actor.restart(obs)
        scorer.restart(obs)
        v, w = actor.motion(obs)
        c = motion_class(v, w, ep.task.agent.max_speed_mps, ep.task.agent.max_turn_rate_radps)
        twin = cls(ep.task)
        twin.restart(obs)
        assert scorer.action_probability(obs, c) == 1.0
        assert twin.action_probability(obs, (c + 1) % len(MOTION_CLASSES)) == 0.0


def _episodes(strategy, seeds, scenario="webots-a-7", condition="fog+time=150"):
    sc = load_scenario(scenario)
    out = []
    for seed in seeds:
        memory = MemoryLog()
        run_episode(Episode(sc, condition, seed), strategy, log=memory)
        out.append(fog.replay_episode(parse_rows(memory.rows), sc, f"seed {seed}"))
    return out


TRUE = AdaptiveSwitchParams(b=(0.2, 0.5, 0.3), K=47, gamma=0.4, beta=1.5)


@pytest.fixture(scope="module")
def adaptive_episodes():
    return _episodes(AdaptiveSwitch(TRUE), [1, 2])


@pytest.fixture(scope="module")
def forward_episodes():
    return _episodes(forward_explore_strategy(ForwardExploreParams(turn_probability=0.04)), [1, 2])


def test_replay_gives_back_the_observations_the_agent_had(adaptive_episodes):
    ep = adaptive_episodes[0]
    assert len(ep.observations) == len(ep.classes) == 1500
    assert [o.k for o in ep.observations[:3]] == [0, 1, 2] and ep.task.pose_frame == "odometry"


def test_the_latent_heuristic_agrees_with_the_logged_mode(adaptive_episodes):
    names = {1: "wall-follow", 2: "area-coverage", 3: "random-walk"}
    pairs = [(names[g], ep.modes[k]) for ep in adaptive_episodes for k, g in fog.latent_heuristics(ep, TRUE)]
    assert len(pairs) > 20
    assert sum(a == b for a, b in pairs) / len(pairs) >= 0.9


def test_the_true_K_is_proposed_and_wins_off_the_grid(adaptive_episodes):
    fit = fog.fit_adaptive(adaptive_episodes, k_grid=(25, 100))
    assert fit.params.K == TRUE.K  # 47 is on neither grid point: the proposal found it
    profile = dict(fit.k_profile)
    assert profile[TRUE.K] == max(profile.values()) and profile[TRUE.K] > profile[25] + 50
    assert fit.params.b[0] == pytest.approx(1 / 3)  # b1 is not identifiable: written as 1/3
    assert sum(fit.episode_loglik) == pytest.approx(fit.loglik)


def test_worker_processes_give_the_same_fit(adaptive_episodes):
    serial = fog.fit_adaptive(adaptive_episodes, k_grid=(25, 100))
    parallel = fog.fit_adaptive(adaptive_episodes, k_grid=(25, 100), jobs=2)
    assert parallel.params == serial.params and parallel.lapse == serial.lapse
    assert parallel.k_profile == serial.k_profile and parallel.episode_loglik == serial.episode_loglik
    assert parallel.flags == serial.flags


def test_a_dask_cluster_gives_the_same_fit(adaptive_episodes, dask_client):
    serial = fog.fit_adaptive(adaptive_episodes, k_grid=(25, 100))
    on_dask = fog.fit_adaptive(adaptive_episodes, k_grid=(25, 100), client=dask_client)
    assert on_dask.params == serial.params and on_dask.lapse == serial.lapse
    assert on_dask.k_profile == serial.k_profile and on_dask.episode_loglik == serial.episode_loglik


def test_a_replayed_episode_travels_as_its_log_and_is_replayed_where_it_arrives(adaptive_episodes):
    ep = adaptive_episodes[0]
    sent = pickle.dumps(ep)
    back = pickle.loads(sent)
    assert back.source == ep.source and back.tests == ep.tests and np.array_equal(back.classes, ep.classes)
    assert [o.pose for o in back.observations] == [o.pose for o in ep.observations]
    pairs = zip(back.observations, ep.observations, strict=True)
    assert all(np.array_equal(a.depth_m, b.depth_m) for a, b in pairs)
    rays_bytes = sum(o.depth_m.nbytes for o in ep.observations)
    assert len(sent) < rays_bytes / 2  # the log's rows (~220 bytes a step), not the observations
    with pytest.raises(TypeError, match="without its log cannot be sent"):
        pickle.dumps(dataclasses.replace(ep, log=None))


def test_each_model_explains_its_own_episodes_better(adaptive_episodes, forward_episodes):
    for episodes, winner in ((adaptive_episodes, "adaptive"), (forward_episodes, "forward")):
        a = fog.fit_adaptive(episodes, k_grid=(25, 100))
        f = fog.fit_forward(episodes)
        assert (a.loglik > f.loglik) == (winner == "adaptive"), (winner, a.loglik, f.loglik)


def test_forward_explore_turn_probability_is_recovered(forward_episodes):
    fit = fog.fit_forward(forward_episodes)
    assert 0.025 < fit.params.turn_probability < 0.06
    assert sum(fog.loglik_forward(forward_episodes, fit.params, fit.lapse)) == pytest.approx(fit.loglik)
    worse = dataclasses.replace(fit.params, turn_probability=0.2)
    assert sum(fog.loglik_forward(forward_episodes, worse, fit.lapse)) < fit.loglik


def test_the_lapse_is_fitted_not_fixed(forward_episodes):
    # a fixed ε = 0.02 pulled small turn probabilities down; a robot does not lapse at all
    fit, fixed = fog.fit_forward(forward_episodes), fog.fit_forward(forward_episodes, lapse=0.02)
    assert fit.lapse_fitted and not fixed.lapse_fitted and fixed.lapse == 0.02
    assert fit.lapse < 0.005 and fit.loglik > fixed.loglik and fit.n_free == fixed.n_free + 1


def test_votes_count_every_restart_that_shows_and_rank_K_above_its_divisors(adaptive_episodes):
    votes = fog._k_votes(adaptive_episodes, TRUE, fog._prepare(adaptive_episodes, TRUE))
    ranked = [k for k, _ in votes]
    assert ranked[0] == TRUE.K
    counts = dict(votes)
    assert counts[(TRUE.K + 1) // 2 - 1] >= counts[TRUE.K]  # 23 votes with 47, and for more: chance
    assert 2 * (TRUE.K + 1) - 1 in counts  # a later timeout's failure votes for 2(K+1)-1 as well
    # every failure votes for K = 1, 2, 3 (one of four consecutive spans divides by K + 1): no information,
    # and no proposal (a 100-participant study once proposed all three: half its fit time)
    assert min(counts) > 3


def test_flags_name_bounds_flat_directions_and_the_k_search_edge():
    def only_b(v):  # a log-likelihood that depends on b_ratio only
        return -((v[0] - 1.0) ** 2) * 10

    x = np.array([1.0, 0.0, 0.0, 0.0])
    flags = fog._adaptive_flags(only_b, x, True, 30, 900, [30, 60], 0.0, 100, -50.0, 0.73, 0.5, 1.0, 0.01)
    codes = {(f.parameter, f.code) for f in flags}
    assert ("gamma", "flat") in codes and ("beta", "flat") in codes and ("lapse", "flat") in codes
    assert ("b_ratio", "flat") not in codes and ("K", "k-at-search-edge") in codes
    assert not any(f.code == "poor-fit" for f in flags)  # better than the baseline, ε = 0.01
    flags = fog._adaptive_flags(
        only_b, x, False, 900, 900, [30, 900], 0.0, 100, 10.0, 0.0001, 0.999, 999, 0.2
    )
    codes = {(f.parameter, f.code) for f in flags}
    assert {
        ("b_ratio", "at-bound"),
        ("gamma", "at-bound"),
        ("beta", "at-bound"),
        ("K", "no-timeout"),
    } <= codes
    assert ("lapse", "poor-fit") in codes and ("adaptive-switch", "poor-fit") in codes


def test_replay_refuses_another_scenario_and_an_episode_without_steps():
    memory = MemoryLog()
    run_episode(Episode(load_scenario("matlab-1"), "fog", 0), AdaptiveSwitch(), log=memory, max_steps=5)
    log = parse_rows(memory.rows)
    with pytest.raises(ValueError, match="content hash"):
        fog.replay_episode(log, load_scenario("matlab-2"), "x.jsonl")
    empty = dataclasses.replace(log, steps=[])
    with pytest.raises(ValueError, match="no steps"):
        fog.replay_episode(empty, load_scenario("matlab-1"), "x.jsonl")
    moved = dataclasses.replace(log, steps=[{**log.steps[0], "pose": [9.0, 9.0, 0.0]}, *log.steps[1:]])
    with pytest.raises(ValueError, match="does not replay"):
        fog.replay_episode(moved, load_scenario("matlab-1"), "x.jsonl")
    with pytest.raises(ValueError, match="no episodes"):
        fog.fit_adaptive([])


def test_replay_starts_from_the_logged_start_pose_and_horizon_of_a_study_hunt():
    # a study hunt: the protocol's start region on the shipped scenario (its content hash unchanged) and
    # the trial's own horizon, as app.live.participants.Hunt builds it
    shipped = load_scenario("human-study")
    hunt = dataclasses.replace(
        shipped,
        start_region=with_random_start(shipped).start_region,
        limits=dataclasses.replace(shipped.limits, horizon_s=3.0),
    )
    memory = MemoryLog()
    run_episode(Episode(hunt, "fog", 7), AdaptiveSwitch(), log=memory)
    log = parse_rows(memory.rows)
    assert log.header["start_pose"] != list(shipped.start_pose) and len(log.steps) == 30
    replayed = fog.replay_episode(log, shipped, "hunt.jsonl")
    assert len(replayed.observations) == 30 and replayed.task.horizon_s == 3.0
    # an older log, without a start pose, replays from the scenario's start
    memory = MemoryLog()
    run_episode(Episode(shipped, "fog", 7), AdaptiveSwitch(), log=memory, max_steps=10)
    old = parse_rows(memory.rows)
    old = dataclasses.replace(old, header={k: v for k, v in old.header.items() if k != "start_pose"})
    assert len(fog.replay_episode(old, shipped, "old.jsonl").observations) == 10
    # and a drawn start the replay ignored would not come back
    wrong = dataclasses.replace(log, header={**log.header, "start_pose": list(shipped.start_pose)})
    with pytest.raises(ValueError, match="does not replay"):
        fog.replay_episode(wrong, shipped, "hunt.jsonl")
