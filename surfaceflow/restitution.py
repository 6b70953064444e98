"""The theory's effective coefficient of restitution e from a contact model's normal restitution e_n,
its tangential restitution of sticking impacts β₀ and its friction μ (THEORY.md §8).

Mappings, each named (``MAPPINGS``) and valid in a stated range; outside it they raise
:class:`InvalidParameter` naming the mapping, never a silent number:

* ``"seed"`` — the equation of the paper's source (after Table I): the fluctuation energy a collision of
  frictional spheres dissipates, (1 − e²)/4 = (1 − e_n²)/4 + b − b² [1 + 5(1 + β₀)/(14 − 5(1 + β₀))] with
  b = (1 + β₀)/7, solved for e. It needs β₀ (measured by ``surfaceflow collide``), −1 ≤ β₀ ≤ 1, and has a
  solution only where the right-hand side is at most 1/4; β₀ = −1 (frictionless) gives e = e_n.
* ``"chialvo-sundaresan"`` — e = e_n − (3/2) μ exp(−3μ) (Chialvo & Sundaresan, Phys. Fluids 25, 070603,
  2013), valid where it leaves 0 < e < 1.
* ``"normal"`` — e = e_n, the theory's own assumption of frictionless spheres: valid only for μ = 0.
"""
from __future__ import annotations

import math

import numpy as np

from surfaceflow.infra.errors import InvalidParameter, check_real

MAPPINGS = ("seed", "chialvo-sundaresan", "normal")


def seed_dissipation(e_n: float, beta0: float) -> float:
    """(1 − e²)/4 of the seed's equation, the dimensionless energy loss of a frictional collision.

    Parameters
    ----------
    e_n : float
        Normal restitution.
    beta0 : float or array_like
        Sticking tangential restitution β₀.

    Returns
    -------
    float or numpy.ndarray
    """
    b = (1.0 + beta0) / 7.0
    return (1.0 - e_n * e_n) / 4.0 + b - b * b * (1.0 + 5.0 * (1.0 + beta0) / (14.0 - 5.0 * (1.0 + beta0)))


def effective_restitution(mapping: str, e_n: float, friction: float, beta0: float | None = None) -> float:
    """The effective e of ``mapping``.

    Parameters
    ----------
    mapping : str
        One of ``MAPPINGS``.
    e_n : float
        Normal restitution, in [0, 1].
    friction : float
        ≥ 0.
    beta0 : float, optional
        The sticking tangential restitution, in [−1, 1] (for ``"seed"``).

    Returns
    -------
    float

    Raises
    ------
    InvalidParameter
        For an unknown mapping, an input out of range, friction with the mapping 'normal', no β₀ for 'seed', or a
        mapping that gives no e in (0, 1).
    """
    if mapping not in MAPPINGS:
        raise InvalidParameter("e_mapping", mapping, "one of " + ", ".join(MAPPINGS))
    e_n = check_real("e_n", e_n, 0.0, 1.0, high_open=False)
    friction = check_real("friction", friction, 0.0, None, low_open=False)
    if mapping == "normal":
        if friction > 0.0:
            raise InvalidParameter("friction", friction, "0 for the mapping 'normal'",
                                   "e = e_n holds for frictionless spheres only: use 'seed' or 'chialvo-sundaresan'")
        return e_n
    if mapping == "chialvo-sundaresan":
        e = e_n - 1.5 * friction * math.exp(-3.0 * friction)
        if not 0.0 < e < 1.0:
            raise InvalidParameter("e", e, "(0, 1) from the mapping 'chialvo-sundaresan'",
                                   f"e_n = {e_n:g} and friction = {friction:g} give e = {e:.3g}")
        return e
    if beta0 is None:
        raise InvalidParameter("beta0", None, "a measured tangential restitution in [-1, 1] for the mapping 'seed'",
                               "run 'surfaceflow collide' on the scene")
    beta0 = check_real("beta0", beta0, -1.0, 1.0, low_open=False, high_open=False)
    loss = seed_dissipation(e_n, beta0)
    if loss > 0.25:
        raise InvalidParameter("e", f"1 - e^2 = {4 * loss:.3f}", "a solution of the mapping 'seed' (1 - e^2 <= 1)",
                               f"e_n = {e_n:g} with beta0 = {beta0:.3g} dissipates more than a collision can; the "
                               "seed's equation has no solution for beta0 in [%.3g, %.3g]" % no_solution_interval(e_n))
    return math.sqrt(1.0 - 4.0 * loss)


def no_solution_interval(e_n: float) -> tuple[float, float] | None:
    """The interval of β₀ in [−1, 1] where the seed's dissipation exceeds 1/4 for ``e_n`` (no e), or None.

    The dissipation is a concave quadratic in b = (1 + β₀)/7 times a rational factor, so that set is one interval;
    its ends are found on a grid of 2,001 points and refined by bisection.

    Parameters
    ----------
    e_n : float

    Returns
    -------
    tuple of float or None
    """
    grid = np.linspace(-1.0, 1.0, 2001)
    over = seed_dissipation(e_n, grid) > 0.25
    if not over.any():
        return None
    first, last = int(np.flatnonzero(over)[0]), int(np.flatnonzero(over)[-1])

    def edge(inside: float, outside: float) -> float:
        for _ in range(60):
            mid = 0.5 * (inside + outside)
            inside, outside = (mid, outside) if seed_dissipation(e_n, mid) > 0.25 else (inside, mid)
        return inside

    low = grid[0] if first == 0 else edge(grid[first], grid[first - 1])
    high = grid[-1] if last == grid.size - 1 else edge(grid[last], grid[last + 1])
    return float(low), float(high)
