"""The calibration's fit and its statistics: the residuals whitened by each case's covariance, the fitted
inputs by bounded least squares (:func:`scipy.optimize.least_squares`, trust-region reflective) on the full
solution, their covariance, the in-sample pulls, the leave-one-case-out predictions, the trends left over,
and what the fit's χ² says."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..criteria import CONFIDENCE
from ..judging.statistics import student_factor, weighted_least_squares, with_error
from ..study_records import Trend
from .calibration_cases import OBSERVABLES, CaseData
from .calibration_model import BOUNDS, STEPS, as_array, clip, step

#: the fit's budget: evaluations of every case (accepted steps and rejected trials)
MAX_EVALUATIONS = 60
#: the fit has converged when the Gauss–Newton step moves no parameter by more than this fraction of its
#: difference step, ...
STEP_TOLERANCE = 0.05
#: ... or the linearised χ² can fall by less than this (the parameters within √0.01 = 0.1 σ of its
#: minimum), ...
CHI2_RESOLUTION = 0.01
#: ... or an accepted step lowers χ² by less than this fraction
CHI2_TOLERANCE = 1e-6
#: what a campaign varies that a ratio DEM / theory may follow: the gap, the angle, the particles' friction
TREND_VARIABLES = ("W", "tan_theta", "friction")
#: χ² this far in the lower tail (p above 1 − this) says the stated errors are too large or correlated
LOW_TAIL = 0.01


def base_covariance(dem_err, G, correlation=None) -> np.ndarray:
    """Per case the covariance of its numbers from the DEM and its measured inputs, C⁰ = D R D + G Gᵀ.

    Parameters
    ----------
    dem_err : ndarray, shape (cases, observables)
        σ_DEM, the diagonal of D.
    G : ndarray, shape (cases, observables, inputs)
        The measured inputs' signed shifts
        (:meth:`~analysis.studies.calibration_model.CampaignModel.input_shifts`).
    correlation : ndarray, shape (cases, observables, observables), optional
        R, the DEM numbers' correlation; None: the identity.

    Returns
    -------
    ndarray, shape (cases, observables, observables)
    """
    cases, n = dem_err.shape
    R = np.broadcast_to(np.eye(n), (cases, n, n)) if correlation is None else np.asarray(correlation, dtype=float)
    return np.einsum("co,cop,cp->cop", dem_err, R, dem_err) + np.einsum("com,cpm->cop", G, G)


def whitening(dem_err, G, correlation=None, model_variance=None):
    """Per case the inverse Cholesky factor of the covariance of its numbers.

    C = D R D + G Gᵀ (:func:`base_covariance`) + diag(model_variance), the last the model error's
    (ε_k s_ik)² (:mod:`analysis.studies.model_error`): residuals and Jacobian rows multiplied by it are
    independent with unit variance.

    Parameters
    ----------
    dem_err : ndarray, shape (cases, observables)
        σ_DEM.
    G : ndarray, shape (cases, observables, inputs)
        The measured inputs' signed shifts.
    correlation : ndarray, shape (cases, observables, observables), optional
        R; None: the identity.
    model_variance : ndarray, shape (cases, observables), optional
        The model error's variance of each number; None: no model error.

    Returns
    -------
    ndarray, shape (cases, observables, observables)
        L⁻¹ with C = L Lᵀ.
    """
    C = base_covariance(dem_err, G, correlation)
    if model_variance is not None:
        C = C + np.einsum("co,op->cop", model_variance, np.eye(dem_err.shape[1]))
    return np.linalg.inv(np.linalg.cholesky(C))


def residuals(f, dem, white):
    """The whitened residuals of the data about the theory, and χ².

    Parameters
    ----------
    f, dem : ndarray, shape (cases, observables)
        The theory's numbers and the DEM's.
    white : ndarray, shape (cases, observables, observables)
        :func:`whitening`.

    Returns
    -------
    r : ndarray, shape (cases, observables)
        L⁻¹(DEM − f); a NaN theory makes its case's rows NaN.
    chi2 : float
        Σ r² over the finite rows (a trial point with a NaN row is never accepted).
    """
    r = np.einsum("cpo,co->cp", white, dem - f)
    return r, float(np.sum(np.where(np.isfinite(r), r, 0.0) ** 2))


def usable(A, r):
    """The rows (numbers) of the whitened Jacobian and residuals that are finite.

    Parameters
    ----------
    A : ndarray, shape (cases, observables, fitted)
    r : ndarray, shape (cases, observables)

    Returns
    -------
    A, r : ndarray
        Flattened to (rows, fitted) and (rows,), the rows with a NaN in either left out.
    """
    A, r = A.reshape(-1, A.shape[-1]), r.reshape(-1)
    ok = np.isfinite(r) & np.all(np.isfinite(A), axis=1)
    return A[ok], r[ok]


def covariance(A: np.ndarray) -> np.ndarray:
    """The fitted inputs' covariance (AᵀA)⁻¹ from the usable rows of the whitened Jacobian.

    Parameters
    ----------
    A : ndarray, shape (..., fitted)

    Returns
    -------
    ndarray, shape (fitted, fitted)
        NaN where the rows do not constrain every parameter (fewer rows than parameters, or a singular AᵀA):
        the calibration then reports them unconstrained (status 4).
    """
    rows = A.reshape(-1, A.shape[-1])
    rows = rows[np.all(np.isfinite(rows), axis=1)]
    n = A.shape[-1]
    if rows.shape[0] < n or np.linalg.matrix_rank(rows) < n:
        return np.full((n, n), np.nan)
    return np.linalg.inv(rows.T @ rows)


@dataclass(frozen=True)
class InputFit:
    """Where :func:`fit_inputs` ended: the fitted inputs ``theta``, the cases' numbers ``f`` (cases ×
    observables), their solutions' names and the Jacobian ``J`` (cases × observables × fitted) there, χ², the
    ``iterations`` taken, the ``outcome`` and ``remaining``, the linearised χ² decrease still possible at θ
    over max(1, χ²/dof) (the square of the distance to that minimum in scaled σ), and per parameter whether
    it is ``at_bound``: the linearised minimum without the bounds lies beyond its bound."""

    theta: np.ndarray
    f: np.ndarray
    J: np.ndarray
    chi2: float
    iterations: int
    outcome: str
    solutions: list[str]
    remaining: float
    at_bound: tuple[bool, ...]


class _Objective:
    """The whitened residuals and Jacobian of the model at θ for :func:`scipy.optimize.least_squares`.

    Trust-region reflective asks for the Jacobian exactly at each point it accepts (and at its start): there
    the model adopts that point's solutions as its warm starts, and the point becomes the fit's current one
    (``theta``, ``f``, ``solutions``, ``chi2``, ``J``)."""

    def __init__(self, model, dem, white, theta, f, solutions, J):
        self.model, self.dem, self.white = model, dem, white
        self.evaluated = {np.asarray(theta, float).tobytes(): (f, solutions, None)}
        self.theta, self.f, self.solutions, self.J = np.array(theta, float), f, solutions, J
        self.chi2 = residuals(f, dem, white)[1]
        self.iterations, self.state, self.remaining = 0, None, math.nan
        self.at_bound = (False,) * len(model.fit)

    def residuals(self, theta):
        """θ → (f(θ) − DEM) whitened, flattened; NaN where a case is not solved by the full solution (such a
        trial point is never accepted)."""
        known = self.evaluated.get(theta.tobytes())
        if known is None:
            known = self.model.at(theta)
            self.evaluated[theta.tobytes()] = known
        f, solutions, _ = known
        r = residuals(f, self.dem, self.white)[0].reshape(-1)
        return np.full(r.size, np.nan) if np.isnan(f).any() or any(s != "full" for s in solutions) else -r

    def jacobian(self, theta):
        """θ, a point just accepted → the whitened Jacobian there, flattened; a row not solved by the same
        solution is zero (it leaves the step: it adds to neither JᵀJ nor Jᵀr)."""
        if not np.array_equal(theta, self.theta) or self.J is None:
            f, solutions, firsts = self.evaluated[theta.tobytes()]
            self.model.adopt(firsts)
            self.theta, self.f, self.solutions = np.array(theta, float), f, solutions
            self.chi2 = residuals(f, self.dem, self.white)[1]
            self.J = self.model.jacobian(self.theta, f, solutions)
            self.evaluated = {theta.tobytes(): (f, solutions, None)}  # the trials before it are done with
        A = np.einsum("cpo,cof->cpf", self.white, self.J).reshape(-1, len(self.model.fit))
        return np.where(np.isfinite(A), A, 0.0)

    def check(self) -> str | None:
        """'converged' (the Gauss–Newton step below ``STEP_TOLERANCE`` of the difference steps, or the linearised
        χ² within ``CHI2_RESOLUTION`` of its minimum), 'unconstrained' (fewer usable numbers than parameters, or a
        singular normal matrix) or None, at the current point; sets ``remaining`` and ``at_bound``."""
        n_fit = len(self.model.fit)
        r = residuals(self.f, self.dem, self.white)[0]
        A, b = usable(np.einsum("cpo,cof->cpf", self.white, self.J), r)
        if A.shape[0] < n_fit or np.linalg.matrix_rank(A) < n_fit:
            return "unconstrained"
        H, g = A.T @ A, A.T @ b
        tolerance = STEP_TOLERANCE * np.abs([step(n, x) for n, x in zip(self.model.fit, self.theta)])
        unbounded = self.theta + np.linalg.solve(H, g)
        self.at_bound = tuple(bool(x < BOUNDS[n][0] or x > BOUNDS[n][1]) for x, n in zip(unbounded, self.model.fit))
        gauss_newton = clip(unbounded, self.model.fit) - self.theta
        # a misfit (χ²/dof > 1) scales the resolution as it scales the errors (``stderr_scaled``)
        scale = max(1.0, self.chi2 / max(b.size - n_fit, 1))
        self.remaining = float(g @ np.linalg.solve(H, g)) / scale
        return "converged" if np.all(np.abs(gauss_newton) <= tolerance) or self.remaining < CHI2_RESOLUTION else None

    def callback(self, intermediate):
        """After each iteration: stop where :meth:`check` says the fit is done."""
        self.iterations += 1
        self.state = self.check()
        if self.state is not None:
            raise StopIteration


def fit_inputs(model, theta, f, solutions, J, dem, white) -> InputFit:
    """Minimise χ² = Σ ‖L⁻¹(DEM − f(θ))‖² over the fitted inputs θ inside ``BOUNDS``.

    Trust-region reflective least squares (:func:`scipy.optimize.least_squares`, strictly inside the
    bounds) with the model's forward-difference Jacobian (each case's rows whitened by ``white``), from
    ``theta``, where every case is solved; a trial point is accepted only where every case is solved by
    the full solution. It stops when :meth:`_Objective.check` says converged; when no trial step longer
    than ``STEP_TOLERANCE`` of the smallest difference step lowers χ² (outcome 'resolution', the full
    solution's numbers being rough on that scale, while the linearised minimum lies within one scaled σ;
    'stalled', the same, the minimum farther); when an accepted step lowers χ² by less than
    ``CHI2_TOLERANCE`` of it ('converged'); or after ``MAX_EVALUATIONS`` ('iterations').

    Parameters
    ----------
    model : CampaignModel
        The cases' theory (or any object with its ``fit``, ``at``, ``adopt`` and ``jacobian``).
    theta : ndarray
        The start, inside ``BOUNDS``.
    f : ndarray, shape (cases, observables)
        The numbers at ``theta``, every case solved by the full solution.
    solutions : list of str
        Their solutions' names.
    J : ndarray, shape (cases, observables, fitted)
        The Jacobian at ``theta``.
    dem : ndarray, shape (cases, observables)
        The DEM's numbers.
    white : ndarray, shape (cases, observables, observables)
        :func:`whitening` of the cases' covariance.

    Returns
    -------
    InputFit
        Its outcome 'converged', 'resolution', 'stalled', 'iterations' or 'unconstrained'.
    """
    objective = _Objective(model, dem, white, theta, f, solutions, J)
    state = objective.check()
    if state is None:
        lower, upper = (np.array([BOUNDS[n][i] for n in model.fit]) for i in (0, 1))
        result = least_squares(objective.residuals, objective.theta, jac=objective.jacobian, bounds=(lower, upper),
                               method="trf", x_scale=np.array([STEPS[n] for n in model.fit]), ftol=CHI2_TOLERANCE,
                               xtol=STEP_TOLERANCE * min(STEPS[n] for n in model.fit), gtol=None,
                               max_nfev=MAX_EVALUATIONS, callback=objective.callback)
        if objective.state is not None:
            state = objective.state
        elif result.status == 0:
            state = "iterations"
        elif result.status in (2, 4):
            state = "converged"
        else:  # the trial steps fell below the step tolerance (status 3)
            state = objective.check() or ("resolution" if objective.remaining < 1.0 else "stalled")
    return InputFit(objective.theta, objective.f, objective.J, objective.chi2, objective.iterations, state,
                    objective.solutions, objective.remaining, objective.at_bound)


def residual_pulls(dem, theory, dem_err, var_in, J, cov) -> np.ndarray:
    """In-sample pulls (DEM − theory)/σ_r with σ_r² = σ_DEM² + σ_in² − (J C Jᵀ)_jj, the residual's own variance.

    The fit pulls the theory towards the data it was fitted to, by the leverage (J C Jᵀ)_jj of that number (for
    a linear fit with errors σ alone, σ² h_ii with h the hat matrix), so a residual scatters less than
    σ_DEM² + σ_in².

    Parameters
    ----------
    dem, theory, dem_err : ndarray, shape (cases, observables)
        The DEM's numbers, the calibrated theory's and σ_DEM.
    var_in : ndarray, shape (cases, observables)
        σ_in², the measured inputs' share of each number's variance (and the model error's, where fitted).
    J : ndarray, shape (cases, observables, fitted)
        The Jacobian.
    cov : ndarray, shape (fitted, fitted)
        C, the fitted inputs' covariance.

    Returns
    -------
    ndarray, shape (cases, observables)
        NaN where σ_r² is not positive.
    """
    leverage = np.einsum("cof,fg,cog->co", J, cov, J)
    variance = dem_err ** 2 + var_in - leverage
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(variance > 0, (dem - theory) / np.sqrt(np.where(variance > 0, variance, 1.0)), np.nan)


def leave_one_out(model, theta, r, A, J, var_in):
    """Each case predicted by the fit to the others: that fit linearised, one Gauss–Newton step from θ with
    the case's rows removed (exact for a linear model), and the case solved there.

    Parameters
    ----------
    model : CampaignModel
        The cases' theory.
    theta : ndarray
        The fit to every case.
    r, A : ndarray
        The whitened residuals (cases × observables) and Jacobian (cases × observables × fitted) there.
    J : ndarray
        The Jacobian, not whitened.
    var_in : ndarray, shape (cases, observables)
        The variance of each number from the case's measured inputs (and the model error, where fitted: a
        prediction of a case is uncertain by it too).

    Returns
    -------
    theory, band : ndarray, shape (cases, observables)
        Each case's numbers at its refit and their band (the refit's covariance and ``var_in``); NaN where
        there is no prediction.
    solutions : list of str
        Per case, 'full'; 'unconstrained' where the others do not constrain every parameter, 'analytical' or
        'none' where the full solution failed there.
    """
    refits = []
    for k in range(len(model.cases)):
        keep = np.arange(len(model.cases)) != k
        cov_k = covariance(A[keep])
        Ak, rk = usable(A[keep], r[keep])
        shift = cov_k @ (Ak.T @ rk)
        refits.append((clip(theta + shift, model.fit) if np.all(np.isfinite(shift)) else None, cov_k))
    numbers, names, _ = model.evaluate([[model.values(c, theta if t is None else t)]
                                        for c, (t, _) in zip(model.cases, refits)])
    f = as_array([n[0] for n in numbers])
    band = np.array([np.sqrt(np.einsum("of,fg,og->o", J[k], cov_k, J[k]) + var_in[k])
                     for k, (_, cov_k) in enumerate(refits)])
    solutions = ["unconstrained" if t is None else n[0] for (t, _), n in zip(refits, names)]
    for k, solution in enumerate(solutions):
        if solution != "full":
            f[k] = band[k] = np.nan
    return f, band, solutions


def trends(cases: list[CaseData], ratio: np.ndarray, ratio_err: np.ndarray) -> list[Trend]:
    """The ratio DEM / theory of each observable against each of ``TREND_VARIABLES`` (W, tan θ, the particles'
    friction), each slope tested at ``CONFIDENCE`` on its own.

    The slope is the weighted straight line's (:func:`analysis.judging.statistics.weighted_least_squares`,
    its error inflated by the Birge ratio of the scatter about the line). With m slopes tested (a variable
    with one value has none) a set that explains every case shows at least one significant in up to
    1 − 0.95^m of campaigns (:func:`chance_trend`; 26 % for six, fewer as the three ratios are correlated),
    so one marginal trend alone is weak evidence. A family-wise test (Bonferroni,
    99.2 % each) was rejected: on a campaign of four cases (two degrees of freedom per slope) it misses a
    planted 20 % trend in q.

    Parameters
    ----------
    cases : list of CaseData
        The cases, in the rows' order.
    ratio, ratio_err : ndarray, shape (cases, observables)
        DEM / theory and its standard error (NaN: no ratio).

    Returns
    -------
    list of Trend
        Per variable and observable; slope None where fewer than three cases have a ratio or the variable
        has one value only (or is unknown, None, for some case).
    """
    out = []
    for variable in TREND_VARIABLES:
        x = np.array([getattr(c, variable) for c in cases], dtype=float)  # None (unknown) becomes NaN
        for j, name in enumerate(OBSERVABLES):
            y, s = ratio[:, j], ratio_err[:, j]
            ok = with_error(y, s)
            # one value of the variable leaves no slope; its weighted spread is rounding, not zero
            if not np.all(np.isfinite(x)) or ok.sum() < 3 or np.ptp(x[ok]) == 0:
                out.append(Trend(name, variable, None, None, None, False))
                continue
            line = weighted_least_squares(np.column_stack([np.ones(int(ok.sum())), x[ok]]), y[ok], s[ok])
            slope, stderr = float(line.coefficients[1]), float(line.stderr[1])
            factor = student_factor(line.dof)
            out.append(Trend(name, variable, slope, stderr, slope * float(np.ptp(x[ok])), bool(abs(slope) > factor * stderr)))
    return out


def chance_trend(tested: int) -> float:
    """The most often a set that explains every case shows a significant trend by chance: 1 − CONFIDENCE^m over
    m tested slopes (:func:`trends`; independent slopes, the upper bound).

    Parameters
    ----------
    tested : int
        The slopes tested (a :class:`Trend` with a slope).

    Returns
    -------
    float
    """
    return 1.0 - CONFIDENCE ** tested


def fit_status(outcome: str, fallback: list[str], parameters: dict, iterations: int,
               incomplete: dict[str, str], remaining: float = math.nan) -> tuple[int, str]:
    """The calibration's status and message.

    Parameters
    ----------
    outcome : str
        :attr:`InputFit.outcome`, or 'passes' where the inputs still moved after the calibration's last pass.
    fallback : list of str
        The cases not solved by the full solution at the fit.
    parameters : dict
        The fitted :class:`FittedParameter` s.
    iterations : int
        The fit's iterations.
    incomplete : dict
        Case label → what its band lacks (:attr:`CampaignModel.incomplete`).
    remaining : float
        :attr:`InputFit.remaining`.

    Returns
    -------
    status : int
        0 converged (or to the full solution's resolution, said); 1 not converged; 2 a case not solved by
        the full solution at the fit; 3 a parameter on its bound; 4 the data do not constrain every parameter.
    message : str
    """
    at_bound = [n for n, p in parameters.items() if p.at_bound]
    partial = "".join(f"; case {label}: {why}" for label, why in sorted(incomplete.items()))
    if outcome == "unconstrained" or any(p.stderr is None for p in parameters.values()):
        return 4, f"the cases' numbers do not constrain every fitted parameter (after {iterations} iterations){partial}"
    if fallback:
        return 2, (f"the full solution did not solve {', '.join(fallback)} at the fit, so the fit is not the full "
                   f"solution's{partial}")
    distance = f"the linearised minimum {math.sqrt(remaining):.2g} (scaled) sigma away" if math.isfinite(remaining) else ""
    if outcome not in ("converged", "resolution"):
        why = {"stalled": "no step lowers chi2, " + distance,
               "passes": "the inputs still moved when the covariance was evaluated again for the last time"}
        return 1, f"not converged: {why.get(outcome, 'evaluations spent')} after {iterations} iterations{partial}"
    if at_bound:
        return 3, f"converged on the bound of {', '.join(at_bound)}: its error is not defined{partial}"
    if outcome == "resolution":
        return 0, (f"converged to the full solution's resolution in {iterations} iterations: no shorter step lowers "
                   f"chi2, {distance}{partial}")
    return 0, f"converged in {iterations} iterations{partial}"


def meaning(chi2_per_dof: float | None, p_value: float | None, dof: int, status: int = 0,
            model_error: bool = False) -> str:
    """What χ²/dof and its p-value say, for a fit of ``status`` (only a converged fit, 0 or 3, is tested).

    Parameters
    ----------
    chi2_per_dof, p_value : float or None
        The fit's; None without degrees of freedom.
    dof : int
        Its degrees of freedom.
    status : int
        :func:`fit_status`'s.
    model_error : bool
        The errors include a fitted model error (χ² is then near its degrees of freedom by construction, and
        what the cases say of the theory is the model error's size).

    Returns
    -------
    str
        One sentence: p below 1 − ``CONFIDENCE`` rejects one set for every case, p above 1 − ``LOW_TAIL`` says
        the errors are overstated (or correlated), otherwise the cases are consistent with one set.
    """
    if status not in (0, 3):
        return f"not tested: the fit did not succeed (status {status})"
    if p_value is None:
        return f"no degrees of freedom left ({dof}): the fit cannot be tested"
    stated = f"chi2/dof = {chi2_per_dof:.3g} on {dof} degrees of freedom (p = {p_value:.2g})"
    errors = "the stated errors and the fitted model error" if model_error else "the stated errors"
    if p_value < 1 - CONFIDENCE:
        return (f"{stated}: one parameter set does not explain every case within {errors}; the pulls "
                "and trends say where")
    if p_value > 1 - LOW_TAIL:
        return (f"{stated}: the cases scatter less about one parameter set than {errors} allow: the "
                "errors are overstated or correlated, and the test is weak")
    return f"{stated}: the cases are consistent with one parameter set within {errors}"
