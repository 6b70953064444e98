"""Constitutive relations of the extended kinetic theory (Berzi & Jenkins 2011, Table I).

Everything is dimensionless: lengths in particle diameters d, stresses in ρ_p g d, velocities in
(g d)^½, the granular temperature T in g d (one third of the mean square velocity fluctuation).
Every function takes numpy arrays (or scalars) and broadcasts; none loops in Python.

Names follow the paper: ``nu`` is the volume fraction ν, ``G`` is ν times the radial distribution
function at contact, ``e`` the (effective) coefficient of restitution.

The Q row of Table I (energy flux) is missing from the paper's text; ``conductivity`` implements the
Garzó–Dufty form recorded in THEORY.md §2, whose dense limit is exactly the paper's M₀ (Eq. 21).
"""
from __future__ import annotations

import numpy as np

SQRT_PI = np.sqrt(np.pi)

#: Volume fraction at which the paper switches from Carnahan–Starling to the modified Torquato G.
NU_SWITCH = 0.49
#: Volume fraction at which G diverges (the paper's random close packing for sheared spheres).
NU_SINGULAR = 0.60
#: The paper's coefficient of the dense branch of G (Table I). It leaves a small jump at ν = 0.49.
G_DENSE_COEFFICIENT = 0.63


def radial_distribution(nu, dense_coefficient: float = G_DENSE_COEFFICIENT):
    """G(ν) = ν g₀(ν) of Table I.

    G = ν(1 − ν/2)/(1 − ν)³ for ν ≤ 0.49 (Carnahan–Starling) and G = a ν/(0.60 − ν) for 0.49 < ν < 0.60 with
    a = 0.63 (the paper's value). The two branches do not join at ν = 0.49 (2.789 against 2.806);
    ``dense_coefficient`` is exposed so that a solver can choose the continuous value explicitly (THEORY.md §1),
    never silently.

    Parameters
    ----------
    nu : array_like
        Volume fraction ν.
    dense_coefficient : float, optional
        a.

    Returns
    -------
    numpy.ndarray
    """
    nu = np.asarray(nu, dtype=float)
    carnahan_starling = nu * (1.0 - 0.5 * nu) / (1.0 - nu) ** 3
    with np.errstate(divide="ignore", invalid="ignore"):
        torquato = dense_coefficient * nu / (NU_SINGULAR - nu)
    return np.where(nu <= NU_SWITCH, carnahan_starling, torquato)


def _j_denominator(e):
    # 24 − 6(1−e)² − 5(1−e²) = 13 + 12e − e², written as in Table I.
    return 24.0 - 6.0 * (1.0 - e) ** 2 - 5.0 * (1.0 - e * e)


def viscosity_function(e, G):
    """J(e, G) of Table I, so that the shear viscosity is η = (2J/5π^½) p/(F T^½).

    J = (1+e)/2 + (π/32)[5 + 2(1+e)(3e−1)G][5 + 4(1+e)G] / {[24 − 6(1−e)² − 5(1−e²)] G²}.

    Parameters
    ----------
    e : float or array_like
        Coefficient of restitution.
    G : array_like
        G = ν g₀(ν).

    Returns
    -------
    numpy.ndarray
    """
    G = np.asarray(G, dtype=float)
    numerator = (5.0 + 2.0 * (1.0 + e) * (3.0 * e - 1.0) * G) * (5.0 + 4.0 * (1.0 + e) * G)
    return 0.5 * (1.0 + e) + (np.pi / 32.0) * numerator / (_j_denominator(e) * G * G)


def viscosity_function_dense(e):
    """J_H, the dense limit G → ∞ of J (below Eq. 8).

    J_H = (1+e)/2 + (π/4)(3e−1)(1+e)²/[24 − (1−e)(11−e)].

    Parameters
    ----------
    e : float or array_like
        Coefficient of restitution.

    Returns
    -------
    numpy.ndarray
    """
    e = np.asarray(e, dtype=float)
    return 0.5 * (1.0 + e) + 0.25 * np.pi * (3.0 * e - 1.0) * (1.0 + e) ** 2 / (
        24.0 - (1.0 - e) * (11.0 - e))


def _m_denominator(e):
    return 16.0 - 7.0 * (1.0 - e)


def conductivity_function(e, G):
    """M(e, G) of THEORY.md §2, so that the conductivity is κ = (4/π^½) ν G M T^½.

    M = (1+e)/2 + (π/16)[5 + 3(1+e)²(2e−1)G][5 + 6(1+e)G] / {(1+e)[16 − 7(1−e)] G²}.

    Parameters
    ----------
    e : float or array_like
        Coefficient of restitution.
    G : array_like
        G = ν g₀(ν).

    Returns
    -------
    numpy.ndarray
    """
    G = np.asarray(G, dtype=float)
    numerator = (5.0 + 3.0 * (1.0 + e) ** 2 * (2.0 * e - 1.0) * G) * (5.0 + 6.0 * (1.0 + e) * G)
    return 0.5 * (1.0 + e) + (np.pi / 16.0) * numerator / ((1.0 + e) * _m_denominator(e) * G * G)


def conductivity_function_dense(e):
    """M₀, the dense limit of M (Eq. 21): M₀ = (1+e)/2 + 9π(1+e)²(2e−1)/{8[16 − 7(1−e)]}.

    Parameters
    ----------
    e : float or array_like
        Coefficient of restitution.

    Returns
    -------
    numpy.ndarray
    """
    e = np.asarray(e, dtype=float)
    return 0.5 * (1.0 + e) + 9.0 * np.pi * (1.0 + e) ** 2 * (2.0 * e - 1.0) / (8.0 * _m_denominator(e))


def contact_value_log_slope(nu, blend: float = 0.0):
    """ν ∂ln χ/∂ν of the radial distribution at contact χ = G/ν (the same for either dense coefficient).

    ν[3/(1 − ν) − 1/(2 − ν)] for ν ≤ 0.49, ν/(0.60 − ν) above. The two branches' slopes jump at ν = 0.49 (2.56
    against 4.45) even where G itself is made continuous.

    Parameters
    ----------
    nu : array_like
        Volume fraction ν.
    blend : float, optional
        > 0 joins the branches smoothly over 0.49 ± blend (a cubic smoothstep between the two branches), which a
        solver whose right-hand side contains this slope needs (the Garzó–Dufty flux, :mod:`surfaceflow.full`);
        0 is Table I as printed.

    Returns
    -------
    numpy.ndarray
    """
    nu = np.asarray(nu, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        dilute = nu * (3.0 / (1.0 - nu) - 1.0 / (2.0 - nu))
        dense = nu / (NU_SINGULAR - nu)
    if blend <= 0.0:
        return np.where(nu <= NU_SWITCH, dilute, dense)
    w = np.clip((nu - (NU_SWITCH - blend)) / (2.0 * blend), 0.0, 1.0)
    w = w * w * (3.0 - 2.0 * w)
    return np.where(w <= 0.0, dilute, np.where(w >= 1.0, dense, (1.0 - w) * dilute + w * dense))


def garzo_dufty_ratio(e, nu, G, blend: float = 0.0):
    """μ*/κ* of Garzó & Dufty (1999) with c* = 0 (the approximation under M of THEORY.md §2).

    The energy flux Q = −κ dT/dy − λ dν/dy then has λ = κ (T/ν) μ*/κ* (:func:`density_gradient_conductivity`).

    With χ = G/ν, ζ* = (5/12) χ (1 − e²), ν_κ* = (χ/3)(1 + e)[1 + 33(1 − e)/16]:
    κ_k* = (2/3)[1 + (3/5) G (1+e)²(2e−1)] / (ν_κ* − 2ζ*),
    κ* = κ_k* [1 + (6/5) G (1+e)] + (256/25π) ν G (1+e),
    μ* = 2 [(1 + ν∂lnχ/∂ν) ζ* κ_k* − (4/5) G (1 + (ν/2)∂lnχ/∂ν)(1+e) e(1−e)] / (2ν_κ* − 3ζ*)
         × [1 + (6/5) G (1+e)].
    ν∂lnχ/∂ν enters because the term comes from ∂ζ/∂n ∝ ∂(nχ)/∂n (MFiX's ``gt_pde_gd_99`` writes
    ν ∂χ/∂ν there; we keep the logarithmic derivative that this origin implies). Limits: 0 at e = 1
    (elastic spheres have no such flux); 20(1 − e)/(19 − 3e) as ν → 0. κ* = (512/25π) ν G M exactly:
    κ* and the paper's M come from one source (tests/test_constitutive.py).

    Parameters
    ----------
    e : float or array_like
        Coefficient of restitution.
    nu : array_like
        Volume fraction ν.
    G : array_like
        G = ν g₀(ν).
    blend : float, optional
        That of :func:`contact_value_log_slope`.

    Returns
    -------
    numpy.ndarray
    """
    nu = np.asarray(nu, dtype=float)
    G = np.asarray(G, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        chi = np.where(nu > 0, G / nu, 1.0)
    slope = contact_value_log_slope(nu, blend)
    zeta = (5.0 / 12.0) * chi * (1.0 - e * e)
    nu_kappa = (chi / 3.0) * (1.0 + e) * (1.0 + 33.0 * (1.0 - e) / 16.0)
    kappa_k = (2.0 / 3.0) * (1.0 + 0.6 * G * (1.0 + e) ** 2 * (2.0 * e - 1.0)) / (nu_kappa - 2.0 * zeta)
    enhancement = 1.0 + 1.2 * G * (1.0 + e)
    kappa = kappa_k * enhancement + 256.0 / (25.0 * np.pi) * nu * G * (1.0 + e)
    mu_k = 2.0 * ((1.0 + slope) * zeta * kappa_k
                  - 0.8 * G * (1.0 + 0.5 * slope) * (1.0 + e) * e * (1.0 - e)) / (2.0 * nu_kappa - 3.0 * zeta)
    return mu_k * enhancement / kappa


def density_gradient_conductivity(nu, G, e, T, blend: float = 0.0):
    """λ = κ (T/ν) μ*/κ* (Garzó & Dufty 1999; off in the paper): Q = −κ dT/dy − λ dν/dy.

    Parameters
    ----------
    nu : array_like
        Volume fraction ν.
    G : array_like
        G = ν g₀(ν).
    e : float or array_like
        Coefficient of restitution.
    T : array_like
        Granular temperature.
    blend : float, optional
        That of :func:`contact_value_log_slope`.

    Returns
    -------
    numpy.ndarray
    """
    nu = np.asarray(nu, dtype=float)
    return conductivity(nu, G, e, T) * T * garzo_dufty_ratio(e, nu, G, blend) / nu


def pressure(nu, G, e, T):
    """Particle pressure p = 4 ν G F T with F = (1 + e)/2 + 1/(4G) (Table I), that is p = ν [1 + 2(1+e) G] T.

    Parameters
    ----------
    nu : array_like
        Volume fraction ν.
    G : array_like
        G = ν g₀(ν).
    e : float or array_like
        Coefficient of restitution.
    T : array_like
        Granular temperature.

    Returns
    -------
    numpy.ndarray
    """
    return nu * (1.0 + 2.0 * (1.0 + e) * G) * T


def pressure_derivative(nu, G, e, T, blend: float = 0.0):
    """∂p/∂ν at fixed T of :func:`pressure`: [1 + 2(1+e)(G + ν G′)] T.

    ν G′ = G (1 + ν ∂ln χ/∂ν) because G = ν χ (the slope and ``blend`` of :func:`contact_value_log_slope`; the same
    for either dense coefficient).

    Parameters
    ----------
    nu : array_like
        Volume fraction ν.
    G : array_like
        G = ν g₀(ν).
    e : float or array_like
        Coefficient of restitution.
    T : array_like
        Granular temperature.
    blend : float, optional
        That of :func:`contact_value_log_slope`.

    Returns
    -------
    numpy.ndarray
    """
    nu = np.asarray(nu, dtype=float)
    return (1.0 + 2.0 * (1.0 + e) * G * (2.0 + contact_value_log_slope(nu, blend))) * T


def shear_viscosity(nu, G, e, T):
    """η = (2J/5π^½) p/(F T^½) = (8J/5π^½) ν G T^½ (Table I); s = η du/dy.

    Parameters
    ----------
    nu : array_like
        Volume fraction ν.
    G : array_like
        G = ν g₀(ν).
    e : float or array_like
        Coefficient of restitution.
    T : array_like
        Granular temperature.

    Returns
    -------
    numpy.ndarray
    """
    return 8.0 * viscosity_function(e, G) / (5.0 * SQRT_PI) * nu * G * np.sqrt(T)


def conductivity(nu, G, e, T):
    """κ = (4/π^½) ν G M T^½ (THEORY.md §2); Q = −κ dT/dy.

    Parameters
    ----------
    nu : array_like
        Volume fraction ν.
    G : array_like
        G = ν g₀(ν).
    e : float or array_like
        Coefficient of restitution.
    T : array_like
        Granular temperature.

    Returns
    -------
    numpy.ndarray
    """
    return 4.0 / SQRT_PI * nu * G * conductivity_function(e, G) * np.sqrt(T)


def dissipation_rate(nu, G, e, T, L):
    """Rate of collisional dissipation Γ = (12/π^½)(ν G / L)(1 − e²) T^{3/2} (Table I).

    Parameters
    ----------
    nu : array_like
        Volume fraction ν.
    G : array_like
        G = ν g₀(ν).
    e : float or array_like
        Coefficient of restitution.
    T : array_like
        Granular temperature.
    L : array_like
        Correlation length.

    Returns
    -------
    numpy.ndarray
    """
    T = np.asarray(T, dtype=float)
    return 12.0 / SQRT_PI * nu * G / L * (1.0 - e * e) * T * np.sqrt(T)


def correlation_ratio(G, shear_rate, T, c):
    """f = (c/2) G^{1/3} |du/dy|/T^{1/2}, the argument of the correlation length L = max(1, f).

    Parameters
    ----------
    G : array_like
        G = ν g₀(ν).
    shear_rate : array_like
        du/dy.
    T : array_like
        Granular temperature.
    c : float

    Returns
    -------
    numpy.ndarray
    """
    return 0.5 * c * np.cbrt(G) * np.abs(shear_rate) / np.sqrt(T)


def correlation_length(G, shear_rate, T, c):
    """L = max[1, (c/2) G^{1/3} (du/dy)/T^{1/2}] (Table I, in the reading of THEORY.md §1).

    The text copy of the paper prints "1/2^c"; the form c/2 is the one consistent with Eqs. (5), (6) and (8), and the
    tests check that consistency.

    Parameters
    ----------
    G : array_like
        G = ν g₀(ν).
    shear_rate : array_like
        du/dy.
    T : array_like
        Granular temperature.
    c : float

    Returns
    -------
    numpy.ndarray
    """
    return np.maximum(1.0, correlation_ratio(G, shear_rate, T, c))
