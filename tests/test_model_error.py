"""The model error's estimate (analysis.studies.model_error) on the one case with a closed form: numbers
scattering about one fitted mean, where the restricted likelihood's total variance is the sample variance
on n − 1 degrees of freedom."""
import numpy as np
import pytest
from scipy.stats import chi2

from analysis.studies.model_error import INTERVAL_RISE, deviance, fit_model_error, model_error_intervals, unidentified

SIGMA = 0.01


def one_mean(r):
    """Residuals r about a fitted mean (J a column of ones), each with the stated error SIGMA, scale 1."""
    r = np.asarray(r, float)[:, None]
    n = r.shape[0]
    return r - r.mean(), np.full((n, 1, 1), SIGMA ** 2), np.ones((n, 1)), np.ones((n, 1, 1))


def test_the_restricted_likelihood_of_one_mean_gives_the_sample_variance_on_n_minus_one():
    rng = np.random.default_rng(3)
    args = one_mean(0.05 * rng.standard_normal(9))
    eps = fit_model_error(*args)
    residual = args[0][:, 0]
    # σ² + ε² = Σ r²/(n − 1), the REML variance of a sample about its fitted mean
    assert eps[0] ** 2 + SIGMA ** 2 == pytest.approx(np.sum(residual ** 2) / (residual.size - 1), rel=1e-6)
    fit = model_error_intervals(eps, *args)
    for end in (fit.lower[0], fit.upper[0]):  # the interval ends where ℓ has risen by one
        assert deviance([end], *args) - fit.deviance == pytest.approx(INTERVAL_RISE, abs=1e-6)
    assert 0 < fit.lower[0] < eps[0] < fit.upper[0]
    rise = deviance([0.0], *args) - fit.deviance
    assert fit.p_zero[0] == pytest.approx(0.5 * chi2.sf(rise, 1), rel=1e-9) and fit.p_zero[0] < 1e-3


def test_a_scatter_within_the_stated_errors_gives_no_model_error_and_an_upper_limit():
    args = one_mean([0.004, -0.006, 0.002, 0.0, -0.003, 0.005])  # Σr²/(n − 1) below σ²
    eps = fit_model_error(*args)
    fit = model_error_intervals(eps, *args)
    assert eps[0] == pytest.approx(0.0, abs=1e-6) and fit.lower[0] == 0.0 and fit.p_zero[0] == 1.0
    assert deviance([fit.upper[0]], *args) - fit.deviance == pytest.approx(INTERVAL_RISE, abs=1e-6)


def test_a_model_error_is_fitted_only_where_the_numbers_leave_more_degrees_of_freedom_than_it_takes():
    # three ε from 3n numbers less the fitted inputs: one case less e and c leaves 1, two cases 4 (one beyond the ε)
    names = ("holdup", "flow_rate", "depth_paper")
    one, two = dict.fromkeys(names, 1), dict.fromkeys(names, 2)
    assert unidentified(one, 2) == ("not fitted: 3 numbers less 2 fitted inputs leave 1 degree(s) of freedom, "
                                    "not more than the 3 model errors")
    assert "leave 3 degree(s)" in unidentified(two, 3)  # the boundary: as many degrees of freedom as ε
    assert unidentified(two, 2) is None
    # a case without a q error: enough numbers, but q's ε would rest on one number
    assert unidentified({**two, "flow_rate": 1, "holdup": 5}, 2) == "not fitted: flow_rate with fewer than two numbers"
