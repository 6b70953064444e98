"""A sidewall friction that is mobilised by sliding: the theory's constant μ_w of Eq. (1) replaced by a
function of the local state (THEORY.md §8: in DEM the mobilised wall friction falls from the
particle–wall coefficient at fast sliding towards zero in the creeping bed; Artoni & Richard, PRL 115,
158001, 2015, collapse it on the ratio of a sliding velocity to the velocity fluctuations).

The law is written in the theory's own variables, ξ = u / T^½ (the theory knows u and T, not the slip
of the particles touching the wall):

    τ_w = μ(ξ) p,   μ(ξ) = K μ_max [1 − exp(−(ξ/ξ₀)^n)],

with μ_max the particle–wall coefficient (full sliding), ξ₀ and n fitted to τ_w/σ_w measured in DEM, and
K = σ_w/σ_yy (Janssen) converting a law fitted on the wall's own normal stress to the theory's p = σ_yy.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from surfaceflow.infra.errors import check_real


def mobilised_fraction(xi, xi_0, n):
    """1 − exp(−(ξ/ξ₀)^n), the mobilised fraction of μ_max, for ξ ≥ 0.

    Parameters
    ----------
    xi : array_like
        ξ; negative ξ counts as 0.
    xi_0 : float
    n : float

    Returns
    -------
    numpy.ndarray
    """
    xi = np.maximum(np.asarray(xi, dtype=float), 0.0)
    return -np.expm1(-((xi / xi_0) ** n))


@dataclass(frozen=True)
class WallFrictionLaw:
    """μ(ξ) = janssen · mu_max · [1 − exp(−(ξ/xi_0)^n)] (module docstring); every field > 0."""

    mu_max: float
    xi_0: float
    n: float = 1.0
    janssen: float = 1.0

    def __post_init__(self):
        for name in ("mu_max", "xi_0", "n", "janssen"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), 0.0, None))

    def mobilised(self, xi):
        """The mobilised fraction of μ_max at ξ (:func:`mobilised_fraction`).

        Parameters
        ----------
        xi : array_like

        Returns
        -------
        numpy.ndarray
        """
        return mobilised_fraction(xi, self.xi_0, self.n)

    def __call__(self, xi):
        """μ(ξ), the friction on the theory's p."""
        return self.janssen * self.mu_max * self.mobilised(xi)
