"""The μ(I) comparator: Jop, Forterre & Pouliquen (2005, JFM 541:167), THEORY.md §5.

A local rheology μ(I) = μ_s + (μ₂ − μ_s)/(I₀/I + 1) at constant volume fraction φ with a
width-averaged Coulomb sidewall friction. With z the depth below the free surface (dimensionless,
in d; pressure in ρ_p g d):

    P = φ cos θ z,   τ/P = μ(z) = tan θ − μ_w z / W,   I = γ̇ / P^½   (I = γ̇ d / (P/ρ_p)^½),

so I(z) = I₀ (μ − μ_s)/(μ₂ − μ), the layer flows where μ > μ_s, down to the depth
h = (tan θ − μ_s) W / μ_w, and u(z) = ∫_z^h γ̇ dz′ with u(h) = 0. Depth, velocity and flow rate per
unit width scale exactly as W, W^{3/2} and W^{5/2}. No steady solution exists for tan θ ≥ μ₂ (the
stress ratio at the free surface would exceed μ₂): such angles raise ``ValueError``.

Default parameters are the glass-bead values of Forterre & Pouliquen (2003) quoted by Jop et al.
(2005): μ_s = tan 20.9°, μ₂ = tan 32.76°, I₀ = 0.279, with φ = 0.6 and the sidewall friction of the
Berzi–Jenkins reference set, μ_w = 0.25, W = 57.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from surfaceflow.infra.errors import InvalidParameter, check_real
from surfaceflow.parameters import check_input

# Gauss–Legendre nodes on [0, 1]; with x = s² the integrands below are smooth rational functions.
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(48)
_S = 0.5 * (_NODES + 1.0)
_WS = 0.5 * _WEIGHTS


@dataclass(frozen=True)
class MuIRheology:
    """Jop et al. (2005) heap flow between sidewalls; see the module docstring for the formulas."""

    mu_s: float = math.tan(math.radians(20.9))
    mu_2: float = math.tan(math.radians(32.76))
    I_0: float = 0.279
    phi: float = 0.6
    mu_w: float = 0.25
    W: float = 57.0

    def __post_init__(self):
        check_real("mu_s", self.mu_s, 0.0, None)
        check_real("mu_2", self.mu_2, self.mu_s, None)
        check_real("I_0", self.I_0, 0.0, None)
        check_real("phi", self.phi, 0.0, 1.0)
        check_input("mu_w", self.mu_w)
        check_input("W", self.W)

    def _tan(self, tan_theta) -> np.ndarray:
        t = np.atleast_1d(np.asarray(tan_theta, dtype=float))
        bad = ~np.isfinite(t) | (t < 0.0) | (t >= self.mu_2)
        if np.any(bad):
            raise InvalidParameter("tan_theta", float(t[bad][0]), f"[0, mu_2={self.mu_2:.4g})",
                                   "no steady mu(I) flow at or above mu_2")
        return t

    def flowing_depth(self, tan_theta) -> np.ndarray:
        """h = max(tan θ − μ_s, 0) W / μ_w.

        Parameters
        ----------
        tan_theta : float or array_like

        Returns
        -------
        numpy.ndarray, shape (n_angles,)

        Raises
        ------
        InvalidParameter
            Unless every tan θ is in [0, μ₂) (no steady μ(I) flow at or above μ₂).
        """
        t = self._tan(tan_theta)
        return np.maximum(t - self.mu_s, 0.0) * self.W / self.mu_w

    def _depth_integral(self, tan_theta, power: float) -> np.ndarray:
        """∫₀^h z^power I(z) dz, vectorised: x = z/h = s², Gauss–Legendre in s."""
        t = self._tan(tan_theta)[:, None]
        excess = np.maximum(t - self.mu_s, 0.0)  # tan θ − μ_s
        margin = self.mu_2 - t  # μ₂ − tan θ > 0
        x = _S[None, :] ** 2
        inertial = self.I_0 * excess * (1.0 - x) / (margin + excess * x)  # I(z) at z = x h
        h = excess * self.W / self.mu_w
        integrand = 2.0 * _S[None, :] * x ** power * inertial  # dx = 2 s ds
        return (h ** (power + 1.0) * (integrand @ _WS[:, None]))[:, 0]

    def surface_velocity(self, tan_theta) -> np.ndarray:
        """u(0) = ∫₀^h γ̇ dz = (φ cos θ)^½ ∫₀^h z^½ I dz.

        Parameters
        ----------
        tan_theta : float or array_like

        Returns
        -------
        numpy.ndarray, shape (n_angles,)

        Raises
        ------
        InvalidParameter
            Unless every tan θ is in [0, μ₂) (no steady μ(I) flow at or above μ₂).
        """
        t = self._tan(tan_theta)
        return np.sqrt(self.phi / np.sqrt(1.0 + t * t)) * self._depth_integral(t, 0.5)

    def flow_rate(self, tan_theta) -> np.ndarray:
        """q = φ ∫₀^h u dz = φ ∫₀^h z γ̇ dz = φ (φ cos θ)^½ ∫₀^h z^{3/2} I dz.

        Parameters
        ----------
        tan_theta : float or array_like

        Returns
        -------
        numpy.ndarray, shape (n_angles,)

        Raises
        ------
        InvalidParameter
            Unless every tan θ is in [0, μ₂) (no steady μ(I) flow at or above μ₂).
        """
        t = self._tan(tan_theta)
        return self.phi * np.sqrt(self.phi / np.sqrt(1.0 + t * t)) * self._depth_integral(t, 1.5)
