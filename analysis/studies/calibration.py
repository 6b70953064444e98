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

    χ²(θ) = Σ_cases (DEM − f(θ))ᵀ C⁻¹ (DEM − f(θ)),   C = D R D + G Gᵀ,   D = diag(σ_DEM),

per case over its three numbers, where R is the correlation of the case's three DEM numbers (one run
gives all three: the block means of their series in ``profiles.h5`` at the slowest one's block size,
:func:`surfaceflow.infra.timeseries.blocked_correlation`; holdup and depth move together), column m of G, ∂f/∂x_m σ_m (a forward difference of one σ_m),
carries the uncertainty of the case's measured input x_m into the theory — one input moves all three
numbers together, so C is not diagonal; G is evaluated at the start and again at the fit (two passes).
The minimiser is Levenberg–Marquardt with forward-difference Jacobians, inside ``BOUNDS``, on the
residuals whitened by C's Cholesky factor (:func:`whitening`). The covariance is (AᵀA)⁻¹ of the whitened
Jacobian A; ``stderr`` is its diagonal (the errors as stated),
``stderr_scaled`` that times √(χ²/dof) when above 1 (as if the misfit were noise: read it as how
loosely the data pin the parameters, not as an error of a model that fits).

Leave-one-case-out: the parameters refitted without case k, linearised (one Gauss–Newton step from the
fit with case k's rows removed; exact for a linear model), and case k solved there, its band from that
refit's covariance and case k's own G: a real prediction of each case by the others.

Trends: the ratio DEM / calibrated theory of each observable against W and against tan θ (weighted linear
fit over the cases, each ratio's error the DEM's and its measured inputs'): a slope whose interval at
``CONFIDENCE`` excludes zero is a trend the set does not explain (:func:`trends` on the six tests' joint
false-alarm rate).

What χ² means (``meaning``): only a successful fit is tested; p below 1 − ``CONFIDENCE`` rejects one set
for every case, p above 1 − ``LOW_TAIL`` says the errors are overstated (or correlated), otherwise the
cases are consistent with one set — not proof that it explains them. Cases are solved in parallel worker processes (``workers``, default the machine's cores).
"""
from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import chi2 as chi2_distribution

from dem_cases.campaign import Campaign
from surfaceflow.infra.errors import InputError, InvalidParameter
from surfaceflow.infra.plotting import new_figure, save_figure
from surfaceflow.infra.timeseries import blocked_correlation
from surfaceflow.parameters import TheoryParameters

from ..campaigns.campaign import case_state, machine_cores
from ..criteria import CONFIDENCE
from ..judging.compare import student_factor
from ..judging.origins import outside_range
from ..judging.prediction import theory_numbers_at
from ..markdown import fmt
from ..profiles.coarse_grain import read_profiles
from ..records import (
    CalibratedCase,
    CalibratedNumber,
    CalibrationRecord,
    ComparisonReport,
    FittedParameter,
    Parameter,
    Trend,
)

CALIBRATION_FILE = "calibration.json"
#: the inputs that may be fitted, in TheoryParameters' names
INPUTS = ("e", "c", "alpha", "mu_w")
DEFAULT_FIT = ("e", "c")
#: the DEM numbers the fit uses
OBSERVABLES = ("holdup", "flow_rate", "depth_paper")
#: the box the fit stays in: the theory's range of each input, with a margin from its singular ends; c from
#: half the paper's 0.5, because below it the full solution fails from the analytical guess (measured on the
#: scaling cases W = 6 and 14 at c = 0.05–0.2: it fails at e = 0.9 and 0.96, and at W = 14 at 0.85 too)
BOUNDS = {"e": (0.05, 0.98), "c": (0.25, 5.0), "alpha": (0.02, 1.5), "mu_w": (0.01, 2.0)}
#: forward-difference steps of the Jacobian: large against the solver's relative tolerance (1e-4)
STEPS = {"e": 2e-3, "c": 5e-3, "alpha": 2e-3, "mu_w": 2e-3}
MAX_ITERATIONS = 30
#: the fit has converged when the Gauss–Newton step moves no parameter by more than this fraction of its
#: difference step, ...
STEP_TOLERANCE = 0.05
#: ... or the linearised χ² can fall by less than this (the parameters within √0.01 = 0.1 σ of its
#: minimum), ...
CHI2_RESOLUTION = 0.01
#: ... or an accepted step lowers χ² by less than this fraction
CHI2_TOLERANCE = 1e-6
TREND_VARIABLES = ("W", "tan_theta")


@dataclass(frozen=True)
class CaseData:
    """One case as the fit sees it: ``dem`` maps each observable to (value, stderr); ``inputs`` the
    case's measured :class:`Parameter`s (e, alpha, c, mu_w); ``dem_correlation`` (3, 3) the correlation
    of its DEM numbers, in ``OBSERVABLES`` order (one run gives all three; None: independent)."""

    label: str
    directory: str
    tan_theta: float
    W: float
    dem: dict
    inputs: dict
    dem_correlation: np.ndarray | None = None


def steady_cases(campaign: Campaign, root) -> tuple[list, dict[str, str]]:
    """([(case, its ComparisonReport)] of the done cases with a steady window, {label: why excluded})."""
    root = Path(root)
    chosen, excluded = [], {}
    for case in campaign.cases:
        state = case_state(case, root)
        if state["state"] != "done":
            excluded[case.label] = f"not done ({state['state']}{': ' + state['reason'] if state['reason'] else ''})"
            continue
        try:
            report = ComparisonReport.read(root / case.directory / "report.json")
        except InputError as exc:
            excluded[case.label] = f"report.json unreadable ({exc})"
            continue
        if not report.steady_state.steady:
            excluded[case.label] = f"not steady ({report.steady_state.message})"
            continue
        chosen.append((case, report))
    return chosen, excluded


def campaign_cases(campaign: Campaign, root, fit=DEFAULT_FIT) -> tuple[list[CaseData], dict[str, str]]:
    """(the done, steady cases of a campaign directory as the fit sees them, {label: why excluded}). An
    input the fit does not fit must be measured; a fitted one that is not starts from the theory's
    reference value."""
    chosen, excluded = steady_cases(campaign, root)
    cases = []
    for case, report in chosen:
        dem = {c.name: (c.dem, c.dem_stderr) for c in report.comparisons if c.name in OBSERVABLES}
        missing = [k for k in OBSERVABLES if k not in dem or dem[k][0] is None or not dem[k][1]]
        if missing:
            excluded[case.label] = f"no DEM {', '.join(missing)} with a standard error"
            continue
        inputs = {k: report.parameters.get(k) for k in INPUTS}
        unmeasured = [k for k, p in inputs.items() if p is None or p.value is None]
        if [k for k in unmeasured if k not in fit]:
            excluded[case.label] = f"no measured {', '.join(k for k in unmeasured if k not in fit)}"
            continue
        outside = outside_range(inputs, [k for k in INPUTS if k not in fit])
        if outside is not None:  # a measured input the theory cannot take: the case's finding, named
            excluded[case.label] = outside
            continue
        reference = TheoryParameters()
        inputs.update({k: Parameter(getattr(reference, k), "not measured: the theory's reference value, to start from")
                       for k in unmeasured})
        try:
            series = read_profiles(root / case.directory / "profiles.h5").series
            correlation = blocked_correlation([series[k] for k in OBSERVABLES])
        except (InputError, KeyError) as exc:
            excluded[case.label] = f"no DEM series to correlate its numbers ({exc})"
            continue
        cases.append(CaseData(case.label, case.directory, float(report.tan_theta), float(case.scene["sidewalls.gap"]),
                              dem, inputs, correlation))
    return cases, excluded


def theory_cases(grid, inputs_of, truth: dict, relative_error: float = 0.01, factor=None) -> list[CaseData]:
    """The calibration's control: cases whose DEM numbers are the full solution's own at the inputs
    ``truth`` (e.g. {"e": 0.7, "c": 0.6}) over each case's measured ``inputs_of(W, tan θ)`` (a dict of
    :class:`Parameter`), with standard errors ``relative_error`` of each number; ``factor(W, tan θ,
    name)`` multiplies a number (a planted disagreement). ``grid``: (W, tan θ) pairs."""
    cases = []
    for W, tan_theta in grid:
        inputs = inputs_of(W, tan_theta)
        values = {**{k: p.value for k, p in inputs.items()}, **truth}
        numbers, solution, _, message, *_ = theory_numbers_at(TheoryParameters(W=W, **values), tan_theta, True)
        if solution != "full":
            raise InputError(f"W={W:g}, tan_theta={tan_theta:g}: no full solution at {truth} ({message})",
                             field="truth")
        dem = {k: numbers[k] * (factor(W, tan_theta, k) if factor else 1.0) for k in OBSERVABLES}
        cases.append(CaseData(f"W{W:g}_tan{tan_theta:g}", f"W{W:g}_tan{tan_theta:g}", float(tan_theta), float(W),
                              {k: (v, relative_error * abs(v)) for k, v in dem.items()}, inputs))
    return cases


def check_fit(fit) -> tuple[str, ...]:
    """The names to fit, validated: a non-empty subset of ``INPUTS``."""
    names = tuple(dict.fromkeys(fit))
    unknown = [n for n in names if n not in INPUTS]
    if not names or unknown:
        raise InvalidParameter("fit", ",".join(fit), f"one or more of {', '.join(INPUTS)}")
    return names


def _solve_points(task):
    """Worker: the observables of one case at several input sets, each warm-started from ``guess``;
    returns (numbers or None per set, 'full' | 'analytical' per set, the first set's full solution)."""
    W, tan_theta, points, guess = task
    out, solutions, first = [], [], None
    for i, values in enumerate(points):
        try:
            numbers, solution, _, _, _, fs = theory_numbers_at(TheoryParameters(W=W, **values), tan_theta, True, guess)
        except InvalidParameter:
            out.append(None)
            solutions.append("none")
            continue
        out.append([numbers[k] for k in OBSERVABLES])
        solutions.append(solution)
        if i == 0:
            first = fs
    return out, solutions, first


class _Model:
    """The cases' theory numbers at parameter vectors, solved in parallel and warm-started per case."""

    def __init__(self, cases: list[CaseData], fit: tuple[str, ...], executor):
        self.cases, self.fit, self.executor = cases, fit, executor
        self.guesses = [None] * len(cases)
        self.solves = 0
        self.incomplete: list[str] = []

    def values(self, case: CaseData, theta) -> dict:
        v = {k: case.inputs[k].value for k in INPUTS}
        v.update(zip(self.fit, (float(x) for x in theta)))
        return v

    def evaluate(self, point_sets: list[list[dict]]):
        """Per case, the numbers and solution names at each of its input sets, and the full solution of
        each case's first set (for :meth:`adopt`)."""
        tasks = [(c.W, c.tan_theta, pts, g) for c, pts, g in zip(self.cases, point_sets, self.guesses)]
        self.solves += sum(len(p) for p in point_sets)
        results = list(self.executor.map(_solve_points, tasks)) if self.executor else [_solve_points(t) for t in tasks]
        return [r[0] for r in results], [r[1] for r in results], [r[2] for r in results]

    def restricted(self, keep: list[int]) -> "_Model":
        """The model of the cases ``keep`` only, with their warm starts and the solves counted so far."""
        sub = _Model([self.cases[i] for i in keep], self.fit, self.executor)
        sub.guesses, sub.solves = [self.guesses[i] for i in keep], self.solves
        return sub

    def adopt(self, firsts) -> None:
        """Warm-start every case from now on from its solution at an accepted point."""
        self.guesses = [first if first is not None else g for first, g in zip(firsts, self.guesses)]

    def at(self, theta):
        """(f, solution names, solutions): f has shape (cases, observables); NaN where the theory does not
        apply."""
        numbers, solutions, firsts = self.evaluate([[self.values(c, theta)] for c in self.cases])
        return _as_array([n[0] for n in numbers]), [s[0] for s in solutions], firsts

    def jacobian(self, theta, f0, solutions):
        """∂f/∂θ, shape (cases, observables, fitted), by forward differences from f0 = f(θ); NaN where the
        shifted point was not solved by the same solution as f0 (its rows then leave the fit)."""
        sets = []
        for c in self.cases:
            base = self.values(c, theta)
            sets.append([{**base, name: base[name] + _step(name, base[name])} for name in self.fit])
        numbers, shifted, _ = self.evaluate(sets)
        J = np.empty((len(self.cases), len(OBSERVABLES), len(self.fit)))
        for i, (c, per_case) in enumerate(zip(self.cases, numbers)):
            base = self.values(c, theta)
            for j, name in enumerate(self.fit):
                same = shifted[i][j] == solutions[i]
                J[i, :, j] = ((_as_array([per_case[j]])[0] - f0[i]) / _step(name, base[name]) if same
                              else np.nan)
        return J

    def input_shifts(self, theta, f0, solutions):
        """G, shape (cases, observables, inputs): column m of a case the change of its numbers when its
        measured input m moves by its σ_m (``INPUTS`` order; zero for fitted or exact inputs), so that the
        measured inputs add G Gᵀ to the covariance of the case's numbers. A shift not solved by the same
        solution as f0 is tried the other way; a case where neither is leaves that input out and is named
        in ``self.incomplete``."""
        measured = [[k for k in INPUTS if k not in self.fit and c.inputs[k].uncertainty] for c in self.cases]

        bases = [self.values(c, theta) for c in self.cases]

        def shifted(sign, wanted):
            sets = [[{**base, k: base[k] + sign * c.inputs[k].uncertainty} for k in names if (i, k) in wanted]
                    for i, (c, base, names) in enumerate(zip(self.cases, bases, measured))]
            numbers, names_solved, _ = self.evaluate(sets)
            out = {}
            for i, names in enumerate(measured):
                for k, values, solution in zip([k for k in names if (i, k) in wanted], numbers[i], names_solved[i]):
                    if solution == solutions[i]:
                        out[i, k] = sign * (_as_array([values])[0] - f0[i])
            return out

        every = {(i, k) for i, names in enumerate(measured) for k in names}
        found = shifted(1.0, every)
        missing = every - set(found)
        if missing:  # the other way where the shift left the case's solution
            found.update(shifted(-1.0, missing))
        G = np.zeros((len(self.cases), len(OBSERVABLES), len(INPUTS)))
        for (i, k), column in found.items():
            G[i, :, INPUTS.index(k)] = column
        self.incomplete = sorted({self.cases[i].label for i, k in every - set(found)})
        return G


def _step(name: str, value: float) -> float:
    """The forward-difference step of ``name`` at ``value``, stepping inward at the upper bound."""
    h = STEPS[name] * max(1.0, abs(value))
    return -h if value + h > BOUNDS[name][1] else h


def _as_array(rows) -> np.ndarray:
    return np.array([[np.nan] * len(OBSERVABLES) if r is None else r for r in rows], dtype=float)


def _clip(theta, fit):
    return np.array([min(max(x, BOUNDS[n][0]), BOUNDS[n][1]) for x, n in zip(theta, fit)])


def whitening(dem_err, G, correlation=None):
    """Per case the inverse Cholesky factor of the covariance of its numbers, C = D R D + G Gᵀ with
    D = diag(σ_DEM), R the DEM numbers' correlation (cases, observables, observables; None: the identity)
    and G the measured inputs' shifts (:meth:`_Model.input_shifts`): residuals and Jacobian rows
    multiplied by it are independent with unit variance. Shape (cases, observables, observables)."""
    cases, n = dem_err.shape
    R = np.broadcast_to(np.eye(n), (cases, n, n)) if correlation is None else np.asarray(correlation, dtype=float)
    C = np.einsum("co,cop,cp->cop", dem_err, R, dem_err) + np.einsum("com,cpm->cop", G, G)
    return np.linalg.inv(np.linalg.cholesky(C))


def _residuals(f, dem, white):
    """Whitened residuals (cases × observables) and χ²; a NaN theory makes its case's rows NaN (not
    counted: a trial point with one is never accepted)."""
    r = np.einsum("cpo,co->cp", white, dem - f)
    return r, float(np.sum(np.where(np.isfinite(r), r, 0.0) ** 2))


def _levenberg_marquardt(model: _Model, theta, f, solutions, J, dem, white):
    """Minimise χ² from ``theta``, where every case is solved: ``f`` its numbers, ``solutions`` their
    solutions' names, ``J`` the Jacobian there. Returns (θ, f, J, χ², iterations, outcome, solution names,
    remaining), outcome 'converged' | 'resolution' (no step longer than ``STEP_TOLERANCE`` of the difference
    steps lowers χ², the full solution's numbers being rough on that scale, while the linearised minimum lies
    within one scaled σ) | 'stalled' (the same, the linearised minimum farther) | 'iterations' (not
    converged) | 'unconstrained' (fewer usable numbers than parameters, or a singular normal matrix);
    ``remaining`` the linearised χ² decrease still possible at θ over max(1, χ²/dof), the square of the
    distance to that minimum in scaled σ. A trial point is accepted only where every case is solved by the
    full solution."""
    r, chi2 = _residuals(f, dem, white)
    lam, iterations, n_fit = 1e-3, 0, len(model.fit)
    remaining = math.nan
    for iterations in range(1, MAX_ITERATIONS + 1):
        A, b = _usable(np.einsum("cpo,cof->cpf", white, J), r)
        if A.shape[0] < n_fit or np.linalg.matrix_rank(A) < n_fit:
            return theta, f, J, chi2, iterations, "unconstrained", solutions, remaining
        H, g = A.T @ A, A.T @ b
        tolerance = STEP_TOLERANCE * np.abs([_step(n, x) for n, x in zip(model.fit, theta)])
        gauss_newton = _clip(theta + np.linalg.solve(H, g), model.fit) - theta
        # a misfit (χ²/dof > 1) scales the resolution as it scales the errors (``stderr_scaled``)
        scale = max(1.0, chi2 / max(b.size - n_fit, 1))
        remaining = float(g @ np.linalg.solve(H, g)) / scale
        if np.all(np.abs(gauss_newton) <= tolerance) or remaining < CHI2_RESOLUTION:
            return theta, f, J, chi2, iterations, "converged", solutions, remaining
        while True:
            trial = _clip(theta + np.linalg.solve(H + lam * np.diag(np.diag(H)), g), model.fit)
            # damped below the resolution (or without bound): no step found
            if np.all(np.abs(trial - theta) <= tolerance) or lam > 1e8:
                outcome = "resolution" if remaining < 1.0 else "stalled"
                return theta, f, J, chi2, iterations, outcome, solutions, remaining
            f_trial, s_trial, firsts = model.at(trial)
            r_trial, chi2_trial = _residuals(f_trial, dem, white)
            if chi2_trial < chi2 and not np.isnan(f_trial).any() and all(s == "full" for s in s_trial):
                break
            lam *= 4.0
        model.adopt(firsts)
        small = chi2 - chi2_trial <= CHI2_TOLERANCE * max(chi2, 1e-12)
        theta, f, r, chi2, solutions = trial, f_trial, r_trial, chi2_trial, s_trial
        lam = max(lam / 3.0, 1e-7)
        J = model.jacobian(theta, f, solutions)
        if small:
            return theta, f, J, chi2, iterations, "converged", solutions, remaining
    return theta, f, J, chi2, iterations, "iterations", solutions, remaining


def _usable(A, r):
    """The rows (numbers) of the weighted Jacobian ``A`` (cases × obs × fitted) and residuals ``r`` that are
    finite, flattened."""
    A, r = A.reshape(-1, A.shape[-1]), r.reshape(-1)
    ok = np.isfinite(r) & np.all(np.isfinite(A), axis=1)
    return A[ok], r[ok]


def _weighted_slope(x, y, s):
    """(slope, its standard error) of the 1/s²-weighted straight line through (x, y ± s)."""
    w = 1.0 / s ** 2
    xm = np.sum(w * x) / np.sum(w)
    sxx = np.sum(w * (x - xm) ** 2)
    if sxx <= 0:
        return None, None
    slope = float(np.sum(w * (x - xm) * y) / sxx)
    intercept = float(np.sum(w * y) / np.sum(w) - slope * xm)
    dof = x.size - 2
    stderr = 1.0 / math.sqrt(sxx)
    if dof > 0:  # the scatter about the line, when larger than the errors say
        birge = math.sqrt(float(np.sum(w * (y - intercept - slope * x) ** 2)) / dof)
        stderr *= max(1.0, birge)
    return slope, stderr


def trends(cases: list[CaseData], ratio: np.ndarray, ratio_err: np.ndarray) -> list[Trend]:
    """The ratio DEM / theory of each observable against W and tan θ (module docstring), each slope tested
    at ``CONFIDENCE`` on its own: with six slopes a set that explains every case shows at least one
    significant in up to 1 − 0.95⁶ = 26 % of campaigns (fewer, as the three ratios are correlated), so one
    marginal trend alone is weak evidence. A family-wise test (Bonferroni, 99.2 % each) was rejected: on a
    campaign of four cases (two degrees of freedom per slope) it misses a planted 20 % trend in q."""
    out = []
    for variable in TREND_VARIABLES:
        x = np.array([getattr(c, variable) for c in cases], dtype=float)
        for j, name in enumerate(OBSERVABLES):
            y, s = ratio[:, j], ratio_err[:, j]
            ok = np.isfinite(y) & np.isfinite(s) & (s > 0)
            # one value of the variable leaves no slope; its weighted spread is rounding, not zero
            testable = ok.sum() >= 3 and np.ptp(x[ok]) > 0
            slope, stderr = _weighted_slope(x[ok], y[ok], s[ok]) if testable else (None, None)
            if slope is None:
                out.append(Trend(name, variable, None, None, None, False))
                continue
            factor = student_factor(int(ok.sum()) - 2)
            out.append(Trend(name, variable, slope, stderr, slope * float(np.ptp(x[ok])), bool(abs(slope) > factor * stderr)))
    return out


def calibrate(cases: list[CaseData], fit=DEFAULT_FIT, workers: int | None = None, campaign: str = "",
              excluded: dict | None = None) -> CalibrationRecord:
    """One parameter set for ``cases`` (module docstring)."""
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
    start = _clip(np.array([float(np.mean([c.inputs[n].value for c in cases])) for n in fit]), fit)
    with ProcessPoolExecutor(workers) if workers > 1 else _NoPool() as executor:
        pool = executor if workers > 1 else None
        model = _Model(cases, fit, pool)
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
        R = np.array([np.eye(len(OBSERVABLES)) if c.dem_correlation is None else c.dem_correlation for c in cases])
        white = whitening(dem_err, model.input_shifts(start, f0, solutions), R)
        theta, f, J, chi2, iterations, outcome, solutions, _ = _levenberg_marquardt(
            model, start, f0, solutions, model.jacobian(start, f0, solutions), dem, white)
        G = model.input_shifts(theta, f, solutions)  # the second pass: the inputs' shifts at the fit
        white = whitening(dem_err, G, R)
        theta, f, J, chi2, more, outcome, solutions, remaining = _levenberg_marquardt(
            model, theta, f, solutions, J, dem, white)
        iterations += more
        r, chi2 = _residuals(f, dem, white)
        A = np.einsum("cpo,cof->cpf", white, J)
        var_in = np.sum(G ** 2, axis=-1)
        cov = _covariance(A)
        loo = _leave_one_out(model, theta, r, A, J, var_in)
    dof = int(np.isfinite(r).sum()) - len(fit)  # the numbers χ² counts
    chi2_per_dof = chi2 / dof if dof > 0 else None
    p_value = float(chi2_distribution.sf(chi2, dof)) if dof > 0 else None
    scale = math.sqrt(max(1.0, chi2_per_dof or 1.0))
    stderr = np.sqrt(np.diag(cov))
    parameters = {n: FittedParameter(float(theta[i]), _finite(stderr[i]), _finite(stderr[i] * scale), float(start[i]),
                                     bool(theta[i] <= BOUNDS[n][0] or theta[i] >= BOUNDS[n][1]))
                  for i, n in enumerate(fit)}
    band = np.sqrt(np.einsum("cof,fg,cog->co", J, cov, J) + var_in)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = dem / f
        # the fitted parameters' share of the band is common to every case: it moves all ratios together and
        # would hide a trend, so a ratio carries the DEM's and its measured inputs' errors only
        ratio_err = np.abs(ratio) * np.sqrt((dem_err / dem) ** 2 + var_in / f ** 2)
    pulls = residual_pulls(dem, f, dem_err, var_in, J, cov)
    fallback = [f"{c.label} ({s})" for c, s in zip(cases, solutions) if s != "full"]
    status, message = _status(outcome, fallback, parameters, iterations, model.incomplete, remaining)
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
                                           loo[2][i], R[i].tolist()))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(stderr, stderr)
    return CalibrationRecord(
        campaign=campaign, success=status == 0, status=status, message=message, fitted=list(fit),
        measured=[k for k in INPUTS if k not in fit], observables=list(OBSERVABLES), parameters=parameters,
        covariance=cov.tolist(), correlation=corr.tolist(), chi2=chi2, dof=dof, chi2_per_dof=chi2_per_dof,
        p_value=p_value, meaning=_meaning(chi2_per_dof, p_value, dof, status), cases=record_cases,
        excluded=excluded, trends=trends(cases, ratio, ratio_err), iterations=iterations,
        solves=model.solves, workers=workers, wall_time_s=time.monotonic() - start_time)


def residual_pulls(dem, theory, dem_err, var_in, J, cov) -> np.ndarray:
    """In-sample pulls (DEM − theory)/σ_r, (cases, observables), with σ_r² = σ_DEM² + σ_in² − (J C Jᵀ)_jj
    the residual's own variance: the fit pulls the theory towards the data it was fitted to, by the
    leverage (J C Jᵀ)_jj of that number (for a linear fit with errors σ alone, σ² h_ii with h the hat
    matrix), so a residual scatters less than σ_DEM² + σ_in²; NaN where that variance is not positive.
    J (cases, observables, fitted), C the fitted parameters' covariance, σ_in² the measured inputs' share."""
    leverage = np.einsum("cof,fg,cog->co", J, cov, J)
    variance = dem_err ** 2 + var_in - leverage
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(variance > 0, (dem - theory) / np.sqrt(np.where(variance > 0, variance, 1.0)), np.nan)


class _NoPool:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def _finite(x) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def _covariance(A: np.ndarray) -> np.ndarray:
    """(AᵀA)⁻¹ of the usable rows of the weighted Jacobian ``A``; NaN where the rows do not constrain every
    parameter (fewer rows than parameters, or a singular AᵀA)."""
    rows = A.reshape(-1, A.shape[-1])
    rows = rows[np.all(np.isfinite(rows), axis=1)]
    n = A.shape[-1]
    if rows.shape[0] < n or np.linalg.matrix_rank(rows) < n:
        return np.full((n, n), np.nan)
    return np.linalg.inv(rows.T @ rows)


def _leave_one_out(model: _Model, theta, r, A, J, var_in):
    """(theory, band, solution) of each case from the fit to the others (module docstring): arrays (cases ×
    obs) and per case the solution that gave them ('full'; 'unconstrained' where the others do not
    constrain every parameter, 'analytical' or 'none' where the full solution failed there: NaN numbers).
    ``r`` and ``A`` are the weighted residuals and Jacobian at the fit, ``J`` the raw Jacobian."""
    refits = []
    for k in range(len(model.cases)):
        keep = np.arange(len(model.cases)) != k
        cov_k = _covariance(A[keep])
        Ak, rk = _usable(A[keep], r[keep])
        shift = cov_k @ (Ak.T @ rk)
        refits.append((_clip(theta + shift, model.fit) if np.all(np.isfinite(shift)) else None, cov_k))
    numbers, names, _ = model.evaluate([[model.values(c, theta if t is None else t)]
                                        for c, (t, _) in zip(model.cases, refits)])
    f = _as_array([n[0] for n in numbers])
    band = np.array([np.sqrt(np.einsum("of,fg,og->o", J[k], cov_k, J[k]) + var_in[k])
                     for k, (_, cov_k) in enumerate(refits)])
    solutions = ["unconstrained" if t is None else n[0] for (t, _), n in zip(refits, names)]
    for k, solution in enumerate(solutions):
        if solution != "full":
            f[k] = band[k] = np.nan
    return f, band, solutions


def _status(outcome: str, fallback: list[str], parameters: dict, iterations: int,
            incomplete: list[str], remaining: float = math.nan) -> tuple[int, str]:
    """(status, message): 0 converged (or to the full solution's resolution, said); 1 not converged; 2 a
    case not solved by the full solution at the fit; 3 a parameter on its bound; 4 the data do not
    constrain every parameter. ``remaining``: :func:`_levenberg_marquardt`'s."""
    at_bound = [n for n, p in parameters.items() if p.at_bound]
    partial = (f"; the band of {', '.join(sorted(set(incomplete)))} lacks an input whose shifted solve failed"
               if incomplete else "")
    if outcome == "unconstrained" or any(p.stderr is None for p in parameters.values()):
        return 4, f"the cases' numbers do not constrain every fitted parameter (after {iterations} iterations){partial}"
    if fallback:
        return 2, (f"the full solution did not solve {', '.join(fallback)} at the fit, so the fit is not the full "
                   f"solution's{partial}")
    distance = f"the linearised minimum {math.sqrt(remaining):.2g} (scaled) sigma away" if math.isfinite(remaining) else ""
    if outcome not in ("converged", "resolution"):
        return 1, (f"not converged: {'no step lowers chi2, ' + distance if outcome == 'stalled' else 'iterations spent'}"
                   f" after {iterations} iterations{partial}")
    if at_bound:
        return 3, f"converged on the bound of {', '.join(at_bound)}: its error is not defined{partial}"
    if outcome == "resolution":
        return 0, (f"converged to the full solution's resolution in {iterations} iterations: no shorter step lowers "
                   f"chi2, {distance}{partial}")
    return 0, f"converged in {iterations} iterations{partial}"


#: χ² this far in the lower tail (p above 1 − this) says the stated errors are too large or correlated
LOW_TAIL = 0.01


def _meaning(chi2_per_dof: float | None, p_value: float | None, dof: int, status: int = 0) -> str:
    """What χ²/dof and its p-value say, for a fit of ``status`` (only a converged fit, 0, is tested)."""
    if status not in (0, 3):
        return f"not tested: the fit did not succeed (status {status})"
    if p_value is None:
        return f"no degrees of freedom left ({dof}): the fit cannot be tested"
    stated = f"chi2/dof = {chi2_per_dof:.3g} on {dof} degrees of freedom (p = {p_value:.2g})"
    if p_value < 1 - CONFIDENCE:
        return (f"{stated}: one parameter set does not explain every case within the stated errors; the pulls "
                "and trends say where")
    if p_value > 1 - LOW_TAIL:
        return (f"{stated}: the cases scatter less about one parameter set than their stated errors allow: the "
                "errors are overstated or correlated, and the test is weak")
    return f"{stated}: the cases are consistent with one parameter set within the stated errors"


LABELS = {"holdup": "holdup", "flow_rate": "q", "depth_paper": "depth"}


def _cell(x, digits: int = 4) -> str:
    """A number of calibration.md: blank where it is missing or not finite."""
    return fmt(_finite(x), digits, missing="")


def markdown_lines(record: CalibrationRecord) -> list[str]:
    """calibration.md: the fit, its χ², each case against it and against its leave-one-out prediction."""
    lines = [f"# Calibration of campaign {record.campaign}", "",
             f"{record.message}. Fitted to every case at once: {', '.join(record.fitted)}; measured per case: "
             f"{', '.join(record.measured)}; {len(record.cases)} case(s), numbers {', '.join(record.observables)} "
             f"({record.solves} full solutions on {record.workers} worker(s) in {record.wall_time_s:.1f} s).", "",
             f"**{record.meaning}.**", "",
             "| parameter | value | ± (errors as stated) | ± (scaled by √(χ²/dof) where above 1) | start |",
             "|---|---|---|---|---|"]
    for name, p in record.parameters.items():
        if p.at_bound:
            errors = "not defined (on its bound) | not defined"
        else:
            errors = f"{_cell(p.stderr, 2) or 'not constrained'} | {_cell(p.stderr_scaled, 2)}"
        lines.append(f"| {name} | {p.value:.4g}{' (on its bound)' if p.at_bound else ''} | {errors} | {p.start:.4g} |")
    if len(record.fitted) > 1:
        lines += ["", "Correlation of the fitted parameters: " + "; ".join(
            f"{a}–{b} {_cell(record.correlation[i][j], 2) or 'undefined'}" for i, a in enumerate(record.fitted)
            for j, b in enumerate(record.fitted) if j > i) + "."]
    R = np.array([c.dem_correlation for c in record.cases], dtype=float)
    pairs = [(i, j) for i in range(len(record.observables)) for j in range(i + 1, len(record.observables))]
    lines += ["", "Correlation of each case's DEM numbers (one run gives all three; in the fit's covariance), mean "
              "over the cases (range): " + "; ".join(
                  f"{LABELS[record.observables[i]]}–{LABELS[record.observables[j]]} {R[:, i, j].mean():.2f} "
                  f"({R[:, i, j].min():.2f} to {R[:, i, j].max():.2f})" for i, j in pairs) + "."]
    lines += ["", "Each case: DEM ± σ, the calibrated theory ± band (pull), and the case predicted by the fit to "
              "the others (pull; that fit linearised: one Gauss–Newton step from the fit to all, exact for a "
              "linear model).", "",
              "| case | W | tan θ | " + " | ".join(f"{LABELS[k]} DEM | theory | pull | left out | pull"
                                                   for k in record.observables) + " |",
              "|---|---|---|" + "---|" * (5 * len(record.observables))]
    for c in record.cases:
        cells = []
        for k in record.observables:
            n = c.numbers[k]
            cells += [f"{n.dem:.4g} ± {n.dem_stderr:.2g}", f"{_cell(n.theory)} ± {_cell(n.theory_band, 2)}",
                      _cell(n.pull, 2), f"{_cell(n.loo_theory)} ± {_cell(n.loo_band, 2)}", _cell(n.loo_pull, 2)]
        mark = "" if c.solution == "full" else f" ({c.solution})"
        if c.loo_solution != "full":
            mark += f" (left out: {c.loo_solution})"
        lines.append(f"| {c.label}{mark} | {c.W:g} | {c.tan_theta:g} | " + " | ".join(cells) + " |")
    lines += ["", f"Trends left over (DEM / theory against each variable, its error the DEM's and the measured "
              f"inputs'; each slope significant at the {100 * CONFIDENCE:.0f} % level, so one of the "
              f"{len(record.trends)} is by chance in up to a quarter of campaigns):", ""]
    for t in record.trends:
        if t.slope is None:
            values = {getattr(c, t.variable) for c in record.cases}
            why = f"one value of {t.variable} only" if len(values) < 2 else "fewer than three cases with a ratio"
            lines.append(f"- {LABELS[t.observable]} against {t.variable}: not tested ({why})")
        else:
            lines.append(f"- {LABELS[t.observable]} against {t.variable}: the ratio changes by {t.change:+.3g} across "
                         f"the range (slope {t.slope:.3g} ± {t.stderr:.2g}){': **significant**' if t.significant else ''}")
    return lines + excluded_lines(record.excluded)


def excluded_summary(excluded: dict[str, str]) -> str:
    """The excluded cases and why, in one parenthesis for a one-line error ('' when none)."""
    return f" ({'; '.join(f'{k}: {v}' for k, v in excluded.items())})" if excluded else ""


def excluded_lines(excluded: dict[str, str]) -> list[str]:
    """The markdown list of a campaign study's excluded cases and why (none: no lines)."""
    return ["", "Excluded cases:", "", *[f"- {k}: {v}" for k, v in excluded.items()]] if excluded else []


def write_calibration(record: CalibrationRecord, directory) -> list[str]:
    """calibration.json, calibration.md and the figures in ``directory`` (atomically); the names written."""
    from surfaceflow.infra.files import write_text_atomic

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    record.write(directory / CALIBRATION_FILE)
    write_text_atomic(directory / "calibration.md", "\n".join(markdown_lines(record)) + "\n")
    return [CALIBRATION_FILE, "calibration.md", _cases_figure(record, directory), _correlation_figure(record, directory)]


def _cases_figure(record: CalibrationRecord, directory: Path) -> str:
    """Every case's DEM number against the calibrated theory (band) and its leave-one-out prediction."""
    fig, axes = new_figure(1, len(record.observables), figsize=(4.2 * len(record.observables), 4.2), squeeze=False)
    for ax, k in zip(axes[0], record.observables):
        dem = np.array([c.numbers[k].dem for c in record.cases])
        err = np.array([c.numbers[k].dem_stderr for c in record.cases])
        for attr, band, style, label in (("theory", "theory_band", "o", "calibrated"),
                                         ("loo_theory", "loo_band", "s", "left out")):
            th = np.array([np.nan if getattr(c.numbers[k], attr) is None else getattr(c.numbers[k], attr)
                           for c in record.cases])
            bd = np.array([np.nan if getattr(c.numbers[k], band) is None else getattr(c.numbers[k], band)
                           for c in record.cases])
            ax.errorbar(th, dem, xerr=bd, yerr=err, fmt=style, ms=4, capsize=2, label=label,
                        mfc="none" if attr == "loo_theory" else None)
        finite = np.concatenate([dem[np.isfinite(dem)], [0.0]])
        top = 1.1 * float(np.max(finite)) if finite.size else 1.0
        ax.plot([0, top], [0, top], "k:", lw=1)
        ax.set_xlabel(f"theory {LABELS[k]}")
        ax.set_ylabel(f"DEM {LABELS[k]}")
        ax.legend(fontsize=7)
    fig.suptitle(f"{record.campaign}: fitted {', '.join(record.fitted)}; chi2/dof = {_cell(record.chi2_per_dof, 3)}")
    return save_figure(fig, directory / "calibration_cases.png")


def _correlation_figure(record: CalibrationRecord, directory: Path) -> str:
    """The fitted parameters' joint 68.3 % and 95.4 % covariance ellipses (Δχ² = 2.30 and 6.18 for two
    parameters), pairwise (one panel per pair; one parameter: its value and 1σ interval)."""
    names = record.fitted
    pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))] or [(0, 0)]
    fig, axes = new_figure(1, len(pairs), figsize=(4.2 * len(pairs), 4.0), squeeze=False)
    cov = np.array(record.covariance)
    for ax, (i, j) in zip(axes[0], pairs):
        pi, pj = record.parameters[names[i]], record.parameters[names[j]]
        if pi.stderr is None or pj.stderr is None:
            ax.set_title("not constrained by the cases", fontsize=8)
            continue
        if i == j:
            ax.errorbar([0], [pi.value], yerr=[pi.stderr], fmt="o", capsize=3)
            ax.set_ylabel(names[i])
            continue
        sub = cov[np.ix_([i, j], [i, j])]
        vals, vecs = np.linalg.eigh(sub)
        angle = np.linspace(0, 2 * np.pi, 200)
        for level, delta_chi2 in (("68.3 %", 2.30), ("95.4 %", 6.18)):
            circle = np.stack([np.cos(angle), np.sin(angle)]) * np.sqrt(delta_chi2 * np.maximum(vals, 0))[:, None]
            x, y = vecs @ circle
            ax.plot(pi.value + x, pj.value + y, "-", lw=1, label=level)
        ax.plot([pi.value], [pj.value], "k+")
        ax.set_xlabel(names[i])
        ax.set_ylabel(names[j])
        ax.legend(fontsize=7)
    return save_figure(fig, directory / "calibration_correlation.png")
