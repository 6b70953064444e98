"""`surfaceflow campaign calibrate DIR`: one set of the theory's inputs for every case of a campaign.

Data: every done case of the campaign whose averaging window is steady (a drifting case is excluded,
with its reason), each giving its DEM holdup, flow rate q and depth (the paper's convention) with their
standard errors, and its measured inputs (``report.json``: e mapped from the collisions, α at the bed,
μ_w = ∫τ_w/∫σ_yy, c the paper's), each with its standard uncertainty.

Fitted and measured: the names in ``fit`` (default e and c: the material's restitution and the
correlation length's coefficient, which no case measures directly) are one value for the whole campaign;
every other input keeps each case's own measured value. A fitted input's measured values are not used.

The fit: generalised least squares of the full solution (:func:`analysis.judging.prediction.theory_numbers_at`,
warm-started from the case's last accepted solution; a case it cannot solve at the start is excluded),

    χ²(θ) = Σ_cases (DEM − f(θ))ᵀ C⁻¹ (DEM − f(θ)),   C = D R D + G Gᵀ + E²,   D = diag(σ_DEM),

per case over its three numbers, where R is the correlation of the case's three DEM numbers (one run
gives all three: the block means of their series in ``profiles.h5`` at the slowest one's block size,
:func:`surfaceflow.infra.timeseries.blocked_correlation`; holdup and depth move together), column m of G,
σ_m ∂f/∂x_m (:func:`analysis.judging.propagation.combine`: the central difference of ±σ_m, one-sided where a
side leaves the case's solution), carries the uncertainty of the case's measured input x_m into the theory —
one input moves all three numbers together, so C is not diagonal. E = diag(ε_k f_k) is the theory's model
error (:mod:`analysis.studies.model_error`, docs/decisions/0027): the theory is good to a fraction ε_k of its
number k over the campaign, ε fitted with the inputs by restricted maximum likelihood (``model_error``, where
the numbers can tell it: :func:`~analysis.studies.model_error.unidentified`; without it E = 0). The minimiser
is bounded least squares (:func:`~analysis.studies.calibration_fit.fit_inputs`: trust-region reflective inside
``BOUNDS``, forward-difference Jacobians) on the residuals whitened by C's Cholesky factor
(:func:`~analysis.studies.calibration_fit.whitening`), C held fixed; then G and ε (at f there) are evaluated
again and the inputs fitted again, pass by pass (the first without a model error),
until a fit takes no step (``MAX_PASSES`` at most). The covariance is (AᵀA)⁻¹ of the whitened Jacobian A;
``stderr`` is its diagonal (the stated errors, and the model error where fitted). Without a model error
``stderr_scaled`` is that times √(χ²/dof) when above 1 (as if the misfit were noise: read it as how loosely
the data pin the parameters, not as an error of a model that fits); with one the misfit is the model error's,
and there is no scaling.

Leave-one-case-out: the parameters refitted without case k, linearised (one Gauss–Newton step from the
fit with case k's rows removed; exact for a linear model, and kept inside ``BOUNDS``, so that a parameter the
fit put on its bound stays there when the others push it the same way), and case k solved there, its band from
that refit's covariance, case k's own G and the model error: a prediction of each case by the others.

Trends: the ratio DEM / calibrated theory of each observable against W, tan θ and the particles' friction
(weighted linear fit over the cases, each ratio's error the DEM's and its measured inputs'): a slope whose
interval at ``CONFIDENCE`` excludes zero is a trend the set does not explain
(:func:`~analysis.studies.calibration_fit.trends`; the tests' joint false-alarm rate,
:func:`~analysis.studies.calibration_fit.chance_trend`).

What χ² means (:func:`~analysis.studies.calibration_fit.meaning`): only a successful fit is tested; p below
1 − ``CONFIDENCE`` rejects one set for every case, p above 1 − ``LOW_TAIL`` says the errors are overstated (or
correlated), otherwise the cases are consistent with one set — not proof that it explains them. With a
fitted model error χ² is near its degrees of freedom by construction: what the cases say of the theory is
then ε, with its profile-likelihood interval and its test of ε = 0; ``chi2_stated`` keeps χ² of the stated
errors alone. Cases are solved in parallel worker
processes (``workers``, default the machine's cores).

The cases: :mod:`analysis.studies.calibration_cases`; the model and its process pool:
:mod:`analysis.studies.calibration_model`; the fit's statistics: :mod:`analysis.studies.calibration_fit`;
calibration.md and the figures: :mod:`analysis.studies.calibration_report`.
"""
from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2 as chi2_distribution

from surfaceflow.infra.errors import InputError

from ..campaigns.campaign import machine_cores
from ..judging.statistics import with_error
from ..records import Parameter
from ..study_records import CalibratedCase, CalibratedNumber, CalibrationRecord, FittedParameter, ModelError
from .calibration_cases import DEFAULT_FIT, INPUTS, OBSERVABLES, CaseData, check_fit, excluded_summary
from .calibration_fit import (
    InputFit,
    base_covariance,
    covariance,
    fit_inputs,
    fit_status,
    leave_one_out,
    meaning,
    residual_pulls,
    residuals,
    trends,
    whitening,
)
from .calibration_model import CampaignModel, NoPool, clip
from .model_error import fit_model_error, model_error_intervals, unidentified

#: the most times the covariance (G at the inputs reached, and the model error) is evaluated and the inputs
#: fitted again; the passes end when a fit takes no step
MAX_PASSES = 6


def _finite(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


@dataclass(frozen=True)
class _Passes:
    """Where the passes of :func:`_fit_passes` ended: the last fit, the measured inputs' shifts G and the model
    error ε there (zero where not fitted), the iterations and passes taken, and the outcome ('passes' where
    the inputs still moved in the last pass allowed, else the last fit's)."""

    fit: InputFit
    G: np.ndarray
    eps: np.ndarray
    iterations: int
    passes: int
    outcome: str


def _fit_passes(model, start, f0, solutions, dem, dem_err, R, model_error: bool) -> _Passes:
    """The inputs fitted at a fixed covariance, then the covariance evaluated again where they are (G, and the
    model error ε at the theory's numbers there: the t₀ scale), until a fit takes no step and ε stays; the first
    pass has no model error (module docstring)."""
    theta, f, J = start, f0, model.jacobian(start, f0, solutions)
    G = model.input_shifts(start, f0, solutions)
    eps = np.zeros(len(OBSERVABLES))
    iterations = 0
    for passes in range(1, MAX_PASSES + 1):
        result = fit_inputs(model, theta, f, solutions, J, dem, whitening(dem_err, G, R, (eps * f) ** 2))
        iterations += result.iterations
        moved = not np.array_equal(result.theta, theta)
        theta, f, J, solutions = result.theta, result.f, result.J, result.solutions
        if moved:
            G = model.input_shifts(theta, f, solutions)
        used, eps = eps, (fit_model_error(dem - f, base_covariance(dem_err, G, R), f, J) if model_error else eps)
        if result.outcome not in ("converged", "resolution") or (not moved and np.array_equal(eps, used)):
            return _Passes(result, G, eps, iterations, passes, result.outcome)
    return _Passes(result, G, eps, iterations, MAX_PASSES, "passes")


def calibrate(cases: list[CaseData], fit=DEFAULT_FIT, workers: int | None = None, campaign: str = "",
              excluded: dict | None = None, model_error: bool = True) -> CalibrationRecord:
    """One parameter set for ``cases`` (module docstring).

    Parameters
    ----------
    cases : list of CaseData
        The campaign's cases (:func:`~analysis.studies.calibration_cases.campaign_cases`).
    fit : sequence of str
        The inputs fitted to every case at once (default e and c).
    workers : int, optional
        Worker processes that solve the cases (default: the machine's cores, at most one per case).
    campaign : str
        The campaign's name, for the record and errors.
    excluded : dict, optional
        Label → why, of the cases already left out; the cases the full solution cannot start from join them.
    model_error : bool
        Fit the theory's fractional model error per observable beside the inputs where the numbers can
        (:func:`~analysis.studies.model_error.unidentified`; False: the stated errors alone, the inputs' errors
        also scaled by the Birge ratio).

    Returns
    -------
    CalibrationRecord

    Raises
    ------
    InvalidParameter
        Where ``fit`` names anything but the inputs.
    InputError
        Where no case is given, or too few cases are left to fit ``fit``.
    """
    fit = check_fit(fit)
    if not cases:
        raise InputError(f"campaign {campaign!r}: no case to calibrate on{excluded_summary(excluded or {})}",
                         field="cases")
    n_obs = len(cases) * len(OBSERVABLES)
    if n_obs <= len(fit):
        raise InputError(f"fit={','.join(fit)}: {len(fit)} parameters from {n_obs} numbers of {len(cases)} case(s); "
                         "fit fewer or add cases", field="fit")
    start_time = time.monotonic()
    workers = workers or min(machine_cores(), len(cases))
    excluded = dict(excluded or {})
    start = clip(np.array([float(np.mean([c.inputs[n].value for c in cases])) for n in fit]), fit)
    with ProcessPoolExecutor(workers) if workers > 1 else NoPool() as executor:
        model = CampaignModel(cases, fit, executor if workers > 1 else None)
        f0, solutions, firsts = model.at(start)
        model.adopt(firsts)
        keep = []
        for i, (c, row, solution) in enumerate(zip(cases, f0, solutions)):  # a case the full solution cannot start from
            if solution == "full" and np.all(np.isfinite(row)):
                keep.append(i)
            else:
                excluded[c.label] = (f"the full solution does not solve it at the start "
                                     f"({', '.join(f'{n} = {x:.4g}' for n, x in zip(fit, start))}; {solution})")
        if len(keep) * len(OBSERVABLES) <= len(fit):
            raise InputError(f"campaign {campaign!r}: {len(keep)} case(s) left to fit {len(fit)} parameters"
                             f"{excluded_summary(excluded)}", field="cases")
        if len(keep) < len(cases):
            model, f0, solutions = model.restricted(keep), f0[keep], [solutions[i] for i in keep]
        cases = model.cases
        dem = np.array([[c.dem[k][0] for k in OBSERVABLES] for c in cases], dtype=float)
        dem_err = np.array([[c.dem[k][1] for k in OBSERVABLES] for c in cases], dtype=float)
        counts = with_error(dem, dem_err).sum(axis=0).tolist()
        note = unidentified(dict(zip(OBSERVABLES, counts)), len(fit)) if model_error else None
        model_error = model_error and note is None
        R = np.array([np.eye(len(OBSERVABLES)) if c.dem_correlation is None else c.dem_correlation for c in cases])
        passes = _fit_passes(model, start, f0, solutions, dem, dem_err, R, model_error)
        result, G, eps = passes.fit, passes.G, passes.eps
        theta, f, J, solutions = result.theta, result.f, result.J, result.solutions
        var_model = (eps * f) ** 2
        white = whitening(dem_err, G, R, var_model)
        r, chi2 = residuals(f, dem, white)
        A = np.einsum("cpo,cof->cpf", white, J)
        var_measured = np.sum(G ** 2, axis=-1)
        var_in = var_measured + var_model
        cov = covariance(A)
        loo = leave_one_out(model, theta, r, A, J, var_in)
    errors = {}
    if model_error:
        interval = model_error_intervals(eps, dem - f, base_covariance(dem_err, G, R), f, J)
        errors = {k: ModelError(float(interval.values[j]), float(interval.lower[j]), float(interval.upper[j]),
                                float(interval.p_zero[j])) for j, k in enumerate(OBSERVABLES)}
    dof = int(np.isfinite(r).sum()) - len(fit)  # the numbers χ² counts
    chi2_per_dof = chi2 / dof if dof > 0 else None
    p_value = float(chi2_distribution.sf(chi2, dof)) if dof > 0 else None
    # without a model error, the misfit scales the errors as if it were noise (the Birge ratio)
    scale = None if model_error else math.sqrt(max(1.0, chi2_per_dof or 1.0))
    stderr = np.sqrt(np.diag(cov))
    parameters = {n: FittedParameter(float(theta[i]), _finite(stderr[i]),
                                     None if scale is None else _finite(stderr[i] * scale), float(start[i]),
                                     result.at_bound[i])
                  for i, n in enumerate(fit)}
    band = np.sqrt(np.einsum("cof,fg,cog->co", J, cov, J) + var_in)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = dem / f
        # the fitted parameters' share of the band is common to every case: it moves all ratios together and
        # would hide a trend, so a ratio carries the DEM's and its measured inputs' errors only (a scatter
        # beyond them, the model error's, inflates a trend's error by its line's Birge ratio)
        ratio_err = np.abs(ratio) * np.sqrt((dem_err / dem) ** 2 + var_measured / f ** 2)
    pulls = residual_pulls(dem, f, dem_err, var_in, J, cov)
    fallback = [f"{c.label} ({s})" for c, s in zip(cases, solutions) if s != "full"]
    status, message = fit_status(passes.outcome, fallback, parameters, passes.iterations, model.incomplete,
                                 result.remaining)
    record_cases = []
    for i, c in enumerate(cases):
        numbers = {}
        for j, name in enumerate(OBSERVABLES):
            lo_f, lo_band = loo[0][i, j], loo[1][i, j]
            numbers[name] = CalibratedNumber(
                float(dem[i, j]), float(dem_err[i, j]), _finite(f[i, j]), _finite(band[i, j]),
                _finite(pulls[i, j]),
                _finite(lo_f), _finite(lo_band), _finite((dem[i, j] - lo_f) / math.hypot(dem_err[i, j], lo_band)))
        inputs = {k: (Parameter(float(theta[fit.index(k)]), "fitted to the campaign",
                                parameters[k].stderr or 0.0) if k in fit else c.inputs[k]) for k in INPUTS}
        record_cases.append(CalibratedCase(c.label, c.directory, c.tan_theta, c.W, inputs, solutions[i], numbers,
                                           loo[2][i], R[i].tolist(), c.friction))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(stderr, stderr)
    return CalibrationRecord(
        campaign=campaign, success=status == 0, status=status, message=message, fitted=list(fit),
        measured=[k for k in INPUTS if k not in fit], observables=list(OBSERVABLES), parameters=parameters,
        covariance=cov.tolist(), correlation=corr.tolist(), model_error=errors, model_error_note=note or "", chi2=chi2,
        chi2_stated=residuals(f, dem, whitening(dem_err, G, R))[1], dof=dof, chi2_per_dof=chi2_per_dof,
        p_value=p_value, meaning=meaning(chi2_per_dof, p_value, dof, status, model_error), cases=record_cases,
        excluded=excluded, trends=trends(cases, ratio, ratio_err), iterations=passes.iterations,
        passes=passes.passes, solves=model.solves, workers=workers, wall_time_s=time.monotonic() - start_time)
