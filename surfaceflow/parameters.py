"""Validated parameter sets of the theory.

Every check raises :class:`InvalidParameter` (a ``ValueError``) whose one-line message names the
parameter, the value received and the allowed range, so the CLI can print it as it is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, asdict


class InputError(ValueError):
    """Bad user input. Its message is one line naming what is wrong and what is allowed; the CLI
    prints it as ``surfaceflow: error: <message>`` and exits with status 2."""


class InvalidParameter(InputError):
    """A parameter outside its valid range; ``name`` is the parameter's name."""

    def __init__(self, name: str, value, allowed: str, why: str = ""):
        self.name = name
        self.value = value
        self.allowed = allowed
        text = f"{name}={value!r} is out of range: allowed {allowed}"
        super().__init__(f"{text} ({why})" if why else text)


def check_real(name: str, value, low: float | None = None, high: float | None = None,
               low_open: bool = True, high_open: bool = True) -> float:
    """Return ``value`` as a float if it is finite and inside the interval, else raise.

    ``low``/``high`` of ``None`` mean unbounded; ``*_open`` choose strict inequalities.
    """
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    allowed = f"{left}{'-inf' if low is None else f'{low:g}'}, {'inf' if high is None else f'{high:g}'}{right}"
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidParameter(name, value, f"a real number in {allowed}") from None
    if not math.isfinite(x):
        raise InvalidParameter(name, value, f"a finite number in {allowed}")
    if low is not None and (x <= low if low_open else x < low):
        raise InvalidParameter(name, x, allowed)
    if high is not None and (x >= high if high_open else x > high):
        raise InvalidParameter(name, x, allowed)
    return x


def check_positive_int(name: str, value) -> int:
    """Return ``value`` if it is an integer ≥ 1 (a bool is not), else raise."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InvalidParameter(name, value, "an integer >= 1")
    return value


@dataclass(frozen=True)
class TheoryParameters:
    """Parameters of the Berzi–Jenkins (2011) theory, all dimensionless.

    e : effective coefficient of restitution, 0 < e < 1.
    alpha : stress ratio s/p at the bed where shear rigidity sets in (the angle of repose of a
        wide channel), 0 < alpha.
    c : coefficient of the correlation length L (Table I), c > 0.
    mu_w : Coulomb friction coefficient of the sidewalls (Eq. 1), mu_w > 0.
    W : gap between the sidewalls in particle diameters, W > 0.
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
        object.__setattr__(self, "mu_w", check_real("mu_w", self.mu_w, 0.0, None))
        object.__setattr__(self, "W", check_real("W", self.W, 0.0, None))
        object.__setattr__(self, "delta", check_real("delta", self.delta, 0.0, None, low_open=False))

    def as_dict(self) -> dict:
        return asdict(self)
