"""DEM profiles against the Berzi–Jenkins theory, and the check of its sidewall assumption.

Everything is dimensionless (d, ρ_p, g); profiles come from :mod:`analysis.coarse_grain`, whose
per-block fields give the standard error of every derived number (each number is computed per block,
stderr = std/√blocks).

The bed and the depth conventions (the same for the DEM and the theory):

* the free surface y_s is the highest y where ν = 0.1; the surface velocity is u(y_s);
* the bed y_0 (the theory's y = 0, where rate-independent rigidity sets in) is the highest y below y_s
  where u falls to ``CREEP_FRACTION`` (1 %) of the surface velocity; α is measured as s/p there;
* depths are measured from y_0 to where ν falls to 0.5, 0.1 and 0.01 ("nu=0.5", ...), and "paper" is
  y_0 to the free surface ν → 0 (the theory's h; in the DEM, where ν = 0.01);
* the holdup is ∫ ν dy above y_0 (the theory's p_0 / cos θ); q = ∫ ν u dy over the whole profile.

A verdict compares |DEM − theory| with ``SIGMAS`` × the DEM standard error plus the model tolerance
``TOLERANCE`` × |theory|: ``agree`` inside, ``disagree`` outside, ``not comparable`` when one side has
no value (no diffuse layer, no walls, a theory that does not apply). A profile agrees when at least
``PROFILE_FRACTION`` of its points in the flowing layer do.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import replace

import numpy as np

from dem_cases import scene_from_mapping
from surfaceflow.analytical import REGIMES, solve_analytical
from surfaceflow.parameters import InvalidParameter, TheoryParameters, check_real

from .coarse_grain import CoarseGrainResults

SIGMAS = 2.0
TOLERANCE = 0.15
PROFILE_FRACTION = 0.8
CREEP_FRACTION = 0.01
SURFACE_NU = 0.1
DEPTH_CONVENTIONS = (0.5, 0.1, 0.01)
PAPER_C = 0.5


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


def _bed(y, nu, u):
    """(y_0, y_s, u_s) of one profile, or Nones where undefined."""
    y_s = _crossing_from_top(y, nu, SURFACE_NU)
    if y_s is None:
        return None, None, None
    u_s = float(np.interp(y_s, y, u))
    below = (y < y_s) & np.isfinite(u) & (u <= CREEP_FRACTION * u_s)
    if u_s <= 0 or not below.any():
        return None, y_s, u_s
    k = int(np.flatnonzero(below)[-1])
    u0, u1 = u[k], u[k + 1]
    level = CREEP_FRACTION * u_s
    return float(y[k] + (y[k + 1] - y[k]) * (level - u0) / (u1 - u0)), y_s, u_s


def _integral_above(y, f, y0):
    fine = np.linspace(y0, y[-1], 4001)
    return float(np.trapezoid(np.nan_to_num(np.interp(fine, y, f)), fine))


def measure(y, fields, tan_theta, W):
    """Every DEM number of one profile set (the time average or one block)."""
    nu, u = fields["volume_fraction"], np.nan_to_num(fields["velocity_x"])
    y0, y_s, u_s = _bed(y, nu, u)
    out = {"bed": y0, "surface": y_s, "surface_velocity": u_s,
           "flow_rate": float(np.trapezoid(nu * u, y))}
    if y0 is None:
        return out
    ratio = fields["stress_ratio"]
    out["alpha"] = float(np.interp(y0, y, np.nan_to_num(ratio)))
    out["holdup"] = _integral_above(y, nu, y0)
    for level in DEPTH_CONVENTIONS:
        top = _crossing_from_top(y, nu, level)
        out[f"depth_nu={level:g}"] = None if top is None else top - y0
    out["depth_paper"] = out["depth_nu=0.01"]
    sin = tan_theta / math.sqrt(1 + tan_theta ** 2)
    s0 = float(np.interp(y0, y, fields["shear_stress"]))
    weight = sin * out["holdup"]
    if "wall_shear_stress" in fields:
        wall = _integral_above(y, fields["wall_shear_stress"], y0)
        normal = _integral_above(y, fields["wall_normal_stress"], y0)
        out["effective_wall_friction"] = wall / normal if normal > 0 else None
        # depth-averaged x-momentum (Eq. 1 from y_0 up): s(y_0) = sin θ ∫ν dy − (2/W) ∫ τ_w dy
        out["momentum_residual"] = (s0 - weight + 2.0 * wall / W) / weight if weight > 0 else None
        flowing = (y > y0) & (y < y_s)
        slip, uu = fields["wall_slip_velocity"][flowing], u[flowing]
        ok = np.isfinite(slip) & (uu > 0)
        out["slip_ratio"] = float(np.sum(slip[ok] * nu[flowing][ok]) / np.sum(uu[ok] * nu[flowing][ok])) if ok.any() else None
    else:
        out["momentum_residual"] = (s0 - weight) / weight if weight > 0 else None
    return out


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


def _verdict(dem, err, theory):
    if dem is None or theory is None or not np.isfinite(dem) or not np.isfinite(theory):
        return "not comparable", None
    bound = SIGMAS * (err or 0.0) + TOLERANCE * abs(theory)
    return ("agree" if abs(dem - theory) <= bound else "disagree"), bound


def _theory_depths(sol, i=0):
    out = {f"depth_nu={level:g}": float(sol.depth_at_volume_fraction(level)[i]) for level in DEPTH_CONVENTIONS}
    out["depth_paper"] = float(sol.h[i])
    return out


def _theory_numbers(params: TheoryParameters, tan_theta: float):
    sol = solve_analytical(params, [tan_theta])
    prof = sol.profiles(n_dense=400, n_diffuse=100)
    y, u = prof.y[0], prof.u[0]
    depths = _theory_depths(sol)
    y_s = depths["depth_nu=0.1"]
    numbers = {"regime": REGIMES[sol.regime[0]], "holdup": float(sol.holdup[0]), "flow_rate": float(sol.q[0]),
               "surface_velocity": float(np.interp(y_s, y, u)), "k": sol.k, **depths,
               "dense_depth": float(sol.H[0]), "diffuse_depth": float(sol.h[0] - sol.H[0])}
    return sol, prof, numbers


def scene_of(results: CoarseGrainResults):
    return scene_from_mapping(tomllib.loads(results.attrs["scene_toml"]))


def compare(results: CoarseGrainResults, e=None, alpha=None, c=None, mu_w=None) -> dict:
    """The comparison report (a JSON-ready dict) of coarse-grained DEM profiles with the theory."""
    scene = scene_of(results)
    tan_theta, W = scene.tan_theta, scene["sidewalls.gap"]
    y, f = results.y, results.fields
    dem, err = dem_numbers(results, tan_theta, W)

    params, sources = {}, {}
    for name, given, scene_value, scene_source in (
            ("e", e, scene["material.restitution"],
             "scene: material.restitution (e_n), taken as the effective e (Table I with beta_0 = -1: the "
             "particle friction's extra dissipation is not mapped)"),
            ("alpha", alpha, dem.get("alpha"), f"measured: s/p at the bed y_0 (u = {CREEP_FRACTION:g} u_surface)"),
            ("c", c, PAPER_C, "the paper's reference value"),
            ("mu_w", mu_w, scene.wall_friction, "scene: sidewalls.friction (particle-wall coefficient)")):
        if given is not None:
            params[name], sources[name] = float(given), "given"
        else:
            params[name], sources[name] = scene_value, scene_source
    report = {"scene": scene.name, "scene_hash": scene.scene_hash(), "tan_theta": tan_theta, "W": W,
              "criteria": {"sigmas": SIGMAS, "model_tolerance": TOLERANCE, "profile_fraction": PROFILE_FRACTION,
                           "creep_fraction": CREEP_FRACTION, "surface_nu": SURFACE_NU},
              "parameters": {k: {"value": params[k], "source": sources[k]} for k in params},
              "measured": {k: {"value": dem[k], "stderr": err[k]} for k in dem}, "theory": None,
              "comparisons": [], "profiles": [], "walls": {}}

    theory_error = None
    try:
        if params["alpha"] is None:
            raise InvalidParameter("alpha", None, "a measured bed", "the DEM profile has no bed (no creep below the flow)")
        if params["mu_w"] <= 0:
            raise InvalidParameter("mu_w", params["mu_w"], "(0, inf)", "no wall friction: the theory's depth is unbounded")
        theory_params = TheoryParameters(e=params["e"], alpha=params["alpha"], c=params["c"], mu_w=params["mu_w"], W=W)
        sol, prof, th = _theory_numbers(theory_params, tan_theta)
    except InvalidParameter as exc:
        theory_error = str(exc)
        sol = prof = None
        th = {}
    report["theory"] = {"numbers": th, "error": theory_error}
    eff = dem.get("effective_wall_friction")
    th_eff = {}
    if sol is not None and eff and eff > 0:
        th_eff = _theory_numbers(replace(theory_params, mu_w=eff), tan_theta)[2]
        report["theory"]["with_effective_wall_friction"] = {"mu_w": eff, "numbers": th_eff}

    for name in ("holdup", "flow_rate", "surface_velocity", *[f"depth_nu={v:g}" for v in DEPTH_CONVENTIONS],
                 "depth_paper"):
        verdict, bound = _verdict(dem.get(name), err.get(name), th.get(name))
        report["comparisons"].append({"name": name, "dem": dem.get(name), "dem_stderr": err.get(name),
                                      "theory": th.get(name), "theory_with_effective_mu_w": th_eff.get(name),
                                      "bound": bound, "verdict": verdict})
    if th.get("regime") == "dense" and dem.get("depth_nu=0.01") is not None:
        report["comparisons"].append({"name": "diffuse_layer", "dem": None, "dem_stderr": None, "theory": 0.0,
                                      "bound": None, "verdict": "not comparable",
                                      "note": "the theory predicts no diffuse layer at this inclination"})

    y0 = dem.get("bed")
    if prof is not None and y0 is not None:
        flowing = (y > y0) & (y < dem["surface"])
        ty = prof.y[0]
        for name, field, theory_profile in (
                ("velocity", "velocity_x", prof.u[0]), ("volume_fraction", "volume_fraction", prof.nu[0]),
                ("granular_temperature", "granular_temperature", prof.T[0]),
                ("stress_ratio", "stress_ratio", prof.stress_ratio[0])):
            report["profiles"].append(_profile(name, y, f[field], results.stderr[field], y0, flowing,
                                               np.interp(y - y0, ty, theory_profile, left=np.nan, right=np.nan)))
        cos = 1 / math.sqrt(1 + tan_theta ** 2)
        p, nu = f["stress_yy"], f["volume_fraction"]
        with np.errstate(divide="ignore", invalid="ignore"):
            eq4 = tan_theta - params["mu_w"] * p / (nu * W * cos)
            above = np.array([_integral_above(y, p, yy) for yy in y])
            integral = tan_theta - 2.0 * params["mu_w"] * above / (W * p)
        report["profiles"].append(_profile("stress_ratio_vs_eq4", y, f["stress_ratio"], results.stderr["stress_ratio"],
                                           y0, flowing, eq4))
        report["profiles"].append(_profile("stress_ratio_vs_integral_form", y, f["stress_ratio"],
                                           results.stderr["stress_ratio"], y0, flowing, integral))
    if "wall_friction" in f and y0 is not None:
        flowing = (y > y0) & (y < dem["surface"])
        walls = report["walls"]
        walls["friction_profile"] = _profile("wall_friction", y, f["wall_friction"], results.stderr["wall_friction"],
                                             y0, flowing, np.full(y.shape, params["mu_w"]))
        walls["normal_stress_vs_pressure"] = _profile("wall_normal_stress_vs_stress_yy", y, f["wall_normal_stress"],
                                                      results.stderr["wall_normal_stress"], y0, flowing, f["stress_yy"])
        walls["stress_zz_vs_stress_yy"] = _profile("stress_zz_vs_stress_yy", y, f["stress_zz"], results.stderr["stress_zz"],
                                                   y0, flowing, f["stress_yy"])
        verdict, bound = _verdict(eff, err.get("effective_wall_friction"), params["mu_w"])
        walls["effective_friction"] = {"dem": eff, "dem_stderr": err.get("effective_wall_friction"),
                                       "theory": params["mu_w"], "bound": bound, "verdict": verdict}
        walls["slip_ratio"] = {"dem": dem.get("slip_ratio"), "dem_stderr": err.get("slip_ratio"),
                               "meaning": "mass-weighted wall slip velocity over the mean velocity in the flowing layer"}
    res = dem.get("momentum_residual")
    verdict = "not comparable" if res is None else (
        "agree" if abs(res) <= SIGMAS * (err.get("momentum_residual") or 0.0) + 0.05 else "disagree")
    report["momentum_balance"] = {"residual": res, "stderr": err.get("momentum_residual"), "tolerance": 0.05,
                                  "verdict": verdict,
                                  "meaning": "(s(y_0) - sin(theta) * holdup + (2/W) * integral of tau_w) / (sin(theta) * holdup)"}
    return _json_ready(report)


def _profile(name, y, dem, stderr, y0, flowing, theory):
    ok = flowing & np.isfinite(dem) & np.isfinite(theory)
    bound = SIGMAS * np.nan_to_num(stderr) + TOLERANCE * np.abs(theory)
    within = ok & (np.abs(dem - theory) <= bound)
    n = int(ok.sum())
    fraction = float(within.sum() / n) if n else None
    verdict = "not comparable" if not n else ("agree" if fraction >= PROFILE_FRACTION else "disagree")
    return {"name": name, "points": n, "fraction_within": fraction, "verdict": verdict, "y": y, "y_above_bed": y - y0,
            "dem": dem, "dem_stderr": stderr, "theory": theory, "in_flowing_layer": flowing}


def _json_ready(x):
    if isinstance(x, dict):
        return {k: _json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_ready(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_json_ready(v) for v in x.tolist()]
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def check_inputs(e=None, alpha=None, c=None, mu_w=None) -> None:
    """Validate given theory parameters up front (one-line errors naming the option)."""
    for name, value, low, high in (("--e", e, 0.0, 1.0), ("--alpha", alpha, 0.0, None), ("--c", c, 0.0, None),
                                   ("--mu-w", mu_w, 0.0, None)):
        if value is not None:
            check_real(name, value, low, high)
