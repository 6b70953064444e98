"""The sidewall friction law measured on the particles and fed back into the theory.

Measured: at every independent height (one per kernel support) of the flowing layer, the theory's domain
between the bed y₀ and the free surface (below y₀ the pile creeps and its wall friction is partly static,
not a function of the flow), where the walls carry a normal stress, the mobilised fraction τ_w/(σ_w μ_max) of the
particle–wall coefficient μ_max against ξ = u/T^½, the theory's own variables
(:mod:`surfaceflow.wall_law`); the law 1 − exp(−(ξ/ξ₀)^n) fitted by weighted least squares (weights
1/σ² from the profiles' standard errors; ξ taken as exact) with its covariance, inflated by the Birge ratio
√(χ²/dof) when above 1; the same law is fitted against the contact points' slip over T^½ (Artoni &
Richard's variable) for its χ²/dof only, to say which of the two orders the data better. The Janssen ratio K = ∫σ_w/∫σ_yy above the bed converts it to the theory's p.

Fed back: the full solution with the measured inputs of ``compare`` (e mapped, α and the constant
μ_w = ∫τ_w/∫σ_yy measured) and again with μ_w replaced by the law K μ_max [1 − exp(−(ξ/ξ₀)^n)]
(:func:`surfaceflow.full.solve_with_wall_law`), each compared with the DEM's numbers (holdup, flow rate,
surface velocity, depths) under the verdict rule of :mod:`analysis.judging.compare`, with bands by central
differences: α and μ_w for the constant, α, ξ₀ and n for the law.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import curve_fit
from scipy.stats import chi2 as chi2_distribution

from surfaceflow.analytical import solve_analytical
from surfaceflow.full import solve_full, solve_with_wall_law
from surfaceflow.infra.errors import InputError, InvalidParameter
from surfaceflow.infra.plotting import new_figure, save_figure
from surfaceflow.parameters import TheoryParameters, internal_parameters
from surfaceflow.wall_law import WallFrictionLaw, mobilised_fraction

from ..judging.compare import independent_points, integrated_verdict, steady_window
from ..judging.measured import COMPARED, DEFAULT_MAPPING, series_errors, theory_inputs
from ..judging.origins import not_applicable
from ..judging.propagation import propagate
from ..judging.statistics import variance_inflation
from ..judging.theory_numbers import full_numbers
from ..markdown import fmt, write_with_markdown
from ..profiles.coarse_grain import CoarseGrainResults
from ..profiles.observables import measure
from ..profiles.profile_file import read_profiles
from ..study_records import CampaignWallLawRecord, WallLawComparison, WallLawFit, WallLawRecord
from .calibration_cases import excluded_lines, excluded_summary, steady_cases

WALL_LAW_FILE = "wall_law.json"


def _fit(x, y, s):
    """((ξ₀, n), their covariance inflated by the Birge ratio, χ²/dof) of the mobilised fraction y ± s against x:
    the inflation :func:`analysis.judging.statistics.variance_inflation`'s, χ²/dof NaN without degrees of freedom."""
    (xi_0, n), cov = curve_fit(mobilised_fraction, x, y, p0=(float(np.median(x)), 1.0), sigma=s, absolute_sigma=True,
                               bounds=((1e-6, 0.05), (1e4, 20.0)))
    dof = x.size - 2
    chi2 = float(np.sum(((y - mobilised_fraction(x, xi_0, n)) / s) ** 2))
    return (xi_0, n), cov * variance_inflation(chi2, dof), chi2 / dof if dof > 0 else math.nan


def fit_wall_law(results: CoarseGrainResults) -> WallLawFit:
    """The law of the module docstring fitted to one set of profiles.

    Parameters
    ----------
    results : CoarseGrainResults

    Returns
    -------
    WallLawFit
        ``success`` False, with the reason, where the profiles have no walls or too few points.
    """
    scene = results.meta.scene
    mu_max = scene.wall_friction
    f, err = results.fields, results.stderr
    if not mu_max or "wall_friction" not in f:
        return WallLawFit.failed("no frictional sidewalls with wall forces in these profiles", mu_max)
    dem = measure(results.y, f, scene.tan_theta, scene["sidewalls.gap"])
    if dem.get("bed") is None or dem.get("janssen_ratio") is None:
        return WallLawFit.failed("no free surface or no bed in these profiles", mu_max)
    u, T = f["velocity_x"], f["granular_temperature"]
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = u / np.sqrt(T)
        m, sm = f["wall_friction"] / mu_max, err["wall_friction"] / mu_max
    use = ((results.y > dem["bed"]) & (results.y < dem["surface"]) & independent_points(results.y, results.meta)
           & (u > 0) & (T > 0) & (f["wall_normal_stress"] > 0) & np.isfinite(xi) & np.isfinite(m) & np.isfinite(sm)
           & (sm > 0))
    points = int(use.sum())
    if points < 4:
        return WallLawFit.failed(f"{points} usable heights: too few to fit a two-parameter law", mu_max)
    x, y, s = xi[use], m[use], sm[use]
    try:
        (xi_0, n), cov, chi2 = _fit(x, y, s)
    except (RuntimeError, ValueError) as exc:
        return WallLawFit.failed(f"the fit did not converge: {exc}", mu_max)
    # the same law against the contact points' sliding velocity (Artoni & Richard's variable), for comparison
    with np.errstate(divide="ignore", invalid="ignore"):
        xi_slip = f["wall_contact_slip_velocity"] / np.sqrt(T)
    both = use & np.isfinite(xi_slip) & (xi_slip > 0)
    try:
        slip_chi2 = _fit(xi_slip[both], m[both], sm[both])[2] if both.sum() > 3 else None
    except (RuntimeError, ValueError):
        slip_chi2 = None
    errors = series_errors(results)
    janssen_se = errors["janssen_ratio"].stderr if "janssen_ratio" in errors else 0.0
    return WallLawFit(
        success=True, message=f"fitted on {points} independent heights, xi = {x.min():.3g}..{x.max():.3g}",
        mu_max=float(mu_max), xi_0=float(xi_0), xi_0_stderr=float(math.sqrt(cov[0, 0])), n=float(n),
        n_stderr=float(math.sqrt(cov[1, 1])), correlation=float(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])),
        chi2_per_dof=chi2, slip_chi2_per_dof=slip_chi2, points=points, janssen=float(dem["janssen_ratio"]),
        janssen_stderr=float(janssen_se),
        xi=x.tolist(), mobilised=y.tolist(), mobilised_stderr=s.tolist())


def _solve(params, tan_theta, law: WallFrictionLaw | None, start=None):
    """The full solution with the constant μ_w of ``params`` (law None) or with ``law`` from ``start``."""
    if law is None:
        return solve_full(params, tan_theta, guess=start)
    return solve_with_wall_law(params, tan_theta, law, start)


def law_shape_axes(xi_0_stderr: float, n_stderr: float, correlation: float) -> list[tuple[float, np.ndarray]]:
    """The principal axes of the covariance C of the law's ξ₀ and n.

    C = Σ_k σ_k² v_k v_kᵀ: shifting along each axis by ±σ_k and adding the squared central differences gives a band
    gᵀ C g for a response g to first order, the correlation of ξ₀ and n included (shifting each alone would count
    their shared error twice when they are correlated).

    Parameters
    ----------
    xi_0_stderr : float
    n_stderr : float
    correlation : float
        The correlation of ξ₀ and n.

    Returns
    -------
    list of tuple of (float, numpy.ndarray)
        [(σ_k, unit vector v_k)].
    """
    c = correlation * xi_0_stderr * n_stderr
    values, vectors = np.linalg.eigh(np.array([[xi_0_stderr ** 2, c], [c, n_stderr ** 2]]))
    return [(float(math.sqrt(max(v, 0.0))), vectors[:, k]) for k, v in enumerate(values)]


def _numbers_and_band(params, tan_theta, law, start, shifts: dict):
    """(numbers, band, message, solution) of one theory; ``shifts``: name → (σ, function(params, law, delta) →
    (params, law)) of the inputs its band propagates (:func:`analysis.judging.propagation.propagate`: central
    differences, one-sided where a shifted solve fails on one side; an input failing on both is named in the
    message). Without a converged central solution: (None, {}, why, None)."""
    sol = _solve(params, tan_theta, law, start)
    if not sol.success:
        return None, {}, f"the full solution did not converge (status {sol.status}: {sol.message})", None
    central = full_numbers(sol)

    def evaluate(name, delta):
        try:
            p, lw = shifts[name][1](params, law, delta)
        except InvalidParameter:  # the shifted input leaves the theory's range (e.g. mu_w - sigma <= 0)
            return None
        shifted = _solve(p, tan_theta, lw, sol)
        return full_numbers(shifted) if shifted.success else None

    band = propagate(evaluate, {name: sigma for name, (sigma, _) in shifts.items()}, central)
    return central, band.band(central), band.message, sol


def _comparisons(dem: dict, errors: dict, numbers: dict | None, band: dict) -> list[WallLawComparison]:
    out = []
    for name in COMPARED:
        theory = None if numbers is None else numbers.get(name)
        verdict, bound = integrated_verdict(dem.get(name), errors.get(name), theory, band.get(name))
        error = errors.get(name)
        out.append(WallLawComparison(name=name, dem=dem.get(name), dem_stderr=error.stderr if error else None,
                                     theory=theory, theory_band=band.get(name), bound=bound, verdict=verdict))
    return out


def wall_law_study(results: CoarseGrainResults, e=None, e_mapping: str = DEFAULT_MAPPING,
                   collisions=None, law_fit: WallLawFit | None = None, law_source: str = "",
                   own_fit: WallLawFit | None = None) -> WallLawRecord:
    """The law fitted to ``results`` and the theory with the constant μ_w and with the law, against the DEM.

    Parameters
    ----------
    results : CoarseGrainResults
    e : float, optional
        Given e.
    e_mapping : str, optional
    collisions : CollisionRecord, optional
    law_fit : WallLawFit, optional
        (e.g. :func:`pooled_fit` of a campaign) gives the law's ξ₀ and n and their errors instead of the case's own
        fit; μ_max and K stay the case's own.
    law_source : str, optional
        Names ``law_fit``.
    own_fit : WallLawFit, optional
        :func:`fit_wall_law` of ``results`` when the caller has made it already.

    Returns
    -------
    WallLawRecord
    """
    scene = results.meta.scene
    tan_theta, W = scene.tan_theta, scene["sidewalls.gap"]
    dem = measure(results.y, results.fields, tan_theta, W)
    errors = series_errors(results)
    inputs = theory_inputs(results, dem, errors, e=e, e_mapping=e_mapping, collisions=collisions)
    fit = own_fit if own_fit is not None else fit_wall_law(results)
    steady = steady_window(results).verdict
    missing = [k for k, v in inputs.items() if v.value is None]
    if missing or not fit.success:
        why = fit.message if not fit.success else f"no {', '.join(missing)}: {inputs[missing[0]].source}"
        return WallLawRecord(scene=scene.name, scene_hash=scene.scene_hash(), steady=steady, fit=fit, inputs=inputs,
                             constant=[], law=[], constant_message=why, law_message=why)
    try:
        params = TheoryParameters(e=inputs["e"].value, alpha=inputs["alpha"].value, c=inputs["c"].value,
                                  mu_w=inputs["mu_w"].value, W=W)
        solve_analytical(params, [tan_theta])  # refuses the inputs the theory does not apply to (k <= alpha)
    except InvalidParameter as exc:  # a measured input outside the theory's ranges is a finding, not the user's fault
        why = f"the theory does not apply: {not_applicable(inputs, exc)}"
        return WallLawRecord(scene=scene.name, scene_hash=scene.scene_hash(), steady=steady, fit=fit, inputs=inputs,
                             constant=[], law=[], constant_message=why, law_message=why)
    shape = law_fit if law_fit is not None else fit
    law = WallFrictionLaw(fit.mu_max, shape.xi_0, shape.n, fit.janssen)
    source = law_source if law_fit is not None else "fitted on this case"

    def alpha(p, lw, d):
        return internal_parameters(p, "the wall-law study's band", alpha=p.alpha + d), lw

    def mu_w(p, lw, d):
        return internal_parameters(p, "the wall-law study's band", mu_w=p.mu_w + d), lw

    def along(direction):
        def shift(p, lw, d):
            return p, replace(lw, xi_0=max(lw.xi_0 + d * direction[0], 1e-6), n=max(lw.n + d * direction[1], 0.05))
        return shift

    law_axes = {f"xi_0 and n (axis {k + 1})": (sigma, along(direction))
                for k, (sigma, direction) in enumerate(law_shape_axes(shape.xi_0_stderr, shape.n_stderr,
                                                                       shape.correlation))}
    constant, c_band, c_message, c_sol = _numbers_and_band(
        params, tan_theta, None, None, {"alpha": (inputs["alpha"].uncertainty, alpha),
                                        "mu_w": (inputs["mu_w"].uncertainty, mu_w)})
    if c_sol is None:
        return WallLawRecord(scene=scene.name, scene_hash=scene.scene_hash(), steady=steady, fit=fit, inputs=inputs,
                             constant=_comparisons(dem, errors, None, {}), law=_comparisons(dem, errors, None, {}),
                             constant_message=c_message, law_message="no constant-friction solution to start from")
    with_law, l_band, l_message, _ = _numbers_and_band(
        params, tan_theta, law, c_sol, {"alpha": (inputs["alpha"].uncertainty, alpha), **law_axes})
    verdicts = (_comparisons(dem, errors, constant, c_band), _comparisons(dem, errors, with_law, l_band))
    if steady != "steady":  # a drifting window gets no verdict
        verdicts = tuple([c.replace(verdict="not steady") for c in side] for side in verdicts)
    return WallLawRecord(scene=scene.name, scene_hash=scene.scene_hash(), steady=steady, fit=fit, inputs=inputs,
                         constant=verdicts[0], law=verdicts[1], constant_message=c_message, law_message=l_message,
                         law_source=source)


def pooled_fit(fits: list[WallLawFit]) -> WallLawFit:
    """One law for several cases: the points of every successful fit in ``fits`` fitted at once (:func:`_fit`).

    Parameters
    ----------
    fits : list of WallLawFit
        Their points (ξ, mobilised fraction ± σ) are pooled.

    Returns
    -------
    WallLawFit
        ``mu_max`` is the cases' common one (None if they differ; the fractions are each case's own), ``janssen``
        None (each case keeps its K). Failed where no case has a fitted law.
    """
    good = [f for f in fits if f.success]
    if not good:
        return WallLawFit.failed("no case with a fitted wall law", None)
    x, y, s = (np.concatenate([np.asarray(getattr(f, k), float) for f in good])
               for k in ("xi", "mobilised", "mobilised_stderr"))
    mu = {f.mu_max for f in good}
    try:
        (xi_0, n), cov, chi2 = _fit(x, y, s)
    except (RuntimeError, ValueError) as exc:
        return WallLawFit.failed(f"the pooled fit did not converge: {exc}", None)
    if not np.all(np.isfinite(cov)) or not math.isfinite(chi2):
        return WallLawFit.failed(f"the pooled points do not determine xi_0 and n ({x.size} heights, xi = "
                                 f"{x.min():.3g}..{x.max():.3g})", None)
    p_value = float(chi2_distribution.sf(chi2 * (x.size - 2), x.size - 2))
    consistent = ("the cases are consistent with one law" if p_value >= 0.05 else
                  f"one law does not fit every case within the errors (p = {p_value:.2g})")
    return WallLawFit(
        success=True, message=f"fitted on {x.size} heights of {len(good)} case(s), xi = {x.min():.3g}..{x.max():.3g}; "
                              f"{consistent}",
        mu_max=mu.pop() if len(mu) == 1 else None, xi_0=float(xi_0), xi_0_stderr=float(math.sqrt(cov[0, 0])),
        n=float(n), n_stderr=float(math.sqrt(cov[1, 1])),
        correlation=float(cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])), chi2_per_dof=chi2, points=int(x.size),
        xi=x.tolist(), mobilised=y.tolist(), mobilised_stderr=s.tolist())


def chi2_per_point(fit: WallLawFit, xi_0: float, n: float) -> float | None:
    """χ²/N of a case's points under the law (ξ₀, n) fitted elsewhere (no parameter of its own).

    Parameters
    ----------
    fit : WallLawFit
        The case's fit.
    xi_0 : float
    n : float

    Returns
    -------
    float or None
        None where the case's fit failed.
    """
    if not fit.success:
        return None
    y, s = np.asarray(fit.mobilised), np.asarray(fit.mobilised_stderr)
    return float(np.mean(((y - mobilised_fraction(np.asarray(fit.xi), xi_0, n)) / s) ** 2))


def campaign_wall_law(campaign, root) -> CampaignWallLawRecord:
    """One law for every done, steady case of a campaign directory, then each case's theory with it.

    Reads ``profiles.h5`` and ``report.json`` of each case; its theory takes its own μ_max, K and measured inputs,
    e from its report.

    Parameters
    ----------
    campaign : Campaign
    root : str or path-like

    Returns
    -------
    CampaignWallLawRecord

    Raises
    ------
    InputError
        Where no pooled law can be fitted (naming the cases excluded).
    """
    root = Path(root)
    chosen, excluded = steady_cases(campaign, root)
    studied = {}
    for case, report in chosen:
        path = root / case.directory / "profiles.h5"
        if not path.exists():
            excluded[case.label] = "no profiles.h5"
            continue
        e = report.parameters["e"].value if "e" in report.parameters else None
        if e is None:
            excluded[case.label] = "no effective restitution e in its report"
            continue
        try:
            results = read_profiles(path)
        except InputError as exc:
            excluded[case.label] = f"profiles.h5 unreadable: {exc}"
            continue
        fit = fit_wall_law(results)
        if not fit.success:
            excluded[case.label] = f"no wall law: {fit.message}"
            continue
        studied[case.label] = (results, fit, e)
    pooled = pooled_fit([fit for _, fit, _ in studied.values()])
    if not pooled.success:
        raise InputError(f"campaign {campaign.name!r}: {pooled.message}{excluded_summary(excluded)}", field="cases")
    source = f"fitted to campaign {campaign.name} ({pooled.message})"
    cases = {label: wall_law_study(results, e=e, law_fit=pooled, law_source=source, own_fit=fit)
             for label, (results, fit, e) in studied.items()}
    chi2 = {label: chi2_per_point(fit, pooled.xi_0, pooled.n) for label, (_, fit, _) in studied.items()}
    return CampaignWallLawRecord(campaign=campaign.name, pooled=pooled, cases=cases, chi2_per_dof=chi2,
                                 excluded=excluded)


def write_campaign_wall_law(record: CampaignWallLawRecord, directory) -> list[str]:
    """Write campaign_wall_law.json, .md and .png in ``directory``, atomically.

    The figure shows every case's points and the pooled law.

    Parameters
    ----------
    record : CampaignWallLawRecord
    directory : str or path-like

    Returns
    -------
    list of str
        The names written.
    """
    directory = Path(directory)
    written = write_with_markdown(record, directory, "campaign_wall_law", "\n".join(campaign_markdown_lines(record)))
    fig, ax = new_figure(figsize=(6.0, 4.2))
    for label, case in record.cases.items():
        f = case.fit
        ax.errorbar(f.xi, f.mobilised, yerr=2 * np.asarray(f.mobilised_stderr), fmt="o", ms=3, label=label)
    p = record.pooled
    line = np.geomspace(max(min(p.xi), 1e-3), max(p.xi), 200)
    ax.plot(line, mobilised_fraction(line, p.xi_0, p.n), "k-",
            label=f"pooled: ξ₀ = {p.xi_0:.3g}, n = {p.n:.2g}, χ²/dof = {p.chi2_per_dof:.2g}")
    ax.set_xscale("log")
    ax.set_xlabel("ξ = u / T^½")
    ax.set_ylabel("mobilised fraction of the particle–wall friction")
    ax.set_title(f"campaign {record.campaign}: one sidewall friction law", fontsize=9)
    ax.legend(fontsize=6)
    save_figure(fig, directory / "campaign_wall_law.png")
    return [*written, "campaign_wall_law.png"]


def campaign_markdown_lines(record: CampaignWallLawRecord) -> list[str]:
    """campaign_wall_law.md.

    The pooled law, each case's own law and χ² under the pooled one, and each case's verdicts with the constant μ_w
    and with the pooled law.

    Parameters
    ----------
    record : CampaignWallLawRecord

    Returns
    -------
    list of str
    """
    p = record.pooled
    lines = [f"# One sidewall friction law for campaign {record.campaign}", "",
             f"τ_w/σ_w = μ_max [1 − exp(−(ξ/ξ₀)^n)], ξ = u/T^½, {p.message}: ξ₀ = {p.xi_0:.3g} ± {p.xi_0_stderr:.2g}, "
             f"n = {p.n:.3g} ± {p.n_stderr:.2g} (correlation {p.correlation:.2f}), χ²/dof = {p.chi2_per_dof:.3g}.", "",
             "| case | own ξ₀ | own n | own χ²/dof | χ²/N under the pooled law | q DEM | constant μ_w | verdict | "
             "pooled law | verdict | agreements (constant, law) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    totals = [0, 0, 0]
    for label, case in record.cases.items():
        f = case.fit
        q = {c.name: c for c in case.constant}.get("flow_rate"), {c.name: c for c in case.law}.get("flow_rate")
        agree = [sum(c.verdict == "agree" for c in side) for side in (case.constant, case.law)]
        totals = [totals[0] + agree[0], totals[1] + agree[1], totals[2] + len(case.constant)]
        lines.append(f"| {label} | {f.xi_0:.3g} ± {f.xi_0_stderr:.2g} | {f.n:.3g} ± {f.n_stderr:.2g} | "
                     f"{f.chi2_per_dof:.3g} | {fmt(record.chi2_per_dof[label], 2)} | {fmt(q[0] and q[0].dem, 2)} | "
                     f"{fmt(q[0] and q[0].theory, 2)} | {q[0].verdict if q[0] else '—'} | {fmt(q[1] and q[1].theory, 2)} | "
                     f"{q[1].verdict if q[1] else '—'} | {agree[0]}, {agree[1]} of {len(case.constant)} |")
    lines += ["", f"In all: {totals[0]} of {totals[2]} numbers agree with the constant μ_w, {totals[1]} with the pooled "
                  "law (holdup, q, surface velocity and depths of every case)."]
    return lines + excluded_lines(record.excluded)


def write_wall_law(record: WallLawRecord, directory) -> list[str]:
    """Write ``wall_law.json`` and ``wall_law.png`` (the mobilised friction against ξ with the fitted law).

    Parameters
    ----------
    record : WallLawRecord
    directory : str or path-like

    Returns
    -------
    list of str
        The names written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    record.write(directory / WALL_LAW_FILE)
    fit = record.fit
    fig, ax = new_figure(figsize=(5.5, 4.0))
    if fit.success:
        xi = np.asarray(fit.xi)
        ax.errorbar(xi, fit.mobilised, yerr=2 * np.asarray(fit.mobilised_stderr), fmt="o", ms=3, label="DEM τ_w/(σ_w μ_max) ± 2σ")
        line = np.geomspace(max(xi.min(), 1e-3), xi.max(), 200)
        ax.plot(line, mobilised_fraction(line, fit.xi_0, fit.n), "k-",
                label=f"1 − exp(−(ξ/{fit.xi_0:.3g})^{fit.n:.2g}), χ²/dof = {fit.chi2_per_dof:.2g}")
        ax.set_xscale("log")
        ax.legend(fontsize=7)
    ax.set_xlabel("ξ = u / T^½")
    ax.set_ylabel("mobilised fraction of the particle–wall friction")
    ax.set_title(f"scene {record.scene}: sidewall friction law" + ("" if fit.success else f" ({fit.message})"), fontsize=9)
    save_figure(fig, directory / "wall_law.png")
    return [WALL_LAW_FILE, "wall_law.png"]


def markdown_lines(record: WallLawRecord) -> list[str]:
    """The wall-law section of a report.

    Parameters
    ----------
    record : WallLawRecord

    Returns
    -------
    list of str
    """
    fit = record.fit
    lines = ["## The sidewall friction law, measured and fed back into the theory", ""]
    if not fit.success:
        return lines + [f"No law: {fit.message}.", ""]
    lines += [f"τ_w/σ_w = μ_max [1 − exp(−(ξ/ξ₀)^n)], ξ = u/T^½, μ_max = {fit.mu_max:g}: ξ₀ = {fit.xi_0:.3g} ± "
              f"{fit.xi_0_stderr:.2g}, n = {fit.n:.3g} ± {fit.n_stderr:.2g} (correlation {fit.correlation:.2f}), "
              f"χ²/dof = {fit.chi2_per_dof:.2g} ({fit.message}; against the contact points' slip over T^½ "
              f"instead, χ²/dof = {fmt(fit.slip_chi2_per_dof, 2)}); K = ∫σ_w/∫σ_yy = {fit.janssen:.3g} puts it on the "
              "theory's p (`wall_law.json`, `wall_law.png`).", "",
              "| quantity | DEM | ± | theory, constant μ_w | ± | verdict | theory, wall law | ± | verdict |",
              "|---|---|---|---|---|---|---|---|---|"]

    for c, w in zip(record.constant, record.law):
        lines.append(f"| {c.name} | {fmt(c.dem)} | {fmt(c.dem_stderr, 2)} | {fmt(c.theory)} | {fmt(c.theory_band, 2)} | "
                     f"{c.verdict} | {fmt(w.theory)} | {fmt(w.theory_band, 2)} | {w.verdict} |")
    for label, message in (("constant", record.constant_message), ("law", record.law_message)):
        if message:
            lines.append(f"\n{label}: {message}")
    agree = [sum(c.verdict == "agree" for c in side) for side in (record.constant, record.law)]
    lines += ["", f"Agreements: {agree[0]} of {len(record.constant)} with the constant μ_w, {agree[1]} of "
                  f"{len(record.law)} with the law.", ""]
    return lines
