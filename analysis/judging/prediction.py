"""The theory's prediction for a DEM case, with a band from the uncertainty of its inputs.

The comparator is the full boundary-value solution (:func:`surfaceflow.full.solve_full`; where it fails
at the angle itself, continuation up from just above the stopping angle, :func:`sweep_full`); the
analytical (trapezoidal) solution is computed beside it, and stands in, marked, where the full
solution does not converge. Below the stopping angle (Eq. 24) the prediction is no flow.

The band propagates each input's standard uncertainty σ (``Parameter.uncertainty``: α from its
standard error and its spread over bed definitions, μ_w from the standard error of the measured
effective friction, e from the spread of the mappings that apply) by central differences: the
prediction is solved again at x ± σ for each such input, and the band of a number f is
√Σ_i ((f(x_i + σ_i) − f(x_i − σ_i))/2)², a linearisation. An input whose ± solves fail is named in
``band_incomplete``; where one side fails (e.g. α − σ below the stopping angle's α, where the theory has
no full solution but no flow), the one-sided difference f(x_i ± σ_i) − f(x_i) stands in for it.
The full solution's own discretisation error is a term of the band too: the numbers solved again at a
tenth of the collocation tolerance, their change. Each term's signed shift δ_i = σ_i ∂f/∂x_i is kept
(``Prediction.band_terms``) so that the theory's covariance Σ_i δ_i δ_iᵀ can be formed (:mod:`analysis.judging.joint`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from surfaceflow.analytical import NO_FLOW, REGIMES, solve_analytical, stopping_angle
from surfaceflow.branch import sweep_full
from surfaceflow.full import FullSolution, solve_full
from surfaceflow.infra.errors import InvalidParameter
from surfaceflow.parameters import TheoryParameters

from ..records import Parameter, Prediction
from .origins import not_applicable
from .propagation import propagate
from .theory_numbers import analytical_numbers, full_numbers

#: the inputs a band is propagated from, in TheoryParameters' names
UNCERTAIN = ("e", "alpha", "mu_w")


#: the collocation tolerance the discretisation term is read at: a tenth of solve_full's default 1e-4
FINE_TOLERANCE = 1e-5
DISCRETISATION = "discretisation"


def _full(params: TheoryParameters, tan_theta: float, guess=None, options=None, continuation: bool = True):
    """The converged full solution at tan θ (from ``guess``, a neighbouring solution, if given), by
    continuation from near the stopping angle if the direct solve fails; or (None, message). ``options``
    go to :func:`surfaceflow.full.solve_full` (e.g. ``correlation_length=False``, ``tol``)."""
    options = options or {}
    sol = solve_full(params, tan_theta, guess=guess, **options)
    if sol.success:
        return sol, ""
    if not continuation:
        return None, f"the full solution did not converge from its guess (status {sol.status}: {sol.message})"
    start = min(tan_theta, float(stopping_angle(params)) + 0.01)
    swept = sweep_full(params, list(np.linspace(start, tan_theta, 6)), **options)[-1]
    if swept.success:
        return swept, ""
    return None, f"the full solution did not converge (status {swept.status}: {swept.message})"


@dataclass(frozen=True)
class TheoryNumbers:
    """The theory at one parameter set and tan θ, without a band: its headline ``numbers``, the ``solution``
    that gave them ('full' or 'analytical'), its ``profiles`` from the bed up (y, u, nu, T, stress_ratio; empty
    below the stopping angle), the ``message`` why the analytical solution stands in ('' otherwise), the
    ``analytical`` numbers beside, and the converged full solution (``full_solution``; None where the analytical
    one was used)."""

    numbers: dict
    solution: str
    profiles: dict
    message: str
    analytical: dict
    full_solution: FullSolution | None = None


def theory_numbers_at(params: TheoryParameters, tan_theta: float, full: bool, guess=None, options=None,
                      continuation: bool = True) -> TheoryNumbers:
    """The theory's headline numbers at one parameter set and tan θ, without a band.

    Parameters
    ----------
    params : TheoryParameters
        The theory's inputs.
    tan_theta : float
        The inclination.
    full : bool
        Solve the full boundary-value solution (the analytical one stands in where it fails); False: the
        analytical solution only.
    guess : FullSolution, optional
        A neighbouring full solution to start from.
    options : dict, optional
        Passed to :func:`surfaceflow.full.solve_full` (e.g. ``correlation_length=False``, ``tol``).
    continuation : bool
        Where the direct solve fails, continue in tan θ from near the stopping angle (False: a bounded cost
        per solve).

    Returns
    -------
    TheoryNumbers
        Below the stopping angle (Eq. 24) every number is 0 and the solution analytical.

    Raises
    ------
    InvalidParameter
        Where the theory does not apply to ``params`` (e.g. k(e) ≤ α).
    """
    sol = solve_analytical(params, [tan_theta])
    analytical = analytical_numbers(sol)
    if sol.regime[0] == NO_FLOW:
        return TheoryNumbers({k: 0.0 for k in analytical}, "analytical", {}, "below the stopping angle (Eq. 24): no flow",
                             analytical)
    message = ""
    if full:
        fs, message = _full(params, tan_theta, guess, options, continuation)
        if fs is not None:
            p = fs.profiles
            order = np.argsort(p["y"])  # the solution runs from the surface down
            return TheoryNumbers(full_numbers(fs), "full", {k: p[k][order] for k in ("y", "u", "nu", "T", "stress_ratio")},
                                 "", analytical, fs)
    prof = sol.profiles(n_dense=400, n_diffuse=100)
    profiles = {"y": prof.y[0], "u": prof.u[0], "nu": prof.nu[0], "T": prof.T[0], "stress_ratio": prof.stress_ratio[0]}
    return TheoryNumbers(analytical, "analytical", profiles, message, analytical)


def theory_parameters(inputs: dict[str, Parameter], W: float) -> TheoryParameters:
    """The theory's parameters from the inputs' values.

    Parameters
    ----------
    inputs : dict of str to Parameter
        The theory's e, α, c and μ_w.
    W : float
        Sidewall gap.

    Returns
    -------
    TheoryParameters

    Raises
    ------
    InvalidParameter
        Naming a missing e, α or μ_w (with its source).
    """
    value = {k: p.value for k, p in inputs.items()}
    for name in ("e", "alpha", "mu_w"):
        if value[name] is None:
            raise InvalidParameter(name, None, "a value", inputs[name].source)
    return TheoryParameters(e=value["e"], alpha=value["alpha"], c=value["c"], mu_w=value["mu_w"], W=W)


def full_solution(params: TheoryParameters, tan_theta: float):
    """The converged full solution at tan θ, or None.

    By continuation from near the stopping angle where the direct solve fails.

    Parameters
    ----------
    params : TheoryParameters
    tan_theta : float

    Returns
    -------
    FullSolution or None
    """
    return _full(params, tan_theta)[0]




def predict(inputs: dict[str, Parameter], tan_theta: float, W: float, full: bool = True) -> Prediction:
    """The prediction and its band (module docstring).

    Parameters
    ----------
    inputs : dict
        e, alpha, c, mu_w as :class:`Parameter` (their uncertainties give the band).
    tan_theta : float
        The inclination.
    W : float
        The gap between the sidewalls, in d.
    full : bool
        The full solution as the comparator (False: the analytical one).

    Returns
    -------
    Prediction
        Solution 'none' with the reason in ``error`` where the theory does not apply to the inputs (a measured
        input outside its range named as a finding about the flow).
    """
    try:
        params = theory_parameters(inputs, W)
        at = theory_numbers_at(params, tan_theta, full)
        sol = solve_analytical(params, [tan_theta])
    except InvalidParameter as exc:
        return Prediction(inputs=inputs, solution="none", numbers={}, band={}, analytical={},
                          error=not_applicable(inputs, exc))
    numbers, profiles = at.numbers, at.profiles
    terms, profile_terms, incomplete = _band(params, inputs, tan_theta, at)
    if at.full_solution is not None:
        fine = _discretisation(params, tan_theta, numbers, profiles, at.full_solution)
        if fine is not None:
            terms[DISCRETISATION], profile_terms[DISCRETISATION] = fine
    band = {k: math.sqrt(sum(t[k] ** 2 for t in terms.values())) for k in numbers}
    profile_band = {}
    if profiles.get("y") is not None:
        profile_band = {k: np.sqrt(sum((np.nan_to_num(t[k]) ** 2 for t in profile_terms.values()),
                                       np.zeros(len(profiles["y"])))) for k in PROFILE_FIELDS}
    shifts = {f"{k}_shift_{name}": v[k] for name, v in profile_terms.items() for k in PROFILE_FIELDS}
    return Prediction(inputs=inputs, solution=at.solution, numbers=numbers, band=band, analytical=at.analytical,
                      regime=REGIMES[sol.regime[0]], k=float(sol.k), message=at.message, band_incomplete=incomplete,
                      profiles={**profiles, **{f"{k}_band": v for k, v in profile_band.items()}, **shifts},
                      band_terms=terms)


def with_band_term(prediction: Prediction, name: str, shifts: dict, profile_shifts: dict) -> Prediction:
    """``prediction`` with one more term of its band, the band recombined in quadrature.

    Parameters
    ----------
    prediction : Prediction
    name : str
        The term's name.
    shifts : dict
        Signed shifts of its numbers.
    profile_shifts : dict of str to numpy.ndarray
        Signed shifts of its profiles (on its own y), one per ``PROFILE_FIELDS``.

    Returns
    -------
    Prediction
    """
    terms = {**prediction.band_terms, name: shifts}
    band = {k: math.sqrt(sum(t.get(k, 0.0) ** 2 for t in terms.values())) for k in prediction.numbers}
    profiles = dict(prediction.profiles)
    for k in PROFILE_FIELDS:
        profiles[f"{k}_shift_{name}"] = profile_shifts[k]
        profiles[f"{k}_band"] = np.sqrt(profiles[f"{k}_band"] ** 2 + np.nan_to_num(profile_shifts[k]) ** 2)
    return replace(prediction, band=band, band_terms=terms, profiles=profiles)


def _discretisation(params, tan_theta, central, central_profiles, solution):
    """The change of the numbers and profiles when the full solution is solved again, from itself, at
    ``FINE_TOLERANCE``: the discretisation term of the band (None where the finer solve fails)."""
    fine = solve_full(params, tan_theta, guess=solution, tol=FINE_TOLERANCE)
    if not fine.success:
        return None
    numbers = full_numbers(fine)
    order = np.argsort(fine.profiles["y"])
    fine_profiles = {k: fine.profiles[k][order] for k in ("y", *PROFILE_FIELDS)}
    here = _on(central_profiles["y"], fine_profiles)
    return ({k: numbers[k] - central[k] for k in central},
            {k: here[k] - central_profiles[k] for k in PROFILE_FIELDS})


PROFILE_FIELDS = ("u", "nu", "T", "stress_ratio")


def _on(y, profiles: dict) -> dict:
    """The profile fields interpolated onto heights ``y`` (NaN outside the solution's layer)."""
    return {k: np.interp(y, profiles["y"], profiles[k], left=np.nan, right=np.nan) for k in PROFILE_FIELDS}


def _band(params: TheoryParameters, inputs: dict[str, Parameter], tan_theta: float, at: TheoryNumbers):
    """(signed shift σ_i ∂f/∂x_i of each number per input of ``UNCERTAIN``, the same of each profile on the
    central y, the inputs whose shift is one-sided or missing), by :func:`analysis.judging.propagation.propagate`
    about ``at``: a side counts where the same solution (full or analytical) solves it."""
    y = at.profiles.get("y")

    def evaluate(name, delta):
        try:
            shifted = theory_numbers_at(replace(params, **{name: getattr(params, name) + delta}), tan_theta,
                                        at.solution == "full", at.full_solution)
        except InvalidParameter:
            return None
        if shifted.solution != at.solution:
            return None
        profiles = _on(y, shifted.profiles) if y is not None and shifted.profiles else {}
        return {**shifted.numbers, **{PROFILE + k: v for k, v in profiles.items()}}

    central = {**at.numbers, **({PROFILE + k: v for k, v in _on(y, at.profiles).items()} if y is not None else {})}
    result = propagate(evaluate, {name: inputs[name].uncertainty for name in UNCERTAIN}, central)
    terms = {name: {k: shift[k] for k in at.numbers} for name, shift in result.shifts.items()}
    profile_terms = {name: {k: shift[PROFILE + k] for k in PROFILE_FIELDS} for name, shift in result.shifts.items()
                     if all(PROFILE + k in shift for k in PROFILE_FIELDS)}
    return terms, profile_terms, [name for name in UNCERTAIN if name in result.incomplete]


#: the prefix of a profile field among the outputs propagated beside the numbers
PROFILE = "profile:"
