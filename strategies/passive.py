"""Passive satisficing heuristics (paper §"Mathematical Modeling of Human Passive Satisficing Strategies").

Four classifiers over categorical features, all naive Bayes underneath (structure ``Y -> X_l``). Each sorts
the p observed features by a value v_I(x_j) and uses the first i of them:

| estimator      | v_I(x_j), the sort key                             | i, the count (i ∈ 1..p)            |
|----------------|----------------------------------------------------|------------------------------------|
| `ProbGain`     | max_y p(y | x_j) - max_y p(y)                      | argmax_i γ^i Σ_{j≤i} v_I           |
| `LogOdds`      | log p(x_j | y1) - log p(x_j | y2), sorted by |v_I| | argmax_i γ^i |v_0 + Σ_{j≤i} v_I|   |
| `InfoFree`     | ProbGain's v_I (or LogOdds', see ``order_by``)     | ⌈p exp(-λ / t_T)⌉                  |
| `BayesOptimal` | none                                               | n, always ("Bayes optimal")        |

(the paper's equations eq:probabilitygain, eq:heuristic1, eq:heuristic2, eq:heuristic3), with the time
discount γ(t_T) = exp(-λ / t_T) (eq:TimeDiscount), t_T = ``deadline_s`` and λ = ``lambda_s`` (seconds,
so that λ / t_T is a pure number). Sorting is descending with ties kept in column order; ties in the
argmax go to the smaller i. The decision is the naive-Bayes posterior on the chosen features only,
p(y | x_1..x_i) ∝ p(y) Π_{j≤i} p(x_j | y): O(p log p) for the sort and O(p) for the rest. Every v_I
depends on one (feature, category) pair only, so `fit` tabulates it per category and a decision is a
lookup, a sort and a cumulative sum.

Conventions follow scikit-learn: ``__init__`` only stores parameters, `fit` returns ``self``, learned
attributes end in ``_``, errors quote the bad value. `fit_tables` takes known probability tables instead
of counting (the passive task's cue validities, `strategies.fit.passive`). `decide` returns, per sample,
the prediction, the posterior, how many features were used and which (`PassiveDecisions`).

Input encoding (what `fit` does with X):
- integer (or integral float, or bool) arrays are category indices 0..k_j-1, exactly as
  `sklearn.naive_bayes.CategoricalNB` reads them; k_j = max(max index seen in fit + 1, ``min_categories``);
- string / object arrays are encoded per column by the sorted unique values seen in fit (``categories_``);
  at predict time a value not seen in fit is an error naming the value and the column.

One file, over 600 lines, for one estimator family: the four estimators differ only in the sort key and
the count above; the categorical naive Bayes under them (fitting from data or tables, the input checks
and encodings, `decide`) is their shared private base, which a split would share across files.
"""

from __future__ import annotations

import contextlib
import math
from abc import ABCMeta, abstractmethod
from dataclasses import dataclass
from numbers import Real

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.validation import check_is_fitted

__all__ = [
    "BayesOptimal",
    "InfoFree",
    "LogOdds",
    "PassiveDecisions",
    "ProbGain",
    "info_free_count",
    "log_odds_count",
    "prob_gain_count",
    "time_discount",
]


# --------------------------------------------------------------------------------------------------------
# The three count rules, on already sorted values (the paper's H functions). Pure and batched: the last
# axis holds the p sorted values of one decision, leading axes are independent decisions.
# --------------------------------------------------------------------------------------------------------


def time_discount(deadline_s: float, lambda_s: float) -> float:
    """γ(t_T) = exp(-λ / t_T) (paper Eq. TimeDiscount)."""
    _check_deadline(deadline_s)
    _check_lambda(lambda_s)
    return math.exp(-lambda_s / deadline_s)


def _discount_powers(gamma: float, p: int) -> np.ndarray:
    # γ^1 .. γ^p; for very small γ and large p the tail underflows to 0, which can only make those
    # (already negligible) long prefixes lose, never win.
    return gamma ** np.arange(1, p + 1, dtype=float)


def prob_gain_count(values_sorted: np.ndarray, gamma: float) -> np.ndarray:
    """H_ProbGain = argmax_i γ^i Σ_{j≤i} v_I(x_j), i ∈ 1..p (paper Eq. heuristic1).

    ``values_sorted`` has shape (..., p), each row sorted in descending order. Returns the count(s) i,
    ties going to the smallest i.
    """
    v = np.asarray(values_sorted, dtype=float)
    scores = np.cumsum(v, axis=-1) * _discount_powers(gamma, v.shape[-1])
    return np.argmax(scores, axis=-1) + 1


def log_odds_count(v0: float | np.ndarray, values_sorted: np.ndarray, gamma: float) -> np.ndarray:
    """H_LogOdds = argmax_i γ^i |v_0 + Σ_{j≤i} v_I(x_j)|, i ∈ 1..p (paper Eq. heuristic2).

    ``values_sorted`` holds the signed log-likelihood ratios, shape (..., p), sorted by descending
    absolute value; ``v0`` is the prior log-odds (scalar or one per decision).
    """
    v = np.asarray(values_sorted, dtype=float)
    v0 = np.asarray(v0, dtype=float)[..., None]
    scores = np.abs(v0 + np.cumsum(v, axis=-1)) * _discount_powers(gamma, v.shape[-1])
    return np.argmax(scores, axis=-1) + 1


def info_free_count(p: int, gamma: float) -> int:
    """H_InfoFree = ⌈p exp(-λ / t_T)⌉ (paper Eq. heuristic3), at least 1 (γ can underflow to 0)."""
    return max(1, min(p, int(np.ceil(p * gamma))))


# --------------------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PassiveDecisions:
    """What each of m decisions used and concluded (n = number of features).

    ``order[s]`` lists the feature (column) indices of sample s by descending sort key (v_I; |v_I| for
    LogOdds), ``values[s, j]`` is v_I of feature j as the heuristic defines it (signed; NaN for
    `BayesOptimal`, which ranks nothing), ``used[s, j]`` says whether feature j fed the classifier, and
    ``n_used[s] == used[s].sum()``.
    """

    y_pred: np.ndarray  # (m,) class labels
    proba: np.ndarray  # (m, n_classes) posterior on the used features
    n_used: np.ndarray  # (m,) int
    used: np.ndarray  # (m, n) bool
    order: np.ndarray  # (m, n) int
    values: np.ndarray  # (m, n) float


# --------------------------------------------------------------------------------------------------------
# Parameter and input checks (messages quote the bad value, as scikit-learn's do)
# --------------------------------------------------------------------------------------------------------


def _is_real(x) -> bool:
    return isinstance(x, Real) and not isinstance(x, bool)


def _finite_at_least(x, low: float, *, strict: bool) -> bool:
    # Cheap on the per-decision path (no ABC isinstance): comparisons on anything number-like.
    if isinstance(x, bool):
        return False
    try:
        return bool(x > low if strict else x >= low) and math.isfinite(x)
    except (TypeError, ValueError):
        return False


def _check_deadline(deadline_s) -> None:
    if not _finite_at_least(deadline_s, 0.0, strict=True):
        raise ValueError(
            f"deadline_s (t_T, the time allowed per decision) must be a positive finite number of seconds, "
            f"got {deadline_s!r}"
        )


def _check_lambda(lambda_s) -> None:
    if not _finite_at_least(lambda_s, 0.0, strict=False):
        raise ValueError(
            f"lambda_s (λ in γ = exp(-λ / t_T)) must be a finite number of seconds >= 0, got {lambda_s!r}"
        )


def _check_alpha(alpha) -> None:
    if not _is_real(alpha) or not np.isfinite(alpha) or alpha <= 0:
        raise ValueError(
            f"alpha (additive smoothing of the category counts) must be a positive finite number, got "
            f"{alpha!r}; alpha = 0 would put log(0) in the tables for categories unseen in a class"
        )


def _show(value) -> str:
    """repr of an array entry as the user wrote it (2, 'big'), not numpy's np.int64(2)."""
    return repr(value.item() if isinstance(value, np.generic) else value)


def _first_bad(mask: np.ndarray) -> tuple[int, int]:
    r, c = np.argwhere(mask)[0]
    return int(r), int(c)


def _as_codes_numeric(X: np.ndarray) -> np.ndarray:
    """Category indices from a numeric array, or ValueError quoting the first bad entry."""
    if X.dtype.kind == "b":
        return X.astype(np.intp)
    if X.dtype.kind == "f":
        bad = ~np.isfinite(X)
        if bad.any():
            r, c = _first_bad(bad)
            raise ValueError(
                f"X[{r}, {c}] = {_show(X[r, c])}: categorical features cannot be NaN or infinite"
            )
        bad = np.round(X) != X
        if bad.any():
            r, c = _first_bad(bad)
            raise ValueError(
                f"X[{r}, {c}] = {_show(X[r, c])} is not an integer category index; encode categories as "
                "integers 0..k-1 or pass strings"
            )
    elif X.dtype.kind not in "iu":
        raise ValueError(f"X has dtype {X.dtype}; pass integer category indices or strings")
    codes = X.astype(np.intp)
    bad = codes < 0
    if bad.any():
        r, c = _first_bad(bad)
        raise ValueError(f"X[{r}, {c}] = {_show(X[r, c])}: category indices must be >= 0")
    return codes


def _string_kind(X: np.ndarray) -> bool:
    """True for string input, False for numeric; ValueError for a mixed object array."""
    if X.dtype.kind in "US":
        return True
    if X.dtype.kind != "O":
        return False
    flat = X.ravel()
    is_str = np.fromiter((isinstance(v, str) for v in flat), dtype=bool, count=flat.size)
    if is_str.all():
        return True
    if is_str.any():
        r, c = np.unravel_index(int(np.argmin(is_str)), X.shape)
        raise ValueError(
            f"X[{r}, {c}] = {_show(X[r, c])} is not a string while other entries are; pass all features as "
            "strings or all as integer category indices"
        )
    return False


def _check_2d(X) -> np.ndarray:
    X = np.asarray(X)
    if X.ndim != 2:
        raise ValueError(
            f"X must be 2-D (n_samples, n_features), got an array of shape {X.shape}; reshape a single "
            "sample with X.reshape(1, -1)"
        )
    if X.shape[0] == 0 or X.shape[1] == 0:
        raise ValueError(f"X must have at least one sample and one feature, got shape {X.shape}")
    return X


# --------------------------------------------------------------------------------------------------------
# Estimators
# --------------------------------------------------------------------------------------------------------


class _CategoricalNaiveBayes(ClassifierMixin, BaseEstimator, metaclass=ABCMeta):
    """Shared fit/encoding and the decision loop; subclasses define v_I and the count rule.

    Parameters that shape the tables (``alpha``, ``class_prior``, ``min_categories``, InfoFree's
    ``order_by``) are read by `fit`; t_T and λ are read at decision time, so ``set_params(deadline_s=...)``
    on a fitted heuristic takes effect without refitting.
    """

    # --- parameters checked at fit time ------------------------------------------------------------------

    def _check_params(self) -> None:
        _check_alpha(self.alpha)
        prior = self.class_prior
        if not (prior is None or (isinstance(prior, str) and prior == "equal")):
            arr = None if isinstance(prior, str) else np.asarray(prior)
            if arr is None or arr.ndim != 1 or arr.dtype.kind not in "iuf":
                raise ValueError(
                    f"class_prior must be None (class frequencies), 'equal' or a 1-D array of class "
                    f"probabilities, got {prior!r}"
                )
        if self.min_categories is not None:
            mc = np.asarray(self.min_categories)
            if mc.dtype.kind not in "iu" or np.any(mc < 1) or mc.ndim > 1:
                raise ValueError(
                    f"min_categories must be None, a positive int or a 1-D array of positive ints (one "
                    f"per feature), got {self.min_categories!r}"
                )
        self._check_decision_params()

    def _check_decision_params(self) -> None:
        """Heuristics check t_T and λ here."""

    def _check_classes(self, n_classes: int) -> None:
        """Estimators that need a given number of classes check it here."""

    def _class_log_prior(self, class_count: np.ndarray) -> np.ndarray:
        k = class_count.shape[0]
        prior = self.class_prior
        if prior is None:
            return np.log(class_count) - np.log(class_count.sum())
        if isinstance(prior, str):
            return np.full(k, -np.log(k))
        arr = np.asarray(prior, dtype=float)
        if arr.shape != (k,):
            raise ValueError(
                f"class_prior has {arr.size} entries but y has {k} classes {self.classes_.tolist()!r}; "
                f"got class_prior={prior!r}"
            )
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0) or abs(arr.sum() - 1.0) > 1e-9:
            raise ValueError(f"class_prior must be positive and sum to 1, got {prior!r}")
        return np.log(arr)

    # --- encoding ----------------------------------------------------------------------------------------

    def _encode_fit(self, X) -> np.ndarray:
        X = _check_2d(X)
        if _string_kind(X):
            cats, codes = [], np.empty(X.shape, dtype=np.intp)
            for j in range(X.shape[1]):
                values, inverse = np.unique(X[:, j].astype(str), return_inverse=True)
                cats.append(values)
                codes[:, j] = inverse.ravel()
            self.categories_ = cats
        else:
            codes = _as_codes_numeric(X)
            self.categories_ = None
        return codes

    def _encode(self, X) -> np.ndarray:
        """Category indices for predict-time input; ValueError for anything fit did not see."""
        X = _check_2d(X)
        n = self.n_features_in_
        if X.shape[1] != n:
            raise ValueError(f"X has {X.shape[1]} features, but {type(self).__name__} was fitted with {n}")
        if self.categories_ is not None:
            if not _string_kind(X):
                raise ValueError(
                    f"{type(self).__name__} was fitted on strings; got numeric X (dtype {X.dtype})"
                )
            codes = np.empty(X.shape, dtype=np.intp)
            for j, cats in enumerate(self.categories_):
                col = X[:, j].astype(str)
                pos = np.searchsorted(cats, col).clip(0, cats.size - 1)
                bad = cats[pos] != col
                if bad.any():
                    r = int(np.argmax(bad))
                    raise ValueError(
                        f"X[{r}, {j}] = {_show(X[r, j])} is a category not seen in fit for feature {j} "
                        f"(known: {cats.tolist()!r})"
                    )
                codes[:, j] = pos
            return codes
        if X.dtype.kind in "iu":
            codes = X.astype(np.intp, copy=False)
        elif _string_kind(X):
            raise ValueError(f"{type(self).__name__} was fitted on integer category indices; got strings")
        else:
            codes = _as_codes_numeric(X)
        bad = (codes < 0) | (codes >= self.n_categories_)
        if bad.any():
            r, c = _first_bad(bad)
            raise ValueError(
                f"X[{r}, {c}] = {_show(X[r, c])} is not a category index of feature {c}, which has "
                f"{self.n_categories_[c]} categories (0..{self.n_categories_[c] - 1}) in fit; pass "
                "min_categories to fit to reserve unseen ones"
            )
        return codes

    def _lean_row(self, X) -> np.ndarray | None:
        """The codes of X if it is one valid native-int row of a fitted integer model, else None.

        The single-decision fast path: one unsigned comparison checks 0 <= code < k_j for every
        feature (a negative code wraps to a huge unsigned value). Anything else goes through `_encode`,
        which validates properly and raises the errors.
        """
        if type(X) is not np.ndarray or X.ndim != 2 or X.shape[0] != 1 or X.dtype != _INTP:
            return None
        n_cat_u = self.__dict__.get("_n_cat_u")
        if n_cat_u is None or self.categories_ is not None:
            return None
        row = X[0]
        if row.shape != n_cat_u.shape or np.count_nonzero(row.view(np.uintp) < n_cat_u) != row.shape[0]:
            return None
        return row

    # --- fit -----------------------------------------------------------------------------------------------

    def fit(self, X, y):
        """Learn the class prior and the conditional probability tables p(x_j | y) (additive smoothing).

        p(x_j = c | y) = (N_{y,j,c} + α) / (N_y + α k_j), as `CategoricalNB` computes it.
        """
        self._check_params()
        codes = self._encode_fit(X)
        y = np.asarray(y)
        if y.ndim != 1 or y.shape[0] != codes.shape[0]:
            raise ValueError(
                f"y must be 1-D with one label per row of X ({codes.shape[0]}), got shape {y.shape}"
            )
        if y.dtype.kind == "f" and not np.all(np.isfinite(y)):
            raise ValueError(f"y contains NaN or infinite labels: {y[~np.isfinite(y)][:3].tolist()!r}")
        self.classes_, y_idx = np.unique(y, return_inverse=True)
        y_idx = y_idx.ravel()
        k = self.classes_.shape[0]
        if k < 2:
            raise ValueError(f"y must contain at least 2 classes, got {self.classes_.tolist()!r}")
        self._check_classes(k)
        n = codes.shape[1]
        self.n_features_in_ = n
        n_cat = codes.max(axis=0) + 1
        if self.min_categories is not None:
            n_cat = np.maximum(n_cat, np.broadcast_to(np.asarray(self.min_categories), (n,)))
        self.n_categories_ = n_cat.astype(np.intp)
        self.class_count_ = np.bincount(y_idx, minlength=k).astype(float)
        self.class_log_prior_ = self._class_log_prior(self.class_count_)
        self.category_count_, self.feature_log_prob_ = [], []
        for j in range(n):
            counts = np.zeros((k, self.n_categories_[j]))
            np.add.at(counts, (y_idx, codes[:, j]), 1.0)
            smoothed = counts + self.alpha
            self.category_count_.append(counts)
            # Same expression as CategoricalNB, so BayesOptimal reproduces it bit for bit.
            self.feature_log_prob_.append(np.log(smoothed) - np.log(smoothed.sum(axis=1, keepdims=True)))
        return self._set_tables()

    def fit_tables(self, feature_prob, classes=(0, 1)):
        """Take known tables instead of counting: ``feature_prob[j][y, c] = p(x_j = c | classes[y])``.

        For models whose probabilities are given, not learned (the passive task's cue validities, read by
        `strategies.fit.passive`). Inputs are then integer category indices 0..k_j-1 (k_j the table's
        width). The class prior is ``class_prior``, with None read as equal (there are no class counts);
        ``alpha`` and ``min_categories`` are not used. Every entry must be > 0 (log p is taken) and each
        row must sum to 1.
        """
        self._check_params()
        self.classes_ = np.asarray(classes)
        k = self.classes_.shape[0]
        if self.classes_.ndim != 1 or k < 2 or np.unique(self.classes_).shape[0] != k:
            raise ValueError(f"classes must be at least 2 distinct labels, got {classes!r}")
        self._check_classes(k)
        tables = [np.asarray(t, dtype=float) for t in feature_prob]
        if not tables:
            raise ValueError("fit_tables needs at least one feature table")
        for j, t in enumerate(tables):
            if t.ndim != 2 or t.shape[0] != k or t.shape[1] < 1:
                raise ValueError(f"feature_prob[{j}] must have shape ({k}, k_j), got {t.shape}")
            if not np.all(np.isfinite(t)) or np.any(t <= 0) or np.any(np.abs(t.sum(axis=1) - 1) > 1e-9):
                raise ValueError(
                    f"feature_prob[{j}] must hold probabilities > 0 whose rows sum to 1, got {t.tolist()!r}"
                )
        self.categories_ = None
        self.n_features_in_ = len(tables)
        self.n_categories_ = np.array([t.shape[1] for t in tables], dtype=np.intp)
        self.class_count_ = None
        self.class_log_prior_ = self._class_log_prior(np.ones(k))
        self.category_count_ = None
        self.feature_log_prob_ = [np.log(t) for t in tables]
        return self._set_tables()

    def _set_tables(self):
        """Everything a decision needs, from ``feature_log_prob_`` and ``class_log_prior_``."""
        n, k = self.n_features_in_, self.classes_.shape[0]
        # Flat per-(feature, category) tables: a decision is lookups into these, no per-call table work.
        self._offsets = np.concatenate([[0], np.cumsum(self.n_categories_)[:-1]]).astype(np.intp)
        self._n_cat_u = self.n_categories_.astype(np.uintp)
        self._ranks = np.arange(1, n + 1, dtype=float)
        self._flat_log_prob = np.ascontiguousarray(np.concatenate(self.feature_log_prob_, axis=1).T)
        self._flat_value = self._category_values()  # (Σk_j,)
        self._flat_sort_key = -self._category_sort_keys(self._flat_value)  # ascending argsort = descending
        self.feature_values_ = np.split(self._flat_value, self._offsets[1:])
        # Two classes: decide on the posterior log-odds c = v_0 + Σ log-likelihood ratios (the paper's c_i).
        self._flat_llr = self._flat_log_prob[:, 0] - self._flat_log_prob[:, 1] if k == 2 else None
        self.v0_ = float(self.class_log_prior_[0] - self.class_log_prior_[1]) if k == 2 else None
        self._prepare_decisions()
        return self

    def _prepare_decisions(self) -> None:
        """Per-model precomputation for the single-row path (heuristics: the discount powers)."""

    # --- per-category v_I ------------------------------------------------------------------------------

    def _prob_gain_values(self) -> np.ndarray:
        """v_I(x_j) = max_y p(y | x_j) - max_y p(y) (Eq. probabilitygain), from x_j alone.

        Can be < 0 when the prior is not uniform (a feature that weakens the prior's favourite); with a
        uniform prior max_y p(y | x_j) >= 1/K = max_y p(y), so v_I >= 0.
        """
        joint = self._flat_log_prob + self.class_log_prior_
        joint -= joint.max(axis=1, keepdims=True)
        post = np.exp(joint)
        post /= post.sum(axis=1, keepdims=True)
        return post.max(axis=1) - np.exp(self.class_log_prior_).max()

    def _log_odds_values(self) -> np.ndarray:
        """v_I(x_j) = log p(x_j | y1) - log p(x_j | y2), y1 = classes_[0], y2 = classes_[1]."""
        return self._flat_log_prob[:, 0] - self._flat_log_prob[:, 1]

    @abstractmethod
    def _category_values(self) -> np.ndarray:
        """v_I of every (feature, category) pair, flat; NaN where the estimator sorts nothing."""

    def _category_sort_keys(self, values: np.ndarray) -> np.ndarray:
        return values

    # --- decisions ---------------------------------------------------------------------------------------

    # `decide` and the single-row path below call `_counts` / `_row_count`, which the heuristics
    # (`_Satisficing`) declare; BayesOptimal overrides both paths and has no count rule.

    def decide(self, X) -> PassiveDecisions:
        """Decide every row of X: sort its features by v_I, choose how many to use, classify on those."""
        check_is_fitted(self, "feature_log_prob_")
        self._check_decision_params()
        codes = self._encode(X)
        m, n = codes.shape
        flat = codes + self._offsets
        order = np.argsort(self._flat_sort_key[flat], axis=1, kind="stable")
        flat_sorted = np.take_along_axis(flat, order, axis=1)
        k = self._counts(self._flat_value[flat_sorted])
        used = np.zeros((m, n), dtype=bool)
        np.put_along_axis(used, order, np.arange(n) < k[:, None], axis=1)
        # Posterior on the chosen prefix: cumulative sums in sorted order, read at k - 1.
        rows = np.arange(m)
        if self._flat_llr is not None:
            c = self.v0_ + np.cumsum(self._flat_llr[flat_sorted], axis=1)[rows, k - 1]
            jll = np.stack([c, np.zeros(m)], axis=1)  # log-odds form: softmax gives (σ(c), 1 - σ(c))
            y_idx = (c < 0).astype(np.intp)  # c = 0 goes to classes_[0], as argmax would
        else:
            jll = np.cumsum(self._flat_log_prob[flat_sorted], axis=1)[rows, k - 1] + self.class_log_prior_
            y_idx = np.argmax(jll, axis=1)
        return PassiveDecisions(
            y_pred=self.classes_[y_idx],
            proba=_softmax(jll),
            n_used=k,
            used=used,
            order=order,
            values=self._flat_value[flat],
        )

    def _predict_row(self, row: np.ndarray) -> int:
        """Class index for one validated row: the batch computation without the batch bookkeeping.

        Same operations in the same order as `decide` (sequential accumulations), so the two agree
        exactly; a test checks it.
        """
        flat = row + self._offsets
        flat_sorted = flat[self._flat_sort_key[flat].argsort(kind="stable")]
        k = self._row_count(self._flat_value[flat_sorted])
        if self._flat_llr is not None:
            return 0 if self.v0_ + np.add.accumulate(self._flat_llr[flat_sorted])[k - 1] >= 0 else 1
        jll = np.add.reduce(self._flat_log_prob[flat_sorted[:k]], axis=0) + self.class_log_prior_
        return int(jll.argmax())

    def predict(self, X) -> np.ndarray:
        """Class of each row: argmax_y p(y | the features this heuristic chose)."""
        row = self._lean_row(X)
        if row is not None:
            i = self._predict_row(row)
            return self.classes_[i : i + 1].copy()
        return self.decide(X).y_pred

    def predict_proba(self, X) -> np.ndarray:
        """Posterior p(y | chosen features) per row, columns in the order of ``classes_``."""
        return self.decide(X).proba

    def n_features_used(self, X) -> np.ndarray:
        """How many features each row's decision used."""
        return self.decide(X).n_used

    def features_used(self, X) -> np.ndarray:
        """Boolean mask (n_samples, n_features): which features each row's decision used."""
        return self.decide(X).used

    @abstractmethod
    def critical_lambda_s(self, X, deadline_s: float) -> np.ndarray:
        """Per row of X: the supremum λ* such that every 0 < λ < λ* gives, at ``deadline_s``, the count
        this estimator would choose with no time discount at all (γ = 1); 0 where no λ > 0 does.

        The undiscounted count is all p features for InfoFree and for ProbGain with positive values, but
        not always for LogOdds (see `undiscounted_count`). `strategies.time_pressure.full_use_lambda`
        uses this to choose λ for the no-pressure condition.
        """

    @abstractmethod
    def undiscounted_count(self, X) -> np.ndarray:
        """Per row: how many features the rule picks with γ = 1 (λ = 0), its no-pressure limit."""

    def _sorted_values(self, X) -> np.ndarray:
        check_is_fitted(self, "feature_log_prob_")
        flat = self._encode(X) + self._offsets
        order = np.argsort(self._flat_sort_key[flat], axis=1, kind="stable")
        return self._flat_value[np.take_along_axis(flat, order, axis=1)]


_INTP = np.dtype(np.intp)


def _softmax(jll: np.ndarray) -> np.ndarray:
    z = jll - jll.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def _prefix_critical(prefix_scores: np.ndarray, deadline_s: float) -> np.ndarray:
    """Supremum λ below which argmax_i γ^i A_i (γ = exp(-λ / t_T), ties to the smaller i) picks the same
    count as with no discount (γ = 1), per row of A (shape (m, p)).

    With no discount the choice is i* = the first maximiser of A. If A_{i*} > 0 it stays the choice iff
    γ^(i*-i) A_{i*} > A_i for every i < i* with A_i > 0 (later i lose anyway, since γ^i A_i < γ^(i*) A_{i*}),
    i.e. iff λ < t_T min_i ln(A_{i*} / A_i) / (i* - i). When i* = p this is the condition for using all
    features. Rows with A = 0 throughout get +inf (always one feature); rows with max A <= 0 otherwise get
    0: no small λ reproduces the undiscounted choice there (ProbGain with negative v_I only).
    """
    a = np.asarray(prefix_scores, dtype=float)
    m, p = a.shape
    rows = np.arange(m)
    i_star = np.argmax(a, axis=1)
    a_star = a[rows, i_star]
    i = np.arange(p)[None, :]
    gap = (i_star[:, None] - i).astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        crit = deadline_s * np.log(a_star[:, None] / a) / gap
    crit = np.where((i < i_star[:, None]) & (a > 0), crit, np.inf)
    out = crit.min(axis=1)
    all_zero = ~np.any(a != 0, axis=1)
    return np.where(a_star > 0, out, np.where(all_zero, np.inf, 0.0))


class _Satisficing(_CategoricalNaiveBayes):
    """A heuristic with an allowed time t_T (``deadline_s``) and a discount constant λ (``lambda_s``)."""

    @abstractmethod
    def _counts(self, values_sorted: np.ndarray) -> np.ndarray:
        """Batch count rule on (m, p) sorted values."""

    @abstractmethod
    def _row_count(self, values_sorted: np.ndarray) -> int:
        """The same rule for one decision (1-D), written with the cheapest numpy calls."""

    def _check_decision_params(self) -> None:
        _check_deadline(self.deadline_s)
        _check_lambda(self.lambda_s)

    @property
    def gamma(self) -> float:
        """γ(t_T) = exp(-λ / t_T) at the current parameters (Eq. TimeDiscount)."""
        return time_discount(self.deadline_s, self.lambda_s)

    def _prepare_decisions(self) -> None:
        self._prepare_discount()
        if self._flat_llr is not None:  # one lookup and one accumulation give values and log-odds
            self._flat_value_llr = np.ascontiguousarray(np.stack([self._flat_value, self._flat_llr], axis=1))

    def _prepare_discount(self) -> None:
        # γ^1..γ^n for the current (checked) t_T and λ, so that a single decision does not recompute them.
        gamma = self.gamma
        self._discount_for = (self.deadline_s, self.lambda_s, gamma, gamma**self._ranks)

    def set_params(self, **params):
        """As scikit-learn's; on a fitted heuristic a new t_T or λ also refreshes the discount powers."""
        super().set_params(**params)
        if "_discount_for" in self.__dict__ and params.keys() & {"deadline_s", "lambda_s"}:
            # A bad value is reported where it is used, as it would be for an unfitted estimator.
            with contextlib.suppress(ValueError):
                self._prepare_discount()
        return self

    def _discount(self) -> tuple[float, np.ndarray]:
        """(γ, [γ^1..γ^n]) at the current parameters."""
        deadline_s, lambda_s, gamma, powers = self._discount_for
        if self.deadline_s is deadline_s and self.lambda_s is lambda_s:
            return gamma, powers
        # Attributes assigned directly (not through set_params): check and compute per call.
        gamma = self.gamma
        return gamma, gamma**self._ranks


class ProbGain(_Satisficing):
    """Discounted cumulative probability gain (§ProbGain, eqs. probabilitygain, heuristic1).

    Sorts the observed features by v_I(x_j) = max_y p(y | x_j) - max_y p(y) and uses the first
    argmax_i γ^i Σ_{j≤i} v_I(x_j) of them, γ = exp(-λ / t_T).

    Parameters
    ----------
    deadline_s : allowed time t_T per decision [s].
    lambda_s : λ [s] in the time discount γ = exp(-λ / t_T).
    alpha : additive smoothing of the category counts (> 0).
    class_prior : None (class frequencies in y), ``"equal"``, or one probability per class.
    min_categories : minimum number of categories per feature (int or one per feature), for integer input.
    """

    def __init__(self, deadline_s=2.0, lambda_s=0.1, *, alpha=1.0, class_prior=None, min_categories=None):
        self.deadline_s = deadline_s
        self.lambda_s = lambda_s
        self.alpha = alpha
        self.class_prior = class_prior
        self.min_categories = min_categories

    def _category_values(self) -> np.ndarray:
        return self._prob_gain_values()

    def _counts(self, values_sorted: np.ndarray) -> np.ndarray:
        return prob_gain_count(values_sorted, self.gamma)

    def _row_count(self, values_sorted: np.ndarray) -> int:
        scores = np.add.accumulate(values_sorted) * self._discount()[1]
        return int(scores.argmax()) + 1

    def _predict_row(self, row: np.ndarray) -> int:
        if self._flat_llr is None:
            return super()._predict_row(row)
        flat = row + self._offsets
        acc = np.add.accumulate(self._flat_value_llr[flat[self._flat_sort_key[flat].argsort(kind="stable")]])
        k = int((acc[:, 0] * self._discount()[1]).argmax())  # column 0: Σ v_I, column 1: Σ log-odds
        return 0 if self.v0_ + acc[k, 1] >= 0 else 1

    def critical_lambda_s(self, X, deadline_s: float) -> np.ndarray:
        _check_deadline(deadline_s)
        return _prefix_critical(np.cumsum(self._sorted_values(X), axis=1), deadline_s)

    def undiscounted_count(self, X) -> np.ndarray:
        return prob_gain_count(self._sorted_values(X), 1.0)


class LogOdds(_Satisficing):
    """Discounted log-odds ratio (paper §LogOdds, Eq. heuristic2); binary classes only.

    Sorts the observed features by |v_I(x_j)|, v_I = log p(x_j | y1) - log p(x_j | y2) (y1, y2 =
    ``classes_[0]``, ``classes_[1]``), and uses the first argmax_i γ^i |v_0 + Σ_{j≤i} v_I(x_j)| of them,
    with the prior log-odds v_0 = log p(y1) - log p(y2) (``v0_``). Parameters as for `ProbGain`.
    """

    def __init__(self, deadline_s=2.0, lambda_s=0.1, *, alpha=1.0, class_prior=None, min_categories=None):
        self.deadline_s = deadline_s
        self.lambda_s = lambda_s
        self.alpha = alpha
        self.class_prior = class_prior
        self.min_categories = min_categories

    def _check_classes(self, n_classes: int) -> None:
        if n_classes != 2:
            raise ValueError(
                f"LogOdds needs exactly 2 classes (its value is log p(x|y1) - log p(x|y2)), got "
                f"{n_classes}: {self.classes_.tolist()!r}; merge classes first"
            )

    def _category_values(self) -> np.ndarray:
        return self._log_odds_values()

    def _category_sort_keys(self, values: np.ndarray) -> np.ndarray:
        return np.abs(values)

    def _counts(self, values_sorted: np.ndarray) -> np.ndarray:
        return log_odds_count(self.v0_, values_sorted, self.gamma)

    def _row_count(self, values_sorted: np.ndarray) -> int:
        scores = np.abs(self.v0_ + np.add.accumulate(values_sorted)) * self._discount()[1]
        return int(scores.argmax()) + 1

    def _predict_row(self, row: np.ndarray) -> int:
        # The sorted values are the log-likelihood ratios themselves: one accumulation gives both the
        # scores and the decision c_k = v_0 + Σ_{j≤k} v_I.
        flat = row + self._offsets
        c = self.v0_ + np.add.accumulate(
            self._flat_value[flat[self._flat_sort_key[flat].argsort(kind="stable")]]
        )
        k = int((np.abs(c) * self._discount()[1]).argmax())
        return 0 if c[k] >= 0 else 1

    def critical_lambda_s(self, X, deadline_s: float) -> np.ndarray:
        _check_deadline(deadline_s)
        return _prefix_critical(np.abs(self.v0_ + np.cumsum(self._sorted_values(X), axis=1)), deadline_s)

    def undiscounted_count(self, X) -> np.ndarray:
        # |c_i| = |v_0 + Σ_{j≤i} v_I| falls when a later feature points against the running decision, so
        # even with γ = 1 LogOdds stops at the most confident prefix (the paper's note after Prop. 5).
        return log_odds_count(self.v0_, self._sorted_values(X), 1.0)


class InfoFree(_Satisficing):
    """Information-free feature-number discounting (paper §InfoFree, Eq. heuristic3).

    Uses the first ⌈p exp(-λ / t_T)⌉ of the features sorted by value. The paper sorts by "the information
    value v_I"; ``order_by="prob_gain"`` (default) reads that as ProbGain's v_I, ``"log_odds"`` as LogOdds'
    |v_I| (binary classes). With a uniform prior and two classes the two orders coincide,
    since then max_y p(y | x_j) = σ(|log-likelihood ratio|). Other parameters as for `ProbGain`.
    """

    def __init__(
        self,
        deadline_s=2.0,
        lambda_s=0.1,
        *,
        order_by="prob_gain",
        alpha=1.0,
        class_prior=None,
        min_categories=None,
    ):
        self.deadline_s = deadline_s
        self.lambda_s = lambda_s
        self.order_by = order_by
        self.alpha = alpha
        self.class_prior = class_prior
        self.min_categories = min_categories

    def _check_params(self) -> None:
        super()._check_params()
        if self.order_by not in ("prob_gain", "log_odds"):
            raise ValueError(f"order_by must be 'prob_gain' or 'log_odds', got {self.order_by!r}")

    def _check_classes(self, n_classes: int) -> None:
        if self.order_by == "log_odds" and n_classes != 2:
            raise ValueError(
                f"InfoFree(order_by='log_odds') needs exactly 2 classes, got {n_classes}: "
                f"{self.classes_.tolist()!r}; use order_by='prob_gain'"
            )

    def _category_values(self) -> np.ndarray:
        return self._prob_gain_values() if self.order_by == "prob_gain" else self._log_odds_values()

    def _category_sort_keys(self, values: np.ndarray) -> np.ndarray:
        return values if self.order_by == "prob_gain" else np.abs(values)

    def _counts(self, values_sorted: np.ndarray) -> np.ndarray:
        m, p = values_sorted.shape
        return np.full(m, info_free_count(p, self.gamma), dtype=np.intp)

    def _row_count(self, values_sorted: np.ndarray) -> int:
        return info_free_count(values_sorted.shape[0], self._discount()[0])

    def _predict_row(self, row: np.ndarray) -> int:
        if self._flat_llr is None:
            return super()._predict_row(row)
        flat = row + self._offsets
        flat_sorted = flat[self._flat_sort_key[flat].argsort(kind="stable")]
        k = info_free_count(flat.shape[0], self._discount()[0])  # needs no values, only the order
        return 0 if self.v0_ + np.add.accumulate(self._flat_llr[flat_sorted])[k - 1] >= 0 else 1

    def critical_lambda_s(self, X, deadline_s: float) -> np.ndarray:
        # ⌈p γ⌉ = p  <=>  p γ > p - 1  <=>  λ < t_T ln(p / (p - 1)), the same for every row.
        _check_deadline(deadline_s)
        m, p = _check_2d(X).shape[0], self.n_features_in_
        return np.full(m, np.inf if p == 1 else deadline_s * np.log(p / (p - 1)))

    def undiscounted_count(self, X) -> np.ndarray:
        return np.full(_check_2d(X).shape[0], self.n_features_in_, dtype=np.intp)


class BayesOptimal(_CategoricalNaiveBayes):
    """Naive Bayes on all features whatever the time ("Bayes optimal" in the paper's car experiment).

    Its predictions equal `sklearn.naive_bayes.CategoricalNB` with the same ``alpha`` and class prior.
    Parameters as for `ProbGain`, without t_T and λ.
    """

    def __init__(self, *, alpha=1.0, class_prior=None, min_categories=None):
        self.alpha = alpha
        self.class_prior = class_prior
        self.min_categories = min_categories

    def _category_values(self) -> np.ndarray:
        return np.full(self._flat_log_prob.shape[0], np.nan)

    def decide(self, X) -> PassiveDecisions:
        check_is_fitted(self, "feature_log_prob_")
        codes = self._encode(X)
        m, n = codes.shape
        # Sum in CategoricalNB's order (features 0..n-1 from zero, prior last) for identical rounding.
        jll = np.zeros((m, self.classes_.shape[0]))
        for j in range(n):
            jll += self.feature_log_prob_[j][:, codes[:, j]].T
        jll = jll + self.class_log_prior_
        return PassiveDecisions(
            y_pred=self.classes_[np.argmax(jll, axis=1)],
            proba=_softmax(jll),
            n_used=np.full(m, n, dtype=np.intp),
            used=np.ones((m, n), dtype=bool),
            order=np.broadcast_to(np.arange(n), (m, n)).copy(),
            values=np.full((m, n), np.nan),
        )

    def _predict_row(self, row: np.ndarray) -> int:
        jll = np.add.reduce(self._flat_log_prob[row + self._offsets], axis=0) + self.class_log_prior_
        return int(jll.argmax())

    def critical_lambda_s(self, X, deadline_s: float) -> np.ndarray:
        return np.full(_check_2d(X).shape[0], np.inf)

    def undiscounted_count(self, X) -> np.ndarray:
        return np.full(_check_2d(X).shape[0], self.n_features_in_, dtype=np.intp)
