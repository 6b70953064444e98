"""A stable timestep from the Rayleigh and Hertz collision times (the formulas of LIGGGHTS'
``fix check/timestep/gran``, so that the check in the log confirms what was chosen)."""
from __future__ import annotations

import math

#: Above this fraction of the collision time a Hertz contact is not integrated stably.
MAX_STABLE_FRACTION = 0.25


def rayleigh_time(diameter: float, density: float, youngs_modulus: float, poisson_ratio: float) -> float:
    """The Rayleigh time t_R = π r (ρ/G)^½ / (0.1631 ν + 0.8766) with G = Y / (2(1 + ν)).

    Parameters
    ----------
    diameter : float
    density : float
    youngs_modulus : float
    poisson_ratio : float

    Returns
    -------
    float
        In s.
    """
    shear_modulus = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    return math.pi * 0.5 * diameter * math.sqrt(density / shear_modulus) / (0.1631 * poisson_ratio + 0.8766)


def hertz_time(diameter: float, density: float, youngs_modulus: float, poisson_ratio: float,
               impact_velocity: float) -> float:
    """Duration of a Hertz collision of two equal spheres at ``impact_velocity``.

    t_H = 2.87 (m_eff² / (r_eff Y_eff² v))^{1/5}, m_eff = m/2, r_eff = r/2, Y_eff = Y / (2(1 − ν²)).

    Parameters
    ----------
    diameter : float
    density : float
    youngs_modulus : float
    poisson_ratio : float
    impact_velocity : float
        m/s.

    Returns
    -------
    float
        In s.
    """
    r = 0.5 * diameter
    m_eff = 0.5 * density * math.pi * diameter ** 3 / 6.0
    y_eff = youngs_modulus / (2.0 * (1.0 - poisson_ratio ** 2))
    return 2.87 * (m_eff ** 2 / (0.5 * r * y_eff ** 2 * impact_velocity)) ** 0.2


def stable_timestep(diameter, density, youngs_modulus, poisson_ratio, impact_velocity, fraction) -> dict:
    """The timestep ``fraction`` × min(t_R, t_H).

    Parameters
    ----------
    diameter, density, youngs_modulus, poisson_ratio, impact_velocity : float
    fraction : float

    Returns
    -------
    dict
        ``timestep``, ``rayleigh_time``, ``hertz_time``, ``impact_velocity``, ``fraction``.

    Raises
    ------
    ValueError
        For fractions outside (0, ``MAX_STABLE_FRACTION``].
    """
    if not 0.0 < fraction <= MAX_STABLE_FRACTION:
        raise ValueError(f"timestep fraction {fraction!r} is unstable: allowed (0, {MAX_STABLE_FRACTION}]")
    t_r = rayleigh_time(diameter, density, youngs_modulus, poisson_ratio)
    t_h = hertz_time(diameter, density, youngs_modulus, poisson_ratio, impact_velocity)
    return {"timestep": fraction * min(t_r, t_h), "rayleigh_time": t_r, "hertz_time": t_h,
            "impact_velocity": impact_velocity, "fraction": fraction}
