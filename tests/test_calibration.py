"""Campaign calibration: one parameter set recovered exactly from cases the theory itself made, a planted
trend caught, bad requests refused; the CLI on a campaign directory of such cases."""
import functools
import itertools
import json
import math
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm
from synthetic import campaign_directory

from analysis.judging.prediction import theory_numbers_at
from analysis.profiles.profile_file import read_profiles
from analysis.records import Parameter
from analysis.studies.calibration import calibrate
from analysis.studies.calibration_cases import CaseData, campaign_cases, check_fit, steady_cases, theory_cases
from analysis.studies.calibration_fit import (
    CHI2_RESOLUTION,
    fit_inputs,
    leave_one_out,
    meaning,
    residual_pulls,
    trends,
    whitening,
)
from analysis.studies.calibration_model import BOUNDS
from analysis.studies.calibration_report import markdown_lines
from analysis.study_records import CalibrationRecord
from dem_cases.campaign import campaign_from_mapping, load_campaign
from surfaceflow.infra.errors import InputError, InvalidParameter
from surfaceflow.infra.timeseries import blocked_correlation
from surfaceflow.parameters import TheoryParameters

DATA = Path(__file__).parent / "data"
TRUTH = {"e": 0.70, "c": 0.6}
GRID = [(6.0, 0.6), (6.0, 0.7), (10.0, 0.6), (10.0, 0.7)]
#: the campaign of GRID's cases (the cases' order is GRID's)
CAMPAIGN = """
name = "synthetic"
base = "frictional"
combine = "grid"
drop = ["numerics.initial_state"]
[[axes]]
field = "sidewalls.gap"
values = [6.0, 10.0]
[[axes]]
field = "inclination.tan_theta"
values = [0.6, 0.7]
"""


def measured_inputs(W, tan_theta=None):
    """Each case's measured inputs: e mapped (not the truth), α and μ_w measured, c the paper's."""
    return {"e": Parameter(0.744, "mapped", 0.005), "alpha": Parameter(0.23, "measured", 0.01),
            "c": Parameter(0.5, "the paper's", 0.0), "mu_w": Parameter(0.2 + 0.002 * W, "measured", 0.003)}


@functools.cache
def synthetic_cases(q_slope=0.0):
    """Cases whose DEM numbers are the theory's at TRUTH (1 % errors), q times 1 + q_slope (W − 6)."""
    return theory_cases(GRID, measured_inputs, TRUTH, 0.01,
                        lambda W, t, name: 1.0 + q_slope * (W - 6.0) if name == "flow_rate" else 1.0)


def test_a_flow_rate_that_grows_with_the_gap_beyond_the_theory_is_caught_as_a_trend_in_W():
    still = replace(synthetic_cases()[0], label="below the stopping angle", tan_theta=0.3)  # the theory: no flow
    record = calibrate([*synthetic_cases(0.05), still], workers=2, campaign="planted")
    assert list(record.excluded) == ["below the stopping angle"] and "does not solve it" in record.excluded[still.label]
    # the q the theory misses is a model error of q (its ε is not zero), and it is structured: a trend in W
    assert record.model_error["flow_rate"].p_zero < 0.05 and record.model_error["flow_rate"].lower > 0
    assert record.chi2_stated / record.dof > 10 * record.chi2_per_dof
    by = {(t.observable, t.variable): t for t in record.trends}
    assert by["flow_rate", "W"].significant and by["flow_rate", "W"].change > 0
    assert not by["flow_rate", "tan_theta"].significant
    # the widest cases, predicted by the others, fall short of their DEM q
    assert all(c.numbers["flow_rate"].loo_pull > 0 for c in record.cases if c.W == 10.0)


#: the planted fractional model error of each number: lognormal factors exp(ε z) on the theory's own numbers
PLANTED = {"holdup": 0.0, "flow_rate": 0.10, "depth_paper": 0.05}
PLANTED_GRID = [(W, t) for W in (6.0, 9.0, 12.0) for t in (0.6, 0.7)]


def planted_factors(seed=11):
    """factor(W, tan θ, name) = exp(ε_name z): z the normal quantiles of the grid's cases in an order drawn with
    ``seed``, scaled to unit rms, so that ε is each number's rms log-discrepancy exactly (a random draw of six
    would scatter its own rms by a third of ε)."""
    rng = np.random.default_rng(seed)
    z = norm.ppf((np.arange(len(PLANTED_GRID)) + 0.5) / len(PLANTED_GRID))
    z /= np.sqrt(np.mean(z ** 2))
    factors = {(W, t, k): math.exp(eps * zi) for k, eps in PLANTED.items()
               for (W, t), zi in zip(PLANTED_GRID, rng.permutation(z))}
    return lambda W, t, name: factors[W, t, name]


def exact_inputs(W, tan_theta=None):
    """Measured inputs without uncertainty (the model error is then the only variance besides the DEM's), the
    fitted ones' start near TRUTH."""
    return {"e": Parameter(0.71, "mapped"), "alpha": Parameter(0.23, "measured"), "c": Parameter(0.58, "the paper's"),
            "mu_w": Parameter(0.2 + 0.002 * W, "measured")}


def test_a_planted_model_error_is_recovered_with_the_inputs_and_an_absent_one_is_consistent_with_zero():
    cases = theory_cases(PLANTED_GRID, exact_inputs, TRUTH, 0.01, planted_factors())
    record = calibrate(cases, workers=1, campaign="model error")
    assert record.success and record.status == 0, record.message
    for name, planted in PLANTED.items():
        error = record.model_error[name]
        assert error.lower <= planted <= error.upper, (name, error)
    assert record.model_error["holdup"].lower == 0.0 and record.model_error["holdup"].p_zero > 0.05
    assert record.model_error["flow_rate"].p_zero < 1e-6 and record.model_error["depth_paper"].p_zero < 1e-6
    for name, value in TRUTH.items():  # within the errors the model error gives them (no Birge scaling)
        p = record.parameters[name]
        assert p.stderr_scaled is None and abs(p.value - value) < 2 * p.stderr, (name, p)
    # with the stated 1 % errors alone the 10 % and 5 % discrepancies are far beyond χ²'s reach
    assert record.chi2_stated / record.dof > 10 and record.p_value > 0.05


def test_one_case_gives_the_stated_errors_fit_and_says_why_it_has_no_model_error():
    record = calibrate(synthetic_cases()[:1], workers=1, campaign="one")
    assert record.model_error == {} and record.chi2 == record.chi2_stated and record.dof == 1
    assert record.model_error_note.startswith("not fitted: 3 numbers less 2 fitted inputs leave 1 degree(s)")
    assert all(p.stderr_scaled is not None for p in record.parameters.values())  # the Birge ratio's column
    assert "model error: not fitted" in "\n".join(markdown_lines(record))


def test_one_input_moving_all_three_numbers_is_one_correlated_error_not_three():
    # C = I + g gᵀ with g = (1, 1, 0): χ² of d = (1, 1, 0) is dᵀC⁻¹d = 2 − 4/3 = 2/3 (Sherman–Morrison);
    # the diagonal approximation (variances 2, 2, 1) would give 1
    white = whitening(np.ones((1, 3)), np.array([[[1.0], [1.0], [0.0]]]))
    r = white[0] @ np.array([1.0, 1.0, 0.0])
    assert r @ r == pytest.approx(2 / 3, rel=1e-12)
    assert np.sum((np.array([1.0, 1.0, 0.0]) / np.sqrt([2.0, 2.0, 1.0])) ** 2) == pytest.approx(1.0)


def test_the_dem_numbers_correlation_enters_the_covariance_as_d_r_d():
    # C = D R D with D = diag(1, 2, 3) and holdup-depth correlated by 0.8: chi2 = d^T C^-1 d
    D, R = np.array([1.0, 2.0, 3.0]), np.array([[1.0, 0.0, 0.8], [0.0, 1.0, 0.0], [0.8, 0.0, 1.0]])
    d = np.array([1.0, -1.0, 2.0])
    white = whitening(D[None, :], np.zeros((1, 3, 1)), R[None])
    r = white[0] @ d
    assert r @ r == pytest.approx(d @ np.linalg.solve(np.diag(D) @ R @ np.diag(D), d), rel=1e-12)


def test_bad_requests_are_one_line():
    with pytest.raises(InvalidParameter, match="fit='e,gamma'.*one or more of e, c, alpha, mu_w"):
        check_fit(["e", "gamma"])
    with pytest.raises(InputError, match="4 parameters from 3 numbers of 1 case"):
        calibrate(synthetic_cases()[:1], fit=("e", "c", "alpha", "mu_w"), workers=1)
    with pytest.raises(InputError, match="no case to calibrate on"):
        calibrate([], workers=1)


def test_a_campaign_made_by_the_theory_gives_back_its_parameters_through_the_cli_without_its_drifting_case(tmp_path):
    campaign = campaign_directory(tmp_path / "c", CAMPAIGN, synthetic_cases(), drifting_label="gap-10_tan_theta-0p7")
    out = subprocess.run([sys.executable, "-m", "surfaceflow", "campaign", "calibrate", str(campaign), "--fit", "e,c",
                          "--no-model-error"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    record = CalibrationRecord.read(campaign / "calibration.json")
    # without a model error the stated errors alone, and the inputs' errors scaled by the Birge ratio beside them
    assert record.model_error == {} and record.chi2 == record.chi2_stated and record.model_error_note == ""
    assert all(p.stderr_scaled == p.stderr for p in record.parameters.values())  # χ²/dof < 1: no scaling
    assert list(record.excluded) == ["gap-10_tan_theta-0p7"] and "not steady" in record.excluded["gap-10_tan_theta-0p7"]
    assert record.success and record.status == 0, record.message
    for name, value in TRUTH.items():  # converged to within sqrt(CHI2_RESOLUTION) = 0.1 sigma, twice for the nonlinearity
        assert record.parameters[name].value == pytest.approx(value, abs=0.2 * record.parameters[name].stderr)
    assert record.fitted == ["e", "c"] and record.measured == ["alpha", "mu_w"] and record.dof == 3 * 3 - 2
    assert record.chi2_per_dof < 1e-2 and "errors are overstated" in record.meaning  # noise-free cases
    for case in record.cases:
        assert case.solution == case.loo_solution == "full" and case.inputs["e"].source == "fitted to the campaign"
        for number in case.numbers.values():
            assert abs(number.pull) < 0.05 and abs(number.loo_pull) < 0.05 and number.theory_band > 0
    assert not any(t.significant for t in record.trends)
    # each case's DEM numbers correlate as the block means of its stored series do
    series = read_profiles(DATA / "frictional_profiles.h5").series
    np.testing.assert_allclose(record.cases[0].dem_correlation,
                               blocked_correlation([series[k] for k in ("holdup", "flow_rate", "depth_paper")]))
    assert "e = 0.700" in out.stdout and "chi2/dof" in out.stdout
    for name in ("calibration.md", "calibration_cases.png", "calibration_correlation.png"):
        assert (campaign / name).stat().st_size > 0
    # each case's friction is its scene's (the frictional base: 0.5), one value: no trend in it
    assert [c.friction for c in record.cases] == [0.5] * 3
    assert "q against friction: not tested (one value of friction only)" in (campaign / "calibration.md").read_text()
    bad = subprocess.run([sys.executable, "-m", "surfaceflow", "campaign", "calibrate", str(campaign), "--fit", "e,gamma"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--fit=" in bad.stderr, bad.stderr
    assert json.loads((campaign / "calibration.json").read_text())["campaign"] == "synthetic"  # not overwritten


def test_a_damaged_report_excludes_its_case_by_name(tmp_path):
    root = campaign_directory(tmp_path / "c", CAMPAIGN)
    campaign = campaign_from_mapping(tomllib.loads(CAMPAIGN))
    damaged = campaign.cases[1]
    path = root / damaged.directory / "report.json"
    data = json.loads(path.read_text())
    del data["comparisons"]  # still this case's scene hash, so the case counts as done
    path.write_text(json.dumps(data))
    chosen, excluded = steady_cases(campaign, root)
    assert [case.label for case, _ in chosen] == [c.label for c in campaign.cases if c is not damaged]
    assert excluded[damaged.label].startswith("report.json unreadable")


def test_in_sample_pulls_divide_by_the_residuals_own_variance_the_hat_matrix():
    # a linear fit d = X θ + noise with errors σ: Var(r_i) = σ_i² (1 − h_ii), h = X (XᵀWX)⁻¹ XᵀW
    rng = np.random.default_rng(4)
    X = np.column_stack([np.ones(7), np.linspace(0.0, 1.0, 7)])
    sigma = rng.uniform(0.5, 1.5, 7)
    d = X @ [1.0, 2.0] + sigma * rng.standard_normal(7)
    Wt = np.diag(1.0 / sigma ** 2)
    cov = np.linalg.inv(X.T @ Wt @ X)
    fit = X @ cov @ X.T @ Wt @ d
    h = np.diag(X @ cov @ X.T @ Wt)
    pulls = residual_pulls(d[:, None], fit[:, None], sigma[:, None], np.zeros((7, 1)), X[:, None, :], cov)
    np.testing.assert_allclose(pulls[:, 0], (d - fit) / (sigma * np.sqrt(1.0 - h)), rtol=1e-12)
    assert np.sum(h) == pytest.approx(2.0)  # the leverages add up to the parameters fitted


class LinearTheory:
    """A theory linear in the fitted inputs, f_c(θ) = X_c θ (cases × 3 numbers): the fit, its stall and the
    leave-one-out have exact answers. ``jacobian_sign`` −1 hands the fit a Jacobian of the wrong sign."""

    def __init__(self, X, jacobian_sign=1.0):
        self.X, self.sign = np.asarray(X, dtype=float), jacobian_sign
        self.cases = list(range(len(self.X)))
        self.fit = ("e", "c")

    def values(self, case, theta):
        return {"case": case, "theta": np.array(theta, dtype=float)}

    def evaluate(self, point_sets):
        numbers = [[list(self.X[v["case"]] @ v["theta"]) for v in pts] for pts in point_sets]
        return numbers, [["full"] * len(pts) for pts in point_sets], [None] * len(point_sets)

    def at(self, theta):
        return self.X @ np.asarray(theta), ["full"] * len(self.X), [None] * len(self.X)

    def adopt(self, firsts):
        pass

    def jacobian(self, theta, f0, solutions):
        return self.sign * self.X


def linear_campaign(outlier=0.0):
    """Six cases of a linear theory, data X θ* (θ* = (0.7, 0.6)) with unit errors, the last case's q
    moved by ``outlier``."""
    rng = np.random.default_rng(7)
    X = rng.uniform(0.5, 2.0, (6, 3, 2))
    dem = X @ np.array([0.7, 0.6])
    dem[-1, 1] += outlier
    return X, dem, np.ones_like(dem)


def test_the_fit_of_a_linear_theory_is_its_least_squares_solution_and_a_wrong_jacobian_stalls():
    X, dem, err = linear_campaign(outlier=3.0)
    white = whitening(err, np.zeros((6, 3, 1)))
    exact = np.linalg.lstsq(X.reshape(-1, 2), dem.reshape(-1), rcond=None)[0]
    start = np.array([0.5, 0.5])
    model = LinearTheory(X)
    f0, names, _ = model.at(start)
    fit = fit_inputs(model, start, f0, names, model.jacobian(start, f0, names), dem, white)
    theta = fit.theta
    assert fit.outcome == "converged" and fit.iterations > 0 and fit.at_bound == (False, False)
    # converged means the linearised χ² cannot fall by CHI2_RESOLUTION more: exact for a linear theory
    H = X.reshape(-1, 2).T @ X.reshape(-1, 2)
    assert (theta - exact) @ H @ (theta - exact) < CHI2_RESOLUTION
    # every step the wrong Jacobian proposes raises χ²: no step is found, and that is not convergence
    wrong = LinearTheory(X, jacobian_sign=-1.0)
    stalled = fit_inputs(wrong, start, f0, names, wrong.jacobian(start, f0, names), dem, white)
    assert stalled.outcome == "stalled" and stalled.remaining > 1.0
    np.testing.assert_array_equal(stalled.theta, start)  # no step was accepted


def test_leave_one_out_of_a_linear_theory_is_the_exact_refit_without_the_case_and_exposes_an_outlier():
    X, dem, err = linear_campaign(outlier=4.0)
    theta = np.linalg.lstsq(X.reshape(-1, 2), dem.reshape(-1), rcond=None)[0]
    model = LinearTheory(X)
    r = dem - X @ theta  # unit errors: whitening is the identity
    f, band, solutions = leave_one_out(model, theta, r, X, X, np.zeros((6, 3)))
    assert solutions == ["full"] * 6
    for k in range(6):
        keep = np.arange(6) != k
        refit = np.linalg.lstsq(X[keep].reshape(-1, 2), dem[keep].reshape(-1), rcond=None)[0]
        np.testing.assert_allclose(f[k], X[k] @ refit, rtol=1e-10)
        cov_k = np.linalg.inv(X[keep].reshape(-1, 2).T @ X[keep].reshape(-1, 2))
        np.testing.assert_allclose(band[k], np.sqrt(np.einsum("of,fg,og->o", X[k], cov_k, X[k])), rtol=1e-10)
    # the fit to all is pulled towards the outlier, the others' prediction is not
    loo = (dem[-1, 1] - f[-1, 1]) / np.hypot(1.0, band[-1, 1])
    assert loo > 3.0 and dem[-1, 1] - f[-1, 1] > dem[-1, 1] - (X @ theta)[-1, 1]


def test_what_chi2_means_is_said_only_of_a_fit_that_succeeded_and_a_too_small_chi2_is_named():
    assert "consistent with one parameter set" in meaning(1.0, 0.4, 7)
    assert "does not explain" in meaning(3.0, 1e-4, 7)
    assert "errors are overstated" in meaning(1e-4, 1.0 - 1e-9, 7)
    assert meaning(1.0, 0.4, 7, status=1).startswith("not tested")


def test_a_trend_is_significant_exactly_when_its_slope_exceeds_students_factor_times_its_error():
    # nine cases, ratios exactly on a line in W (no scatter): slope/stderr = z; t(7) at 97.5 % is 2.365
    cases = [CaseData(str(i), str(i), 0.45 + 0.05 * (i % 3), W, {}, {}) for i, W in enumerate([6.0] * 3 + [10.0] * 3 + [14.0] * 3)]
    W = np.array([c.W for c in cases])
    err = np.full((9, 3), 0.01)
    stderr = 0.01 / math.sqrt(np.sum((W - W.mean()) ** 2))
    for z, significant in ((2.3, False), (2.4, True)):
        ratio = np.ones((9, 3)) + z * stderr * (W - W.mean())[:, None]
        by = {(t.observable, t.variable): t for t in trends(cases, ratio, err)}
        assert by["flow_rate", "W"].slope == pytest.approx(z * stderr, rel=1e-9)
        assert by["flow_rate", "W"].stderr == pytest.approx(stderr, rel=1e-9)
        assert by["flow_rate", "W"].significant is significant
        assert not by["flow_rate", "tan_theta"].significant


def test_a_ratio_that_falls_with_the_particles_friction_is_a_trend_in_friction_not_in_the_angle():
    # the friction-angle grid: ratios 1.6 frictionless and 0.5 frictional at both angles, 2 % errors:
    # slope −2.2 per unit of friction exactly, the change −1.1 across 0–0.5; nothing left for tan θ
    grid = [(0.0, 0.6), (0.0, 0.65), (0.5, 0.6), (0.5, 0.65)]
    cases = [CaseData(str(i), str(i), t, 10.0, {}, {}, friction=mu) for i, (mu, t) in enumerate(grid)]
    ratio = np.array([[1.0, 1.6 if mu == 0 else 0.5, 1.0] for mu, _ in grid])
    by = {(t.observable, t.variable): t for t in trends(cases, ratio, 0.02 * ratio)}
    assert by["flow_rate", "friction"].slope == pytest.approx(-2.2, rel=1e-12)
    assert by["flow_rate", "friction"].change == pytest.approx(-1.1, rel=1e-12)
    assert by["flow_rate", "friction"].significant and not by["flow_rate", "tan_theta"].significant
    assert by["flow_rate", "W"].slope is None


def test_a_variable_with_one_value_has_no_trend_however_its_weighted_spread_rounds():
    # three cases at W = 6: the weighted mean of 6.0 rounds away from 6.0, which must not become a slope
    cases = [CaseData(str(i), str(i), t, 6.0, {}, {}) for i, t in enumerate((0.45, 0.5, 0.55))]
    ratio = np.array([[1.0, 0.9, 1.1], [1.02, 0.95, 1.05], [0.99, 1.0, 1.0]])
    err = np.array([[0.013, 0.013, 0.017], [0.011, 0.021, 0.016], [0.012, 0.017, 0.018]])  # q's errors round
    by = {(t.observable, t.variable): t for t in trends(cases, ratio, err)}
    assert all(by[k, "W"].slope is None and not by[k, "W"].significant for k in ("holdup", "flow_rate", "depth_paper"))
    assert by["flow_rate", "tan_theta"].slope is not None


def test_the_full_solution_solves_every_steady_stored_scaling_case_at_the_corners_of_the_fits_reach():
    # the calibration's fit moves e and c far from the measured inputs; a hole there would stall it, so the
    # flowing corners of its reach (e 0.85 and 0.96, c on its bounds) are solved without a warm start, as
    # `theory_numbers_at` solves them (directly from the analytical guess, else swept in tan θ)
    root = Path(__file__).parents[1] / "docs" / "campaigns" / "scaling-confounded"
    cases, _ = campaign_cases(load_campaign(root / "campaign.toml"), root)
    assert len(cases) == 8  # all nine but W = 6 at tan θ = 0.45, which drifts
    for case in cases:
        inputs = {k: case.inputs[k].value for k in ("alpha", "mu_w")}
        for e, c in itertools.product((0.85, 0.96), BOUNDS["c"]):
            solved = theory_numbers_at(TheoryParameters(e=e, c=c, W=case.W, **inputs), case.tan_theta, True)
            assert solved.full_solution is not None, f"{case.label} at e={e}, c={c}: {solved.message}"
