"""The statistics every room shares: Student's factor at the suite's confidence, the 1/σ²-weighted
least-squares fit with its Birge inflation, and the ratio of two independent numbers.

The weighted fit of values y_j ± σ_j to a design matrix X (one row per point, one column per coefficient)
minimises χ²(β) = Σ_j (y_j − X_j β)²/σ_j²: with A = X/σ and b = y/σ, β = (AᵀA)⁻¹ Aᵀb and the covariance
(AᵀA)⁻¹ (the errors as stated). Where the points scatter about the fit more than their errors say, χ²/dof > 1
(dof = points − coefficients), the covariance is multiplied by χ²/dof, the square of the Birge ratio
R_B = √(χ²/dof) (Birge 1932): the errors then describe the scatter seen, not a model that fits; below 1
the stated errors stand. The weighted mean is the fit of one column of ones.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import t as student_t

from ..criteria import CONFIDENCE


def student_factor(dof) -> float:
    """The two-sided Student-t factor of ``CONFIDENCE``.

    Parameters
    ----------
    dof : float or None
        Degrees of freedom; None or 0: the normal limit.

    Returns
    -------
    float
        t such that P(|T| ≤ t) = ``CONFIDENCE`` for T of ``dof`` degrees of freedom.
    """
    return float(student_t.ppf(0.5 + CONFIDENCE / 2, dof if dof else 1e9))


def variance_inflation(chi2: float, dof: int) -> float:
    """The factor max(1, χ²/dof) on a fit's covariance (the Birge ratio squared where above 1; 1 without dof).

    Parameters
    ----------
    chi2 : float
        The fit's χ² at its minimum.
    dof : int
        Points minus fitted coefficients.

    Returns
    -------
    float
        At least 1.
    """
    return max(1.0, chi2 / dof) if dof > 0 else 1.0


@dataclass(frozen=True)
class WeightedFit:
    """A weighted least-squares fit (module docstring): its ``coefficients`` β, their ``covariance``
    (AᵀA)⁻¹ times :func:`variance_inflation`, ``chi2`` at β on ``dof`` degrees of freedom, and the Birge
    ratio √(χ²/dof) (``birge``; None without degrees of freedom)."""

    coefficients: np.ndarray
    covariance: np.ndarray
    chi2: float
    dof: int
    birge: float | None

    @property
    def stderr(self) -> np.ndarray:
        """The coefficients' standard errors, √diag(covariance)."""
        return np.sqrt(np.diag(self.covariance))


def weighted_least_squares(design, values, sigmas) -> WeightedFit:
    """The 1/σ²-weighted linear least-squares fit of ``values`` ± ``sigmas`` to ``design`` (module docstring).

    Parameters
    ----------
    design : array_like, shape (points, coefficients)
        The design matrix X.
    values, sigmas : array_like, shape (points,)
        The data y and their standard errors σ (finite, positive).

    Returns
    -------
    WeightedFit
        β, its Birge-inflated covariance, χ², dof and the Birge ratio.

    Raises
    ------
    ValueError
        Where a σ is not finite and positive, a value not finite, or the design does not determine every
        coefficient (fewer points than coefficients, or dependent columns).
    """
    X = np.asarray(design, dtype=float)
    y, s = np.asarray(values, dtype=float), np.asarray(sigmas, dtype=float)
    if X.ndim != 2 or y.shape != (X.shape[0],) or s.shape != y.shape:
        raise ValueError(f"design {X.shape}, values {y.shape} and sigmas {s.shape} do not match")
    if not (np.all(np.isfinite(s)) and np.all(s > 0) and np.all(np.isfinite(y)) and np.all(np.isfinite(X))):
        raise ValueError("every value, sigma and design entry must be finite, every sigma positive")
    A, b = X / s[:, None], y / s
    if np.linalg.matrix_rank(A) < X.shape[1]:
        raise ValueError(f"{X.shape[0]} points do not determine {X.shape[1]} coefficients")
    stated = np.linalg.inv(A.T @ A)
    beta = stated @ (A.T @ b)
    chi2 = float(np.sum((b - A @ beta) ** 2))
    dof = X.shape[0] - X.shape[1]
    return WeightedFit(beta, stated * variance_inflation(chi2, dof), chi2, dof,
                       math.sqrt(chi2 / dof) if dof > 0 else None)


def with_error(values, sigmas) -> np.ndarray:
    """The points with a finite value and a finite, positive standard error: the ones a weighted fit can use.

    Parameters
    ----------
    values, sigmas : array_like
        Of one shape.

    Returns
    -------
    numpy.ndarray of bool
        That shape.
    """
    values, sigmas = np.asarray(values, dtype=float), np.asarray(sigmas, dtype=float)
    return np.isfinite(values) & np.isfinite(sigmas) & (sigmas > 0)


def weighted_mean(values, sigmas) -> WeightedFit | None:
    """The 1/σ²-weighted mean of the points with a finite value and a finite, positive σ: the one-column
    case of :func:`weighted_least_squares` (its standard error 1/√Σσ⁻², inflated by the Birge ratio where
    the points scatter more than that).

    Parameters
    ----------
    values, sigmas : array_like
        The points and their standard errors; the others are left out.

    Returns
    -------
    WeightedFit or None
        One coefficient, the mean; None where no point is left.
    """
    values, sigmas = np.asarray(values, dtype=float), np.asarray(sigmas, dtype=float)
    ok = with_error(values, sigmas)
    if not ok.any():
        return None
    return weighted_least_squares(np.ones((int(ok.sum()), 1)), values[ok], sigmas[ok])


def ratio(numerator, denominator) -> list[float | None]:
    """n/d of two independent numbers [value, 1σ] with its first-order error √((σ_n/d)² + (n σ_d/d²)²), which is
    |n/d|·√((σ_n/n)² + (σ_d/d)²) for n ≠ 0.

    Parameters
    ----------
    numerator, denominator : sequence of two float or None
        [value, standard error].

    Returns
    -------
    list
        [ratio, standard error]: [None, None] where a value is missing or not finite or the denominator is not
        positive; [ratio, None] where only an error is.
    """
    (n, sn), (d, sd) = numerator, denominator
    if n is None or d is None or not (math.isfinite(n) and math.isfinite(d)) or not d > 0:
        return [None, None]
    value = n / d
    if sn is None or sd is None or not (math.isfinite(sn) and math.isfinite(sd)):
        return [value, None]
    return [value, math.hypot(sn / d, n * sd / d ** 2)]
