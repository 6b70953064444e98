"""What the profiles measure for the comparison: the DEM's numbers with their errors and the theory's inputs.

The DEM's numbers (:mod:`analysis.profiles.observables`) per block and as time series, each with a standard
error read on the blocking plateau and the realisation spread (docs/decisions/0007); the theory's inputs,
each a :class:`Parameter` with its source and uncertainty: e mapped from the particles' restitution and
friction (β₀ from their collisions), α at the bed, μ_w = ∫τ_w/∫σ_yy where the walls slide, above the level
where s/p reaches k (docs/decisions/0006), c the paper's; and the bed-definition term of the theory's band.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from liggghts_inputs.collisions import CollisionRecord
from surfaceflow import DEPTH_LEVELS
from surfaceflow.analytical import check_dense_layer_exists, critical_stress_ratio
from surfaceflow.infra.errors import InvalidParameter, check_real
from surfaceflow.infra.timeseries import BlockedError, blocked_stderr, with_extra_variance
from surfaceflow.parameters import TheoryParameters, check_input
from surfaceflow.restitution import MAPPINGS, effective_restitution

from ..criteria import CREEP_FRACTION, REALISATION_DOF, REALISATION_SPREAD, REALISATION_SPREAD_ALPHA
from ..profiles.coarse_grain import CoarseGrainResults
from ..profiles.observables import creep_beds, measure, sliding_layer
from ..records import Measurement, Parameter, Prediction
from .origins import mapping_refusal
from .prediction import PROFILE_FIELDS, theory_numbers_at, theory_parameters, with_band_term

#: The mapping of the particles' (e_n, β₀, μ) to the theory's e unless another is asked for.
DEFAULT_MAPPING = "seed"
#: The integrated numbers every report compares, in its table's order.
COMPARED = ("holdup", "flow_rate", "surface_velocity", *[f"depth_nu={v:g}" for v in DEPTH_LEVELS], "depth_paper")


def per_block_numbers(results: CoarseGrainResults, tan_theta: float, W: float, dense_top: float | None = None) -> list[dict]:
    """The DEM numbers of :func:`measure` for each block of ``results``.

    Parameters
    ----------
    results : CoarseGrainResults
    tan_theta : float
        Slope.
    W : float
        Sidewall gap.
    dense_top : float, optional
        Passed to :func:`measure`.

    Returns
    -------
    list of dict
        One dict per block.
    """
    return [measure(results.y, {k: v[b] for k, v in results.blocks.items()}, tan_theta, W, dense_top=dense_top)
            for b in range(next(iter(results.blocks.values())).shape[0])]


def series_errors(results: CoarseGrainResults) -> dict[str, BlockedError]:
    """The standard error of each DEM number from its own time series (``results.series``) by blocking.

    Read on the Flyvbjerg–Petersen plateau: a slow number (the bed, the wall-friction integral) gets the longer
    blocks it needs; the compared numbers and α with the scatter between realisations added (``REALISATION_SPREAD``).

    Parameters
    ----------
    results : CoarseGrainResults

    Returns
    -------
    dict of str to BlockedError
        Numbers undefined somewhere in the window have none.
    """
    errors = {k: blocked_stderr(v) for k, v in results.series.items()
              if k != "time" and v.size >= 2 and np.all(np.isfinite(v))}
    for key, error in errors.items():
        if key == "alpha":
            errors[key] = with_extra_variance(error, REALISATION_SPREAD_ALPHA, REALISATION_DOF,
                                              f"with {REALISATION_SPREAD_ALPHA:.2g} between realisations")
        elif key in COMPARED:
            errors[key] = with_extra_variance(error, REALISATION_SPREAD * abs(error.mean), REALISATION_DOF,
                                              f"with {100 * REALISATION_SPREAD:.2g} % between realisations")
    return errors


def dem_numbers(results: CoarseGrainResults, tan_theta: float, W: float) -> tuple[dict, dict]:
    """The values and standard errors of every DEM number.

    Parameters
    ----------
    results : CoarseGrainResults
    tan_theta : float
        Slope.
    W : float
        Sidewall gap.

    Returns
    -------
    values : dict
        The number of the time-averaged profiles.
    stderr : dict
        The blocked standard error of its time series (:func:`series_errors`; None where it has none).
    """
    dem = measure(results.y, results.fields, tan_theta, W)
    errors = series_errors(results)
    return dem, {k: errors[k].stderr if k in errors else None for k in dem}


def measurement(value, error: BlockedError | None) -> Measurement:
    """The :class:`Measurement` of ``value`` with its blocked ``error``.

    Parameters
    ----------
    value : float or None
    error : BlockedError or None
        Without one, the measurement has no error ("undefined in part of the window").

    Returns
    -------
    Measurement
    """
    if error is None:
        return Measurement(value=value, stderr=None, dof=None, block_snapshots=None, note="no error: undefined in "
                           "part of the window")
    return Measurement(value=value, stderr=error.stderr, dof=error.dof, block_snapshots=error.block_size,
                       note=error.note)


# -- the theory side -----------------------------------------------------------------------------------
def _half_spread(values) -> float:
    """Half the range of the values that are not None (0 for fewer than two)."""
    values = [v for v in values if v is not None]
    return 0.5 * (max(values) - min(values)) if len(values) > 1 else 0.0


def _mapped(mapping: str, e_n: float, mu: float, beta0):
    try:
        return effective_restitution(mapping, e_n, mu, beta0)
    except InvalidParameter:
        return None


def mapped_restitution(scene, mapping: str, collisions: CollisionRecord | None) -> Parameter:
    """The theory's e for the scene's particles by ``mapping`` (:mod:`surfaceflow.restitution`).

    Its uncertainty is half the range of the mappings that apply (0 if only one does).

    Parameters
    ----------
    scene : Scene
    mapping : str
        The mapping's name.
    collisions : CollisionRecord or None
        Gives β₀ of the particle–particle impacts for "seed".

    Returns
    -------
    Parameter
        Its source says how; a mapping outside its range gives the value None and the reason as the source.
    """
    e_n, mu = scene["material.restitution"], scene["material.friction"]
    measured = collisions.beta0("pair") if collisions is not None else None
    # Without friction the contact has no tangential force, so beta0 = -1 exactly; what collide measures
    # then (-1.01 to -1.03) is its own error, the line of centres turning during the contact.
    beta0 = -1.0 if mu == 0.0 else measured
    try:
        value = effective_restitution(mapping, e_n, mu, beta0)
    except InvalidParameter as exc:
        return Parameter(None, f"mapping '{mapping}' does not apply: {mapping_refusal(exc)}")
    if mapping == "seed" and mu == 0.0:
        how = ("beta0 = -1 for frictionless contacts" + (f" (surfaceflow collide measured {measured:.3f})"
                                                         if measured is not None else ""))
    elif mapping == "seed":
        how = f"beta0 = {beta0:.3f} measured in LIGGGHTS binary collisions (surfaceflow collide)"
    elif mapping == "chialvo-sundaresan":
        how = f"material.friction = {mu:g}"
    else:
        how = "frictionless particles"
    others = [v for v in (_mapped(m, e_n, mu, beta0) for m in MAPPINGS) if v is not None]
    spread = _half_spread(others)
    return Parameter(value, f"mapping '{mapping}' from material.restitution e_n = {e_n:g}, {how}; uncertainty: half "
                            f"the range of the {len(others)} mapping(s) that apply", spread,
                     {"mapping": spread})


def particle_restitution(meta, mapping: str, collisions: CollisionRecord | None) -> Parameter:
    """:func:`mapped_restitution` of the scene of profiles ``meta``.

    Parameters
    ----------
    meta : ProfilesMeta
    mapping : str
    collisions : CollisionRecord or None

    Returns
    -------
    Parameter
        No value, and the reason, when the run is one the suite did not write whose description gave no restitution
        or friction (``plan["unknown"]``, :mod:`analysis.particles.user_run`).
    """
    unknown = [k for k in ("material.restitution", "material.friction") if k in meta.run.plan.get("unknown", ())]
    if unknown:
        return Parameter(None, f"not mapped: the description of this run gives no {' and '.join(unknown)}; give e")
    return mapped_restitution(meta.scene, mapping, collisions)


def _alpha(dem: dict, errors: dict) -> Parameter:
    """α measured at the bed, with its standard error (where the bed is, is the band's bed-definition
    term, :func:`bed_definition_term`, which moves α and μ_w together)."""
    if dem.get("alpha") is None:
        return Parameter(None, "measured: the DEM profile has no bed (no creep below the flow)")
    se = errors["alpha"].stderr if "alpha" in errors else 0.0
    return Parameter(dem["alpha"], f"measured: s/p at the bed y_0 (u = {CREEP_FRACTION:g} u_surface); uncertainty: "
                                   f"its standard error {se:.2g} (the bed's definition: its own term of the band)",
                     se, {"statistical": se})


def sliding_numbers(results: CoarseGrainResults, dem: dict, tan_theta: float, W: float, k: float) -> tuple[dict, dict]:
    """The values and errors of the sliding layer's base y_k and wall friction.

    From :func:`analysis.profiles.observables.sliding_layer` with the theory's ``k`` on the time-averaged profiles,
    each with the standard error of its ``B`` block values, std/√B on B − 1 degrees of freedom (they need k, which the
    time series are not made with).

    Parameters
    ----------
    results : CoarseGrainResults
    dem : dict
        The DEM's numbers (its bed and surface).
    tan_theta : float
    W : float
    k : float
        The theory's k.

    Returns
    -------
    values : dict
    errors : dict of str to BlockedError
    """
    values = sliding_layer(results.y, results.fields, dem["bed"], dem["surface"], k)
    blocks = per_block_numbers(results, tan_theta, W, dense_top=k)
    errors = {}
    for key in values:
        per_block = np.array([np.nan if b.get(key) is None else b[key] for b in blocks], float)
        if values[key] is not None and per_block.size > 1 and np.all(np.isfinite(per_block)):
            errors[key] = BlockedError(values[key], float(per_block.std(ddof=1) / math.sqrt(per_block.size)),
                                       results.meta.block_snapshots, per_block.size, per_block.size - 1, False,
                                       f"from the {per_block.size} blocks' values")
    return values, errors


def _wall_friction(results: CoarseGrainResults, dem: dict, errors: dict, e: Parameter, tan_theta: float,
                   W: float) -> tuple[Parameter, dict, dict]:
    """(μ_w, the sliding layer's numbers, their errors): μ_w as the theory's wall term means it, a sliding
    Coulomb friction acting on p = σ_yy (Eq. 1), measured where the walls slide with the flow: ∫τ_w/∫σ_yy
    above the sliding layer's base y_k, where s/p reaches k(e) (:func:`sliding_numbers`). Its named parts:
    the standard error; half its difference from the Coulomb coefficient ∫τ_w/∫σ_w there (they agree where
    σ_w = σ_yy, as the theory's isotropic p assumes); half the change of y_k's μ_w when k is that of e ± σ_e.
    No bed enters: below y_k the walls creep with the bed and are partly mobilised, which the constant-μ_w
    theory does not describe (the wall law's subject). Where s/p never reaches k (no diffuse layer) the walls
    are taken above the bed y_0."""
    if dem.get("wall_friction_on_p") is None:
        return Parameter(None, "measured: no wall forces in this run; give mu_w"), {}, {}
    if e.value is None:
        return Parameter(None, "measured: needs the theory's k, that is e, which is missing"), {}, {}
    k = float(critical_stress_ratio(e.value))
    values, errs = sliding_numbers(results, dem, tan_theta, W, k)
    if values["wall_friction_sliding"] is None:
        on_p, where = dem["wall_friction_on_p"], f"above the bed (s/p never reaches k = {k:.3g}: no sliding layer)"
        coulomb, se = dem.get("effective_wall_friction"), errors["wall_friction_on_p"].stderr if "wall_friction_on_p" in errors else 0.0
        level = 0.0
    else:
        on_p, where = values["wall_friction_sliding"], f"above y_k = {values['sliding_base']:.3g} d, where s/p = k = {k:.3g}"
        coulomb = values["coulomb_friction_sliding"]
        se = errs["wall_friction_sliding"].stderr if "wall_friction_sliding" in errs else 0.0
        sides = [sliding_layer(results.y, results.fields, dem["bed"], dem["surface"],
                               float(critical_stress_ratio(min(max(e.value + sign * (e.uncertainty or 0.0), 0.0), 1.0))))
                 ["wall_friction_sliding"] for sign in (-1, 1)]
        level = _half_spread(sides)
    parts = {"statistical": se, "normal stress (sigma_w for sigma_yy)": _half_spread([on_p, coulomb]),
             "sliding-layer base (k at e +- sigma_e)": level}
    return (Parameter(on_p, f"measured: integral of tau_w over integral of sigma_yy {where} (the theory's wall term "
                            "is a sliding Coulomb friction on p = sigma_yy); uncertainty: its standard error, half its "
                            "difference from integral tau_w / integral sigma_w there, and the base's change with e",
                      math.sqrt(sum(v ** 2 for v in parts.values())), parts), values, errs)


BED_TERM = "bed definition"


def coherent_term(name: str, inputs) -> bool:
    """Whether a band term is common to the cases of a campaign rather than each case's own: the bed definition
    (every case's theory shifted under the same other choice of bed), and an input not measured from the
    case's own run (e mapped from the material, the reference c); the inputs measured from the run (α, μ_w) and
    the discretisation are the case's own.

    Parameters
    ----------
    name : str
        A key of :attr:`analysis.records.Prediction.band_terms`.
    inputs : mapping
        The case's inputs (:class:`analysis.records.Parameter` by name).

    Returns
    -------
    bool
    """
    if name == BED_TERM:
        return True
    parameter = inputs.get(name)
    return parameter is not None and not (parameter.source or "").startswith("measured")


def bed_definition_term(results: CoarseGrainResults, dem: dict, inputs: dict[str, Parameter], theory: Prediction,
                        tan_theta: float, W: float) -> Prediction:
    """``theory`` with the bed-definition term in its band: where the flow ends is a definition (the DEM's
    velocity creeps on below any bed), and the bed moves α = s/p there and the DEM's holdup and depths
    with it (μ_w is measured above the sliding layer's base, which no bed moves). The theory is solved at
    the α of the shallowest and the deepest creep bed (:func:`analysis.profiles.observables.creep_beds` and y_0) and the DEM
    measured from each; the term is half the change of theory − DEM between them (on the profiles, half
    the change of the theory's profile placed on the DEM's grid). A given α stays fixed.

    Parameters
    ----------
    results : CoarseGrainResults
        The profiles.
    dem : dict
        Their DEM numbers (:func:`analysis.profiles.observables.measure`).
    inputs : dict
        The theory's inputs (:class:`Parameter`).
    theory : Prediction
        The theory at ``inputs``.
    tan_theta, W : float
        The inclination and the gap.

    Returns
    -------
    Prediction
        With the term; ``theory`` unchanged where α is not measured, and with the term named in
        ``band_incomplete`` where a side's full solution fails.
    """
    measured = [k for k in ("alpha",) if inputs[k].source.startswith("measured") and inputs[k].value]
    beds = {k: v for k, v in creep_beds(results.y, results.fields).items() if v is not None}
    if not measured or theory.solution != "full" or not beds or dem.get("bed") is None:
        return theory
    beds[""] = dem["bed"]
    sides = []
    for bed in (min(beds.values()), max(beds.values())):
        at = measure(results.y, results.fields, tan_theta, W, bed=bed)
        given = {"alpha": at.get("alpha")}
        try:
            params = theory_parameters({k: (replace(p, value=given[k]) if k in measured else p)
                                        for k, p in inputs.items()}, W)
            solved = theory_numbers_at(params, tan_theta, True)
        except InvalidParameter:
            solved = None
        # a side unsolved: the band lacks this term, named, so that no verdict counts it as sharp
        if solved is None or solved.solution != "full":
            return replace(theory, band_incomplete=[*theory.band_incomplete, BED_TERM])
        sides.append((bed, at, solved.numbers, solved.profiles))
    (lo_bed, lo_dem, lo_th, lo_prof), (hi_bed, hi_dem, hi_th, hi_prof) = sides
    shifts = {}
    for name in theory.numbers:
        if lo_dem.get(name) is None or hi_dem.get(name) is None:
            continue
        shifts[name] = 0.5 * ((hi_th[name] - hi_dem[name]) - (lo_th[name] - lo_dem[name]))
    on_grid = theory.profiles["y"] + dem["bed"]  # the solution's heights, placed on the DEM's grid
    profile_shifts = {k: 0.5 * (np.interp(on_grid - hi_bed, hi_prof["y"], hi_prof[k], left=np.nan, right=np.nan)
                                - np.interp(on_grid - lo_bed, lo_prof["y"], lo_prof[k], left=np.nan, right=np.nan))
                      for k in PROFILE_FIELDS}
    return with_band_term(theory, BED_TERM, shifts, profile_shifts)


def theory_inputs(results: CoarseGrainResults, dem: dict, errors: dict, e=None, alpha=None, c=None, mu_w=None,
                  e_mapping: str = DEFAULT_MAPPING, collisions: CollisionRecord | None = None) -> dict[str, Parameter]:
    """The theory's e, α, c and μ_w for a DEM case.

    Each given (exact) or from its source with its uncertainty: e mapped, α (s/p at the bed) and μ_w
    (:func:`_wall_friction`: ∫τ_w/∫σ_yy where the walls slide) measured, c the paper's. The sliding layer's numbers
    join ``dem`` and ``errors`` (both updated in place).

    Parameters
    ----------
    results : CoarseGrainResults
    dem : dict
        The case's numbers.
    errors : dict
        Their errors.
    e, alpha, c, mu_w : float, optional
        Given values.
    e_mapping : str, optional
        The restitution mapping.
    collisions : CollisionRecord, optional
        β₀ for the "seed" mapping.

    Returns
    -------
    dict of str to Parameter
    """
    scene = results.meta.scene
    chosen = {"e": Parameter(float(e), "given") if e is not None else particle_restitution(results.meta, e_mapping,
                                                                                             collisions),
              "alpha": _alpha(dem, errors), "c": Parameter(TheoryParameters().c, "the paper's reference value")}
    chosen["mu_w"], sliding, sliding_errors = _wall_friction(results, dem, errors, chosen["e"], scene.tan_theta,
                                                             scene["sidewalls.gap"])
    dem.update(sliding)
    errors.update(sliding_errors)
    for name, given in (("alpha", alpha), ("c", c), ("mu_w", mu_w)):
        if given is not None:
            chosen[name] = Parameter(float(given), "given")
    return chosen


# -- comparisons ---------------------------------------------------------------------------------------
def check_inputs(e=None, alpha=None, c=None, mu_w=None, e_mapping: str = DEFAULT_MAPPING) -> None:
    """Validate given theory parameters up front (one-line errors naming the parameter).

    Each in its range, and a given e and α together leaving a dense layer (k(e) > α). A measured or mapped input
    outside the theory's range is no error of the user's: the report says so (:mod:`analysis.judging.origins`).

    Parameters
    ----------
    e, alpha, c, mu_w : float, optional
        Given theory parameters.
    e_mapping : str, optional
        Must be one of ``MAPPINGS``.

    Raises
    ------
    InvalidParameter
        For an unknown mapping, a parameter out of its range, or e and α leaving no dense layer.
    """
    if e_mapping not in MAPPINGS:
        raise InvalidParameter("e_mapping", e_mapping, "one of " + ", ".join(MAPPINGS))
    if e is not None:
        check_real("e", e, 0.0, 1.0)
    for name, value in (("alpha", alpha), ("c", c), ("mu_w", mu_w)):
        if value is not None:
            check_input(name, value)
    if e is not None and alpha is not None:
        check_dense_layer_exists(TheoryParameters(e=e, alpha=alpha))
