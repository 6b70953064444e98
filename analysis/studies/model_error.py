"""The theory's model error, fitted beside its inputs: one fractional discrepancy ε_k per observable of the
calibration (docs/decisions/0027-model-error-in-the-calibration.md).

Each number k of case i carries, besides its DEM error and its measured inputs' share C_i⁰ = D R D + G Gᵀ
(:mod:`analysis.studies.calibration`), an independent variance (ε_k s_ik)², s_ik the theory's own number: a
Kennedy & O'Hagan (2001) discrepancy that is a fraction ε_k of each number, the same over the campaign,

    C_i(ε) = C_i⁰ + diag(ε_k² s_ik²).

ε is the restricted maximum-likelihood estimate (REML; Patterson & Thompson 1971) at the fitted inputs θ̂,
the minimum over ε ≥ 0 of

    ℓ(ε) = Σ_i [r_iᵀ C_i⁻¹ r_i + ln det C_i] + ln det(Σ_i J_iᵀ C_i⁻¹ J_i),    r_i = DEM_i − f_i(θ̂),

−2 ln of the Gaussian likelihood of the residuals with θ integrated out: the last term takes out the degrees of
freedom the fitted inputs spend, which plain maximum likelihood would count as scatter the model error need
not explain (ε too small by about the fraction of numbers spent on θ). J's rows that left the fit's step (a
shifted solve changed solution) are zero here too. The scale s is the theory where the fit stands, held
fixed while θ is fitted (the "t₀ prescription" for multiplicative errors, Ball et al. 2010, JHEP 05, 075: a
scale that moved with θ inside the fit would pull θ toward smaller numbers); the calibration alternates θ at
fixed C and ε at fixed θ until θ stays.

Where it is fitted: only where the numbers, less the inputs fitted, leave more degrees of freedom than there are
ε, and each ε has two numbers at least (:func:`unidentified`): one case's three numbers less e and c leave one,
which cannot say how good the theory is for three observables (ε would be fitted to nothing but the residuals'
own noise, its interval unbounded).

Uncertainty, from the profile likelihood ℓ_k(ε_k) (the other ε minimised again, θ at its fit: to first order
the inputs and the variances are independent): the 68.3 % interval where ℓ_k − ℓ_min ≤ 1, and the
likelihood-ratio test of ε_k = 0, p = ½ P(χ²₁ > ℓ_k(0) − ℓ_min) (the null on the boundary of ε ≥ 0: a 50:50
mixture of χ²₀ and χ²₁, Self & Liang 1987).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize
from scipy.stats import chi2 as chi2_distribution

#: the profile likelihood's rise that bounds a 68.3 % interval of one parameter (Δℓ = 1)
INTERVAL_RISE = 1.0
#: doublings of the search for the interval's upper end: ℓ grows like the cases' count times ln ε² beyond the
#: data's scatter, so a few suffice; the bound only ends a search that cannot fail
MAX_DOUBLINGS = 64


@dataclass(frozen=True)
class ModelErrorFit:
    """ε̂ per observable (``values``, fractions), the 68.3 % profile-likelihood interval (``lower``, ``upper``),
    the p-value of ε = 0 (``p_zero``), and ℓ at ε̂ (``deviance``)."""

    values: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    p_zero: np.ndarray
    deviance: float


def unidentified(counts: dict[str, int], fitted: int) -> str | None:
    """Why the model error cannot be fitted, or None where it can (module docstring).

    Parameters
    ----------
    counts : dict of str to int
        Per observable (one ε each), its finite numbers over the cases.
    fitted : int
        The inputs fitted to every case.

    Returns
    -------
    str or None
        None where every observable has two numbers or more and their sum less ``fitted`` exceeds the
        observables' count; else why not, for the record.
    """
    numbers, observables = sum(counts.values()), len(counts)
    left = numbers - fitted
    if left <= observables:
        return (f"not fitted: {numbers} numbers less {fitted} fitted inputs leave {left} degree(s) of freedom, "
                f"not more than the {observables} model errors")
    single = [name for name, n in counts.items() if n < 2]
    return f"not fitted: {', '.join(single)} with fewer than two numbers" if single else None


def deviance(eps, residual, base, scale, J) -> float:
    """ℓ(ε) of the module docstring.

    Parameters
    ----------
    eps : array_like, shape (observables,)
        ε (its sign is immaterial: ℓ depends on ε²).
    residual : ndarray, shape (cases, observables)
        DEM − theory at the fit.
    base : ndarray, shape (cases, observables, observables)
        C⁰, positive definite.
    scale : ndarray, shape (cases, observables)
        s, the theory's numbers the fractions are of.
    J : ndarray, shape (cases, observables, fitted)
        ∂f/∂θ at the fit; NaN rows count as zero.

    Returns
    -------
    float
        ℓ; without the REML term where J does not determine every fitted input (a singular Σ JᵀC⁻¹J, whose
        fit the calibration reports as unconstrained).
    """
    eps = np.asarray(eps, dtype=float)
    n = residual.shape[1]
    C = base + np.einsum("co,op->cop", (eps * scale) ** 2, np.eye(n))
    L = np.linalg.cholesky(C)
    r = np.linalg.solve(L, residual[..., None])[..., 0]
    A = np.linalg.solve(L, np.where(np.isfinite(J), J, 0.0))
    value = float(np.sum(r ** 2) + 2.0 * np.sum(np.log(np.diagonal(L, axis1=1, axis2=2))))
    sign, log_det = np.linalg.slogdet(np.einsum("cof,cog->fg", A, A))
    return value + (float(log_det) if sign > 0 else 0.0)


def fit_model_error(residual, base, scale, J) -> np.ndarray:
    """The REML estimate ε̂ (module docstring): the minimum of :func:`deviance` over ε ≥ 0.

    Parameters
    ----------
    residual, base, scale, J : ndarray
        As :func:`deviance` takes them.

    Returns
    -------
    ndarray, shape (observables,)
        ε̂, fractions of the theory's numbers.
    """
    # the start: each observable's rms relative residual, an upper estimate (it counts the DEM's errors too)
    start = np.sqrt(np.mean((residual / scale) ** 2, axis=0))
    # ℓ is even in each ε, so the minimum over ε ≥ 0 is |the unconstrained one|; BFGS's default gradient
    # tolerance (10⁻⁵ of ℓ per unit of ε) is far below the unit of ℓ that is one σ
    best = minimize(deviance, start, args=(residual, base, scale, J), method="BFGS")
    return np.abs(best.x)


def model_error_intervals(values, residual, base, scale, J) -> ModelErrorFit:
    """ε̂ with its profile-likelihood intervals and the tests of ε = 0 (module docstring).

    Parameters
    ----------
    values : ndarray, shape (observables,)
        ε̂ (:func:`fit_model_error`).
    residual, base, scale, J : ndarray
        As :func:`deviance` takes them.

    Returns
    -------
    ModelErrorFit
    """
    def ell(eps):
        return deviance(eps, residual, base, scale, J)

    values = np.asarray(values, dtype=float)
    minimum = ell(values)
    m = values.size
    lower, upper, p_zero = np.empty(m), np.empty(m), np.empty(m)
    # where the upper search starts beyond ε̂: the DEM's own relative error, the scale below which ε is not seen
    relative_dem = np.sqrt(np.mean(np.diagonal(base, axis1=1, axis2=2) / scale ** 2, axis=0))
    for k in range(m):
        others = [j for j in range(m) if j != k]

        def profiled(e, k=k, others=others):
            def at(x):
                eps = np.empty(m)
                eps[k], eps[others] = e, x
                return ell(eps)
            return minimize(at, values[others], method="BFGS").fun if others else ell(np.array([e]))

        # the profile's minimum is ℓ at ε̂, up to the optimiser: the rise is measured from the lower of the two
        floor = min(minimum, profiled(values[k]))

        def rise(e):
            return profiled(e) - floor - INTERVAL_RISE

        at_zero = profiled(0.0) - floor
        p_zero[k] = 1.0 if at_zero <= 0 else 0.5 * float(chi2_distribution.sf(at_zero, 1))
        lower[k] = 0.0 if at_zero <= INTERVAL_RISE else brentq(rise, 0.0, values[k])
        step = max(values[k], relative_dem[k])
        for _ in range(MAX_DOUBLINGS):
            if rise(values[k] + step) > 0:
                break
            step *= 2.0
        upper[k] = brentq(rise, values[k], values[k] + step)
    return ModelErrorFit(values, lower, upper, p_zero, minimum)
