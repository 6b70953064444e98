"""DEM profiles against the Berzi–Jenkins theory, and the check of its sidewall assumption.

Everything is dimensionless (d, ρ_p, g). The DEM's numbers and their conventions (bed, surface,
depths, holdup, q) are :mod:`analysis.profiles.observables`'; each has a standard error from its own time
series, read on the blocking plateau (:func:`analysis.judging.measured.series_errors`), and an interval from Student's t.

The theory is the full boundary-value solution (:mod:`analysis.judging.prediction`; the analytical one beside
it, and in its place, marked, where the full one fails), evaluated twice: with the measured inputs
(μ_w = ∫τ_w/∫σ_yy where the walls slide, above the level where s/p reaches k; α at the bed; e mapped
from the particles' collisions) — the test of the theory's closures — and with the scene's particle–wall friction as μ_w — the test of its
assumption that the sidewalls mobilise their friction. Each prediction carries a band from its
inputs' uncertainties. A verdict is ``agree`` when the DEM's interval and the theory's band overlap at
``CONFIDENCE``, |DEM − theory| ≤ t σ_DEM + z σ_theory; ``disagree`` otherwise; ``not comparable`` when a
side has no value; ``not steady`` for every verdict when the averaging window drifts.

:func:`compare` runs in steps a reader can follow: the steady-state test of the window, the DEM
numbers, the theory's inputs (each with its source and uncertainty), the two predictions, then the
integrated numbers, the profiles, the sidewalls and the momentum balance.
"""
from __future__ import annotations

import math

import numpy as np

from liggghts_inputs.collisions import CollisionRecord
from liggghts_inputs.records import SteadyState
from liggghts_inputs.steady import window_state
from surfaceflow import DEPTH_LEVELS
from surfaceflow.infra.timeseries import BlockedError

from ..criteria import (
    BED_FRACTIONS,
    CONFIDENCE,
    CREEP_FRACTION,
    MOMENTUM_TOLERANCE,
    PROFILE_FRACTION,
    SURFACE_NU,
    THEORY_Z,
)
from ..profiles.coarse_grain import CoarseGrainResults
from ..profiles.kernels import Kernel
from ..profiles.observables import depth_name, integral_above, measure
from ..profiles.order import order_summary
from ..records import (
    Comparison,
    ComparisonReport,
    MomentumBalance,
    Parameter,
    Prediction,
    ProfileComparison,
    Resolution,
    SlipRatio,
    WallCheck,
)
from .joint import JointSetting, joint_members, joint_report
from .ladder import ladder
from .measured import COMPARED, DEFAULT_MAPPING, bed_definition_term, measurement, series_errors, theory_inputs
from .prediction import predict
from .resolution import (
    INCONCLUSIVE,
    judged,
    profile_resolution,
    relative_difference,
    resolution,
    resolution_target,
    theory_variances,
)
from .statistics import student_factor

#: The observables whose drift across the averaging window decides whether it is steady.
STEADY_OBSERVABLES = ("holdup", "flow_rate", "surface_velocity", "bed", "effective_wall_friction", "kinetic_energy")
NOT_STEADY = "not steady"


def integrated_verdict(dem, error: BlockedError | None, theory, band: float = 0.0):
    """The verdict on one integrated number: the DEM's interval and the theory's band overlap at CONFIDENCE, or not.

    Parameters
    ----------
    dem : float or None
        The DEM's value.
    error : BlockedError or None
        The DEM's blocked error; its part of the bound is t σ (Student factor at ``error.dof`` times ``error.stderr``),
        zero without one.
    theory : float or None
        The theory's value.
    band : float, optional
        The theory's band σ_theory; its part of the bound is ``THEORY_Z * band``.

    Returns
    -------
    verdict : str
        ``"agree"`` when ``|dem - theory| <= bound``, ``"disagree"`` otherwise, ``"not comparable"`` when either value
        is missing or not finite.
    bound : float or None
        t σ_DEM + z σ_theory; None when not comparable.
    """
    if dem is None or theory is None or not np.isfinite(dem) or not np.isfinite(theory):
        return "not comparable", None
    statistical = student_factor(error.dof) * error.stderr if error is not None else 0.0
    bound = statistical + THEORY_Z * (band or 0.0)
    return ("agree" if abs(dem - theory) <= bound else "disagree"), bound


def number_resolution(name: str, bound, error: BlockedError | None, theory_value, target: float,
                      steady: SteadyState | None, theory: Prediction | None = None) -> Resolution:
    """The resolution of the verdict on the integrated number ``name`` against ``theory_value``.

    See :mod:`analysis.judging.resolution`.

    Parameters
    ----------
    name : str
        The integrated number.
    bound : float or None
        The verdict's bound.
    error : BlockedError or None
        The DEM's blocked error; its part is t σ.
    theory_value : float or None
        The theory's value.
    target : float
        The resolution target.
    steady : SteadyState or None
        The window's steady-state test; gives the drift it could miss.
    theory : Prediction, optional
        With one, its band's terms and failed terms enter the resolution.

    Returns
    -------
    Resolution
    """
    statistical = student_factor(error.dof) * error.stderr if error is not None else 0.0
    variances = (theory_variances(theory, {term: shifts.get(name) for term, shifts in theory.band_terms.items()})
                 if theory is not None else {})
    drift = steady.drift.get(name) if steady is not None else None
    return resolution(bound, theory_value, statistical, variances, target,
                      drift.detectable if drift is not None else None,
                      theory.band_incomplete if theory is not None else ())


def _integrated(dem: dict, errors: dict, theory: Prediction, scene_theory: Prediction, target: float,
                steady: SteadyState) -> list[Comparison]:
    out = []
    for name in COMPARED:
        error = errors.get(name)
        verdict, bound = integrated_verdict(dem.get(name), error, theory.numbers.get(name), theory.band.get(name))
        verdict_scene, bound_scene = integrated_verdict(dem.get(name), error, scene_theory.numbers.get(name),
                                                        scene_theory.band.get(name))
        res = number_resolution(name, bound, error, theory.numbers.get(name), target, steady, theory)
        verdict_scene = judged(verdict_scene, number_resolution(name, bound_scene, error, scene_theory.numbers.get(name),
                                                                target, steady, scene_theory),
                               relative_difference(dem.get(name), scene_theory.numbers.get(name)))
        out.append(Comparison(name=name, dem=dem.get(name), dem_stderr=error.stderr if error else None,
                              theory=theory.numbers.get(name), bound=bound,
                              verdict=judged(verdict, res, relative_difference(dem.get(name), theory.numbers.get(name))),
                              theory_band=theory.band.get(name), theory_solution=theory.solution,
                              theory_analytical=theory.analytical.get(name),
                              theory_scene=scene_theory.numbers.get(name), theory_scene_band=scene_theory.band.get(name),
                              verdict_scene=verdict_scene, resolution=res))
    if theory.regime == "dense" and dem.get(depth_name(min(DEPTH_LEVELS))) is not None:
        out.append(Comparison(name="diffuse_layer", dem=None, dem_stderr=None, theory=0.0, bound=None,
                              verdict="not comparable", note="the theory predicts no diffuse layer at this inclination"))
    return out


def independent_points(y, meta) -> np.ndarray:
    """The points a profile verdict counts: one grid point per kernel support (2 × its half-extent).

    Neighbours closer than that share particles and are not independent.

    Parameters
    ----------
    y : array_like, shape (n,)
        The grid.
    meta : object
        The profile's metadata (``kernel``, ``width``, ``grid_spacing``).

    Returns
    -------
    numpy.ndarray, shape (n,), bool
        True at the independent points.
    """
    kernel = Kernel(meta.kernel, meta.width, 0.0, 1.0)
    stride = max(1, int(round(2 * kernel.support / meta.grid_spacing)))
    out = np.zeros(len(y), dtype=bool)
    out[::stride] = True
    return out


class _ProfileJudge:
    """Compares profiles of one result set over its flowing layer at its independent points: a point
    agrees when the DEM's interval (t, the blocks' degrees of freedom) and the theory's band overlap."""

    def __init__(self, results: CoarseGrainResults, dem: dict, target: float):
        self.y, self.y0 = results.y, dem["bed"]
        self.flowing = (self.y > self.y0) & (self.y < dem["surface"])
        self.independent = independent_points(self.y, results.meta)
        self.t = student_factor(results.meta.blocks - 1)
        self.target = target

    def __call__(self, name, dem, stderr, theory, band=None, variances=None) -> ProfileComparison:
        """``variances``: the theory's band as named variances per point (:func:`theory_variances`)."""
        ok = self.flowing & self.independent & np.isfinite(dem) & np.isfinite(theory)
        statistical = self.t * np.nan_to_num(stderr)
        bound = statistical + THEORY_Z * (np.nan_to_num(band) if band is not None else 0.0)
        within = ok & (np.abs(dem - theory) <= bound)
        n = int(ok.sum())
        fraction = float(within.sum() / n) if n else None
        verdict = "not comparable" if not n else ("agree" if fraction >= PROFILE_FRACTION else "disagree")
        res = profile_resolution(bound, theory, ok, statistical, variances or {}, self.target)
        return ProfileComparison(name=name, points=n, fraction_within=fraction, verdict=judged(verdict, res), y=self.y,
                                 y_above_bed=self.y - self.y0, dem=dem, dem_stderr=stderr, theory=theory,
                                 in_flowing_layer=self.flowing, counted=ok,
                                 theory_band=band if band is not None else np.zeros_like(self.y), resolution=res)


#: the profiles compared with the theory's: (verdict name, DEM field, theory key)
PROFILES = (("velocity", "velocity_x", "u"), ("volume_fraction", "volume_fraction", "nu"),
            ("granular_temperature", "granular_temperature", "T"), ("stress_ratio", "stress_ratio", "stress_ratio"))


def theory_on_grid(theory: Prediction, above: np.ndarray, key: str) -> np.ndarray:
    """The theory's profile ``key`` at heights ``above`` the bed.

    Parameters
    ----------
    theory : Prediction
        The theory's prediction.
    above : numpy.ndarray
        Heights above the bed.
    key : str
        The profile, or its band (``<key>_band``), or a term's shift (``<key>_shift_<term>``).

    Returns
    -------
    numpy.ndarray
        The profile interpolated at ``above``; NaN outside the solution's layer.
    """
    prof = theory.profiles
    return np.interp(above, prof["y"], prof[key], left=np.nan, right=np.nan)


def _profiles(results: CoarseGrainResults, dem: dict, theory: Prediction, tan_theta: float,
              W: float, target: float) -> list[ProfileComparison]:
    """u, ν, T and s/p against the theory's profiles (with their bands), and s/p against Eq. (4) and its
    integral form evaluated with the DEM's own p and ν and the theory's μ_w."""
    if not theory.profiles or dem.get("bed") is None:
        return []
    judge = _ProfileJudge(results, dem, target)
    y, f, err = results.y, results.fields, results.stderr
    above = y - dem["bed"]
    prof = theory.profiles

    def judged_profile(name, field, key):
        band = theory_on_grid(theory, above, f"{key}_band") if f"{key}_band" in prof else None
        shifts = {term: theory_on_grid(theory, above, f"{key}_shift_{term}") for term in theory.band_terms
                  if f"{key}_shift_{term}" in prof}
        return judge(name, f[field], err[field], theory_on_grid(theory, above, key), band,
                     theory_variances(theory, shifts))

    out = [judged_profile(*row) for row in PROFILES]
    mu_w = theory.inputs["mu_w"].value
    cos = 1 / math.sqrt(1 + tan_theta ** 2)
    p, nu = f["stress_yy"], f["volume_fraction"]
    with np.errstate(divide="ignore", invalid="ignore"):
        eq4 = tan_theta - mu_w * p / (nu * W * cos)
        p_above = np.array([integral_above(y, p, yy) for yy in y])
        integral = tan_theta - 2.0 * mu_w * p_above / (W * p)
    out.append(judge("stress_ratio_vs_eq4", f["stress_ratio"], err["stress_ratio"], eq4))
    out.append(judge("stress_ratio_vs_integral_form", f["stress_ratio"], err["stress_ratio"], integral))
    return out


def _walls(results: CoarseGrainResults, dem: dict, errors: dict, mu_w: float, target: float,
           steady: SteadyState) -> WallCheck | None:
    """The sidewall assumption: the mobilised friction against the scene's μ_w, the wall normal stress
    and σ_zz against σ_yy, the slip."""
    f = results.fields
    if "wall_friction" not in f or dem.get("bed") is None:
        return None
    judge, stderr = _ProfileJudge(results, dem, target), results.stderr
    eff, error = dem.get("effective_wall_friction"), errors.get("effective_wall_friction")
    verdict, bound = integrated_verdict(eff, error, mu_w)
    res = number_resolution("effective_wall_friction", bound, error, mu_w, target, steady)
    verdict = judged(verdict, res, relative_difference(eff, mu_w))
    slip = errors.get("slip_ratio")
    return WallCheck(
        friction_profile=judge("wall_friction", f["wall_friction"], stderr["wall_friction"],
                               np.full(f["wall_friction"].shape, mu_w)),
        normal_stress_vs_pressure=judge("wall_normal_stress_vs_stress_yy", f["wall_normal_stress"],
                                        stderr["wall_normal_stress"], f["stress_yy"]),
        stress_zz_vs_stress_yy=judge("stress_zz_vs_stress_yy", f["stress_zz"], stderr["stress_zz"], f["stress_yy"]),
        effective_friction=Comparison(name="effective_wall_friction", dem=eff, dem_stderr=error.stderr if error else None,
                                      theory=mu_w, bound=bound, verdict=verdict, resolution=res),
        slip_ratio=SlipRatio(dem=dem.get("slip_ratio"), dem_stderr=slip.stderr if slip else None,
                             meaning="mass-weighted wall slip velocity over the mean velocity in the flowing layer"),
        numbers={k: measurement(dem.get(k), errors.get(k)) for k in
                 ("wall_friction_on_p", "janssen_ratio", "wall_weight_share", "contact_slip_ratio")},
        z_balance=_balance(dem, errors, "z_balance_residual",
                           "integral of sigma_zz with the particle-wall contacts over integral of sigma_w, minus 1"))


def _balance(dem: dict, errors: dict, name: str, meaning: str) -> MomentumBalance:
    """A conservation check: the residual ``name`` agrees when within t σ + ``MOMENTUM_TOLERANCE``."""
    res, error = dem.get(name), errors.get(name)
    statistical = student_factor(error.dof) * error.stderr if error is not None else 0.0
    verdict = "not comparable" if res is None else (
        "agree" if abs(res) <= statistical + MOMENTUM_TOLERANCE else "disagree")
    return MomentumBalance(residual=res, stderr=error.stderr if error else None, tolerance=MOMENTUM_TOLERANCE,
                           verdict=verdict, meaning=meaning)


def _momentum_balance(dem: dict, errors: dict) -> MomentumBalance:
    return _balance(dem, errors, "momentum_residual",
                    "(s(y_0) - sin(theta) * holdup + (2/W) * integral of tau_w) / (sin(theta) * holdup); it checks the "
                    "bookkeeping of the coarse-grained stresses, not the theory")


def steady_window(results: CoarseGrainResults) -> SteadyState:
    """The trend test of the averaging window on the observables the verdict uses.

    Parameters
    ----------
    results : CoarseGrainResults
        The run's coarse-grained results; the ``STEADY_OBSERVABLES`` it has (and that are finite) are tested.

    Returns
    -------
    SteadyState
        From :func:`liggghts_inputs.steady.window_state`, at the scene's ``numerics.steady_tolerance``.
    """
    series = results.series
    tested = {k: series[k] for k in STEADY_OBSERVABLES if k in series and np.all(np.isfinite(series[k]))}
    return window_state(series["time"], tested, tolerance=results.meta.scene["numerics.steady_tolerance"])


def _unless_drifting(report: ComparisonReport) -> ComparisonReport:
    """A drifting window is never reported as agreeing or disagreeing: every verdict becomes ``not steady``."""
    if report.steady_state.steady:
        return report
    held = ("agree", "disagree", INCONCLUSIVE)

    def hold(item):
        return item.replace(verdict=NOT_STEADY) if item.verdict in held else item

    def hold_both(c):
        return hold(c).replace(verdict_scene=NOT_STEADY) if c.verdict_scene in held else hold(c)
    walls = report.walls
    if walls is not None:
        walls = walls.replace(**{k: hold(getattr(walls, k)) for k in ("friction_profile", "normal_stress_vs_pressure",
                                                                       "stress_zz_vs_stress_yy", "effective_friction")})
    return report.replace(comparisons=[hold_both(c) for c in report.comparisons], profiles=[hold(p) for p in report.profiles],
                          walls=walls, momentum_balance=hold(report.momentum_balance),
                          joint=hold(report.joint) if report.joint is not None else None)


def _order(results: CoarseGrainResults, dem: dict):
    """The order of the flowing layer (bed to free surface, independent points); None without a bed or
    without the order fields."""
    if dem.get("bed") is None:
        return None
    y = results.y
    flowing = (y > dem["bed"]) & (y < dem["surface"]) & independent_points(y, results.meta)
    return order_summary(y, results.fields, results.stderr, flowing)


def compare(results: CoarseGrainResults, e=None, alpha=None, c=None, mu_w=None, e_mapping: str = DEFAULT_MAPPING,
            collisions: CollisionRecord | None = None, wrong_theories: bool = True) -> ComparisonReport:
    """The comparison of coarse-grained DEM profiles with the theory.

    Parameters
    ----------
    results : CoarseGrainResults
        The run's coarse-grained results.
    e, alpha, c, mu_w : float, optional
        Replace the mapped or measured inputs.
    e_mapping : str, optional
        Names the mapping of the particles' restitution and friction to the theory's e.
    collisions : CollisionRecord, optional
        Gives β₀ for the "seed" mapping.
    wrong_theories : bool, optional
        The ladder of wrong theories (:mod:`analysis.judging.ladder`, twelve more solves) is tried unless False
        (a study that reads only the verdicts, such as a calibration's cases).

    Returns
    -------
    ComparisonReport
    """
    scene = results.meta.scene
    tan_theta, W = scene.tan_theta, scene["sidewalls.gap"]
    dem = measure(results.y, results.fields, tan_theta, W)
    errors = series_errors(results)
    inputs = theory_inputs(results, dem, errors, e, alpha, c, mu_w, e_mapping, collisions)
    theory = bed_definition_term(results, dem, inputs, predict(inputs, tan_theta, W), tan_theta, W)
    scene_mu = (Parameter(scene.wall_friction, "scene: sidewalls.friction (the theory's assumption: fully mobilised)")
                if scene.wall_friction > 0 else Parameter(None, "scene: frictionless sidewalls"))
    scene_inputs = {**inputs, "mu_w": scene_mu}
    scene_theory = bed_definition_term(results, dem, scene_inputs, predict(scene_inputs, tan_theta, W), tan_theta, W)
    target, steady = resolution_target(scene), steady_window(results)
    report = ComparisonReport(
        scene=scene.name, scene_hash=scene.scene_hash(), tan_theta=tan_theta, W=W,
        criteria={"confidence": CONFIDENCE, "theory_z": THEORY_Z, "profile_fraction": PROFILE_FRACTION,
                  "creep_fraction": CREEP_FRACTION, "bed_fractions": list(BED_FRACTIONS), "surface_nu": SURFACE_NU,
                  "profile_points": "one per kernel support (independent points)",
                  "rule": "agree when |DEM - theory| <= t sigma_DEM + z sigma_theory",
                  "resolution_target": target,
                  "averaging_time": results.meta.t_end - results.meta.t_start,
                  "inconclusive": "agree only when the window (bound / |theory|) is within the resolution target; "
                                  "neither agree nor disagree when the steady-state test could miss a drift of more "
                                  "than half the window"},
        steady_state=steady,
        parameters=inputs, measured={k: measurement(dem[k], errors.get(k)) for k in dem}, theory=theory,
        theory_scene=scene_theory, comparisons=_integrated(dem, errors, theory, scene_theory, target, steady),
        profiles=_profiles(results, dem, theory, tan_theta, W, target),
        walls=_walls(results, dem, errors, scene.wall_friction, target, steady),
        momentum_balance=_momentum_balance(dem, errors), order=_order(results, dem))
    members = joint_members(results, dem, errors, {q.name: q for q in report.profiles},
                            {name: field for name, field, _ in PROFILES})
    setting = (JointSetting(results, dem, members, theory, tan_theta, W)
               if members is not None and theory.solution != "none" else None)
    verdicts = {c.name: c.verdict for c in report.comparisons}
    report = report.replace(joint=joint_report(setting, verdicts), ladder=ladder(theory, report.comparisons, setting, tan_theta, W)
                            if wrong_theories else None)
    return _unless_drifting(report)


