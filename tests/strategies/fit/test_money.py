"""strategies.fit.money (MaxEnt IRL over candidate decisions) and its recovery agent, softmax-money."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.episode import Episode
from sim.interface import Action
from sim.log import MemoryLog, parse_rows
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.fit.money import (
    MIN_BOOTSTRAP_EPISODES,
    MIN_READING_DECISIONS,
    CandidateModel,
    Decision,
    _log_likelihood,
    _Stacked,
    candidates,
    choice_probabilities,
    decisions_from_log,
    fit_decisions,
    fit_money,
    information_table,
    recovery_table,
)
from strategies.registry import make_strategy
from strategies.softmax_money import SoftmaxMoney, SoftmaxMoneyParams

TRUE = (20.0, 0.5, 2.0)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("human-study")


@pytest.fixture(scope="module")
def agent_logs(scenario):
    """Three money episodes of one softmax-money agent in known-map mode, with what it chose."""
    out = []
    for seed in (1, 2, 3):
        agent = make_strategy(
            "softmax-money", params=dict(zip(("omega_B", "omega_D", "omega_J"), TRUE, strict=True))
        )
        log = MemoryLog()
        run_episode(Episode(scenario, "money", seed, known_map=True), agent, log=log)
        out.append((parse_rows(log.rows), list(agent.choices_made)))
    return out


def test_information_table_is_the_models_mutual_information_of_the_first_k_features(scenario):
    v = information_table(scenario.model)
    mi = scenario.model.compiled.mutual_information_bits
    assert v.tolist() == [mi[0], mi[1], mi[3], mi[7]]
    assert v[0] == 0.0 and np.all(np.diff(v) > 0)
    assert np.all(np.diff(v, 2) < 0)  # concave here: what separates ω_B from ω_J


def test_candidates_respect_features_left_budget_and_give_no_distance_to_classifying_now():
    info = np.array([0.0, 0.2, 0.3, 0.33])
    targets = [("a", 3.0, 4.0, 0), ("b", 0.5, 0.0, 2)]
    choices, f = candidates((0.0, 0.0), targets, budget_left=2, info_bits=info, model=CandidateModel(1.0))
    assert choices == [("a", 0), ("a", 1), ("a", 2), ("b", 0), ("b", 1)]
    np.testing.assert_allclose(f[:, 0], [0.0, 0.2, 0.3, 0.0, 0.03])
    np.testing.assert_allclose(f[:, 1], [0.0, 4.0, 4.0, 0.0, 0.0])  # b is within reach already
    np.testing.assert_allclose(f[:, 2], [0, 1, 2, 0, 1])
    no_money, _ = candidates((0.0, 0.0), targets, budget_left=None, info_bits=info)
    assert ("a", 3) in no_money and ("b", 1) in no_money and ("b", 2) not in no_money
    assert candidates((0.0, 0.0), targets, budget_left=0, info_bits=info)[0] == [("a", 0), ("b", 0)]


def test_choice_probabilities_are_the_boltzmann_distribution_of_the_utility():
    f = np.array([[0.0, 0.0, 0.0], [0.2, 3.0, 1.0], [0.3, 3.0, 2.0]])
    p = choice_probabilities(f, (10.0, 0.5, 1.0))
    u = np.array([0.0, 2.0 - 1.5 - 1.0, 3.0 - 1.5 - 2.0])
    np.testing.assert_allclose(p, np.exp(u) / np.exp(u).sum())


def _synthetic(beta, n_decisions, rng):
    """Decisions drawn straight from the model (no simulator) on random choice sets."""
    info = np.array([0.0, 0.19, 0.31, 0.32])
    out = []
    for i in range(n_decisions):
        n_targets = int(rng.integers(1, 8))
        targets = [(f"t{j}", *rng.uniform(0, 8, 2), int(rng.integers(0, 3))) for j in range(n_targets)]
        choices, f = candidates(tuple(rng.uniform(0, 8, 2)), targets, int(rng.integers(0, 6)), info)
        c = int(rng.choice(len(choices), p=choice_probabilities(f, beta)))
        out.append(Decision(i // 30, i, choices[c][0], choices[c][1], tuple(choices), f, c))
    return out


def test_gradient_and_hessian_match_finite_differences():
    decisions = _synthetic(TRUE, 60, np.random.default_rng(0))
    data, w = _Stacked.of(decisions), np.ones(60)
    beta = np.array([12.0, 0.3, 1.5])
    _, grad, hess = _log_likelihood(beta, data, w)
    h = 1e-5
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        up, g_up, _ = _log_likelihood(beta + e, data, w)
        down, g_down, _ = _log_likelihood(beta - e, data, w)
        assert grad[j] == pytest.approx((up - down) / (2 * h), rel=1e-5, abs=1e-6)
        np.testing.assert_allclose(hess[:, j], (g_up - g_down) / (2 * h), rtol=1e-4, atol=1e-5)


def test_fit_recovers_beta_from_many_synthetic_decisions():
    decisions = _synthetic(TRUE, 3000, np.random.default_rng(1))
    fit = fit_decisions(decisions, condition="money", n_bootstrap=30, seed=2)
    np.testing.assert_allclose(fit.beta, TRUE, rtol=0.15)
    assert pytest.approx(fit.beta[0] / fit.beta[1]) == fit.I_IG
    assert pytest.approx(fit.beta[0] / fit.beta[2]) == fit.I_IC
    for (lo, hi), b in zip(fit.beta_ci, fit.beta, strict=True):
        assert lo < b < hi
    assert fit.I_IG_ci[0] < TRUE[0] / TRUE[1] < fit.I_IG_ci[1]
    assert fit.log_likelihood > fit.log_likelihood_null
    assert fit.n_episodes == 100 and fit.n_decisions == 3000
    assert fit.flags == () and fit.n_reading_decisions == sum(d.n_read > 0 for d in decisions)


def _flags(fit):
    return {(f.parameter, f.flag) for f in fit.flags}


def test_one_episode_of_three_decisions_gets_no_interval_and_flags(agent_logs):
    """The case that found it: one episode with 3 decisions gave 95 % intervals of zero width
    ([74.73, 74.73], [0, 0]) — resampling one episode returns that episode."""
    log, _ = agent_logs[0]
    decisions = decisions_from_log(log)[:3]
    fit = fit_decisions(decisions, condition="money", n_bootstrap=50)
    assert fit.n_episodes == 1 and fit.n_bootstrap == 0 and fit.bootstrap.shape == (0, 3)
    assert fit.beta_ci == (None, None, None) and fit.I_IG_ci is None and fit.I_IC_ci is None
    doc = fit.as_dict()
    assert all(doc[f"{q}_ci95"] is None for q in ("omega_B", "omega_D", "omega_J", "I_IG", "I_IC"))
    assert all(math.isfinite(b) for b in fit.beta)  # the estimate is kept; only the interval is not
    no_interval = [f for f in fit.flags if f.flag == "no-interval"]
    assert {f.parameter for f in no_interval} == {"omega_B", "omega_D", "omega_J", "I_IC"}
    assert "a bootstrap over 1 episode returns that episode" in no_interval[0].reason
    assert fit.beta[1] < 0 and {("omega_D", "wrong-sign"), ("I_IG", "undefined")} <= _flags(fit)
    assert fit.n_reading_decisions == 3 < MIN_READING_DECISIONS
    assert {("omega_B", "not-identified"), ("omega_J", "not-identified")} <= _flags(fit)
    assert "3 of 3 decisions read a feature" in next(
        f.reason for f in fit.flags if f.flag == "not-identified"
    )
    assert {f.parameter for f in fit.unfit_for_params()} == {"omega_B", "omega_D", "omega_J"}
    assert doc["flags"] == [f.as_dict() for f in fit.flags]


def test_intervals_from_five_episodes_on():
    decisions = _synthetic(TRUE, 150, np.random.default_rng(3))  # 30 a episode: 5 episodes
    fewer = [d for d in decisions if d.episode < MIN_BOOTSTRAP_EPISODES - 1]
    assert fit_decisions(fewer, n_bootstrap=20).beta_ci == (None, None, None)
    fit = fit_decisions(decisions, n_bootstrap=20)
    assert fit.n_episodes == MIN_BOOTSTRAP_EPISODES and fit.n_bootstrap == 20
    assert all(ci is not None and ci[1] > ci[0] for ci in fit.beta_ci)
    assert not any(f.flag == "no-interval" for f in fit.flags)


def test_without_a_bootstrap_a_ratio_over_a_denominator_near_zero_is_unstable():
    """The case that found it: fitted from 3 episodes, β_J = 0.068 against a true 1.10 made I_IC 383
    against 31.6, with no interval to show it."""
    near_zero = _synthetic((20.0, 0.5, 0.3), 60, np.random.default_rng(10))  # 2 episodes: no bootstrap
    fit = fit_decisions(near_zero, n_bootstrap=50)
    assert fit.n_bootstrap == 0 and 0 < fit.beta[2] < 0.3 and ("I_IC", "unstable") in _flags(fit)
    assert ("I_IG", "unstable") not in _flags(fit)
    reason = next(f.reason for f in fit.flags if f.flag == "unstable")
    assert reason.startswith(f"its denominator beta_J = {fit.beta[2]:.3g} is within 1.96 standard errors")
    clear = fit_decisions(_synthetic(TRUE, 600, np.random.default_rng(9)), n_bootstrap=0)
    assert not any(f.flag == "unstable" for f in clear.flags)


def test_beta_B_and_beta_J_are_not_identified_below_the_reading_threshold():
    decisions = _synthetic(TRUE, 600, np.random.default_rng(4))
    reading = [d for d in decisions if d.n_read > 0]
    others = [d for d in decisions if d.n_read == 0]
    assert len(reading) > MIN_READING_DECISIONS and others
    below = fit_decisions(others + reading[: MIN_READING_DECISIONS - 1], n_bootstrap=0)
    at = fit_decisions(others + reading[:MIN_READING_DECISIONS], n_bootstrap=0)
    assert below.n_reading_decisions == MIN_READING_DECISIONS - 1
    assert {
        ("omega_B", "not-identified"),
        ("omega_J", "not-identified"),
        ("I_IC", "not-identified"),
    } <= _flags(below)
    assert not any(f.flag == "not-identified" for f in at.flags)


def test_a_weight_whose_feature_never_varies_is_flat():
    """All targets within reach: every candidate's ΔD is 0, and the likelihood does not depend on β_D."""
    rng = np.random.default_rng(6)
    info = np.array([0.0, 0.19, 0.31, 0.32])
    decisions = []
    for i in range(40):
        targets = [(f"t{j}", 0.1 * j, 0.0, 0) for j in range(3)]
        choices, f = candidates((0.0, 0.0), targets, None, info)
        c = int(rng.choice(len(choices), p=choice_probabilities(f, TRUE)))
        decisions.append(Decision(i // 8, i, choices[c][0], choices[c][1], tuple(choices), f, c))
    fit = fit_decisions(decisions, n_bootstrap=0)
    assert ("omega_D", "flat") in _flags(fit) and ("omega_B", "flat") not in _flags(fit)
    assert "omega_D" in {f.parameter for f in fit.unfit_for_params()}


def test_a_negative_weight_is_flagged_wrong_sign_and_its_ratio_undefined():
    """The case that found it: β_J = −0.94 against a true +0.68 was written into the parameter file as
    omega_J without a word, and I_IC was null in the JSON but "n/a [inf, inf]" on the console."""
    decisions = _synthetic((20.0, 0.5, -1.5), 300, np.random.default_rng(7))  # paying to read is a gain
    fit = fit_decisions(decisions, n_bootstrap=20, seed=1)
    assert fit.beta[2] < 0
    assert {("omega_J", "wrong-sign"), ("I_IC", "undefined")} <= _flags(fit)
    assert "omega_J" in {f.parameter for f in fit.unfit_for_params()}
    doc = fit.as_dict()
    assert doc["I_IC"] is None and doc["I_IC_ci95"] is None  # undefined: no value, no interval
    assert doc["omega_J_ci95"] is not None and doc["I_IG_ci95"] is not None


def test_fit_scale_is_beta_so_omega_and_temperature_together_are_not_identified():
    """Data from (ω, τ) and from (2ω, 2τ) are the same distribution: the fit can only return ω/τ."""
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    a = SoftmaxMoneyParams(omega_B=20.0, omega_D=0.5, omega_J=2.0, temperature=1.0)
    b = SoftmaxMoneyParams(omega_B=40.0, omega_D=1.0, omega_J=4.0, temperature=2.0)
    assert a.beta == b.beta
    fa = fit_decisions(_synthetic(a.beta, 500, rng_a), n_bootstrap=0)
    fb = fit_decisions(_synthetic(b.beta, 500, rng_b), n_bootstrap=0)
    assert fa.beta == fb.beta and fa.beta_ci == (None, None, None)


def test_the_fit_reads_back_exactly_the_decisions_the_agent_made(agent_logs):
    for log, made in agent_logs:
        decisions = decisions_from_log(log)
        assert [(d.k, d.target, d.n_read) for d in decisions] == made
        assert len(made) >= 10


def test_agent_choice_frequencies_match_the_likelihood_the_fit_uses(scenario):
    """The likelihood is that of the strategy's own draws: sample its decision many times at one state."""
    episode = Episode(scenario, "money", 4, known_map=True)
    obs = episode.reset()
    agent = SoftmaxMoney(SoftmaxMoneyParams(omega_B=25.0, omega_D=0.6, omega_J=3.0, temperature=1.5))
    agent.reset(task=episode.task, seed=0)
    for _ in range(30):  # turn in place: a few targets come into view
        obs = episode.step(Action(0.0, 1.5)).observation
        agent._sense(obs)
    todo = [(t, x, y, 0) for t, (x, y) in sorted(agent._detected.items())]
    assert len(todo) >= 2
    choices, f = candidates(obs.pose[:2], todo, obs.budget_left, information_table(scenario.model))
    p = choice_probabilities(f, agent.p.beta)
    counts = np.zeros(len(choices))
    n = 4000
    for _ in range(n):
        agent._goal = None
        agent.choices_made.clear()
        agent._decide(obs)
        _, tid, k = agent.choices_made[0]
        counts[choices.index((tid, k))] += 1
    expected = n * p
    big = expected >= 20
    chi2 = float((((counts - expected) ** 2) / expected)[big].sum())
    assert chi2 < 3 * big.sum() + 30  # loose: a wrong likelihood gives thousands
    assert abs(counts[~big].sum() - expected[~big].sum()) < 5 * math.sqrt(expected[~big].sum() + 1) + 5


def test_decisions_from_a_hand_written_log(scenario):
    """Refused tests are ignored; a visit left for another target keeps that target a candidate; a visit
    open at the end is censored; the state of a decision is the previous row's."""
    log = MemoryLog()
    run_episode(Episode(scenario, "money", 0), make_strategy("script"), log=log, max_steps=1)
    header = log.rows[0]
    a, b = header["targets"][0], header["targets"][1]

    def step(k, pose, visible, test=None, accepted=True, J=0):
        outcome = None if test is None else {"accepted": accepted, "info_bits": 0.0}
        return {"type": "step", "k": k, "pose": pose, "visible": visible, "test": test, "outcome": outcome,
                "J": J}  # fmt: skip

    pa = [a["position_m"][0] - 0.5, a["position_m"][1], 0.0]
    rows = [
        header,
        step(0, [1.0, 1.0, 0.0], [a["id"], b["id"]]),
        step(1, pa, [a["id"]], {"kind": "observe", "target": b["id"]}, accepted=False),  # refused: ignored
        step(2, pa, [a["id"]], {"kind": "observe", "target": a["id"]}, J=1),
        step(3, pa, [a["id"]], {"kind": "classify", "target": b["id"], "label": "treasure"}, J=1),
        step(4, pa, [a["id"]], {"kind": "observe", "target": a["id"]}, J=2),
        step(5, pa, [a["id"]], {"kind": "observe", "target": a["id"]}, J=3),  # still open at the end
        {"type": "end", "k": 6, "t_s": 0.6, "reason": "time_up"},
    ]
    skipped = []
    decisions = decisions_from_log(parse_rows(rows), 0, skipped=skipped)
    assert [(d.k, d.target, d.n_read) for d in decisions] == [(1, a["id"], 1), (3, b["id"], 0)]
    assert skipped == [(0, 4, a["id"])]  # the censored visit
    first, second = decisions
    assert len(first.choices) == 2 * 4  # both targets, k = 0..3, budget 30
    np.testing.assert_allclose(first.features[first.chosen][2], 1.0)
    # At k=3 (state of row 2) a has 1 feature read, so its candidates are k = 0..2.
    assert sorted(c for c in second.choices if c[0] == a["id"]) == [(a["id"], k) for k in range(3)]
    np.testing.assert_allclose(second.features[second.chosen], [0.0, 0.0, 0.0])


def test_fit_money_groups_by_condition_and_refuses_logs_without_decisions(scenario, agent_logs):
    fits = fit_money([log for log, _ in agent_logs], n_bootstrap=10)
    assert list(fits) == ["money"] and fits["money"].n_episodes == 3
    empty = MemoryLog()
    run_episode(Episode(scenario, "none", 0), make_strategy("script"), log=empty, max_steps=5)
    with pytest.raises(ValueError, match=r"\['none'\]: no decision points"):
        fit_money([log for log, _ in agent_logs] + [parse_rows(empty.rows)])
    with pytest.raises(ValueError, match="no episode logs"):
        fit_money([])
    with pytest.raises(ValueError, match="no decision points"):
        fit_decisions([])


def test_params_are_checked():
    with pytest.raises(ValueError, match=r"temperature must be > 0, got 0\.0"):
        SoftmaxMoneyParams(temperature=0.0)
    with pytest.raises(ValueError, match="omega_D must be finite"):
        SoftmaxMoneyParams(omega_D=math.inf)
    with pytest.raises(ValueError, match="reach_m"):
        CandidateModel(-1.0)


def test_recovery_table_reports_r_and_bias():
    true = np.array([[1.0, 2.0], [2.0, 1.0], [3.0, 5.0], [4.0, np.nan]])
    rec = true * 2 + 1
    rows = recovery_table(true, rec, ["a", "b"])
    assert rows[0]["pearson_r"] == pytest.approx(1.0) and rows[0]["bias"] == pytest.approx(3.5)
    assert rows[1]["n"] == 3


def test_false_alarms_in_view_are_not_candidates():
    """lab-1 recognises false alarms (`?k.0` in `visible`, no position): a participant's hunt there is read,
    and no decision offers a false alarm (it crashed the fit on study hunts before)."""
    log = MemoryLog()
    run_episode(
        Episode(load_scenario("lab-1"), "money+time=20", 0), make_strategy("adaptive-switch"), log=log
    )
    episode = parse_rows(log.rows)
    assert any(t.startswith("?") for row in episode.steps for t in row.get("visible") or ())
    decisions = decisions_from_log(episode)
    assert decisions
    assert not any(c[0].startswith("?") for d in decisions for c in d.choices)


def test_a_target_in_reach_at_the_start_is_a_candidate_of_the_first_decision(scenario):
    """No row logs the start's view: a target read and classified at once (row 0) was skipped as "never
    detected", and a scripted participant starting beside one left the money fit nothing to fit."""
    log = MemoryLog()
    run_episode(Episode(scenario, "money", 0), make_strategy("script"), log=log, max_steps=1)
    header = log.rows[0]
    a = header["targets"][0]
    pose = [a["position_m"][0] - 0.5, a["position_m"][1], 0.0]
    rows = [
        header,
        {"type": "step", "k": 0, "pose": pose, "visible": [a["id"]], "J": 1,
         "test": {"kind": "observe", "target": a["id"]}, "outcome": {"accepted": True, "info_bits": 0.1}},
        {"type": "step", "k": 1, "pose": pose, "visible": [a["id"]], "J": 1,
         "test": {"kind": "classify", "target": a["id"], "label": "treasure"}, "outcome": {"accepted": True}},
        {"type": "end", "k": 2, "t_s": 0.2, "reason": "time_up"},
    ]  # fmt: skip
    skipped = []
    decisions = decisions_from_log(parse_rows(rows), 0, skipped=skipped)
    assert [(d.k, d.target, d.n_read) for d in decisions] == [(0, a["id"], 1)] and skipped == []
