"""Validated parameter sets of the theory.

Construction validates every field and raises :class:`infra.errors.InvalidParameter`, whose one-line
message names the parameter, the value received and the allowed range.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

from infra.errors import check_real

#: The sidewall inputs' accepted ranges (ends included). The gap holds at least one sphere; beyond them the
#: walls' depth scale W/μ_w (the layer's depth grows as it, its flow rate as its 5/2 power) leaves double
#: precision (measured: W = 10¹⁰⁰ with μ_w = 10⁹, or μ_w = 10⁻³⁰⁰, gave NaN; μ_w = 10³⁰⁰ an infinite stopping
#: angle), while W/μ_w from 10⁻¹² to 10¹² inside them already spans the narrow- and wide-channel limits.
W_RANGE = (1.0, 1.0e6)
MU_W_RANGE = (1.0e-6, 1.0e6)


@dataclass(frozen=True)
class TheoryParameters:
    """Parameters of the Berzi–Jenkins (2011) theory, all dimensionless.

    e : effective coefficient of restitution, 0 < e < 1.
    alpha : stress ratio s/p at the bed where shear rigidity sets in (the angle of repose of a
        wide channel), 0 < alpha.
    c : coefficient of the correlation length L (Table I), c > 0.
    mu_w : Coulomb friction coefficient of the sidewalls (Eq. 1), mu_w in ``MU_W_RANGE`` (ends included).
    W : gap between the sidewalls in particle diameters, W in ``W_RANGE`` (ends included).
    delta : the δ of Eq. (15), which the paper does not define; 0 (the default) makes s̄/p̄ the
        average of the stress ratio over the dense layer (THEORY.md §3). delta ≥ 0.

    The paper's reference set for glass spheres between glass walls is ``TheoryParameters()``:
    e = 0.6, alpha = 0.4, c = 0.5, mu_w = 0.25, W = 57.
    """

    e: float = 0.6
    alpha: float = 0.4
    c: float = 0.5
    mu_w: float = 0.25
    W: float = 57.0
    delta: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "e", check_real("e", self.e, 0.0, 1.0))
        object.__setattr__(self, "alpha", check_real("alpha", self.alpha, 0.0, None))
        object.__setattr__(self, "c", check_real("c", self.c, 0.0, None))
        object.__setattr__(self, "mu_w", check_real("mu_w", self.mu_w, *MU_W_RANGE, low_open=False, high_open=False))
        object.__setattr__(self, "W", check_real("W", self.W, *W_RANGE, low_open=False, high_open=False))
        object.__setattr__(self, "delta", check_real("delta", self.delta, 0.0, None, low_open=False))

    def as_dict(self) -> dict:
        return asdict(self)
