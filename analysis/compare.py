"""DEM profiles against the Berzi–Jenkins theory, and the check of its sidewall assumption.

Everything is dimensionless (d, ρ_p, g); profiles come from :mod:`analysis.coarse_grain`, whose
per-block fields give the standard error of every derived number (each number is computed per block,
stderr = std/√blocks).

The DEM's numbers and their conventions (bed, surface, depths, holdup, q) are
:mod:`analysis.observables`'; the theory's are mapped onto the same names here.

Verdicts follow :mod:`analysis.criteria`: ``agree`` inside the bound, ``disagree`` outside, ``not
comparable`` when one side has no value (no diffuse layer, no walls, a theory that does not apply).

:func:`compare` runs in steps a reader can follow: measure the DEM numbers, choose the theory's
inputs (each with its source), solve the theory, then compare the integrated numbers, the profiles,
the sidewalls and the momentum balance, and assemble the :class:`ComparisonReport`.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from infra.errors import InvalidParameter, check_real
from surfaceflow import DEPTH_LEVELS, depth_key
from surfaceflow.analytical import REGIMES, AnalyticalSolution, solve_analytical
from surfaceflow.parameters import TheoryParameters

from .coarse_grain import CoarseGrainResults
from .criteria import CREEP_FRACTION, MODEL_TOLERANCE, MOMENTUM_TOLERANCE, PROFILE_FRACTION, SIGMAS, SURFACE_NU
from .observables import _integral_above, depth_name, measure
from .records import (
    Comparison,
    ComparisonReport,
    Measurement,
    MomentumBalance,
    Parameter,
    ProfileComparison,
    SlipRatio,
    TheoryNumbers,
    WallCheck,
)

#: The integrated numbers every report compares, in its table's order.
COMPARED = ("holdup", "flow_rate", "surface_velocity", *[f"depth_nu={v:g}" for v in DEPTH_LEVELS], "depth_paper")


def per_block_numbers(results: CoarseGrainResults, tan_theta: float, W: float) -> list[dict]:
    """The DEM numbers of :func:`measure` for each block of ``results`` (one dict per block)."""
    return [measure(results.y, {k: v[b] for k, v in results.blocks.items()}, tan_theta, W)
            for b in range(next(iter(results.blocks.values())).shape[0])]


def dem_numbers(results: CoarseGrainResults, tan_theta: float, W: float) -> tuple[dict, dict]:
    """(values, standard errors) of every DEM number: the time average, and std/√blocks of the blocks'."""
    dem = measure(results.y, results.fields, tan_theta, W)
    blocks = per_block_numbers(results, tan_theta, W)
    return dem, {k: _stderr([b.get(k) for b in blocks]) for k in dem}


def _stderr(values):
    v = np.array([np.nan if x is None else x for x in values], dtype=float)
    if np.isnan(v).any() or v.size < 2:
        return None
    return float(np.std(v, ddof=1) / math.sqrt(v.size))


# -- the theory side -----------------------------------------------------------------------------------
def analytical_numbers(sol: AnalyticalSolution, i: int = 0) -> dict:
    """The comparable numbers of angle ``i`` of an analytical solution: holdup, flow_rate,
    surface_velocity (u where ν = ``SURFACE_NU`` in its linear diffuse layer) and the depths."""
    prof = sol.profiles(n_dense=400, n_diffuse=100)
    depths = {f"depth_{key}": value for key, value in sol.depths(i).items()}
    surface = float(sol.depth_at_volume_fraction(SURFACE_NU)[i])
    return {"holdup": float(sol.holdup[i]), "flow_rate": float(sol.q[i]),
            "surface_velocity": float(np.interp(surface, prof.y[i], prof.u[i])), **depths}


def full_numbers(sol) -> dict:
    """The comparable numbers of a converged :class:`surfaceflow.full.FullSolution` (same keys as
    :func:`analytical_numbers`)."""
    y, u = sol.profiles["y"], sol.profiles["u"]
    depths = {f"depth_{key}": float(sol.depths[key]) for key in (*map(depth_key, DEPTH_LEVELS), "paper")}
    return {"holdup": float(sol.holdup), "flow_rate": float(sol.q),
            "surface_velocity": float(np.interp(sol.depths[depth_key(SURFACE_NU)], y, u)), **depths}


def _theory_numbers(params: TheoryParameters, tan_theta: float):
    sol = solve_analytical(params, [tan_theta])
    numbers = {"regime": REGIMES[sol.regime[0]], "k": sol.k, **analytical_numbers(sol),
               "dense_depth": float(sol.H[0]), "diffuse_depth": float(sol.h[0] - sol.H[0])}
    return sol.profiles(n_dense=400, n_diffuse=100), numbers


def theory_inputs(scene, dem: dict, e=None, alpha=None, c=None, mu_w=None) -> dict[str, Parameter]:
    """The theory's e, α, c and μ_w for a DEM scene: given, or each from its stated source."""
    defaults = TheoryParameters()
    choices = (
        ("e", e, scene["material.restitution"],
         "scene: material.restitution (e_n), taken as the effective e (Table I with beta_0 = -1: the "
         "particle friction's extra dissipation is not mapped)"),
        ("alpha", alpha, dem.get("alpha"), f"measured: s/p at the bed y_0 (u = {CREEP_FRACTION:g} u_surface)"),
        ("c", c, defaults.c, "the paper's reference value"),
        ("mu_w", mu_w, scene.wall_friction, "scene: sidewalls.friction (particle-wall coefficient)"))
    return {name: Parameter(float(given), "given") if given is not None else Parameter(value, source)
            for name, given, value, source in choices}


def _solve_theory(params: dict[str, Parameter], tan_theta: float, W: float, dem: dict):
    """(TheoryNumbers, profiles of the theory or None)."""
    value = {k: p.value for k, p in params.items()}
    try:
        if value["alpha"] is None:
            raise InvalidParameter("alpha", None, "a measured bed", "the DEM profile has no bed (no creep below the flow)")
        if value["mu_w"] <= 0:
            raise InvalidParameter("mu_w", value["mu_w"], "(0, inf)", "no wall friction: the theory's depth is unbounded")
        theory_params = TheoryParameters(e=value["e"], alpha=value["alpha"], c=value["c"], mu_w=value["mu_w"], W=W)
        prof, numbers = _theory_numbers(theory_params, tan_theta)
    except InvalidParameter as exc:
        return TheoryNumbers(numbers={}, error=str(exc)), None
    eff = dem.get("effective_wall_friction")
    with_eff = None
    if eff and eff > 0:
        with_eff = {"mu_w": eff, "numbers": _theory_numbers(replace(theory_params, mu_w=eff), tan_theta)[1]}
    return TheoryNumbers(numbers=numbers, error=None, with_effective_wall_friction=with_eff), prof


# -- comparisons ---------------------------------------------------------------------------------------
def _verdict(dem, err, theory):
    if dem is None or theory is None or not np.isfinite(dem) or not np.isfinite(theory):
        return "not comparable", None
    bound = SIGMAS * (err or 0.0) + MODEL_TOLERANCE * abs(theory)
    return ("agree" if abs(dem - theory) <= bound else "disagree"), bound


def _integrated(dem: dict, err: dict, theory: TheoryNumbers) -> list[Comparison]:
    th = theory.numbers
    th_eff = (theory.with_effective_wall_friction or {}).get("numbers", {})
    out = []
    for name in COMPARED:
        verdict, bound = _verdict(dem.get(name), err.get(name), th.get(name))
        out.append(Comparison(name=name, dem=dem.get(name), dem_stderr=err.get(name), theory=th.get(name),
                              bound=bound, verdict=verdict, theory_with_effective_mu_w=th_eff.get(name)))
    if th.get("regime") == "dense" and dem.get(depth_name(min(DEPTH_LEVELS))) is not None:
        out.append(Comparison(name="diffuse_layer", dem=None, dem_stderr=None, theory=0.0, bound=None,
                              verdict="not comparable", note="the theory predicts no diffuse layer at this inclination"))
    return out


def _profile(name, y, dem, stderr, y0, flowing, theory) -> ProfileComparison:
    ok = flowing & np.isfinite(dem) & np.isfinite(theory)
    bound = SIGMAS * np.nan_to_num(stderr) + MODEL_TOLERANCE * np.abs(theory)
    within = ok & (np.abs(dem - theory) <= bound)
    n = int(ok.sum())
    fraction = float(within.sum() / n) if n else None
    verdict = "not comparable" if not n else ("agree" if fraction >= PROFILE_FRACTION else "disagree")
    return ProfileComparison(name=name, points=n, fraction_within=fraction, verdict=verdict, y=y, y_above_bed=y - y0,
                             dem=dem, dem_stderr=stderr, theory=theory, in_flowing_layer=flowing)


def _profiles(results: CoarseGrainResults, dem: dict, mu_w: float, tan_theta: float, W: float,
              theory_profiles) -> list[ProfileComparison]:
    """u, ν, T and s/p against the theory's profiles, and s/p against Eq. (4) and its integral form
    evaluated with the DEM's own p and ν."""
    y0 = dem.get("bed")
    if theory_profiles is None or y0 is None:
        return []
    y, f, err = results.y, results.fields, results.stderr
    flowing = (y > y0) & (y < dem["surface"])
    ty = theory_profiles.y[0]
    out = [_profile(name, y, f[field], err[field], y0, flowing,
                    np.interp(y - y0, ty, theory[0], left=np.nan, right=np.nan))
           for name, field, theory in (("velocity", "velocity_x", theory_profiles.u),
                                       ("volume_fraction", "volume_fraction", theory_profiles.nu),
                                       ("granular_temperature", "granular_temperature", theory_profiles.T),
                                       ("stress_ratio", "stress_ratio", theory_profiles.stress_ratio))]
    cos = 1 / math.sqrt(1 + tan_theta ** 2)
    p, nu = f["stress_yy"], f["volume_fraction"]
    with np.errstate(divide="ignore", invalid="ignore"):
        eq4 = tan_theta - mu_w * p / (nu * W * cos)
        above = np.array([_integral_above(y, p, yy) for yy in y])
        integral = tan_theta - 2.0 * mu_w * above / (W * p)
    out.append(_profile("stress_ratio_vs_eq4", y, f["stress_ratio"], err["stress_ratio"], y0, flowing, eq4))
    out.append(_profile("stress_ratio_vs_integral_form", y, f["stress_ratio"], err["stress_ratio"], y0, flowing,
                        integral))
    return out


def _walls(results: CoarseGrainResults, dem: dict, err: dict, mu_w: float) -> WallCheck | None:
    y0 = dem.get("bed")
    f = results.fields
    if "wall_friction" not in f or y0 is None:
        return None
    y, stderr = results.y, results.stderr
    flowing = (y > y0) & (y < dem["surface"])
    eff = dem.get("effective_wall_friction")
    verdict, bound = _verdict(eff, err.get("effective_wall_friction"), mu_w)
    return WallCheck(
        friction_profile=_profile("wall_friction", y, f["wall_friction"], stderr["wall_friction"], y0, flowing,
                                  np.full(y.shape, mu_w)),
        normal_stress_vs_pressure=_profile("wall_normal_stress_vs_stress_yy", y, f["wall_normal_stress"],
                                           stderr["wall_normal_stress"], y0, flowing, f["stress_yy"]),
        stress_zz_vs_stress_yy=_profile("stress_zz_vs_stress_yy", y, f["stress_zz"], stderr["stress_zz"], y0, flowing,
                                        f["stress_yy"]),
        effective_friction=Comparison(name="effective_wall_friction", dem=eff,
                                      dem_stderr=err.get("effective_wall_friction"), theory=mu_w, bound=bound,
                                      verdict=verdict),
        slip_ratio=SlipRatio(dem=dem.get("slip_ratio"), dem_stderr=err.get("slip_ratio"),
                             meaning="mass-weighted wall slip velocity over the mean velocity in the flowing layer"))


def _momentum_balance(dem: dict, err: dict) -> MomentumBalance:
    res, sigma = dem.get("momentum_residual"), err.get("momentum_residual")
    verdict = "not comparable" if res is None else (
        "agree" if abs(res) <= SIGMAS * (sigma or 0.0) + MOMENTUM_TOLERANCE else "disagree")
    return MomentumBalance(residual=res, stderr=sigma, tolerance=MOMENTUM_TOLERANCE, verdict=verdict,
                           meaning="(s(y_0) - sin(theta) * holdup + (2/W) * integral of tau_w) / (sin(theta) * holdup)")


def compare(results: CoarseGrainResults, e=None, alpha=None, c=None, mu_w=None) -> ComparisonReport:
    """The comparison of coarse-grained DEM profiles with the theory (``e``, ``alpha``, ``c``, ``mu_w``
    override the scene's or the measured inputs)."""
    scene = results.meta.scene
    tan_theta, W = scene.tan_theta, scene["sidewalls.gap"]
    dem, err = dem_numbers(results, tan_theta, W)
    params = theory_inputs(scene, dem, e, alpha, c, mu_w)
    theory, theory_profiles = _solve_theory(params, tan_theta, W, dem)
    return ComparisonReport(
        scene=scene.name, scene_hash=scene.scene_hash(), tan_theta=tan_theta, W=W,
        criteria={"sigmas": SIGMAS, "model_tolerance": MODEL_TOLERANCE, "profile_fraction": PROFILE_FRACTION,
                  "creep_fraction": CREEP_FRACTION, "surface_nu": SURFACE_NU},
        parameters=params, measured={k: Measurement(dem[k], err[k]) for k in dem}, theory=theory,
        comparisons=_integrated(dem, err, theory),
        profiles=_profiles(results, dem, params["mu_w"].value, tan_theta, W, theory_profiles),
        walls=_walls(results, dem, err, params["mu_w"].value), momentum_balance=_momentum_balance(dem, err))


def check_inputs(e=None, alpha=None, c=None, mu_w=None) -> None:
    """Validate given theory parameters up front (one-line errors naming the parameter)."""
    for name, value, low, high in (("e", e, 0.0, 1.0), ("alpha", alpha, 0.0, None), ("c", c, 0.0, None),
                                   ("mu_w", mu_w, 0.0, None)):
        if value is not None:
            check_real(name, value, low, high)
