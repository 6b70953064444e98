"""The shared statistics (analysis.judging.statistics): the weighted least-squares fit and its Birge inflation,
exact on small cases worked by hand; the weighted mean its one-column case."""
import math

import numpy as np
import pytest

from analysis.judging.statistics import (
    student_factor,
    variance_inflation,
    weighted_least_squares,
    weighted_mean,
    with_error,
)


def test_a_line_through_exact_points_keeps_its_stated_covariance():
    x = np.array([0.0, 1.0, 2.0, 3.0])
    fit = weighted_least_squares(np.column_stack([np.ones(4), x]), 1.0 + 2.0 * x, np.full(4, 0.5))
    np.testing.assert_allclose(fit.coefficients, [1.0, 2.0], rtol=1e-12)
    assert fit.dof == 2 and fit.chi2 == pytest.approx(0.0, abs=1e-20) and fit.birge == pytest.approx(0.0, abs=1e-9)
    # stated (XᵀWX)⁻¹ with W = 4 I: the slope's variance 1/(4 Σ(x − x̄)²) = 1/20
    assert fit.stderr[1] == pytest.approx(math.sqrt(1 / 20), rel=1e-12)


def test_a_scatter_larger_than_the_errors_inflates_the_covariance_by_chi2_per_dof():
    # values 1 ± 1 and 4 ± 2: weights 1 and 1/4, mean (1 + 1)/1.25 = 1.6, χ² = 0.36 + 1.44 = 1.8 on 1 dof,
    # stated variance 1/1.25 = 0.8, inflated 0.8 · 1.8 = 1.44
    fit = weighted_mean([1.0, 4.0], [1.0, 2.0])
    assert fit.coefficients[0] == pytest.approx(1.6, rel=1e-12)
    assert fit.chi2 == pytest.approx(1.8, rel=1e-12) and fit.dof == 1
    assert fit.birge == pytest.approx(math.sqrt(1.8), rel=1e-12) and fit.stderr[0] == pytest.approx(1.2, rel=1e-12)
    assert variance_inflation(1.8, 1) == pytest.approx(1.8) and variance_inflation(0.5, 1) == 1.0
    assert variance_inflation(3.0, 0) == 1.0  # no degrees of freedom: the stated errors stand


def test_the_weighted_mean_leaves_out_points_without_a_value_or_an_error_and_one_point_is_not_inflated():
    fit = weighted_mean([2.0, np.nan, 5.0, 7.0], [0.5, 1.0, np.inf, 0.0])
    assert fit.coefficients[0] == 2.0 and fit.stderr[0] == 0.5 and fit.dof == 0 and fit.birge is None
    assert weighted_mean([np.nan], [1.0]) is None


def test_a_design_that_does_not_determine_its_coefficients_is_refused():
    with pytest.raises(ValueError, match="do not determine"):
        weighted_least_squares(np.column_stack([np.ones(3), np.full(3, 6.0)]), [1.0, 2.0, 3.0], np.ones(3))
    with pytest.raises(ValueError, match="positive"):
        weighted_least_squares(np.ones((2, 1)), [1.0, 2.0], [1.0, 0.0])


def test_students_factor_is_the_normal_one_without_degrees_of_freedom():
    assert student_factor(None) == pytest.approx(1.959963984540054, rel=1e-8)  # t at 1e9 dof
    assert student_factor(7) == pytest.approx(2.364624251592784, rel=1e-12)  # t(7) at 97.5 %


def test_a_point_is_usable_only_with_a_finite_value_and_a_finite_positive_error():
    values = np.array([[1.0, np.nan, 2.0], [3.0, 4.0, np.inf]])
    sigmas = np.array([[0.1, 0.1, 0.0], [np.nan, -0.1, 0.2]])
    assert with_error(values, sigmas).tolist() == [[True, False, False], [False, False, False]]
    assert with_error([5.0], [1e-300]).tolist() == [True]
