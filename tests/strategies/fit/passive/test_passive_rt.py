"""strategies.fit.passive.rt: choices and response times together. The censored
likelihood against scipy's, and the fit on a few synthetic participants whose response times come from
the model: the population constants, λ and the heuristic come back."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from sim.passive_log import PassiveLog, passive_header
from strategies.fit.passive.analysis import fit_passive
from strategies.fit.passive.model import GAMMA_GRID, FitTables, PairModel
from strategies.fit.passive.recovery import simulate_heuristic_agent
from strategies.fit.passive.rt import (
    RT_FORMS,
    RtParams,
    rt_loglik,
    rt_table,
    simulate_rts,
    simulate_rts_scaled,
)
from strategies.fit.passive.trials import group_trials
from strategies.stimuli import DEFAULT_CUES

MODEL = PairModel(tuple(c.name for c in DEFAULT_CUES), tuple(c.validity for c in DEFAULT_CUES))
CUE_ROWS = [{"name": c.name, "values": list(c.values), "validity": c.validity} for c in DEFAULT_CUES]
TRUE_RT = RtParams(250.0, 60.0, 40.0)


def _participant(name, heuristic, level, gamma, seed, rt=TRUE_RT, times=None):
    """A heuristic agent answering generated trials, its response time from the model (timed out when
    it reaches the deadline); `times(n_used, deadlines_ms, rng)` draws them otherwise."""
    from strategies.stimuli import TEST_DEADLINES_MS

    lam = -TEST_DEADLINES_MS[level] / 1000.0 * math.log(gamma)
    trials, answers = simulate_heuristic_agent(heuristic, level, lam, 0.05, seed=seed, cues=DEFAULT_CUES)
    n_used = []
    for t in trials:
        g = math.exp(-lam / (t.deadline_ms / 1000.0))
        n_used.append(
            int(MODEL.heuristic_tables(heuristic, np.array([g]))[1][0][MODEL.pattern_index(t.left, t.right)])
        )
    rng = np.random.default_rng(seed)
    deadlines = np.array([t.deadline_ms for t in trials], dtype=float)
    rts = (
        simulate_rts(np.array(n_used), rt, rng) if times is None else times(np.array(n_used), deadlines, rng)
    )
    recs = []
    for i, (t, a, r) in enumerate(zip(trials, answers, rts, strict=True)):
        late = bool(r >= t.deadline_ms)
        recs.append(t.record(f"t{i}", None if late else a, None if late else float(r), late))
    return PassiveLog(passive_header(CUE_ROWS, participant=name), tuple(recs), f"{name}.jsonl")


def test_the_censored_likelihood_is_normal_density_and_survival():
    log = _participant("p", "ProbGain", "intense", 0.9, seed=1)
    _, (group,) = group_trials([log])
    assert group.censored_patterns.size > 0 and np.isfinite(group.rts_ms).all()
    tables = FitTables.of(MODEL, np.array([1.0, 0.6, 0.2]))
    t = rt_table(tables, group, "ProbGain")
    theta = RtParams(230.0, 70.0, 55.0)
    used = tables.heuristic["ProbGain"][1]
    for gi in range(3):
        x = used[gi][group.patterns]
        xc = used[gi][group.censored_patterns]
        mu, muc = theta.t0_ms + theta.ms_per_feature * x, theta.t0_ms + theta.ms_per_feature * xc
        direct = stats.norm.logpdf(group.rts_ms, mu, theta.sd_ms).sum()
        direct += stats.norm.logsf(500.0, muc, theta.sd_ms).sum()
        assert rt_loglik(t, theta, 500.0)[t.index[gi]] == pytest.approx(direct, rel=1e-9)


@pytest.fixture(scope="module")
def fitted():
    people = [
        ("a", "ProbGain", "moderate", 0.95),
        ("b", "InfoFree", "moderate", 0.6),
        ("c", "InfoFree", "intense", 0.9),
        ("d", "LogOdds", "none", 0.9),
        ("e", "ProbGain", "none", 0.5),
    ]
    logs = [_participant(n, h, lv, g, seed=10 + i) for i, (n, h, lv, g) in enumerate(people)]
    return (
        people,
        fit_passive(logs),
        sum(1 for log in logs for t in log.trials if t.phase == "test" and t.timed_out),
    )


def test_the_population_constants_come_back(fitted):
    _, fit, timed_out = fitted
    # times from the model itself (one t0, k, σ at every deadline): the shared form has the least AIC
    assert fit.rt.form == "shared" and {f.form for f in fit.rt.forms} == set(RT_FORMS)
    aic = {f.form: f.aic for f in fit.rt.forms}
    assert aic["shared"] < aic["scaled"] and aic["shared"] < aic["per_deadline"]
    assert len({p for _, p in fit.rt.params_by_deadline}) == 1
    p = fit.rt.params_at(2000.0)
    assert abs(p.t0_ms - 250) < 25 and abs(p.ms_per_feature - 60) < 8 and abs(p.sd_ms - 40) < 6
    # ... and the response times look like the model's at every deadline
    assert [g.deadline_ms for g in fit.rt.goodness] == [2000.0, 750.0, 500.0]
    assert not any(g.poor for g in fit.rt.goodness), fit.rt.goodness
    for g in fit.rt.goodness:
        assert g.n > 0 and len(g.quantiles) == 9
        assert all(abs(obs - pred) < 40 for _, obs, pred in g.quantiles), g.quantiles
    assert fit.rt.n_censored > 0  # the intense and moderate deadlines cut some trials off
    assert fit.rt.n_censored == timed_out  # each timed-out trial once (it was once per distinct γ row)


def test_lambda_and_the_heuristic_come_back_from_response_times(fitted):
    people, fit, _ = fitted
    by = {g.participant: g for g in fit.rt.groups}
    choice = {g.participant: g for g in fit.groups}
    for name, heuristic, _, gamma in people:
        g = by[name]
        if name == "e":  # ProbGain at γ = 0.5 reads one feature on every trial: so do the other two there,
            # the same cue, so the three are one model of choices and times alike: a tie, not an error
            assert g.best_heuristic == "ProbGain = LogOdds = InfoFree"
            assert all(h.features_used_mean == 1 for h in g.heuristics)
            continue
        assert g.best_heuristic == heuristic, (name, g.best_heuristic)
        h = next(x for x in g.heuristics if x.name == heuristic)
        # the profile is known on the grid only: a true γ between two grid points may sit past the edge
        step = GAMMA_GRID[0] - GAMMA_GRID[1]
        assert h.gamma_interval[0] - step <= gamma <= h.gamma_interval[1] + step, (name, h.gamma_interval)
        assert h.loglik == pytest.approx(h.loglik_choice + h.loglik_rt)
        # the response times narrow λ down beyond what the choices alone allow
        c = next(x for x in choice[name].heuristics if x.name == heuristic)
        assert h.gamma_interval[1] - h.gamma_interval[0] < c.gamma_interval[1] - c.gamma_interval[0]


def test_without_response_times_there_is_no_joint_fit():
    log = _participant("p", "ProbGain", "none", 0.9, seed=2)
    bare = PassiveLog(
        log.header,
        tuple(type(t)(**{**t.__dict__, "rt_ms": None}) for t in log.trials if not t.timed_out),
        log.source,
    )
    assert fit_passive([bare]).rt is None
    assert fit_passive([log], response_times=False).rt is None


def _scaled_times(n_used, deadlines_ms, rng):
    return simulate_rts_scaled(n_used, TRUE_RT, deadlines_ms, rng)


def test_times_that_scale_with_the_deadline_get_a_form_that_lets_them_and_lambda_comes_back():
    """People who answer faster, in proportion, under a shorter deadline (lognormal noise: not the model's
    form): one t0, k, σ for all deadlines (the old pooled fit) is the worst form by AIC and recovers λ
    worse than the form chosen."""
    people = [
        (f"s{i}", h, lv, g)
        for i, (h, lv, g) in enumerate(
            [
                ("ProbGain", "none", 0.9),
                ("LogOdds", "none", 0.5),
                ("InfoFree", "none", 0.7),
                ("ProbGain", "moderate", 0.95),
                ("LogOdds", "moderate", 0.6),
                ("InfoFree", "moderate", 0.8),
                ("ProbGain", "intense", 0.97),
                ("LogOdds", "intense", 0.85),
                ("InfoFree", "intense", 0.9),
            ]
        )
    ]
    logs = [
        _participant(n, h, lv, g, seed=40 + i, times=_scaled_times) for i, (n, h, lv, g) in enumerate(people)
    ]
    chosen = fit_passive(logs)
    shared = fit_passive(logs, rt_form="shared")
    aic = {f.form: f.aic for f in chosen.rt.forms}
    assert chosen.rt.form != "shared" and aic["shared"] > max(aic["scaled"], aic["per_deadline"])
    assert shared.rt.form == "shared" and [f.form for f in shared.rt.forms] == ["shared"]
    at = {ms: p for ms, p in chosen.rt.params_by_deadline}
    assert at[500.0].t0_ms + at[500.0].ms_per_feature < 0.5 * (at[2000.0].t0_ms + at[2000.0].ms_per_feature)

    def lambda_error(fit) -> float:
        by = {g.participant: g for g in fit.rt.groups}
        errors = []
        for name, heuristic, _, gamma in people:
            h = next(x for x in by[name].heuristics if x.name == heuristic)
            errors.append(abs(math.log(h.gamma) - math.log(gamma)))
        return float(np.mean(errors))

    assert lambda_error(chosen) < lambda_error(shared)


def test_response_times_unlike_the_models_are_flagged_a_poor_fit():
    """Half the answers fast, half slow whatever was read (two modes, no dependence on features): the
    model's mixture cannot hold that, and the deadline's check says so."""

    def two_modes(n_used, deadlines_ms, rng):
        fast = rng.random(n_used.shape) < 0.5
        return np.where(fast, rng.normal(200.0, 15.0, n_used.shape), rng.normal(1500.0, 15.0, n_used.shape))

    logs = [_participant(f"b{i}", "ProbGain", "none", 0.8, seed=70 + i, times=two_modes) for i in range(3)]
    fit = fit_passive(logs)
    (g,) = fit.rt.goodness
    assert g.poor and g.ks_d > g.ks_critical and g.n == fit.rt.n_rt
    assert fit.rt.form == "shared" and len(fit.rt.forms) == 1  # one deadline: the forms coincide
