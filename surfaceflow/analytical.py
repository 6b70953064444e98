"""The approximate analytical solution of Berzi & Jenkins (2011), Eqs. (4)–(18) and (20)–(24).

A steady, fully developed surface flow on an erodible bed between sidewalls a gap W apart: a dense
algebraic layer 0 ≤ y ≤ H (production of fluctuation energy balances dissipation, ν = 0.6) under a
dilute diffuse layer H ≤ y ≤ h solved with the trapezoidal rule. y is normal to the free surface,
upwards, with y = 0 at the bed (where s/p = α) and y = h at the free surface.

Regimes of an inclination tan θ (THEORY.md §3):

* ``no_flow``: tan θ < tan θ_stop (Eq. 24); h = H = q = 0.
* ``dense``: tan θ_stop ≤ tan θ < k; a dense algebraic layer only.
* ``dense+diffuse``: tan θ ≥ k; the dense layer has its maximal depth and a diffuse layer sits on it.

Decisions where the paper is silent (recorded in docs/decisions/0018-where-the-paper-is-silent.md):

* δ of Eq. (15) is a parameter defaulting to 0 (``TheoryParameters.delta``).
* In the dense layer the coefficients F and J take their dense limits and ν = 0.6, as in Eq. (16);
  the profiles of T and L use the local G(y) that Eq. (7) gives for the local s/p, while u(y) is Eq.
  (17), which uses Ḡ.
* In the diffuse layer the trapezoidal rule makes every profile linear between its values at H and
  h: ν and p fall linearly to 0, s/p stays at k, T stays at T_H (the energy balance with the
  algebraic balance at H and s = Γ = 0 at h gives Q_H = Q_h = 0, so T_h = T_H) and u rises
  linearly to u_h = u_H + (h − H) u'_H / 2 (the trapezoidal rule applied to du/dy = s/η with
  s_h = 0).
* At the stopping angle h jumps from 0 to h_stop: the theory's flows stop at a finite depth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from surfaceflow.infra.errors import InvalidParameter

from .constitutive import SQRT_PI, conductivity_function_dense, viscosity_function_dense
from .parameters import TheoryParameters

#: The volume fraction of the dense layer assumed by Eqs. (9), (12) and (16).
NU_DENSE = 0.6
#: The volume fractions at which flowing depths are reported (:meth:`AnalyticalSolution.depths`,
#: ``FullSolution.depths`` of :mod:`surfaceflow.full`), beside the paper's h.
DEPTH_LEVELS = (0.5, 0.1, 0.01)

REGIMES = ("no_flow", "dense", "dense+diffuse")
NO_FLOW, DENSE, DENSE_DIFFUSE = 0, 1, 2


def critical_stress_ratio(e):
    """k, the stress ratio at the top of the dense layer, where L = 1 (Eq. 8).

    k = [24 J_H (1 − e) / (5π (1 + e))]^½; it depends on e alone (k(0.6) = 0.580).

    Parameters
    ----------
    e : float or array_like
        Coefficient of restitution.

    Returns
    -------
    numpy.ndarray
    """
    e = np.asarray(e, dtype=float)
    return np.sqrt(24.0 * viscosity_function_dense(e) / (5.0 * np.pi) * (1.0 - e) / (1.0 + e))


def _stress_ratio_coefficient(e, c):
    """C such that s/p = C G^{-1/9} in the dense algebraic layer (Eq. 7), F and J dense."""
    jh = viscosity_function_dense(e)
    return 4.0 * jh / (5.0 * SQRT_PI * (1.0 + e)) * np.cbrt(15.0 * (1.0 - e * e) / (jh * c))


def algebraic_G(stress_ratio, e, c):
    """G in the dense algebraic layer as a function of the local s/p: Eq. (7) inverted.

    G = [C / (s/p)]⁹ with C = (4 J_H / 5π^½(1+e)) [15(1 − e²)/(J_H c)]^{1/3}.

    Parameters
    ----------
    stress_ratio : array_like
        s/p.
    e : float
    c : float

    Returns
    -------
    numpy.ndarray
    """
    return (_stress_ratio_coefficient(e, c) / np.asarray(stress_ratio, dtype=float)) ** 9


def algebraic_correlation_length(G, e, c):
    """L in the dense algebraic layer, L = ½ [15(1 − e²) c²/J_H]^{1/3} G^{2/9} (Eq. 6).

    Parameters
    ----------
    G : array_like
    e : float
    c : float

    Returns
    -------
    numpy.ndarray
    """
    jh = viscosity_function_dense(e)
    return 0.5 * np.cbrt(15.0 * (1.0 - e * e) * c * c / jh) * np.asarray(G, dtype=float) ** (2.0 / 9.0)


def stopping_height(e, alpha):
    """h_stop, the depth below which the energy balance of Eq. (20) cannot hold (Eq. 23).

    The positive root of Eq. (22) with h = L₀; a function of e and α only.

    Parameters
    ----------
    e : float or array_like
    alpha : float

    Returns
    -------
    numpy.ndarray
    """
    e = np.asarray(e, dtype=float)
    jh = viscosity_function_dense(e)
    m0 = conductivity_function_dense(e)
    a = 5.0 * np.pi * (1.0 + e) * alpha ** 2 / jh
    root = np.sqrt(144.0 * (1.0 - e) ** 2 + 80.0 * np.pi * (1.0 + e) * alpha ** 2
                   * np.sqrt(3.0 * (1.0 - e) * m0) / jh)
    return (12.0 * (1.0 - e) + root) / a


def stopping_angle(params: TheoryParameters):
    """tan θ_stop = α + μ_w h_stop / W (Eq. 24): it falls towards α as the gap W grows.

    Parameters
    ----------
    params : TheoryParameters

    Returns
    -------
    numpy.ndarray
    """
    return params.alpha + params.mu_w / params.W * stopping_height(params.e, params.alpha)


def depth_key(level: float) -> str:
    """The key of the depth at volume fraction ``level`` in the depths of either solution: "nu=0.1".

    Parameters
    ----------
    level : float

    Returns
    -------
    str
    """
    return f"nu={level:g}"


def _largest_e_with_dense_layer(alpha: float) -> float:
    # k(e) falls monotonically from k(0) > 1 to k(1) = 0, so k(e) = α has one root for α < k(0).
    return brentq(lambda e: float(critical_stress_ratio(e)) - alpha, 1e-12, 1.0 - 1e-15)


class NoDenseLayer(InvalidParameter):
    """k(e) ≤ α: no dense layer (Eq. 13). Refused as ``e`` out of range for the given α (the user's wording,
    the e that a dense layer needs); ``alpha`` and ``k`` say which stress ratios met, so that a caller whose α
    was measured can name α instead (:func:`analysis.judging.origins.not_applicable`)."""

    def __init__(self, e: float, alpha: float, k: float, allowed: str):
        super().__init__("e", e, allowed, f"k(e) = {k:.4g} <= alpha: spheres too elastic for a dense layer to exist")
        self.alpha = alpha
        self.k = k


def check_dense_layer_exists(params: TheoryParameters) -> float:
    """Return k(e), or raise if k ≤ α: then the dense layer has no extent (Eq. 13).

    Parameters
    ----------
    params : TheoryParameters

    Returns
    -------
    float
        k(e).

    Raises
    ------
    NoDenseLayer
        If k ≤ α (an :class:`InvalidParameter`, naming the e allowed at that α).
    """
    k = float(critical_stress_ratio(params.e))
    if k <= params.alpha:
        if params.alpha < float(critical_stress_ratio(1e-12)):
            e_max = _largest_e_with_dense_layer(params.alpha)
            allowed = f"(0, {e_max:.4g}) at alpha = {params.alpha:g}"
        else:
            allowed = f"none at alpha = {params.alpha:g}"
        raise NoDenseLayer(params.e, params.alpha, k, allowed)
    return k


#: The steepest inclination accepted, tan θ = 100 (θ = 89.4°): steeper is not a heap flow, and the
#: solution's powers of p overflow long before an infinite tan θ (q is finite up to tan θ ≈ 1e106).
TAN_THETA_MAX = 100.0


def as_tan_theta(tan_theta) -> np.ndarray:
    """``tan_theta`` as a 1-d float array.

    Parameters
    ----------
    tan_theta : float or array_like

    Returns
    -------
    numpy.ndarray, shape (n,)

    Raises
    ------
    InvalidParameter
        One line, unless it is at most 1-d and every value is in [0, TAN_THETA_MAX].
    """
    t = np.atleast_1d(np.asarray(tan_theta, dtype=float))
    if t.ndim != 1:
        raise InvalidParameter("tan_theta", f"array of shape {t.shape}", "a 1-d array of values >= 0")
    bad = ~np.isfinite(t) | (t < 0.0) | (t > TAN_THETA_MAX)
    if np.any(bad):
        raise InvalidParameter("tan_theta", float(t[bad][0]), f"[0, {TAN_THETA_MAX:g}]")
    return t


@dataclass(frozen=True)
class AnalyticalSolution:
    """The analytical solution for an array of inclinations; every array has shape (n_angles,).

    Attributes: tan_theta; regime (int codes into ``REGIMES``); k (scalar); H, the depth of the
    dense layer (Eq. 13); h, the total flowing depth (Eqs. 10 + 13); p_H and p_0, the pressure at
    the top of the dense layer and at the bed (Eqs. 9, 12); G_bar (Ḡ at s̄/p̄, Eq. 15); u_H, the
    velocity at y = H (Eq. 17); q_H and q, the flow rate per unit width of the dense layer and in
    all (Eqs. 18, 11); A, the coefficient of Eq. (16). All are 0 where the regime is ``no_flow``.
    """

    params: TheoryParameters
    tan_theta: np.ndarray
    regime: np.ndarray
    k: float
    H: np.ndarray
    h: np.ndarray
    p_H: np.ndarray
    p_0: np.ndarray
    G_bar: np.ndarray
    A: np.ndarray
    u_H: np.ndarray
    q_H: np.ndarray
    q: np.ndarray

    @property
    def regime_names(self) -> list[str]:
        return [REGIMES[r] for r in self.regime]

    def depth_at_volume_fraction(self, level: float) -> np.ndarray:
        """Height where ν falls to ``level``.

        In the linear diffuse layer of the trapezoidal rule, H + (h − H)(1 − level/0.6); h itself when there is no
        diffuse layer.

        Parameters
        ----------
        level : float
            0 < level < 0.6.

        Returns
        -------
        numpy.ndarray
            One height per angle.
        """
        return self.H + (self.h - self.H) * (1.0 - level / NU_DENSE)

    def depths(self, i: int = 0) -> dict[str, float]:
        """The depths of angle ``i`` under the keys of ``FullSolution.depths``.

        Parameters
        ----------
        i : int, optional
            The angle's index.

        Returns
        -------
        dict of str to float
            ``depth_key(level)`` ("nu=0.5", "nu=0.1", "nu=0.01") for each of ``DEPTH_LEVELS``
            (:meth:`depth_at_volume_fraction`) and "paper", the paper's h.
        """
        out = {depth_key(level): float(self.depth_at_volume_fraction(level)[i]) for level in DEPTH_LEVELS}
        out["paper"] = float(self.h[i])
        return out

    @property
    def holdup(self) -> np.ndarray:
        """Particle volume per unit bed area above y = 0, p_0 / cos θ (from Eq. 2)."""
        return self.p_0 * np.sqrt(1.0 + self.tan_theta ** 2)

    def profiles(self, n_dense: int = 64, n_diffuse: int = 16) -> "AnalyticalProfiles":
        """Profiles against y that the solution implies; see :func:`analytical_profiles`.

        Parameters
        ----------
        n_dense : int, optional
        n_diffuse : int, optional

        Returns
        -------
        AnalyticalProfiles
        """
        return analytical_profiles(self, n_dense, n_diffuse)


#: Angles per block: small enough that a block's temporaries stay in the CPU cache and are
#: reused by the allocator (whole-array temporaries of 10⁶ angles cost more in page faults than
#: in arithmetic), large enough that the per-block overhead of the ufunc calls is negligible.
BLOCK_SIZE = 4096
_OUTPUTS = ("H", "h", "p_H", "p_0", "G_bar", "A", "u_H", "q_H", "q")


def solve_analytical(params: TheoryParameters, tan_theta) -> AnalyticalSolution:
    """The analytical solution of Eqs. (8)–(18) for every inclination in ``tan_theta``.

    Vectorised over the angles (in cache-sized blocks).

    Parameters
    ----------
    params : TheoryParameters
    tan_theta : float or array_like

    Returns
    -------
    AnalyticalSolution

    Raises
    ------
    InvalidParameter
        For negative or non-finite tan θ and when k(e) ≤ α.
    """
    k = check_dense_layer_exists(params)
    t = as_tan_theta(tan_theta)
    e = params.e
    jh = float(viscosity_function_dense(e))
    constants = dict(
        k=k, alpha=params.alpha, depth_scale=params.W / params.mu_w, t_stop=float(stopping_angle(params)),
        mean_shift=0.5 * params.mu_w * params.delta / params.W,
        inv_C=1.0 / float(_stress_ratio_coefficient(e, params.c)),
        A_scale=math.sqrt(25.0 * math.pi * (1.0 + e) / (32.0 * jh * jh * NU_DENSE ** 3)),
        wall_scale=params.mu_w / (NU_DENSE * params.W))
    out = {name: np.empty_like(t) for name in _OUTPUTS}
    regime = np.empty(t.shape, dtype=np.int8)
    for start in range(0, t.size, BLOCK_SIZE):
        block = slice(start, start + BLOCK_SIZE)
        regime[block], *values = _solve_block(t[block], **constants)
        for name, value in zip(_OUTPUTS, values):
            out[name][block] = value
    return AnalyticalSolution(params=params, tan_theta=t, regime=regime, k=k, **out)


def _solve_block(t, k, alpha, depth_scale, t_stop, mean_shift, inv_C, A_scale, wall_scale):
    """Eqs. (9)–(18) for one block of inclinations; returns the regime codes and ``_OUTPUTS``."""
    flowing = t >= t_stop
    # Zeroing the depths of non-flowing angles zeroes every pressure, velocity and flow rate below.
    scale = flowing * depth_scale
    sec = np.sqrt(1.0 + t * t)  # 1/cos θ
    cos = 1.0 / sec
    # Clipping below at α only touches non-flowing angles (tan θ_stop > α); it keeps H ≥ 0.
    top_ratio = np.clip(t, alpha, k)  # min[k, tan θ], the stress ratio at y = H
    H = (top_ratio - alpha) * scale  # Eq. (13)
    diffuse = (2.0 * (np.maximum(t, k) - k)) * scale  # h − H, Eq. (10)
    p_H = (0.5 * NU_DENSE) * diffuse * cos  # Eq. (9)
    p_0 = p_H + NU_DENSE * H * cos  # Eq. (12) at y = 0
    # Eq. (15); Ḡ = (C / s̄p̄)⁹ (Eq. 7), so Ḡ^{-1/2} = (s̄p̄ / C)^{9/2}: A without a ninth power.
    scaled = (0.5 * (top_ratio + alpha) + mean_shift) * inv_C
    inv_sqrt_G = scaled * scaled
    inv_sqrt_G *= inv_sqrt_G
    inv_sqrt_G *= np.sqrt(scaled)
    A = A_scale * inv_sqrt_G * sec  # Eq. (16)
    A *= flowing
    wall = wall_scale * sec  # μ_w / (0.6 W cos θ)
    p0_3 = p_0 * np.sqrt(p_0)  # p_0^{3/2}
    pH_3 = p_H * np.sqrt(p_H)
    p0_5, pH_5 = p0_3 * p_0, pH_3 * p_H
    u_H = A * ((2.0 / 3.0) * t * (p0_3 - pH_3) - 0.4 * wall * (p0_5 - pH_5))  # Eq. (17) at p = p_H
    # Eq. (18) multiplied out in p_H/p_0 (no division, so p_0 = 0 is harmless), with tan θ / sin θ
    # written as 1/cos θ so that it holds at θ = 0 too.
    q_H = (2.0 / 35.0) * A * sec * ((7.0 / 3.0) * t * (3.0 * p0_5 - 5.0 * p_H * p0_3 + 2.0 * pH_5)
                                    - wall * (5.0 * p0_5 * p_0 - 7.0 * p_H * p0_5 + 2.0 * pH_5 * p_H))
    q = q_H + (0.5 * NU_DENSE) * u_H * diffuse  # Eq. (11)
    regime = flowing.astype(np.int8)
    regime += flowing & (t >= k)  # NO_FLOW = 0, DENSE = 1, DENSE_DIFFUSE = 2
    G_bar = flowing / (inv_sqrt_G * inv_sqrt_G)
    return regime, H, H + diffuse, p_H, p_0, G_bar, A, u_H, q_H, q


@dataclass(frozen=True)
class AnalyticalProfiles:
    """Profiles implied by the analytical solution; arrays of shape (n_angles, n_dense + n_diffuse).

    Columns 0 … n_dense−1 span the dense layer 0 ≤ y ≤ H, the rest the diffuse layer H < y ≤ h
    (``in_diffuse`` marks them; for angles without a diffuse layer they repeat y = H = h).
    Fields: y, nu (0.6 in the dense layer, linear to 0 in the diffuse layer), p, stress_ratio
    (s/p), u, T and L.
    """

    y: np.ndarray
    in_diffuse: np.ndarray
    nu: np.ndarray
    p: np.ndarray
    stress_ratio: np.ndarray
    u: np.ndarray
    T: np.ndarray
    L: np.ndarray


def analytical_profiles(sol: AnalyticalSolution, n_dense: int = 64, n_diffuse: int = 16) -> AnalyticalProfiles:
    """u, p, s/p, T, L against y for every angle of ``sol`` (module docstring: the decisions).

    Dense layer: p from Eq. (12), s/p from Eq. (4) with ν = 0.6, u from Eq. (17), G from Eq. (7), T = p/(4 ν G F)
    with F = (1+e)/2, L from Eq. (6). Diffuse layer: the linear profiles of the trapezoidal rule. For ``no_flow``
    angles every profile is 0.

    Parameters
    ----------
    sol : AnalyticalSolution
    n_dense : int, optional
        Points in the dense layer (≥ 2).
    n_diffuse : int, optional
        Points in the diffuse layer (≥ 1).

    Returns
    -------
    AnalyticalProfiles

    Raises
    ------
    InvalidParameter
        For n_dense < 2 or n_diffuse < 1.
    """
    if n_dense < 2 or n_diffuse < 1:
        raise InvalidParameter("n_dense/n_diffuse", (n_dense, n_diffuse), "n_dense >= 2, n_diffuse >= 1")
    params = sol.params
    e, c = params.e, params.c
    t = sol.tan_theta[:, None]
    cos = 1.0 / np.sqrt(1.0 + t * t)
    H, h = sol.H[:, None], sol.h[:, None]
    p_H, p_0, A = sol.p_H[:, None], sol.p_0[:, None], sol.A[:, None]
    flowing = (sol.regime != NO_FLOW)[:, None]
    wall = params.mu_w / (NU_DENSE * params.W * cos)

    # Dense layer, parametrised by p from p_0 (y = 0) to p_H (y = H).
    s = np.linspace(0.0, 1.0, n_dense)[None, :]
    y_dense = s * H
    p_dense = p_0 + (p_H - p_0) * s
    ratio_dense = t - wall * p_dense  # Eq. (4) with ν = 0.6
    u_dense = A * ((2.0 / 3.0) * t * (p_0 ** 1.5 - p_dense ** 1.5) - 0.4 * wall * (p_0 ** 2.5 - p_dense ** 2.5))
    with np.errstate(divide="ignore"):
        G_dense = np.where(flowing, algebraic_G(np.where(flowing, ratio_dense, 1.0), e, c), 0.0)
    T_dense = np.where(flowing, p_dense / (2.0 * NU_DENSE * (1.0 + e) * np.where(flowing, G_dense, 1.0)), 0.0)
    L_dense = np.where(flowing, algebraic_correlation_length(G_dense, e, c), 0.0)

    # Diffuse layer: linear between y = H and y = h (trapezoidal rule).
    f = np.linspace(0.0, 1.0, n_diffuse + 1)[None, 1:]
    y_diffuse = H + f * (h - H)
    shear_rate_H = A * ratio_dense[:, -1:] * np.sqrt(p_H) * NU_DENSE * cos  # Eq. (16) × dp/dy
    u_surface = u_dense[:, -1:] + 0.5 * (h - H) * shear_rate_H
    u_diffuse = u_dense[:, -1:] + f * (u_surface - u_dense[:, -1:])
    ones = np.ones_like(y_diffuse)
    has_diffuse = (sol.regime == DENSE_DIFFUSE)[:, None]

    def join(dense, diffuse):
        return np.concatenate([dense, diffuse], axis=1)

    return AnalyticalProfiles(
        y=join(y_dense, y_diffuse),
        in_diffuse=join(np.zeros_like(y_dense, dtype=bool), np.broadcast_to(has_diffuse, y_diffuse.shape)),
        nu=np.where(flowing, join(NU_DENSE * np.ones_like(y_dense), NU_DENSE * (1.0 - f) * ones), 0.0),
        p=join(p_dense, p_H * (1.0 - f)),
        stress_ratio=np.where(flowing, join(ratio_dense, ratio_dense[:, -1:] * ones), 0.0),
        u=join(u_dense, u_diffuse),
        T=join(T_dense, T_dense[:, -1:] * ones),
        L=join(L_dense, np.where(flowing, ones, 0.0)),
    )
