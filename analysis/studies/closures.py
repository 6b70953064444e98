"""Table I of Berzi & Jenkins (2011) tested height by height on coarse-grained DEM profiles.

At every independent point (one per kernel support) of the flowing layer y_0 < y < y_s, with the measured
ν, T, u' = du/dy, p (the trace of the stress over 3: the kinetic theory's isotropic pressure) and s, and
Table I's G(ν) (:mod:`surfaceflow.constitutive`):

* ``equation_of_state`` — p/(ν T) against f₁ = 1 + 2(1 + e)G (Table I: p = 4νGFT, F = (1 + e)/2 + 1/(4G));
  fit: the singularity ν_c of the dense branch G = 0.63 ν/(ν_c − ν), from the points with ν > 0.49, each
  giving ν_c = ν (1 + 0.63/G_DEM) with G_DEM = (p/(νT) − 1)/[2(1 + e)];
* ``viscosity`` — s/u' against η = (8J/5π^½) ν G T^½;
* ``shear_rate`` — u'/T^½ against the energy balance production = dissipation, η u'² = Γ, that is
  (u'/T^½)² L = 15(1 − e²)/(2J) with L = max[1, (c/2) G^{1/3} u'/T^½]: where L > 1 the seed's Eq. (5),
  (u'/T^½)³ = 15(1 − e²)/(J c G^{1/3});
* ``dissipation`` — Γ_DEM = s u' (the production, which the dense layer dissipates where the divergence of
  the energy flux is negligible) against Γ = (12/π^½)(νG/L)(1 − e²)T^{3/2} with L of the measured shear
  rate; fit: c from the points where the measured L_DEM = Γ(L = 1)/Γ_DEM exceeds 1, each giving
  c = 2 L_DEM T^½/(G^{1/3} u').

* ``energy_flux`` — the coarse-grained y-flux of fluctuation energy Q (kinetic + collisional, positive
  upward; profiles coarse-grained with contacts) against Table I's −κ dT/dy with the measured T; fits: the
  share (dQ/dy)/(s u') of the production that the flux divergence takes in the dense layer, and the
  coefficient a of Garzó & Dufty's density-gradient term in Q = −κ dT/dy − a λ dν/dy (0 for Table I's
  flux, 1 with the term that the full solution's ``density_gradient_flux`` switches on).

The two energy-balance relations are tested where ν > 0.49 (the dense layer, where the theory itself
neglects the flux divergence, which the energy flux's fit measures); profiles without contacts hold no
collisional flux, and the energy flux is then untested (``ClosuresRecord.untested`` says so). Where ν ≥ 0.60, Table I's G is undefined: such
points are counted (``outside_range``), never compared.

Statistics: the ratio DEM / Table I at a point and its standard error by the delete-one-block jackknife
over the profiles' blocks (the derivative u' taken on each replicate); Table I's band from e's uncertainty
(a central difference). A point agrees when |ratio − 1| ≤ t σ + z σ_band (t the Student factor at
``CONFIDENCE`` for blocks − 1 degrees of freedom, z = ``THEORY_Z``); a relation agrees when at least
``PROFILE_FRACTION`` of its points do — the profile rule of :mod:`analysis.judging.compare`. Coefficients and fits
are weighted means (weights 1/σ², :func:`analysis.judging.statistics.weighted_mean`) whose standard error is
inflated by the Birge ratio √(χ²/dof) when it exceeds 1 (the scatter about the mean is then larger than the
points' errors).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from surfaceflow.constitutive import (
    G_DENSE_COEFFICIENT,
    NU_SINGULAR,
    NU_SWITCH,
    conductivity,
    correlation_length,
    density_gradient_conductivity,
    dissipation_rate,
    pressure,
    radial_distribution,
    shear_viscosity,
    viscosity_function,
)
from surfaceflow.infra.errors import InputError
from surfaceflow.infra.plotting import new_figure, save_figure
from surfaceflow.parameters import TheoryParameters

from ..criteria import PROFILE_FRACTION, THEORY_Z
from ..judging.compare import independent_points, steady_window
from ..judging.measured import DEFAULT_MAPPING, particle_restitution
from ..judging.origins import outside_range
from ..judging.statistics import student_factor, weighted_mean, with_error
from ..profiles.coarse_grain import CoarseGrainResults
from ..profiles.observables import measure
from ..profiles.order import ordered_heights
from ..records import Parameter
from ..study_records import ClosuresRecord, ClosureTest

#: the relations tested, with what is measured and what Table I gives
RELATIONS = {
    "equation_of_state": ("p / (nu T)", "f1 = 1 + 2 (1 + e) G"),
    "viscosity": ("s / u'", "eta = (8 J / 5 pi^1/2) nu G T^1/2"),
    "shear_rate": ("u' / T^1/2", "(u'/T^1/2)^2 L = 15 (1 - e^2) / (2 J), L = max[1, (c/2) G^1/3 u'/T^1/2]"),
    "dissipation": ("s u' (the production)", "Gamma = (12 / pi^1/2) (nu G / L) (1 - e^2) T^3/2, L of the measured u'"),
    "energy_flux": ("Q (kinetic + collisional flux of fluctuation energy)",
                    "-kappa dT/dy, kappa = (4 / pi^1/2) nu G M T^1/2"),
}
#: relations of the energy balance, tested in the dense layer only
DENSE_ONLY = ("shear_rate", "dissipation")
CLOSURES_FILE = "closures.json"
FIELDS = ("volume_fraction", "velocity_x", "granular_temperature", "pressure", "shear_stress")
#: the profile of the relation that only profiles with contacts hold (:mod:`analysis.profiles.coarse_grain`)
FLUX_FIELD = "energy_flux"


def energy_balance_shear_rate(G, e, c):
    """u'/T^½ at which Table I's production η u'² equals its dissipation Γ.

    √[15(1 − e²)/(2J)] where that leaves L = 1, else the root of Eq. (5), [15(1 − e²)/(J c G^{1/3})]^{1/3}.

    Parameters
    ----------
    G : array_like
    e : float
    c : float

    Returns
    -------
    numpy.ndarray
    """
    G = np.asarray(G, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        J = viscosity_function(e, G)
        short = np.sqrt(7.5 * (1.0 - e * e) / J)
        long = np.cbrt(15.0 * (1.0 - e * e) / (J * c * np.cbrt(G)))
    return np.where(0.5 * c * np.cbrt(G) * short <= 1.0, short, long)


def _table_one(f: dict, y, e: float, c: float) -> dict:
    """Each relation's (DEM value, Table I's value) on the grid, arrays (..., n) for fields (..., n)."""
    nu, T, p, s = f["volume_fraction"], f["granular_temperature"], f["pressure"], f["shear_stress"]
    du = np.gradient(f["velocity_x"], y, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        G = np.where(nu < NU_SINGULAR, radial_distribution(np.clip(nu, 0.0, None)), np.nan)
        root_T = np.sqrt(T)
        p_over_nu_T, production = p / (nu * T), s * du
        L_dem = dissipation_rate(nu, G, e, T, 1.0) / production  # Γ(L = 1) / Γ_DEM
        flux = {}
        if FLUX_FIELD in f:
            Q = f[FLUX_FIELD]
            kappa_term = -conductivity(nu, G, e, T) * np.gradient(T, y, axis=-1)
            # the Garzó–Dufty term −λ dν/dy with the piecewise G of the measured ν (no blend)
            lam_term = -density_gradient_conductivity(nu, G, e, T) * np.gradient(nu, y, axis=-1)
            flux = {"energy_flux": (Q, kappa_term),
                    "divergence_share": (np.gradient(Q, y, axis=-1) / production, None),
                    "flux_residual": (Q - kappa_term, lam_term)}
        return {**flux, "equation_of_state": (p_over_nu_T, pressure(nu, G, e, T) / (nu * T)),
                "viscosity": (s / du, shear_viscosity(nu, G, e, T)),
                "shear_rate": (du / root_T, energy_balance_shear_rate(G, e, c)),
                "dissipation": (production, dissipation_rate(nu, G, e, T, correlation_length(G, du, T, c))),
                "singular_nu": (nu * (1.0 + G_DENSE_COEFFICIENT * 2.0 * (1.0 + e) / (p_over_nu_T - 1.0)), None),
                "c": (2.0 * L_dem * root_T / (np.cbrt(G) * du), None),
                "L": (L_dem, None)}


def _jackknife(blocks: dict, y, e, c) -> list[dict]:
    """:func:`_table_one` of each delete-one-block mean of the profiles."""
    n = next(iter(blocks.values())).shape[0]
    total = {k: v.sum(axis=0) for k, v in blocks.items()}
    return [_table_one({k: (total[k] - blocks[k][i]) / (n - 1) for k in blocks}, y, e, c) for i in range(n)]


def _jackknife_stderr(values: np.ndarray) -> np.ndarray:
    """√[(n − 1)/n Σ (θ_i − θ̄)²] over axis 0 of the replicates θ_i, (n, m) → (m,)."""
    n = values.shape[0]
    with np.errstate(invalid="ignore"):
        return np.sqrt((n - 1) / n * np.sum((values - values.mean(axis=0)) ** 2, axis=0))


def _mean(values, stderr) -> tuple[float | None, float | None]:
    """(the weighted mean of the points with a value and an error, its Birge-inflated standard error):
    :func:`analysis.judging.statistics.weighted_mean`; (None, None) without points."""
    fit = weighted_mean(values, stderr)
    return (None, None) if fit is None else (float(fit.coefficients[0]), float(fit.stderr[0]))


def closure_tests(results: CoarseGrainResults, e: Parameter, c: float | None = None) -> ClosuresRecord:
    """Table I against a set of profiles, relation by relation (module docstring).

    Parameters
    ----------
    results : CoarseGrainResults
        The profiles, with per-block fields in at least three blocks.
    e : Parameter
        The theory's e; its uncertainty gives Table I's band.
    c : float, optional
        The correlation length's coefficient (default: the paper's).

    Returns
    -------
    ClosuresRecord

    Raises
    ------
    InputError
        Without e, without the blocks the jackknife needs, or without a flowing layer; an e outside the
        theory's (0, 1), as a mapping may give it (elastic spheres map to e = 1), worded by its origin
        (:mod:`analysis.judging.origins`).
    """
    if e.value is None:
        raise InputError(f"e: no effective restitution ({e.source}); give e explicitly", field="e")
    outside = outside_range({"e": e}, ("e",))
    if outside is not None:
        raise InputError(f"e: {outside}; give e explicitly", field="e")
    c = TheoryParameters().c if c is None else float(c)
    if results.meta.blocks < 3 or not all(k in results.blocks for k in FIELDS):
        raise InputError(f"{results.meta.source}: the closures need per-block profiles of {', '.join(FIELDS)} in "
                         f"at least 3 blocks (got {results.meta.blocks})", field="blocks")
    scene = results.meta.scene
    y = results.y
    dem = measure(y, results.fields, scene.tan_theta, scene["sidewalls.gap"])
    if dem.get("bed") is None:
        raise InputError(f"{results.meta.source}: no flowing layer (no bed below the free surface)", field="profiles")
    steady = steady_window(results)
    central = _table_one(results.fields, y, e.value, c)
    used = FIELDS + ((FLUX_FIELD,) if FLUX_FIELD in results.blocks else ())
    replicates = _jackknife({k: results.blocks[k] for k in used}, y, e.value, c)
    de = e.uncertainty or 0.0
    shifted = ((_table_one(results.fields, y, min(e.value + de, 1.0), c), _table_one(results.fields, y, e.value - de, c))
               if de > 0 else None)
    flowing = (y > dem["bed"]) & (y < dem["surface"]) & independent_points(y, results.meta)
    crystal = ordered_heights(results.fields)
    nu, T = results.fields["volume_fraction"], results.fields["granular_temperature"]
    t = student_factor(results.meta.blocks - 1)
    relations = {}
    for name, (measured_as, formula) in RELATIONS.items():
        if name not in central:
            continue
        here = flowing & (nu > NU_SWITCH) if name in DENSE_ONLY else flowing
        measured, theory = central[name]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = measured / theory
            ratio_err = _jackknife_stderr(np.array([r[name][0] / r[name][1] for r in replicates]))
            band = (np.abs(shifted[0][name][1] - shifted[1][name][1]) / 2.0 if shifted else np.zeros_like(y))
            relative_band = np.nan_to_num(band / np.abs(theory))
        outside = here & (nu >= NU_SINGULAR)
        ok = here & with_error(ratio, ratio_err) & ~outside
        within = np.abs(ratio - 1.0) <= t * ratio_err + THEORY_Z * relative_band
        points = int(ok.sum())
        fraction = float(np.sum(within & ok) / points) if points else None
        verdict = ("not comparable" if not points else "not steady" if not steady.steady else
                   "agree" if fraction >= PROFILE_FRACTION else "disagree")
        coefficient, coefficient_err = _mean(ratio[ok], ratio_err[ok])
        relations[name] = ClosureTest(
            name=name, formula=formula, measured_as=measured_as, points=points, outside_range=int(outside.sum()),
            coefficient=coefficient, coefficient_stderr=coefficient_err,
            rms_misfit=float(np.sqrt(np.mean((ratio[ok] - 1.0) ** 2))) if points else None,
            ratio_range=[float(ratio[ok].min()), float(ratio[ok].max())] if points else [None, None],
            fraction_within=fraction, verdict=verdict,
            nu_range=[float(nu[ok].min()), float(nu[ok].max())] if points else [None, None],
            T_range=[float(T[ok].min()), float(T[ok].max())] if points else [None, None],
            fit=_fit(name, central, replicates, ok, nu),
            note=_note(name, points, int(outside.sum()), None if crystal is None else int(np.sum(crystal & ok))),
            y=y[ok].tolist(), nu=nu[ok].tolist(), dem=measured[ok].tolist(),
            dem_stderr=(ratio_err * np.abs(theory))[ok].tolist(), theory=theory[ok].tolist(), theory_band=band[ok].tolist(),
            ordered=None if crystal is None else int(np.sum(crystal & ok)))
    return ClosuresRecord(
        scene=scene.name, scene_hash=scene.scene_hash(), e=e,
        c=Parameter(c, "the paper's reference value" if c == TheoryParameters().c else "given"),
        bed=float(dem["bed"]), surface=float(dem["surface"]), blocks=int(results.meta.blocks),
        steady=steady.verdict, relations=relations,
        untested={} if "energy_flux" in relations else {
            "energy_flux": "Q = -kappa dT/dy needs the collisional flux of fluctuation energy, which profiles "
                           "coarse-grained without contacts do not hold"})


def closures(results: CoarseGrainResults, e: float | None = None, c: float | None = None,
             e_mapping: str = DEFAULT_MAPPING, collisions=None) -> ClosuresRecord:
    """:func:`closure_tests` with e given (exact) or mapped from the particles as ``compare`` maps it.

    Parameters
    ----------
    results : CoarseGrainResults
    e : float, optional
        Given e (exact).
    c : float, optional
    e_mapping : str, optional
        The mapping of the particles' restitution and friction to e.
    collisions : CollisionRecord, optional
        β₀ for "seed".

    Returns
    -------
    ClosuresRecord
    """
    chosen = (Parameter(float(e), "given") if e is not None else
              particle_restitution(results.meta, e_mapping, collisions))
    return closure_tests(results, chosen, c)


def _fit(name: str, central: dict, replicates: list[dict], ok, nu) -> dict:
    """A relation's own constants: ν_c of G from the dense points of the equation of state, c of L from
    the points of the dissipation where L_DEM > 1, and with the energy flux the share (dQ/dy)/(s u') of
    the production that its divergence takes in the dense layer (which Eq. 5 and the dissipation test
    neglect)."""
    if name == "equation_of_state":
        key, use = "singular_nu", ok & (nu > NU_SWITCH)
    elif name == "dissipation":
        key, use = "c", ok & (central["L"][0] > 1.0)
    elif name == "energy_flux":
        key, use = "divergence_share", ok & (nu > NU_SWITCH)
    else:
        return {}
    values = central[key][0]
    errors = _jackknife_stderr(np.array([r[key][0] for r in replicates]))
    mean, error = _mean(values[use], errors[use])
    fit = {key: mean, f"{key}_stderr": error, "points": float(use.sum())}
    if name == "energy_flux":
        fit.update(_garzo_dufty_fit(central, replicates, ok))
    return fit


def _garzo_dufty_fit(central: dict, replicates: list[dict], ok) -> dict:
    """The coefficient a of Q_DEM = −κ T' − a λ ν' (0: Table I's flux, 1: with Garzó & Dufty's
    density-gradient term): weighted least squares of the residual Q_DEM + κ T' on −λ ν' over the
    points ``ok`` (weights 1/σ² of the residual), its standard error by the jackknife of a itself."""
    residual, term = central["flux_residual"]
    sigma = _jackknife_stderr(np.array([r["flux_residual"][0] for r in replicates]))
    use = ok & np.isfinite(residual) & np.isfinite(term) & np.isfinite(sigma) & (sigma > 0)
    if use.sum() < 2:
        return {"garzo_dufty": None, "garzo_dufty_stderr": None}
    w = 1.0 / sigma[use] ** 2

    def slope(r, g):
        return float(np.sum(w * r[use] * g[use]) / np.sum(w * g[use] ** 2))

    a = slope(residual, term)
    jack = np.array([slope(*r["flux_residual"]) for r in replicates])
    return {"garzo_dufty": a, "garzo_dufty_stderr": float(_jackknife_stderr(jack[:, None])[0])}


def _note(name: str, points: int, outside: int, ordered: int | None) -> str:
    where = "flowing-layer points with nu > 0.49 (the dense layer)" if name in DENSE_ONLY else "flowing-layer points"
    text = f"{points} independent {where}"
    if outside:
        text += f"; {outside} more at nu >= {NU_SINGULAR:g}, where Table I's G is undefined"
    if ordered:
        text += f"; {ordered} of them in ordered layers, where Table I is tested on a crystal, not a fluid"
    return text


def write_closures(record: ClosuresRecord, directory) -> list[str]:
    """Write ``closures.json`` and one figure per relation in ``directory``.

    The figures are ``closure_<name>.png``: DEM and Table I against ν.

    Parameters
    ----------
    record : ClosuresRecord
    directory : str or path-like
        Created if missing.

    Returns
    -------
    list of str
        The names written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    record.write(directory / CLOSURES_FILE)
    names = [CLOSURES_FILE]
    for name, test in record.relations.items():
        fig, ax = new_figure(1, 1, figsize=(5.0, 3.8))
        nu = np.asarray(test.nu, float)
        dem, err = np.asarray(test.dem, float), np.asarray(test.dem_stderr, float)
        theory, band = np.asarray(test.theory, float), np.asarray(test.theory_band, float)
        ax.errorbar(nu, dem, yerr=err, fmt="o", ms=3, label=f"DEM: {test.measured_as}")
        ax.errorbar(nu, theory, yerr=THEORY_Z * band, fmt="s", ms=3, mfc="none", label="Table I")
        ax.set_xlabel("volume fraction ν")
        if np.all(dem > 0) and np.all(theory > 0):
            ax.set_yscale("log")
        coefficient = "—" if test.coefficient is None else f"{test.coefficient:.3g} ± {test.coefficient_stderr:.2g}"
        ax.set_title(f"{name}: DEM / Table I = {coefficient} ({test.verdict})", fontsize=9)
        ax.legend(fontsize=7)
        save_figure(fig, directory / f"closure_{name}.png")
        names.append(f"closure_{name}.png")
    return names


def markdown_lines(record: ClosuresRecord) -> list[str]:
    """The closures section of a report: one row per relation.

    Parameters
    ----------
    record : ClosuresRecord

    Returns
    -------
    list of str
    """
    lines = ["## Table I, height by height", "",
             f"e = {record.e.value:.3f} ({record.e.source}), c = {record.c.value:g}; flowing layer "
             f"{record.bed:.1f} < y < {record.surface:.1f} d, {record.blocks} blocks (`closures.json`, "
             "`closure_*.png`).", "",
             "| relation | DEM | Table I | DEM / Table I: mean, range | rms misfit | points within | ν range | fit | verdict |",
             "|---|---|---|---|---|---|---|---|---|"]
    for test in record.relations.values():
        coefficient = "—" if test.coefficient is None else (
            f"{test.coefficient:.3g} ± {test.coefficient_stderr:.2g}, {test.ratio_range[0]:.2g}–{test.ratio_range[1]:.2g}")
        fraction = "—" if test.fraction_within is None else f"{test.fraction_within:.0%} of {test.points}"
        span = "—" if test.nu_range[0] is None else f"{test.nu_range[0]:.2f}–{test.nu_range[1]:.2f}"
        fit = ", ".join(f"{k} = {v:.3g} ± {test.fit[k + '_stderr']:.2g}" for k, v in test.fit.items()
                        if not k.endswith("_stderr") and k != "points" and v is not None) or "—"
        misfit = "—" if test.rms_misfit is None else f"{test.rms_misfit:.2g}"
        lines.append(f"| {test.name} | {test.measured_as} | {test.formula} | {coefficient} | {misfit} | {fraction} | "
                     f"{span} | {fit} | {test.verdict} |")
        if test.outside_range or test.ordered:
            lines.append(f"| | {test.note} | | | | | | | |")
    lines += [""] + [f"Not tested: {k} — {v}." for k, v in record.untested.items()] + [""]
    return lines
