"""strategies.fit.passive.profile: the closed-form lapse rate is the numerical maximum; λ from γ."""

from __future__ import annotations

import math

import pytest
from scipy.optimize import minimize_scalar

from strategies.fit.passive.profile import lambda_of, lapse_fit


@pytest.mark.parametrize(("k", "m", "t"), [(100, 7, 5), (40, 40, 0), (10, 30, 2), (50, 0, 3), (0, 0, 9)])
def test_lapse_is_the_numerical_maximum(k, m, t):
    eps, ll = lapse_fit(k, m, t)

    def nll(e):
        return -(t * math.log(0.5) + k * math.log(1 - e / 2) + (m * math.log(e / 2) if m else 0.0))

    best = minimize_scalar(nll, bounds=(1e-9, 1.0), method="bounded", options={"xatol": 1e-10})
    assert float(ll) == pytest.approx(max(-best.fun, -nll(1.0)), abs=1e-6)
    if k + m:
        assert float(eps) == pytest.approx(min(1.0, best.x if -best.fun > -nll(1.0) else 1.0), abs=1e-4)


def test_lambda_at_gamma_one_is_plus_zero():
    assert math.copysign(1.0, lambda_of(1.0, 0.75)) == 1.0 and str(lambda_of(1.0, 0.5)) == "0.0"
    assert lambda_of(0.5, 2.0) == pytest.approx(2 * math.log(2))
