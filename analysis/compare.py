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
from scipy.stats import t as student_t

from infra.errors import InvalidParameter, check_real
from infra.timeseries import BlockedError, blocked_stderr
from liggghts_inputs.records import SteadyState
from liggghts_inputs.steady import window_state
from surfaceflow import DEPTH_LEVELS, depth_key
from surfaceflow.analytical import REGIMES, AnalyticalSolution, solve_analytical
from surfaceflow.parameters import TheoryParameters

from .coarse_grain import CoarseGrainResults
from .criteria import CONFIDENCE, CREEP_FRACTION, MODEL_TOLERANCE, MOMENTUM_TOLERANCE, PROFILE_FRACTION, SURFACE_NU
from .kernels import Kernel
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

#: The observables whose drift across the averaging window decides whether it is steady.
STEADY_OBSERVABLES = ("holdup", "flow_rate", "surface_velocity", "bed", "effective_wall_friction", "kinetic_energy")
NOT_STEADY = "not steady"
#: The integrated numbers every report compares, in its table's order.
COMPARED = ("holdup", "flow_rate", "surface_velocity", *[f"depth_nu={v:g}" for v in DEPTH_LEVELS], "depth_paper")


def per_block_numbers(results: CoarseGrainResults, tan_theta: float, W: float) -> list[dict]:
    """The DEM numbers of :func:`measure` for each block of ``results`` (one dict per block)."""
    return [measure(results.y, {k: v[b] for k, v in results.blocks.items()}, tan_theta, W)
            for b in range(next(iter(results.blocks.values())).shape[0])]


def series_errors(results: CoarseGrainResults) -> dict[str, BlockedError]:
    """The standard error of each DEM number from its own time series (``results.series``) by
    blocking, read on the Flyvbjerg–Petersen plateau: a slow number (the bed, the wall-friction
    integral) gets the longer blocks it needs. Numbers undefined somewhere in the window have none."""
    return {k: blocked_stderr(v) for k, v in results.series.items()
            if k != "time" and v.size >= 2 and np.all(np.isfinite(v))}


def dem_numbers(results: CoarseGrainResults, tan_theta: float, W: float) -> tuple[dict, dict]:
    """(values, standard errors) of every DEM number: the number of the time-averaged profiles, and
    the blocked standard error of its time series (:func:`series_errors`; None where it has none)."""
    dem = measure(results.y, results.fields, tan_theta, W)
    errors = series_errors(results)
    return dem, {k: errors[k].stderr if k in errors else None for k in dem}


def _measurement(value, error: BlockedError | None) -> Measurement:
    if error is None:
        return Measurement(value=value, stderr=None, dof=None, block_snapshots=None, note="no error: undefined in "
                           "part of the window")
    return Measurement(value=value, stderr=error.stderr, dof=error.dof, block_snapshots=error.block_size,
                       note=error.note)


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
def _t(dof) -> float:
    """The two-sided Student-t factor of ``CONFIDENCE`` for ``dof`` degrees of freedom (normal if None)."""
    return float(student_t.ppf(0.5 + CONFIDENCE / 2, dof)) if dof else float(student_t.ppf(0.5 + CONFIDENCE / 2, 1e9))


def _verdict(dem, error: BlockedError | None, theory):
    if dem is None or theory is None or not np.isfinite(dem) or not np.isfinite(theory):
        return "not comparable", None
    statistical = _t(error.dof) * error.stderr if error is not None else 0.0
    bound = statistical + MODEL_TOLERANCE * abs(theory)
    return ("agree" if abs(dem - theory) <= bound else "disagree"), bound


def _integrated(dem: dict, errors: dict, theory: TheoryNumbers) -> list[Comparison]:
    th = theory.numbers
    th_eff = (theory.with_effective_wall_friction or {}).get("numbers", {})
    out = []
    for name in COMPARED:
        error = errors.get(name)
        verdict, bound = _verdict(dem.get(name), error, th.get(name))
        out.append(Comparison(name=name, dem=dem.get(name), dem_stderr=error.stderr if error else None,
                              theory=th.get(name), bound=bound, verdict=verdict,
                              theory_with_effective_mu_w=th_eff.get(name)))
    if th.get("regime") == "dense" and dem.get(depth_name(min(DEPTH_LEVELS))) is not None:
        out.append(Comparison(name="diffuse_layer", dem=None, dem_stderr=None, theory=0.0, bound=None,
                              verdict="not comparable", note="the theory predicts no diffuse layer at this inclination"))
    return out


def independent_points(y, meta) -> np.ndarray:
    """(n,) bool: one grid point per kernel support (2 × its half-extent), the points a profile verdict
    counts; neighbours closer than that share particles and are not independent."""
    kernel = Kernel(meta.kernel, meta.width, 0.0, 1.0)
    stride = max(1, int(round(2 * kernel.support / meta.grid_spacing)))
    out = np.zeros(len(y), dtype=bool)
    out[::stride] = True
    return out


def _profile(name, y, dem, stderr, y0, flowing, theory, independent, dof) -> ProfileComparison:
    ok = flowing & independent & np.isfinite(dem) & np.isfinite(theory)
    bound = _t(dof) * np.nan_to_num(stderr) + MODEL_TOLERANCE * np.abs(theory)
    within = ok & (np.abs(dem - theory) <= bound)
    n = int(ok.sum())
    fraction = float(within.sum() / n) if n else None
    verdict = "not comparable" if not n else ("agree" if fraction >= PROFILE_FRACTION else "disagree")
    return ProfileComparison(name=name, points=n, fraction_within=fraction, verdict=verdict, y=y, y_above_bed=y - y0,
                             dem=dem, dem_stderr=stderr, theory=theory, in_flowing_layer=flowing,
                             counted=ok)


class _ProfileJudge:
    """Compares profiles of one result set over its flowing layer at its independent points."""

    def __init__(self, results: CoarseGrainResults, dem: dict):
        self.y, self.y0 = results.y, dem["bed"]
        self.flowing = (self.y > self.y0) & (self.y < dem["surface"])
        self.independent = independent_points(self.y, results.meta)
        self.dof = results.meta.blocks - 1

    def __call__(self, name, dem, stderr, theory) -> ProfileComparison:
        return _profile(name, self.y, dem, stderr, self.y0, self.flowing, theory, self.independent, self.dof)


def _profiles(results: CoarseGrainResults, dem: dict, mu_w: float, tan_theta: float, W: float,
              theory_profiles) -> list[ProfileComparison]:
    """u, ν, T and s/p against the theory's profiles, and s/p against Eq. (4) and its integral form
    evaluated with the DEM's own p and ν."""
    if theory_profiles is None or dem.get("bed") is None:
        return []
    judge = _ProfileJudge(results, dem)
    y, f, err = results.y, results.fields, results.stderr
    y0, ty = dem["bed"], theory_profiles.y[0]
    out = [judge(name, f[field], err[field], np.interp(y - y0, ty, theory[0], left=np.nan, right=np.nan))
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
    out.append(judge("stress_ratio_vs_eq4", f["stress_ratio"], err["stress_ratio"], eq4))
    out.append(judge("stress_ratio_vs_integral_form", f["stress_ratio"], err["stress_ratio"], integral))
    return out


def _walls(results: CoarseGrainResults, dem: dict, errors: dict, mu_w: float) -> WallCheck | None:
    f = results.fields
    if "wall_friction" not in f or dem.get("bed") is None:
        return None
    judge, stderr = _ProfileJudge(results, dem), results.stderr
    eff, error = dem.get("effective_wall_friction"), errors.get("effective_wall_friction")
    verdict, bound = _verdict(eff, error, mu_w)
    slip = errors.get("slip_ratio")
    return WallCheck(
        friction_profile=judge("wall_friction", f["wall_friction"], stderr["wall_friction"], np.full(f["wall_friction"].shape, mu_w)),
        normal_stress_vs_pressure=judge("wall_normal_stress_vs_stress_yy", f["wall_normal_stress"],
                                        stderr["wall_normal_stress"], f["stress_yy"]),
        stress_zz_vs_stress_yy=judge("stress_zz_vs_stress_yy", f["stress_zz"], stderr["stress_zz"], f["stress_yy"]),
        effective_friction=Comparison(name="effective_wall_friction", dem=eff, dem_stderr=error.stderr if error else None,
                                      theory=mu_w, bound=bound, verdict=verdict),
        slip_ratio=SlipRatio(dem=dem.get("slip_ratio"), dem_stderr=slip.stderr if slip else None,
                             meaning="mass-weighted wall slip velocity over the mean velocity in the flowing layer"))


def _momentum_balance(dem: dict, errors: dict) -> MomentumBalance:
    res, error = dem.get("momentum_residual"), errors.get("momentum_residual")
    statistical = _t(error.dof) * error.stderr if error is not None else 0.0
    verdict = "not comparable" if res is None else (
        "agree" if abs(res) <= statistical + MOMENTUM_TOLERANCE else "disagree")
    return MomentumBalance(residual=res, stderr=error.stderr if error else None, tolerance=MOMENTUM_TOLERANCE,
                           verdict=verdict,
                           meaning="(s(y_0) - sin(theta) * holdup + (2/W) * integral of tau_w) / (sin(theta) * holdup); "
                                   "it checks the bookkeeping of the coarse-grained stresses, not the theory")


def steady_window(results: CoarseGrainResults) -> SteadyState:
    """The trend test (:func:`liggghts_inputs.steady.window_state`) of the averaging window on the
    observables the verdict uses (``STEADY_OBSERVABLES`` that the run has)."""
    series = results.series
    tested = {k: series[k] for k in STEADY_OBSERVABLES if k in series and np.all(np.isfinite(series[k]))}
    return window_state(series["time"], tested, tolerance=results.meta.scene["numerics.steady_tolerance"])


def _unless_drifting(report: ComparisonReport) -> ComparisonReport:
    """A drifting window is never reported as agreeing or disagreeing: every verdict becomes ``not steady``."""
    if report.steady_state.steady:
        return report
    def hold(item):
        return item.replace(verdict=NOT_STEADY) if item.verdict in ("agree", "disagree") else item
    walls = report.walls
    if walls is not None:
        walls = walls.replace(**{k: hold(getattr(walls, k)) for k in ("friction_profile", "normal_stress_vs_pressure",
                                                                       "stress_zz_vs_stress_yy", "effective_friction")})
    return report.replace(comparisons=[hold(c) for c in report.comparisons], profiles=[hold(p) for p in report.profiles],
                          walls=walls, momentum_balance=hold(report.momentum_balance))


def compare(results: CoarseGrainResults, e=None, alpha=None, c=None, mu_w=None) -> ComparisonReport:
    """The comparison of coarse-grained DEM profiles with the theory (``e``, ``alpha``, ``c``, ``mu_w``
    override the scene's or the measured inputs)."""
    scene = results.meta.scene
    tan_theta, W = scene.tan_theta, scene["sidewalls.gap"]
    dem = measure(results.y, results.fields, tan_theta, W)
    errors = series_errors(results)
    params = theory_inputs(scene, dem, e, alpha, c, mu_w)
    theory, theory_profiles = _solve_theory(params, tan_theta, W, dem)
    report = ComparisonReport(
        scene=scene.name, scene_hash=scene.scene_hash(), tan_theta=tan_theta, W=W,
        criteria={"confidence": CONFIDENCE, "model_tolerance": MODEL_TOLERANCE, "profile_fraction": PROFILE_FRACTION,
                  "creep_fraction": CREEP_FRACTION, "surface_nu": SURFACE_NU,
                  "profile_points": "one per kernel support (independent points)"},
        steady_state=steady_window(results),
        parameters=params, measured={k: _measurement(dem[k], errors.get(k)) for k in dem}, theory=theory,
        comparisons=_integrated(dem, errors, theory),
        profiles=_profiles(results, dem, params["mu_w"].value, tan_theta, W, theory_profiles),
        walls=_walls(results, dem, errors, params["mu_w"].value), momentum_balance=_momentum_balance(dem, errors))
    return _unless_drifting(report)


def check_inputs(e=None, alpha=None, c=None, mu_w=None) -> None:
    """Validate given theory parameters up front (one-line errors naming the parameter)."""
    for name, value, low, high in (("e", e, 0.0, 1.0), ("alpha", alpha, 0.0, None), ("c", c, 0.0, None),
                                   ("mu_w", mu_w, 0.0, None)):
        if value is not None:
            check_real(name, value, low, high)
