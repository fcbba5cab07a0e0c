"""The passive heuristics: Appendix A's propositions, exhaustive checks, sklearn conventions, errors.

One file, over 600 lines: it mirrors strategies/passive.py, one estimator family checked against one
set of exhaustive tables."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.model_selection import cross_val_score
from sklearn.naive_bayes import CategoricalNB

from strategies.car_experiment import CarExperimentConfig, load_car_data, split_indices
from strategies.passive import (
    BayesOptimal,
    InfoFree,
    LogOdds,
    ProbGain,
    info_free_count,
    log_odds_count,
    prob_gain_count,
    time_discount,
)
from strategies.time_pressure import category_grid, full_use_lambda

HEURISTICS = (ProbGain, LogOdds, InfoFree)
ALL = (*HEURISTICS, BayesOptimal)

# ------------------------------------------------------------------------------------------------------
# Random tables: a random data set (so the tables are what `fit` really produces, smoothing included),
# a random class prior, and one observed row.
# ------------------------------------------------------------------------------------------------------


@st.composite
def random_case(draw, cls, *, prior="any", max_features=7, max_categories=4, n_classes=2):
    n = draw(st.integers(2, max_features))
    k = np.array(draw(st.lists(st.integers(2, max_categories), min_size=n, max_size=n)))
    m = draw(st.integers(2, 40))
    alpha = draw(st.sampled_from([1e-3, 0.1, 0.5, 1.0, 2.0]))
    if prior == "equal":
        class_prior = "equal"
    else:
        p = draw(st.floats(0.05, 0.95))
        class_prior = draw(st.sampled_from(["equal", None, (p, 1 - p)])) if n_classes == 2 else None
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    y = rng.integers(0, n_classes, m)
    y[:n_classes] = np.arange(n_classes)  # every class present
    # Per-class category distributions, sometimes sharp, so that tables range from flat to decisive.
    sharp = draw(st.sampled_from([0.3, 1.0, 5.0]))
    X = np.empty((m, n), dtype=np.intp)
    for j in range(n):
        probs = rng.dirichlet(np.full(k[j], sharp), size=n_classes)
        X[:, j] = [rng.choice(k[j], p=probs[c]) for c in y]
    est = cls(alpha=alpha, class_prior=class_prior, min_categories=k).fit(X, y)
    row = np.array([[rng.integers(0, kj) for kj in k]], dtype=np.intp)
    return est, row


def sorted_values(est, row) -> np.ndarray:
    d = est.decide(row)
    return np.take_along_axis(d.values, d.order, axis=1)[0]


def count(est, row, deadline_s, lambda_s) -> int:
    est.set_params(deadline_s=deadline_s, lambda_s=lambda_s)
    return int(est.decide(row).n_used[0])


lambdas = st.floats(1e-3, 10.0)

# ------------------------------------------------------------------------------------------------------
# Propositions 1-3 (ProbGain)
# ------------------------------------------------------------------------------------------------------


@given(random_case(ProbGain), lambdas, st.floats(1.0, 100.0))
def test_proposition_1_prob_gain_uses_all_features(case, lambda_s, factor):
    """t_T >= λ p / ln(1 + α/p), α = v_I(x_p) / v_I(x_1)  =>  ProbGain uses all p features.

    Precondition the paper does not state: every value positive, v_I(x_p) > 0 (so α > 0). ProbGain's v_I
    can be negative (non-uniform prior; see the counterexample below); with v_I(x_p) = 0 the bound is
    infinite. α >= 1e-6 keeps the exact-arithmetic margin far above rounding.
    """
    est, row = case
    v = sorted_values(est, row)
    assume(v[-1] > 0)
    alpha = v[-1] / v[0]
    assume(alpha > 1e-6)
    p = v.size
    bound_s = lambda_s * p / math.log1p(alpha / p)
    assert count(est, row, bound_s * factor, lambda_s) == p


def _negative_value_model() -> tuple[ProbGain, np.ndarray]:
    """Prior 0.8 / 0.2 and two features whose value 1 mildly favours the rarer class: v_I(1) < 0 for both
    (p(y1 | x_j = 1) ≈ 0.73 < 0.8 = max_y p(y))."""
    X = np.array([[1, 1]] * 10 + [[0, 0]] * 15 + [[1, 1]] * 15 + [[0, 0]] * 10)
    y = np.array([0] * 25 + [1] * 25)
    est = ProbGain(class_prior=[0.8, 0.2], alpha=1e-9).fit(X, y)
    row = np.array([[1, 1]])
    return est, row


def test_prob_gain_values_can_be_negative():
    est, row = _negative_value_model()
    v = sorted_values(est, row)
    assert np.all(v < 0)
    assert v == pytest.approx([-0.0727272727, -0.0727272727])


def test_proposition_1_fails_without_positive_values():
    # A table where v_I(x_p) < 0: α < 0 makes ln(1 + α/p) < 0, the "bound" negative, so every t_T satisfies
    # it, yet ProbGain never adds a feature that lowers its sum.
    # Class 0: x_0 = 0 in 9 of 10 rows, x_1 = 1 in 4; class 1: x_0 = 0 in 1 of 10, x_1 = 1 in 6. With the
    # prior 0.7 / 0.3, x_0 = 0 strengthens the favourite (v > 0) and x_1 = 1 weakens it (v < 0).
    x0 = [0] * 9 + [1] + [0] + [1] * 9
    x1 = [1] * 4 + [0] * 6 + [1] * 6 + [0] * 4
    X = np.array([x0, x1]).T
    y = np.array([0] * 10 + [1] * 10)
    est = ProbGain(class_prior=[0.7, 0.3], alpha=1e-9).fit(X, y)
    row = np.array([[0, 1]])
    v = sorted_values(est, row)
    assert v[0] > 0 > v[-1]
    alpha, p = v[-1] / v[0], v.size
    bound_s = 1.0 * p / math.log1p(alpha / p)
    assert bound_s < 0
    assert count(est, row, 100.0, 1.0) == 1 < p


@given(random_case(ProbGain), lambdas, st.floats(1e-3, 1.0 - 1e-9))
def test_proposition_2_prob_gain_uses_one_feature(case, lambda_s, factor):
    """t_T <= λ / ln(p)  =>  ProbGain uses 1 feature.

    Precondition the paper does not state: the largest value is non-negative, v_I(x_1) >= 0 (always true
    with a uniform prior). The bound is tight (a tie at p = 2, v_1 = v_2), so t_T stays a relative 1e-9
    inside it, where rounding cannot decide the tie.
    """
    est, row = case
    v = sorted_values(est, row)
    assume(v[0] >= 0)
    bound_s = lambda_s / math.log(v.size)
    assert count(est, row, bound_s * factor, lambda_s) == 1


def test_proposition_2_fails_with_negative_values():
    # v = [-0.073, -0.073]: γ S_1 = -0.073 γ < γ² S_2 = -0.145 γ² once γ < 1/2, so under intense pressure
    # ProbGain takes *more* features.
    est, row = _negative_value_model()
    lambda_s = 1.0
    t_s = 0.5 * lambda_s / math.log(2)  # inside the bound of Proposition 2
    assert count(est, row, t_s, lambda_s) == 2


pairs_of_deadlines = st.tuples(st.floats(1e-3, 30.0), st.floats(1e-6, 1e3))  # λ/t_1, t_2/t_1 - 1


@given(random_case(ProbGain), lambdas, pairs_of_deadlines)
def test_proposition_3_prob_gain_monotone_in_allowed_time(case, lambda_s, ratios):
    """t_T,2 > t_T,1  =>  H_ProbGain(t_T,2) >= H_ProbGain(t_T,1).

    Precondition the paper does not state: v_I(x_1) >= 0. Then every prefix with a positive sum has
    increasing differences in (i, ln γ) and prefixes with a sum <= 0 never win.
    """
    est, row = case
    assume(sorted_values(est, row)[0] >= 0)
    u1, rel = ratios
    t1_s = lambda_s / u1
    t2_s = t1_s * (1 + rel)
    assert count(est, row, t2_s, lambda_s) >= count(est, row, t1_s, lambda_s)


def test_proposition_3_fails_with_negative_values():
    # Same table: more time -> fewer features.
    est, row = _negative_value_model()
    assert count(est, row, 0.5, 1.0) == 2  # γ = e^-2 < 1/2
    assert count(est, row, 10.0, 1.0) == 1  # γ = e^-0.1 > 1/2


# ------------------------------------------------------------------------------------------------------
# Propositions 4-5 (LogOdds)
# ------------------------------------------------------------------------------------------------------


@given(random_case(LogOdds), lambdas, st.floats(1e-3, 1.0 - 1e-9))
def test_proposition_4_log_odds_uses_one_feature(case, lambda_s, factor):
    """t_T <= λ / ln(1 + (p - 1) / |1 + β|), β = v_0 / v_I(x_1)  =>  LogOdds uses 1 feature.

    No extra precondition: |v_0 + Σ_{j≤i} v_I| <= |v_0 + v_1| + (i - 1)|v_1| holds for any signs, because
    the features are sorted by |v_I|. Only v_I(x_1) != 0 (β defined) and |1 + β| > 0 (else the bound is
    t_T <= 0). As for Proposition 2 the bound is tight, so t_T stays a relative 1e-9 inside it.
    """
    est, row = case
    v = sorted_values(est, row)
    assume(v[0] != 0)
    beta = est.v0_ / v[0]
    assume(abs(1 + beta) > 1e-9)
    p = v.size
    bound_s = lambda_s / math.log1p((p - 1) / abs(1 + beta))
    assert count(est, row, bound_s * factor, lambda_s) == 1


@given(random_case(LogOdds), lambdas, pairs_of_deadlines)
def test_proposition_5_log_odds_monotone_in_allowed_time(case, lambda_s, ratios):
    """t_T,2 > t_T,1  =>  H_LogOdds(t_T,2) >= H_LogOdds(t_T,1). No extra precondition: |c_i| >= 0."""
    est, row = case
    u1, rel = ratios
    t1_s = lambda_s / u1
    t2_s = t1_s * (1 + rel)
    assert count(est, row, t2_s, lambda_s) >= count(est, row, t1_s, lambda_s)


def test_log_odds_need_not_use_all_features_with_unlimited_time():
    # The paper's note after Proposition 5: |c_i| is not monotone in i.
    v = np.array([3.0, -2.0, 1.0])  # sorted by |v|; |c| = 3, 1, 2
    for gamma in (0.5, 0.9, 0.999999, 1.0):
        assert log_odds_count(0.0, v, gamma) == 1


# ------------------------------------------------------------------------------------------------------
# Heuristic vs exhaustive search
# ------------------------------------------------------------------------------------------------------


def _brute_force_values(est, row) -> list[float]:
    """v_I per feature of `row`, recomputed from the fitted tables with plain Python."""
    prior = [math.exp(a) for a in est.class_log_prior_]
    out = []
    for j, c in enumerate(row[0]):
        lp = [est.feature_log_prob_[j][y, c] for y in range(len(prior))]
        if isinstance(est, LogOdds):
            out.append(lp[0] - lp[1])
        else:
            joint = [prior[y] * math.exp(lp[y]) for y in range(len(prior))]
            out.append(max(joint) / sum(joint) - max(prior))
    return out


def _brute_force_best_prefix(est, row, gamma) -> tuple[int, list[float]]:
    v = _brute_force_values(est, row)
    key = (lambda x: -abs(x)) if isinstance(est, LogOdds) else (lambda x: -x)
    ordered = sorted(v, key=key)
    scores = []
    for i in range(1, len(ordered) + 1):
        s = sum(ordered[:i])
        scores.append(gamma**i * (abs(est.v0_ + s) if isinstance(est, LogOdds) else s))
    return scores, ordered


@settings(max_examples=150)
@given(
    st.sampled_from([ProbGain, LogOdds]).flatmap(lambda cls: random_case(cls, max_features=10)),
    lambdas,
    st.floats(0.01, 100.0),
)
def test_heuristic_choice_is_the_best_prefix_found_by_brute_force(case, lambda_s, deadline_s):
    est, row = case
    est.set_params(deadline_s=deadline_s, lambda_s=lambda_s)
    d = est.decide(row)
    k = int(d.n_used[0])
    scores, ordered = _brute_force_best_prefix(est, row, time_discount(deadline_s, lambda_s))
    best = max(scores)
    tol = 1e-9 * max(1.0, abs(best))
    assert scores[k - 1] >= best - tol  # the heuristic's choice is optimal among all prefixes ...
    first_best = next(i for i, s in enumerate(scores) if s >= best - tol) + 1
    if sum(s >= best - tol for s in scores) == 1:
        assert k == first_best  # ... and is *the* optimum when it is unique beyond rounding
    # The features it used are the k with the largest values (compared as values, which is what matters
    # when two features tie).
    used_values = sorted(np.asarray(d.values[0])[d.used[0]], key=lambda x: -abs(x))
    expect = sorted(ordered[:k], key=lambda x: -abs(x))
    np.testing.assert_allclose(used_values, expect, rtol=1e-12, atol=1e-15)


@settings(max_examples=60)
@given(random_case(ProbGain, prior="equal", max_features=8), lambdas, st.floats(0.01, 100.0))
def test_prob_gain_best_prefix_is_the_best_of_all_subsets(case, lambda_s, deadline_s):
    # With values >= 0 (uniform prior) the best subset of each size is the top of the sorted order, so
    # the O(n log n) prefix search loses nothing against the 2^n subsets.
    est, row = case
    v = np.array(_brute_force_values(est, row))
    gamma = time_discount(deadline_s, lambda_s)
    best_subset = max(
        gamma ** len(s) * float(v[list(s)].sum())
        for r in range(1, v.size + 1)
        for s in itertools.combinations(range(v.size), r)
    )
    est.set_params(deadline_s=deadline_s, lambda_s=lambda_s)
    d = est.decide(row)
    chosen = gamma ** int(d.n_used[0]) * float(d.values[0][d.used[0]].sum())
    assert chosen == pytest.approx(best_subset, rel=1e-9, abs=1e-15)


def test_log_odds_best_prefix_is_not_always_the_best_subset():
    # v sorted by |v|: [3, -2.9, 2]. Prefixes score 3γ, 0.1γ², 2.1γ³; the subset {3, 2} scores 5γ².
    v = np.array([3.0, -2.9, 2.0])
    gamma = 0.9
    k = int(log_odds_count(0.0, v, gamma))
    prefix_best = gamma**k * abs(v[:k].sum())
    assert k == 1
    assert gamma**2 * (3.0 + 2.0) > prefix_best


# ------------------------------------------------------------------------------------------------------
# The count rules themselves
# ------------------------------------------------------------------------------------------------------


def test_count_rules_on_explicit_values():
    v = np.array([0.4, 0.3, 0.1])
    assert prob_gain_count(v, 1.0) == 3
    assert prob_gain_count(v, 0.9) == 3  # 0.4·0.9 = .36, 0.7·.81 = .567, 0.8·.729 = .583
    assert prob_gain_count(v, 0.8) == 2  # .32, .448, .4096
    assert prob_gain_count(v, 0.1) == 1
    assert prob_gain_count(np.stack([v, v[::-1] * 0 + 0.2]), 0.9).tolist() == [3, 3]
    assert log_odds_count(-1.0, np.array([2.0, 1.0]), 0.9) == 2  # |1|·.9, |2|·.81
    assert info_free_count(6, 1.0) == 6
    assert info_free_count(6, 0.75) == 5  # ⌈4.5⌉
    assert info_free_count(6, 0.5) == 3
    assert info_free_count(6, 0.0) == 1


def test_time_discount_is_exp_minus_lambda_over_t():
    assert time_discount(2.0, 0.5) == pytest.approx(math.exp(-0.25))
    assert time_discount(2.0, 0.0) == 1.0


@given(random_case(InfoFree), lambdas, st.floats(0.01, 100.0))
def test_info_free_uses_ceil_p_gamma_features(case, lambda_s, deadline_s):
    est, row = case
    p = est.n_features_in_
    expect = max(1, math.ceil(p * math.exp(-lambda_s / deadline_s)))
    assert count(est, row, deadline_s, lambda_s) == expect


# ------------------------------------------------------------------------------------------------------
# Decisions: what is exposed per sample, and the single-row path
# ------------------------------------------------------------------------------------------------------


@settings(max_examples=50)
@given(
    st.sampled_from(ALL).flatmap(lambda cls: random_case(cls, max_features=12)),
    st.floats(0.05, 5.0),
    st.floats(0.01, 3.0),
)
def test_decisions_are_consistent_and_the_single_row_path_agrees(case, deadline_s, lambda_s):
    est, _ = case
    if not isinstance(est, BayesOptimal):
        est.set_params(deadline_s=deadline_s, lambda_s=lambda_s)
    rng = np.random.default_rng(0)
    X = np.stack([rng.integers(0, k, 64) for k in est.n_categories_], axis=1).astype(np.intp)
    d = est.decide(X)
    n = X.shape[1]
    assert d.used.sum(axis=1).tolist() == d.n_used.tolist()
    assert np.all((d.n_used >= 1) & (d.n_used <= n))
    # The used features are the first n_used of `order`.
    for s in range(X.shape[0]):
        assert set(d.order[s, : d.n_used[s]].tolist()) == set(np.flatnonzero(d.used[s]).tolist())
    np.testing.assert_allclose(d.proba.sum(axis=1), 1.0)
    assert np.array_equal(d.y_pred, est.classes_[np.argmax(d.proba, axis=1)])
    rows = np.concatenate([est.predict(X[s : s + 1]) for s in range(X.shape[0])])
    assert np.array_equal(rows, d.y_pred)
    assert np.array_equal(est.predict(X), d.y_pred)


@pytest.mark.parametrize("cls", HEURISTICS)
def test_single_row_path_with_the_parameters_given_at_fit(cls):
    # The single-row path reuses the discount powers computed in fit while t_T and λ are unchanged, and
    # recomputes them after set_params; both must agree with the batch path.
    rng = np.random.default_rng(5)
    X = rng.integers(0, 3, (300, 8))
    y = (X[:, :3].sum(axis=1) + rng.integers(0, 3, 300) > 4).astype(int)
    counts = set()
    for deadline_s, lambda_s in ((2.0, 0.01), (1.0, 0.3), (0.5, 0.9)):
        est = cls(deadline_s=deadline_s, lambda_s=lambda_s).fit(X, y)
        single = np.concatenate([est.predict(X[i : i + 1]) for i in range(300)])
        assert np.array_equal(single, est.decide(X).y_pred)
        counts |= set(est.n_features_used(X).tolist())
    assert len(counts) > 2  # the settings really differ
    # Parameters changed after fit, through set_params and by plain assignment, are honoured too.
    est = cls(deadline_s=2.0, lambda_s=0.01).fit(X, y)
    est.set_params(deadline_s=0.5, lambda_s=0.9)
    single = np.concatenate([est.predict(X[i : i + 1]) for i in range(300)])
    assert np.array_equal(single, est.decide(X).y_pred)
    est.deadline_s = 1.0
    single = np.concatenate([est.predict(X[i : i + 1]) for i in range(300)])
    assert np.array_equal(single, est.decide(X).y_pred)
    est.set_params(deadline_s=-1.0)
    with pytest.raises(ValueError, match=r"deadline_s .* got -1.0"):
        est.predict(X[:1])


@pytest.mark.parametrize("cls", [ProbGain, InfoFree, BayesOptimal])
def test_more_than_two_classes(cls):
    rng = np.random.default_rng(3)
    X = rng.integers(0, 3, (90, 5))
    y = np.repeat(["a", "b", "c"], 30)
    X[y == "b", 0] = 1  # make feature 0 informative
    est = cls().fit(X, y)
    assert est.classes_.tolist() == ["a", "b", "c"]
    d = est.decide(X)
    assert d.proba.shape == (90, 3)
    assert set(d.y_pred) <= {"a", "b", "c"}
    assert np.array_equal(np.concatenate([est.predict(X[i : i + 1]) for i in range(90)]), d.y_pred)


# ------------------------------------------------------------------------------------------------------
# BayesOptimal against CategoricalNB; sklearn conventions
# ------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def car():
    return load_car_data()


@pytest.fixture(scope="module")
def car_split(car):
    train, test = split_indices(car.X.shape[0], CarExperimentConfig(n_splits=1, seed=0))[0]
    return car.X[train], car.y[train], car.X[test], car.y[test]


@pytest.mark.parametrize("alpha", [1.0, 0.5])
def test_bayes_optimal_equals_categorical_nb_on_the_car_test_split(car_split, alpha):
    X_train, y_train, X_test, _ = car_split
    ours = BayesOptimal(alpha=alpha, class_prior="equal").fit(X_train, y_train)
    ref = CategoricalNB(alpha=alpha, class_prior=[0.5, 0.5]).fit(X_train, y_train)
    assert np.array_equal(ours.predict(X_test), ref.predict(X_test))
    assert np.array_equal(
        np.concatenate([ours.predict(X_test[i : i + 1]) for i in range(len(X_test))]), ref.predict(X_test)
    )
    np.testing.assert_allclose(ours.predict_proba(X_test), ref.predict_proba(X_test), rtol=1e-12)
    for j in range(X_train.shape[1]):
        np.testing.assert_array_equal(ours.feature_log_prob_[j], ref.feature_log_prob_[j])


def test_string_input_is_encoded_by_sorted_categories(car):
    from strategies.car_experiment import CAR_CATEGORIES

    X_str = np.array([[CAR_CATEGORIES[j][c] for j, c in enumerate(row)] for row in car.X[:400]])
    est_str = ProbGain(class_prior="equal").fit(X_str, car.y[:400])
    est_int = ProbGain(class_prior="equal").fit(car.X[:400], car.y[:400])
    assert est_str.categories_[3].tolist() == ["2", "4", "more"]
    assert est_int.categories_ is None
    # Naive Bayes does not care how categories are numbered: same decisions either way.
    assert np.array_equal(est_str.predict(X_str), est_int.predict(car.X[:400]))
    bad = X_str[:2].copy()
    bad[1, 4] = "huge"
    with pytest.raises(ValueError, match=r"X\[1, 4\] = 'huge' is a category not seen in fit"):
        est_str.predict(bad)
    with pytest.raises(ValueError, match="fitted on strings"):
        est_str.predict(car.X[:2])


@pytest.mark.parametrize("cls", ALL)
def test_sklearn_conventions(cls, car):
    est = cls(alpha=0.5) if cls is BayesOptimal else cls(deadline_s=1.0, lambda_s=0.05, alpha=0.5)
    assert not [k for k in vars(est) if k.endswith("_")]  # __init__ only stores parameters
    with pytest.raises(NotFittedError):
        est.predict(car.X[:3])
    with pytest.raises(NotFittedError):
        est.predict(car.X[:1])  # the single-row path too
    twin = clone(est)
    assert twin.get_params() == est.get_params()
    assert est.fit(car.X, car.y) is est
    assert est.n_features_in_ == 6 and est.classes_.tolist() == [0, 1]
    assert 0.7 < est.score(car.X, car.y) <= 1.0
    scores = cross_val_score(twin, car.X, car.y, cv=5)
    assert scores.shape == (5,) and np.all((scores > 0.5) & (scores <= 1.0))


def test_deadline_and_lambda_take_effect_without_refitting(car):
    est = InfoFree(deadline_s=2.0, lambda_s=0.0).fit(car.X, car.y)
    assert est.n_features_used(car.X[:5]).tolist() == [6] * 5
    est.set_params(deadline_s=1.0, lambda_s=math.log(4))  # γ = 1/4 -> ⌈1.5⌉ = 2
    assert est.n_features_used(car.X[:5]).tolist() == [2] * 5
    assert est.features_used(car.X[:1]).sum() == 2


# ------------------------------------------------------------------------------------------------------
# Errors quote the bad value
# ------------------------------------------------------------------------------------------------------

X_OK = np.array([[0, 1], [1, 0], [1, 1], [0, 0]])
Y_OK = np.array([0, 1, 1, 0])


@pytest.mark.parametrize(
    ("make", "X", "y", "match"),
    [
        (lambda: ProbGain(alpha=0), X_OK, Y_OK, r"alpha .* got 0"),
        (lambda: ProbGain(alpha="1"), X_OK, Y_OK, r"got '1'"),
        (lambda: ProbGain(deadline_s=-1.0), X_OK, Y_OK, r"deadline_s .* got -1.0"),
        (lambda: LogOdds(deadline_s=float("nan")), X_OK, Y_OK, r"got nan"),
        (lambda: InfoFree(lambda_s=-0.5), X_OK, Y_OK, r"lambda_s .* got -0.5"),
        (lambda: InfoFree(order_by="best"), X_OK, Y_OK, r"order_by .* got 'best'"),
        (lambda: ProbGain(class_prior="uniform"), X_OK, Y_OK, r"got 'uniform'"),
        (lambda: ProbGain(class_prior=[0.3, 0.3]), X_OK, Y_OK, r"sum to 1, got \[0.3, 0.3\]"),
        (lambda: ProbGain(class_prior=[1.0]), X_OK, Y_OK, r"1 entries but y has 2 classes"),
        (lambda: ProbGain(min_categories=0), X_OK, Y_OK, r"min_categories .* got 0"),
        (lambda: ProbGain(), X_OK[0], Y_OK, r"2-D .* shape \(2,\)"),
        (lambda: ProbGain(), np.array([[0, np.nan], [1, 0]]), Y_OK[:2], r"X\[0, 1\] = .*nan"),
        (lambda: ProbGain(), np.array([[0, 1.5], [1, 0]]), Y_OK[:2], r"X\[0, 1\] = .*1.5 is not an integer"),
        (lambda: ProbGain(), np.array([[0, -2], [1, 0]]), Y_OK[:2], r"X\[0, 1\] = .*-2.*>= 0"),
        (lambda: ProbGain(), np.array([["a", 1], ["b", 0]], dtype=object), Y_OK[:2], r"X\[0, 1\] = 1"),
        (lambda: ProbGain(), X_OK, Y_OK[:3], r"one label per row of X \(4\)"),
        (lambda: ProbGain(), X_OK, np.zeros(4), r"at least 2 classes, got \[.*0.*\]"),
        (lambda: LogOdds(), X_OK[[0, 1, 2, 3, 0, 1]], np.array([0, 1, 2, 0, 1, 2]), r"exactly 2 classes"),
    ],
)
def test_fit_errors_quote_the_bad_value(make, X, y, match):
    with pytest.raises(ValueError, match=match):
        make().fit(X, y)


@pytest.mark.parametrize("cls", ALL)
def test_predict_errors_quote_the_bad_value(cls):
    est = cls().fit(X_OK, Y_OK)
    with pytest.raises(ValueError, match=r"X\[0, 1\] = 2 is not a category index of feature 1"):
        est.predict(np.array([[0, 2]]))  # the single-row path hands bad rows to the validating path
    with pytest.raises(ValueError, match=r"X\[1, 0\] = -1"):
        est.predict(np.array([[0, 1], [-1, 0]]))
    with pytest.raises(ValueError, match=r"X has 3 features, but .* fitted with 2"):
        est.predict(np.array([[0, 1, 0]]))
    with pytest.raises(ValueError, match="fitted on integer category indices; got strings"):
        est.predict(np.array([["a", "b"]]))
    # int32 rows are valid too (they take the validating path).
    assert est.predict(np.array([[0, 1]], dtype=np.int32)).shape == (1,)


def test_min_categories_reserves_unseen_categories():
    est = ProbGain(min_categories=[2, 4]).fit(X_OK, Y_OK)
    assert est.n_categories_.tolist() == [2, 4]
    assert est.predict(np.array([[0, 3]])).shape == (1,)


# ------------------------------------------------------------------------------------------------------
# The λ rule (strategies.time_pressure.full_use_lambda) on real tables
# ------------------------------------------------------------------------------------------------------


@settings(max_examples=40)
@given(st.sampled_from(HEURISTICS).flatmap(lambda cls: random_case(cls, max_features=5, max_categories=3)))
def test_critical_lambda_is_exact(case):
    """Below λ*(row) the count is the undiscounted one; just above it (for the row that sets the
    minimum) it is not: the derivation is necessary and sufficient, not only sufficient."""
    est, _ = case
    t0_s = 2.0
    grid = category_grid(est.n_categories_)
    crit = est.critical_lambda_s(grid, t0_s)
    undiscounted = est.undiscounted_count(grid)
    finite = np.isfinite(crit) & (crit > 0)
    assume(finite.any())
    r = int(np.argmin(np.where(finite, crit, np.inf)))
    assume(crit[r] / t0_s > 1e-6)  # away from rounding
    est.set_params(deadline_s=t0_s, lambda_s=float(crit[r]) * (1 - 1e-7))
    assert np.array_equal(est.n_features_used(grid)[finite], undiscounted[finite])
    est.set_params(lambda_s=float(crit[r]) * (1 + 1e-7))
    assert est.n_features_used(grid[r : r + 1])[0] != undiscounted[r]


def test_lambda_rule_gives_all_features_under_no_pressure_on_car(car_split):
    X_train, y_train, _, _ = car_split
    for cls in HEURISTICS:
        est = cls(class_prior="equal").fit(X_train, y_train)
        choice = full_use_lambda(est, 2.0)
        est.set_params(deadline_s=2.0, lambda_s=choice.lambda_s)
        grid = category_grid(est.n_categories_)
        used = est.n_features_used(grid)
        if cls is LogOdds:
            # LogOdds: its own undiscounted choice, fewer than 6 features on most inputs (n_short).
            assert np.array_equal(used, est.undiscounted_count(grid))
            assert choice.n_short == int((used < 6).sum()) > 0
        else:
            assert used.min() == 6 and choice.n_short == 0
        # Tight: 1 % more λ and some input changes its choice.
        est.set_params(lambda_s=choice.critical_lambda_s * 1.01)
        assert not np.array_equal(est.n_features_used(grid), used)


def test_info_free_order_by_log_odds():
    rng = np.random.default_rng(8)
    X = rng.integers(0, 3, (200, 6))
    y = (X[:, 0] + X[:, 1] + rng.integers(0, 2, 200) > 2).astype(int)
    kw = dict(deadline_s=1.0, lambda_s=0.5)
    # Equal priors, two classes: max_y p(y | x) = σ(|log-likelihood ratio|), so both orders coincide.
    a = InfoFree(order_by="prob_gain", class_prior="equal", **kw).fit(X, y)
    b = InfoFree(order_by="log_odds", class_prior="equal", **kw).fit(X, y)
    assert np.array_equal(a.features_used(X), b.features_used(X))
    # An unequal prior makes ProbGain's value (which can be negative) rank differently from |log-odds|.
    a = InfoFree(order_by="prob_gain", class_prior=[0.85, 0.15], **kw).fit(X, y)
    b = InfoFree(order_by="log_odds", class_prior=[0.85, 0.15], **kw).fit(X, y)
    assert not np.array_equal(a.features_used(X), b.features_used(X))
    with pytest.raises(ValueError, match="order_by='log_odds'\\) needs exactly 2 classes"):
        InfoFree(order_by="log_odds").fit(X, y + (X[:, 2] == 2))


def test_lambda_rule_leaves_out_prob_gain_rows_without_a_critical_lambda():
    # Row (1, 1) of this table has only negative values: no small λ reproduces ProbGain's undiscounted
    # choice there (Proposition 3 fails on it), so the rule leaves it out and counts it.
    est, _ = _negative_value_model()
    choice = full_use_lambda(est, 2.0)
    assert choice.n_unachievable == 1 and choice.n_rows == 4
    assert est.critical_lambda_s(np.array([[1, 1]]), 2.0)[0] == 0.0


# ------------------------------------------------------------------------------------------------------
# fit_tables: known tables instead of counts (the passive task's cue validities)
# ------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ALL)
def test_fit_tables_decides_as_fit_with_the_same_tables(cls):
    rng = np.random.default_rng(3)
    X = rng.integers(0, 3, size=(200, 4))
    y = rng.integers(0, 2, size=200)
    learned = cls(class_prior="equal").fit(X, y)
    tables = [np.exp(t) for t in learned.feature_log_prob_]
    given = cls(class_prior="equal").fit_tables(tables, classes=(0, 1))
    grid = category_grid(learned.n_categories_)
    a, b = learned.decide(grid), given.decide(grid)
    np.testing.assert_array_equal(a.y_pred, b.y_pred)
    np.testing.assert_array_equal(a.n_used, b.n_used)
    np.testing.assert_allclose(a.proba, b.proba, rtol=1e-12)


def test_fit_tables_reads_a_missing_prior_as_equal():
    est = LogOdds().fit_tables([[[0.9, 0.1], [0.2, 0.8]]], classes=("a", "b"))
    assert est.v0_ == 0.0
    assert est.predict(np.array([[0]])).tolist() == ["a"]


@pytest.mark.parametrize(
    ("tables", "classes", "match"),
    [
        ([], (0, 1), "at least one feature table"),
        ([[[0.5, 0.5]]], (0, 1), r"shape \(2, k_j\)"),
        ([[[0.5, 0.6], [0.5, 0.5]]], (0, 1), "rows sum to 1"),
        ([[[1.0, 0.0], [0.5, 0.5]]], (0, 1), "probabilities > 0"),
        ([[[0.5, 0.5], [0.5, 0.5]]], (0, 0), "distinct labels"),
    ],
)
def test_fit_tables_errors_quote_the_bad_value(tables, classes, match):
    with pytest.raises(ValueError, match=match):
        ProbGain().fit_tables(tables, classes=classes)
