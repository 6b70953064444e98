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
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from infra.errors import InvalidParameter
from surfaceflow.analytical import NO_FLOW, REGIMES, solve_analytical, stopping_angle
from surfaceflow.full import solve_full, sweep_full
from surfaceflow.parameters import TheoryParameters

from .records import Parameter, Prediction
from .theory_numbers import analytical_numbers, full_numbers

#: the inputs a band is propagated from, in TheoryParameters' names
UNCERTAIN = ("e", "alpha", "mu_w")


def _full(params: TheoryParameters, tan_theta: float, guess=None):
    """The converged full solution at tan θ (from ``guess``, a neighbouring solution, if given), by
    continuation from near the stopping angle if the direct solve fails; or (None, message)."""
    sol = solve_full(params, tan_theta, guess=guess)
    if sol.success:
        return sol, ""
    start = min(tan_theta, float(stopping_angle(params)) + 0.01)
    swept = sweep_full(params, list(np.linspace(start, tan_theta, 6)))[-1]
    if swept.success:
        return swept, ""
    return None, f"the full solution did not converge (status {swept.status}: {swept.message})"


def _numbers(params: TheoryParameters, tan_theta: float, full: bool, guess=None):
    """(numbers, solution name, profiles, message, analytical numbers, full solution or None) at one
    parameter set (raises InvalidParameter where the theory does not apply); the analytical solution
    stands in where the full one fails."""
    sol = solve_analytical(params, [tan_theta])
    analytical = analytical_numbers(sol)
    if sol.regime[0] == NO_FLOW:
        return ({k: 0.0 for k in analytical}, "analytical", {}, "below the stopping angle (Eq. 24): no flow", analytical,
                None)
    message = ""
    if full:
        fs, message = _full(params, tan_theta, guess)
        if fs is not None:
            p = fs.profiles
            order = np.argsort(p["y"])  # the solution runs from the surface down
            return (full_numbers(fs), "full", {k: p[k][order] for k in ("y", "u", "nu", "T", "stress_ratio")}, "",
                    analytical, fs)
    prof = sol.profiles(n_dense=400, n_diffuse=100)
    profiles = {"y": prof.y[0], "u": prof.u[0], "nu": prof.nu[0], "T": prof.T[0], "stress_ratio": prof.stress_ratio[0]}
    return analytical, "analytical", profiles, message, analytical, None


def predict(inputs: dict[str, Parameter], tan_theta: float, W: float, full: bool = True) -> Prediction:
    """The prediction and its band for ``inputs`` (e, alpha, c, mu_w as :class:`Parameter`)."""
    value = {k: p.value for k, p in inputs.items()}
    try:
        for name in ("e", "alpha", "mu_w"):
            if value[name] is None:
                raise InvalidParameter(name, None, "a value", inputs[name].source)
        params = TheoryParameters(e=value["e"], alpha=value["alpha"], c=value["c"], mu_w=value["mu_w"], W=W)
        numbers, solution, profiles, message, analytical, central = _numbers(params, tan_theta, full)
        sol = solve_analytical(params, [tan_theta])
    except InvalidParameter as exc:
        return Prediction(inputs=inputs, solution="none", numbers={}, band={}, analytical={}, error=str(exc))
    band, profile_band, incomplete = _band(params, inputs, tan_theta, solution == "full", numbers, profiles, central)
    return Prediction(inputs=inputs, solution=solution, numbers=numbers, band=band, analytical=analytical,
                      regime=REGIMES[sol.regime[0]], k=float(sol.k), message=message, band_incomplete=incomplete,
                      profiles={**profiles, **{f"{k}_band": v for k, v in profile_band.items()}})


PROFILE_FIELDS = ("u", "nu", "T", "stress_ratio")


def _on(y, profiles: dict) -> dict:
    """The profile fields interpolated onto heights ``y`` (NaN outside the solution's layer)."""
    return {k: np.interp(y, profiles["y"], profiles[k], left=np.nan, right=np.nan) for k in PROFILE_FIELDS}


def _band(params: TheoryParameters, inputs: dict[str, Parameter], tan_theta: float, full: bool, central: dict,
          central_profiles: dict, guess):
    """(band of each number, band of each profile on the central y, inputs whose ± solves failed)."""
    squares = {k: 0.0 for k in central}
    y = central_profiles.get("y")
    profile_squares = {k: np.zeros(len(y)) for k in PROFILE_FIELDS} if y is not None else {}
    incomplete = []
    for name in UNCERTAIN:
        sigma = inputs[name].uncertainty
        if not sigma:
            continue
        sides = []
        for sign in (1.0, -1.0):
            try:
                shifted = replace(params, **{name: getattr(params, name) + sign * sigma})
                numbers, solution, profiles, *_ = _numbers(shifted, tan_theta, full, guess)
            except InvalidParameter:
                numbers, solution = None, None
            ok = numbers is not None and solution == ("full" if full else "analytical")
            sides.append((numbers, _on(y, profiles) if y is not None and profiles else None) if ok else None)
        # one side failed: the one-sided difference from the centre stands for σ f′ (both failed: nothing)
        weight = 0.5
        if None in sides:
            incomplete.append(name)
            here = (central, _on(y, central_profiles) if y is not None else None)
            weight = 1.0 if sides.count(None) == 1 else 0.0
            sides = [s if s is not None else here for s in sides]
        (plus, plus_p), (minus, minus_p) = sides
        for k in squares:
            squares[k] += (weight * (plus[k] - minus[k])) ** 2
        if plus_p is not None and minus_p is not None:
            for k in profile_squares:
                profile_squares[k] += np.nan_to_num(weight * (plus_p[k] - minus_p[k])) ** 2
    return ({k: math.sqrt(v) for k, v in squares.items()}, {k: np.sqrt(v) for k, v in profile_squares.items()},
            incomplete)
