"""Validated parameter sets of the theory.

Construction validates every field and raises :class:`surfaceflow.infra.errors.InvalidParameter`, whose one-line
message names the parameter, the value received and the allowed range.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from surfaceflow.infra.errors import InvalidParameter, check_real

#: Closed ranges of the inputs besides e ∈ (0, 1) (α is bounded above by k(e) where the solution needs it):
#: the gap holds a sphere, and beyond the other ends the analytical solution leaves double precision
#: (docs/ARCHITECTURE.md, "Input ranges").
RANGES = {"alpha": (1.0e-6, None), "c": (1.0e-6, 1.0e6), "mu_w": (1.0e-6, 1.0e6), "W": (1.0, 1.0e6),
          "delta": (0.0, 1.0e6)}


def check_input(name: str, value) -> float:
    """``value`` as a float if it lies in ``RANGES[name]`` (ends included), else a one-line refusal.

    Parameters
    ----------
    name : str
        A key of ``RANGES``.
    value : object

    Returns
    -------
    float

    Raises
    ------
    InvalidParameter
        For a value that is not a finite real number or lies outside the range.
    """
    return check_real(name, value, *RANGES[name], low_open=False, high_open=False)


@dataclass(frozen=True)
class TheoryParameters:
    """Parameters of the Berzi–Jenkins (2011) theory, all dimensionless.

    e : effective coefficient of restitution, 0 < e < 1.
    alpha : stress ratio s/p at the bed where shear rigidity sets in (the angle of repose of a
        wide channel).
    c : coefficient of the correlation length L (Table I).
    mu_w : Coulomb friction coefficient of the sidewalls (Eq. 1).
    W : gap between the sidewalls in particle diameters.
    delta : the δ of Eq. (15), which the paper does not define; 0 (the default) makes s̄/p̄ the
        average of the stress ratio over the dense layer (THEORY.md §3).

    alpha, c, mu_w, W and delta each lie in ``RANGES`` (ends included).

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
        for name in RANGES:
            object.__setattr__(self, name, check_input(name, getattr(self, name)))

    def as_dict(self) -> dict:
        """The parameters as a dict (``dataclasses.asdict``).

        Returns
        -------
        dict
        """
        return asdict(self)


def internal_parameters(params: TheoryParameters, step: str, **changes) -> TheoryParameters:
    """``params`` with ``changes`` made by a step of the library (a sweep's start, a continuation, a shifted
    theory), validated as every parameter set is.

    Parameters
    ----------
    params : TheoryParameters
        The set the step starts from.
    step : str
        What the step is, as a message names it ("shallow start of the sweep").
    **changes
        The fields the step changes.

    Returns
    -------
    TheoryParameters

    Raises
    ------
    InvalidParameter
        Of origin ``INTERNAL`` naming ``step``, where a changed value leaves ``RANGES``: the user never gave
        that value, so the refusal never names it as their input.
    """
    try:
        return replace(params, **changes)
    except InvalidParameter as exc:
        raise exc.in_step(step) from None
