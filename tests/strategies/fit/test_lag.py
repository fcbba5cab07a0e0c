"""strategies.fit.lag: the G statistic against scipy and pgmpy, the lag tests on coded data with a known
lag, the discretisation of real episode logs, and the refusals."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.stats import chi2, chi2_contingency

from sim.episode import Episode
from sim.log import MemoryLog, parse_rows
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.fit.lag import (
    DECISION_STATES,
    OBSERVATION_STATES,
    Discretisation,
    EncodedEpisode,
    LagTest,
    condition_flags,
    conditional_g_test,
    encode_episode,
    fit_lag,
    holm_adjusted,
    lag_tests,
    lagged_table,
    last_significant_lag,
    permutation_p,
    select_lag,
    sequential_stop,
)
from strategies.registry import make_strategy


def _reference_g(d, x, s):
    """Per-stratum uncorrected G from scipy, df from the non-empty rows and columns."""
    g, df = 0.0, 0
    for value in np.unique(s):
        xs, ds = x[s == value], d[s == value]
        ux, xi = np.unique(xs, return_inverse=True)
        ud, di = np.unique(ds, return_inverse=True)
        if len(ux) < 2 or len(ud) < 2:
            continue
        table = np.zeros((len(ux), len(ud)))
        np.add.at(table, (xi, di), 1)
        stat, _, dof, _ = chi2_contingency(table, correction=False, lambda_="log-likelihood")
        g, df = g + stat, df + dof
    return g, df


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_conditional_g_matches_scipy_per_stratum_on_sparse_data(seed):
    rng = np.random.default_rng(seed)
    n = 300
    s = rng.integers(0, 40, n)  # many strata, few rows each: empty cells everywhere
    x = rng.integers(0, 4, n)
    d = (x + rng.integers(0, 3, n)) % 5  # some dependence
    g, df = conditional_g_test(d, x, s)
    g_ref, df_ref = _reference_g(d, x, s)
    assert df == df_ref
    assert g == pytest.approx(g_ref, rel=1e-9, abs=1e-9)


def test_conditional_g_matches_pgmpy_where_no_stratum_is_two_by_two():
    import pandas as pd  # pgmpy's dependency
    from pgmpy.estimators import CITests

    rng = np.random.default_rng(5)
    n = 3000
    s = rng.integers(0, 3, n)
    x = rng.integers(0, 3, n)  # 3 × 4 tables per stratum, all cells full: no Yates correction
    d = np.where(rng.random(n) < 0.3, x, rng.integers(0, 4, n))
    g, df = conditional_g_test(d, x, s)
    data = pd.DataFrame({"X": x, "D": d, "S": s})
    with pytest.warns(FutureWarning):
        g_pg, _, df_pg = CITests.g_sq("X", "D", ["S"], data, boolean=False)
    assert df == df_pg == 3 * 2 * 3
    assert g == pytest.approx(g_pg, rel=1e-9)


def test_permutation_p_holds_its_level_where_the_chi2_approximation_does_not():
    """Under D ⊥ X | S with many small strata, χ²(df) rejects nearly always; the permutation p does not."""
    rng = np.random.default_rng(7)
    chi2_rejects, perm_rejects = 0, 0
    reps = 40
    for _ in range(reps):
        s = np.unique(rng.integers(0, 400, 2000), return_inverse=True)[1].ravel()  # ~5 rows a stratum
        x, d = rng.integers(0, 3, 2000), rng.integers(0, 4, 2000)
        g, df = conditional_g_test(d, x, s)
        chi2_rejects += chi2.sf(g, df) < 0.05
        perm_rejects += permutation_p(d, x, s, g, 100, rng) < 0.05
    assert chi2_rejects / reps > 0.9
    assert perm_rejects / reps < 0.15


def test_permutation_p_is_small_under_dependence_and_refuses_without_a_rng():
    rng = np.random.default_rng(8)
    s = rng.integers(0, 5, 1000)
    x = rng.integers(0, 3, 1000)
    d = np.where(rng.random(1000) < 0.3, x, rng.integers(0, 3, 1000))
    g, _ = conditional_g_test(d, x, s)
    assert permutation_p(d, x, s, g, 99, rng) == pytest.approx(0.01)  # no shuffle reaches the observed G
    with pytest.raises(ValueError, match="seeded rng"):
        lag_tests([EncodedEpisode("none", x, d)], max_lag=2, permutations=10)


def test_g_is_twice_the_log_likelihood_gain_of_the_longer_window():
    rng = np.random.default_rng(3)
    obs = rng.integers(0, 4, 2000)
    dec = rng.integers(0, 3, 2000)
    _, tests = lag_tests([EncodedEpisode("none", obs, dec)], max_lag=4)
    for shorter, longer in itertools.pairwise(tests):
        assert shorter.g == pytest.approx(2 * (longer.log_likelihood_m - shorter.log_likelihood_m), rel=1e-9)


def _coded_agent(lag, n, rng, noise=0.2):
    """Observations that hold for a few steps, decisions copying the observation `lag` rows back."""
    obs = np.repeat(rng.integers(0, 4, n // 3 + 1), 3)[:n]
    dec = np.empty(n, dtype=np.int64)
    dec[:lag] = 0
    dec[lag:] = obs[:-lag]
    flip = rng.random(n) < noise
    dec[flip] = rng.integers(0, 4, int(flip.sum()))
    return EncodedEpisode("none", obs, dec)


@pytest.mark.parametrize("lag", [1, 2, 4])
def test_a_known_lag_is_found_in_coded_data(lag):
    rng = np.random.default_rng(10 + lag)
    episodes = [_coded_agent(lag, 3000, rng) for _ in range(2)]
    _, tests = lag_tests(episodes, max_lag=6, previous_decision=False)
    # Every test below the true lag rejects; the one at the true lag is not rejected.
    assert all(t.p_value < 1e-6 for t in tests[: lag - 1])
    assert select_lag(tests, 0.05) == lag


def _tests(*ps):
    """LagTests with the given p-values, Holm-corrected; None is a test with 0 degrees of freedom."""
    return holm_adjusted(
        LagTest(m, 0.0, 0 if p is None else 1, p, 0.0, 1, p) for m, p in enumerate(ps, start=1)
    )


def test_selection_rules_read_the_corrected_tests():
    assert select_lag(_tests(0.001, 0.5, 0.001, 0.9), 0.05) == 2
    assert last_significant_lag(_tests(0.001, 0.5, 0.001, 0.9), 0.05) == 4
    assert select_lag(_tests(0.001, 0.001), 0.05) is None
    assert sequential_stop(_tests(0.001, 0.001), 0.05) == (None, "above-max-lag")
    assert last_significant_lag(_tests(0.001, 0.001), 0.05) == 3
    assert last_significant_lag(_tests(0.5, 0.5), 0.05) == 1
    # Uncorrected, 0.03 < 0.05 would select 4 and read a last significant lag of 4; Holm multiplies the
    # second-smallest of four p-values by 3, the third by 2: 0.06, not rejected.
    assert select_lag(_tests(0.001, 0.001, 0.03, 0.5), 0.05) == 3
    assert last_significant_lag(_tests(0.001, 0.001, 0.03, 0.5), 0.05) == 3


def test_holm_matches_statsmodels_and_skips_the_untested():
    from statsmodels.stats.multitest import multipletests  # pgmpy's dependency

    ps = [0.01, None, 0.04, 0.03, 0.2, 0.005, None, 0.6]
    tests = _tests(*ps)
    tested = [p for p in ps if p is not None]
    _, expected, _, _ = multipletests(tested, alpha=0.05, method="holm")
    assert [t.p_holm for t in tests if t.tested] == pytest.approx(list(expected), rel=1e-12)
    assert [t.p_holm for t in tests if not t.tested] == [None, None]
    assert not any(t.rejected(0.05) for t in tests if not t.tested)


def test_a_zero_df_test_is_not_tested_never_a_selected_lag():
    """The case that found it: a study export's `fit lag` printed "selected lag 1" from a test with G = 0,
    df = 0, p = 1, and "last significant lag 11" from p = 0.046 among ten uncorrected tests."""
    found = _tests(None, *[0.3] * 8, 0.046)
    assert sequential_stop(found, 0.05) == (1, "not-tested")
    assert select_lag(found, 0.05) is None
    assert last_significant_lag(found, 0.05) == 1  # 0.046 × 9 tested: not rejected
    assert last_significant_lag(_tests(None, None), 0.05) is None  # nothing tested: nothing to read

    # Coded data whose decision never varies within a window: every test has 0 df.
    rng = np.random.default_rng(4)
    still = EncodedEpisode("none", rng.integers(0, 4, 400), np.zeros(400, dtype=np.int64))
    rows, tests = lag_tests([still], max_lag=3)
    assert [(t.df, t.g, t.p_value, t.p_chi2, t.p_holm) for t in tests] == [(0, 0.0, None, None, None)] * 3
    flags = condition_flags(tests, 0.05, rows, 1, 2, 3, chi2_p=True)
    assert [(f.parameter, f.flag) for f in flags] == [
        ("test m=1", "not-tested"),
        ("test m=2", "not-tested"),
        ("test m=3", "not-tested"),
        ("selected_lag", "not-tested"),
        ("last_significant_lag", "not-tested"),
        ("episodes", "skipped"),
    ]
    assert "0 degrees of freedom" in flags[0].reason and "1 of 2 episodes" in flags[-1].reason


# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def episode_logs():
    scenario = load_scenario("human-study")
    logs = []
    for condition, seed in (("none", 1), ("money", 2)):
        log = MemoryLog()
        run_episode(
            Episode(scenario, condition, seed), make_strategy("forward-explore"), log=log, max_steps=700
        )
        logs.append(parse_rows(log.rows))
    return logs


def test_encoding_follows_the_row_alignment(episode_logs):
    """An undelayed agent observes a target only when the row before shows one readable in S_I."""
    readable = {OBSERVATION_STATES.index(s) for s in ("read0", "read1", "read2+")}
    seen = 0
    for log in episode_logs:
        ep = encode_episode(log)
        assert len(ep.observation) == len(ep.decision) == len(log.steps)
        assert ep.observation.min() >= 0 and ep.observation.max() < len(OBSERVATION_STATES)
        assert ep.decision.min() >= 0 and ep.decision.max() < len(DECISION_STATES)
        for k in range(1, len(log.steps)):
            if DECISION_STATES[ep.decision[k]].endswith("/observe"):
                assert ep.observation[k - 1] in readable
                seen += 1
    assert seen > 10


def test_budget_spent_shows_in_the_money_episode_only(episode_logs):
    none, money = (encode_episode(log) for log in episode_logs)
    spent = {i for i, s in enumerate(OBSERVATION_STATES) if s.endswith("+spent")}
    assert not spent & set(none.observation.tolist())
    j = np.array([row["J"] for row in episode_logs[1].steps])
    budget = episode_logs[1].header["condition"]["budget"]
    np.testing.assert_array_equal(np.isin(money.observation, list(spent)), j >= budget)


def test_lagged_table_counts_every_pair(episode_logs):
    eps = [encode_episode(log) for log in episode_logs]
    for lag in (1, 5):
        table = lagged_table(eps, lag)
        assert table.sum() == sum(len(e.decision) - lag for e in eps)
    with pytest.raises(ValueError, match="lag must be"):
        lagged_table(eps, 0)


def test_fit_lag_groups_by_condition_and_reports_the_paper(episode_logs):
    fit = fit_lag(episode_logs, max_lag=4)
    assert set(fit.conditions) == {"none", "money"}
    for name, c in fit.conditions.items():
        assert c.paper_selected_lag == {"none": 1, "money": 9}[name]
        assert [t.m for t in c.tests] == [1, 2, 3, 4]
        assert (
            c.rows
            == len(next(log for log in episode_logs if log.header["condition"]["name"] == name).steps) - 5
        )
        assert all(0.0 <= t.p_value <= 1.0 and t.df >= 0 and t.g >= 0 for t in c.tests)
    doc = fit.to_document()
    assert doc["schema"] == "treasurehunt.fit.lag/1"
    assert doc["conditions"]["none"]["tests"][0]["m"] == 1
    assert doc["correction"].startswith("Holm-Bonferroni")
    for c in doc["conditions"].values():
        assert c["episodes_without_rows"] == 0 and isinstance(c["flags"], list)
        assert all(t["p_holm"] >= t["p_value"] for t in c["tests"] if t["tested"])


def test_episodes_without_rows_are_not_counted(episode_logs):
    short = parse_rows([*episode_logs[0].rows[:6], episode_logs[0].end])  # 5 steps: no row at k >= 5
    empty = parse_rows([episode_logs[0].header, episode_logs[0].end])
    c = fit_lag([episode_logs[0], short, empty], max_lag=4).conditions["none"]
    assert c.episodes == 1 and c.episodes_without_rows == 2
    assert c.rows == len(episode_logs[0].steps) - 5
    (skipped,) = [f for f in c.flags if f.parameter == "episodes"]
    assert skipped.flag == "skipped" and "2 of 3 episodes" in skipped.reason


def test_a_wider_centre_changes_the_observation_codes(episode_logs):
    narrow = encode_episode(episode_logs[0], Discretisation(centre_bearing_deg=1.0))
    wide = encode_episode(episode_logs[0], Discretisation(centre_bearing_deg=40.0))
    centre = OBSERVATION_STATES.index("centre")
    assert (wide.observation == centre).sum() > (narrow.observation == centre).sum()


def test_refusals(episode_logs):
    with pytest.raises(ValueError, match="no episode logs"):
        fit_lag([])
    with pytest.raises(ValueError, match="max_lag"):
        fit_lag(episode_logs, max_lag=0)
    with pytest.raises(ValueError, match="alpha"):
        fit_lag(episode_logs, alpha=1.5)
    with pytest.raises(ValueError, match="centre_bearing_deg"):
        Discretisation(centre_bearing_deg=-1.0)
    short = parse_rows([*episode_logs[0].rows[:6], episode_logs[0].end])
    with pytest.raises(ValueError, match=r"condition 'none': no usable rows.*more than 11 steps"):
        fit_lag([short])
    broken = parse_rows([{k: v for k, v in episode_logs[0].header.items() if k != "body"}])
    with pytest.raises(ValueError, match="missing or bad field 'body'"):
        fit_lag([broken])
    bad_step = dict(episode_logs[0].steps[3])
    del bad_step["action"]
    steps = [*episode_logs[0].steps[:3], bad_step]
    with pytest.raises(ValueError, match="step row k=3: missing or bad field 'action'"):
        fit_lag([parse_rows([episode_logs[0].header, *steps])])
    assert math.isfinite(fit_lag(episode_logs, max_lag=2).conditions["none"].tests[0].g)


def test_false_alarms_are_left_out_of_the_observation():
    """A false alarm (`?k.0`, no position in the header) in view codes as nothing in view, not as a crash."""
    for seed in range(10):  # the first episode with a step that sees false alarms only
        log = MemoryLog()
        run_episode(
            Episode(load_scenario("lab-1"), "time=20", seed), make_strategy("adaptive-switch"), log=log
        )
        episode = parse_rows(log.rows)
        visible = [row.get("visible") or () for row in episode.steps]
        only_alarms = [i for i, v in enumerate(visible) if v and all(t.startswith("?") for t in v)]
        if only_alarms:
            break
    coded = encode_episode(episode)
    none = OBSERVATION_STATES.index("none")
    assert only_alarms and all(coded.observation[i] == none for i in only_alarms)
