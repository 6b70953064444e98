"""The DEM's numbers from a set of profiles: the bed, the free surface, holdup, flow rate, depths,
the effective wall friction, the wall slip and the depth-averaged momentum residual.

Conventions (the levels are :mod:`analysis.criteria`'s and the theory's ``DEPTH_LEVELS``):

* the free surface y_s is the highest y where ν = ``SURFACE_NU`` (0.1); the surface velocity is u(y_s);
* the bed y_0 (the theory's y = 0, where rate-independent rigidity sets in) is the highest y below y_s
  where u falls to ``CREEP_FRACTION`` (1 %) of the surface velocity; α is measured as s/p there (and at
  the other creep beds, :func:`creep_beds`: those of ``BED_FRACTIONS`` and where du/dy falls to
  ``SHEAR_BED_FRACTION`` of its largest value, :func:`shear_rate_bed`, whose spread is the band's
  bed-definition term);
* depths are measured from y_0 to where ν falls to 0.5, 0.1 and 0.01 ("depth_nu=0.5", ...), and
  "depth_paper" is y_0 to the free surface ν → 0 (the theory's h; in the DEM, where ν = 0.01);
* the holdup is ∫ ν dy above y_0 (the theory's p_0 / cos θ); q = ∫ ν u dy over the whole profile;
* the sliding layer starts at y_k, the lowest height above y_0 where s/p reaches the theory's k (the top of
  its dense layer, Eq. 5): above it the walls slide with the flow, and the wall friction of the theory's
  sliding Coulomb wall term, ``wall_friction_sliding``, is ∫τ_w/∫σ_yy above y_k (docs/decisions/0006).
"""
from __future__ import annotations

import math

import numpy as np

from surfaceflow import DEPTH_LEVELS, depth_key

from ..criteria import BED_FRACTIONS, CREEP_FRACTION, SHEAR_BED_FRACTION, SURFACE_NU


def depth_name(level) -> str:
    """The report's name of the depth to ν = ``level`` or to the free surface.

    Parameters
    ----------
    level : float or str
        A volume fraction, or "paper" for the free surface.

    Returns
    -------
    str
        "depth_" and the theory's key of that depth (``surfaceflow.depth_key``).
    """
    return "depth_paper" if level == "paper" else f"depth_{depth_key(level)}"


def _crossing_from_top(y, f, level):
    """The highest y where f crosses ``level`` going down from the top (linear interpolation), or None."""
    above = f >= level
    if not above.any():
        return None
    k = int(np.flatnonzero(above)[-1])
    if k == y.size - 1:
        return float(y[-1])
    f0, f1 = f[k], f[k + 1]
    return float(y[k] + (y[k + 1] - y[k]) * (f0 - level) / (f0 - f1))


def _bed(y, nu, u, fraction=CREEP_FRACTION):
    """(y_0, y_s, u_s) of one profile, or Nones where undefined: y_0 the highest point below the
    surface where u = ``fraction`` × u_s."""
    y_s = _crossing_from_top(y, nu, SURFACE_NU)
    if y_s is None:
        return None, None, None
    u_s = float(np.interp(y_s, y, u))
    below = (y < y_s) & np.isfinite(u) & (u <= fraction * u_s)
    if u_s <= 0 or not below.any():
        return None, y_s, u_s
    k = int(np.flatnonzero(below)[-1])
    u0, u1 = u[k], u[k + 1]
    level = fraction * u_s
    return float(y[k] + (y[k + 1] - y[k]) * (level - u0) / (u1 - u0)), y_s, u_s


def shear_rate_bed(y, u, y_s, fraction=SHEAR_BED_FRACTION):
    """The shear-rate bed: where du/dy falls to ``fraction`` of its largest value.

    The highest y below the height of the largest shear rate du/dy (below the free surface ``y_s``) where du/dy
    falls to ``fraction`` of that largest value (linear interpolation).

    Parameters
    ----------
    y : numpy.ndarray, shape (n,)
    u : numpy.ndarray, shape (n,)
    y_s : float
        The free surface.
    fraction : float, optional

    Returns
    -------
    float or None
    """
    rate = np.gradient(u, y)
    below = y < y_s
    if not below.any():
        return None
    top = int(np.argmax(np.where(below, rate, -np.inf)))
    level = fraction * rate[top]
    if level <= 0:
        return None
    slow = np.flatnonzero(rate[:top] <= level)
    if not slow.size:
        return None
    k = int(slow[-1])
    r0, r1 = rate[k], rate[k + 1]
    return float(y[k] + (y[k + 1] - y[k]) * (level - r0) / (r1 - r0))


def integral_above(y, f, y0) -> float:
    """∫ f dy from ``y0`` to the top of the profile.

    The trapezoid rule on 4000 intervals of the profile interpolated linearly, NaN read as 0: the holdup from ν, the
    weight of the layer above ``y0`` from P_yy, the wall forces from the wall stresses.

    Parameters
    ----------
    y : numpy.ndarray, shape (n,)
    f : numpy.ndarray, shape (n,)
    y0 : float

    Returns
    -------
    float
    """
    fine = np.linspace(y0, y[-1], 4001)
    return float(np.trapezoid(np.nan_to_num(np.interp(fine, y, f)), fine))


def creep_beds(y, fields) -> dict[str, float | None]:
    """The beds of the other definitions.

    Where u = fraction × u_s, and where du/dy falls to ``SHEAR_BED_FRACTION`` of its largest value.

    Parameters
    ----------
    y : numpy.ndarray, shape (n,)
    fields : dict of str to numpy.ndarray
        The profiles (``volume_fraction``, ``velocity_x``).

    Returns
    -------
    dict of str to float or None
        Keys ``bed_<fraction>`` for ``BED_FRACTIONS`` and ``bed_shear``; empty without a free surface.
    """
    nu, u = fields["volume_fraction"], np.nan_to_num(fields["velocity_x"])
    y_s = _crossing_from_top(y, nu, SURFACE_NU)
    if y_s is None:
        return {}
    beds = {f"bed_{fraction:g}": _bed(y, nu, u, fraction)[0] for fraction in BED_FRACTIONS}
    beds["bed_shear"] = shear_rate_bed(y, u, y_s)
    return beds


def sliding_layer_base(y, ratio, y0, y_s, k):
    """y_k: where the stress ratio first reaches ``k`` going up from the bed.

    The lowest height between the bed ``y0`` and the free surface ``y_s`` where ``ratio`` first reaches ``k``
    (linear interpolation).

    Parameters
    ----------
    y : numpy.ndarray, shape (n,)
    ratio : numpy.ndarray, shape (n,)
        The stress ratio.
    y0 : float
        The bed.
    y_s : float
        The free surface.
    k : float

    Returns
    -------
    float or None
        None where it does not reach k there (no diffuse layer; above y_s the ratio of the dilute top is noise).
    """
    above = np.flatnonzero((y > y0) & (y < y_s) & (np.nan_to_num(ratio) >= k))
    if not above.size:
        return None
    i = int(above[0])
    if i == 0 or y[i - 1] <= y0:
        return float(y[i])
    r0, r1 = ratio[i - 1], ratio[i]
    return float(y[i - 1] + (y[i] - y[i - 1]) * (k - r0) / (r1 - r0))


def sliding_layer(y, fields, y0, y_s, k) -> dict[str, float | None]:
    """The sliding layer of one profile set.

    Parameters
    ----------
    y : numpy.ndarray, shape (n,)
    fields : dict of str to numpy.ndarray
    y0 : float
        The bed.
    y_s : float
        The free surface.
    k : float
        The theory's k.

    Returns
    -------
    dict of str to float or None
        Its base ``sliding_base`` y_k (:func:`sliding_layer_base`), and above it the wall friction on p,
        ``wall_friction_sliding`` = ∫τ_w/∫σ_yy, and the Coulomb coefficient ``coulomb_friction_sliding`` = ∫τ_w/∫σ_w
        (None where there is no y_k).
    """
    y_k = sliding_layer_base(y, np.nan_to_num(fields["stress_ratio"]), y0, y_s, k)
    if y_k is None:
        return {"sliding_base": None, "wall_friction_sliding": None, "coulomb_friction_sliding": None}
    p, normal = integral_above(y, fields["stress_yy"], y_k), integral_above(y, fields["wall_normal_stress"], y_k)
    tau = integral_above(y, fields["wall_shear_stress"], y_k)
    return {"sliding_base": y_k, "wall_friction_sliding": tau / p if p > 0 else None,
            "coulomb_friction_sliding": tau / normal if normal > 0 else None}


def measure(y, fields, tan_theta, W, bed: float | None = None, dense_top: float | None = None):
    """Every DEM number of one profile set (the time average or one block).

    Parameters
    ----------
    y : numpy.ndarray, shape (n,)
    fields : dict of str to numpy.ndarray
    tan_theta : float
    W : float
        Sidewall gap.
    bed : float, optional
        Replaces the bed y_0 of the convention (module docstring) by another height.
    dense_top : float, optional
        The theory's k; with it the sliding layer's base y_k and its wall friction are measured too.

    Returns
    -------
    dict
        Name → value (None where undefined); only bed, surface, surface velocity and flow rate without a bed.
    """
    nu, u = fields["volume_fraction"], np.nan_to_num(fields["velocity_x"])
    y0, y_s, u_s = _bed(y, nu, u)
    if bed is not None and y_s is not None:
        y0 = float(bed)
    out = {"bed": y0, "surface": y_s, "surface_velocity": u_s,
           "flow_rate": float(np.trapezoid(nu * u, y))}
    if y0 is None:
        return out
    ratio = np.nan_to_num(fields["stress_ratio"])
    out["alpha"] = float(np.interp(y0, y, ratio))
    # α at the other bed definitions (the bed-definition term of the band is analysis.judging.compare's)
    beds = creep_beds(y, fields)
    for key, other in beds.items():
        out[f"alpha_{key}"] = None if other is None else float(np.interp(other, y, ratio))
    out["holdup"] = integral_above(y, nu, y0)
    for level in DEPTH_LEVELS:
        top = _crossing_from_top(y, nu, level)
        out[depth_name(level)] = None if top is None else top - y0
    out["depth_paper"] = out[depth_name(min(DEPTH_LEVELS))]
    sin = tan_theta / math.sqrt(1 + tan_theta ** 2)
    s0 = float(np.interp(y0, y, fields["shear_stress"]))
    weight = sin * out["holdup"]
    if "wall_shear_stress" in fields:
        wall = integral_above(y, fields["wall_shear_stress"], y0)
        normal = integral_above(y, fields["wall_normal_stress"], y0)
        p_integral = integral_above(y, fields["stress_yy"], y0)
        out["effective_wall_friction"] = wall / normal if normal > 0 else None
        # the theory's wall term is mu_w p with p = sigma_yy: the friction it needs is tau_w over sigma_yy
        out["wall_friction_on_p"] = wall / p_integral if p_integral > 0 else None
        out["janssen_ratio"] = normal / p_integral if p_integral > 0 else None
        if dense_top is not None:
            out.update(sliding_layer(y, fields, y0, y_s, dense_top))
        # the share of the weight above the bed the walls carry (their y-force; cos θ ∫ν dy is the weight)
        cos = 1.0 / math.sqrt(1 + tan_theta ** 2)
        out["wall_weight_share"] = (2.0 / W) * integral_above(y, fields["wall_shear_stress_y"], y0) / (
            cos * out["holdup"]) if out["holdup"] > 0 else None
        # z-momentum across the channel: the zz stress with the wall contacts against the wall normal stress
        zz = integral_above(y, fields["stress_zz_with_walls"], y0)
        out["z_balance_residual"] = zz / normal - 1.0 if normal > 0 else None
        # depth-averaged x-momentum (Eq. 1 from y_0 up): s(y_0) = sin θ ∫ν dy − (2/W) ∫ τ_w dy
        out["momentum_residual"] = (s0 - weight + 2.0 * wall / W) / weight if weight > 0 else None
        flowing = (y > y0) & (y < y_s)
        slip, uu = fields["wall_slip_velocity"][flowing], u[flowing]
        ok = np.isfinite(slip) & (uu > 0)
        out["slip_ratio"] = (float(np.sum(slip[ok] * nu[flowing][ok]) / np.sum(uu[ok] * nu[flowing][ok]))
                             if ok.any() else None)
        contact = fields["wall_contact_slip_velocity"][flowing]
        ok = np.isfinite(contact) & (uu > 0)
        out["contact_slip_ratio"] = (float(np.sum(contact[ok] * nu[flowing][ok]) / np.sum(uu[ok] * nu[flowing][ok]))
                                     if ok.any() else None)
    else:
        out["momentum_residual"] = (s0 - weight) / weight if weight > 0 else None
    return out
