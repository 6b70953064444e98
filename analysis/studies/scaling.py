"""How a campaign's numbers scale with the gap W: the exponent b of n ∝ W^b for the DEM and for the theory, each
with its error.

The exponent is the slope of the weighted least-squares line ln n_i = ln A + b ln W_i over the cases i, with
weights 1/σ_i², σ_i = σ(n_i)/n_i the DEM number's relative standard error. The same weights serve the theory,
so the three exponents are one estimator applied to three sets of numbers: the DEM's; the theory with each
case's own measured inputs (``own``); and the theory with one μ_w pooled over the cases, their 1/σ²-weighted
mean, every other input the case's own (``pooled``: what is left of the scaling when the wall friction does
not change with W). The slope is linear in ln n, b = Σ_i a_i ln n_i (:func:`slope_weights`), so an error is
carried exactly to first order:

- the DEM's from its independent σ_i, inflated by the Birge ratio √(χ²/dof) where the points scatter about
  the line by more than their errors (a curve that is not a power law over the range);
- the theory's from its band's terms: each source s shifts the numbers by δ_s,i, hence b by Σ_i a_i δ_s,i/n_i
  (:func:`analysis.judging.propagation.log_combination_error`); a term common to the cases — the bed
  definition, an input not measured from the run, the pooled μ_w (:func:`analysis.judging.measured.coherent_term`)
  — is one source over every case, each case's measured inputs and discretisation its own; they add in
  quadrature.

The ``own`` numbers and terms are those of the case's ``report.json`` (the verdict's theory and band); the
``pooled`` ones are solved again (:func:`analysis.judging.prediction.predict`) with the report's bed-definition
term added: that term is the theory's shift under the DEM's choice of bed, taken as the same at the pooled μ_w.

The local exponents between neighbouring gaps, ln(n₂/n₁)/ln(W₂/W₁), carry their errors the same way.
A gap without a positive number (a theory that stops there: no flow) is left out of that variant's fit and
named; where the variants' gaps then differ, each is fitted again over the gaps all share (``common``), one
estimator over one range. Fewer than 3 distinct gaps give no exponent: a status, never a number.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..campaigns.campaign import load_campaign_directory
from ..judging.measured import BED_TERM, coherent_term
from ..judging.prediction import predict
from ..judging.propagation import band_sources, log_combination_error
from ..judging.statistics import weighted_least_squares, weighted_mean
from ..markdown import fmt, fmt_pm, write_with_markdown
from ..records import ComparisonReport, Parameter
from ..study_records import Exponent, LocalExponent, ScalingCase, ScalingRecord
from .calibration_cases import OBSERVABLES, campaign_cases, excluded_lines

#: the theory's variants: the case's own measured inputs, or μ_w pooled over the cases
VARIANTS = ("dem", "own", "pooled")
#: the fewest distinct gaps an exponent is fitted over
MIN_GAPS = 3


def slope_weights(W, relative_errors) -> np.ndarray:
    """The weights a_i of the weighted least-squares slope b = Σ_i a_i ln n_i of ln n against ln W.

    Parameters
    ----------
    W : array_like, shape (cases,)
        The gaps.
    relative_errors : array_like, shape (cases,)
        σ_i/n_i, the DEM numbers' relative standard errors, which weight the fit.

    Returns
    -------
    numpy.ndarray, shape (cases,)
        a = [(XᵀΣ⁻¹X)⁻¹ XᵀΣ⁻¹]₁ with X = [1, ln W] and Σ = diag(σ_i²/n_i²); Σ a_i = 0 and Σ a_i ln W_i = 1.
    """
    x = np.log(np.asarray(W, dtype=float))
    w = 1.0 / np.asarray(relative_errors, dtype=float) ** 2
    centre = np.sum(w * x) / np.sum(w)
    return w * (x - centre) / np.sum(w * (x - centre) ** 2)


def _has_number(values, relative_errors) -> np.ndarray:
    """Which gaps have a positive number with a positive error (a theory that stops at a gap has 0 there)."""
    return np.isfinite(values) & (values > 0) & np.isfinite(relative_errors) & (relative_errors > 0)


def local_exponents(W, values, relative_errors, sources: dict | None = None) -> list[LocalExponent]:
    """The exponents between neighbouring distinct gaps, ln(n₂/n₁)/ln(W₂/W₁), with their errors.

    Parameters
    ----------
    W, values, relative_errors : array_like, shape (cases,)
        Gaps in increasing order, numbers and the DEM's relative standard errors (independent).
    sources : dict, optional
        Name → (cases,) signed shifts of the numbers (the theory's band terms,
        :func:`analysis.judging.propagation.band_sources`); given, the
        errors come from them instead of ``relative_errors``.

    Returns
    -------
    list of LocalExponent
        One per pair of neighbouring distinct gaps (none where a number of the pair is missing).
    """
    W, values, rel = (np.asarray(v, dtype=float) for v in (W, values, relative_errors))
    out = []
    for i in range(len(W) - 1):
        if W[i + 1] == W[i] or not _has_number(values[i:i + 2], rel[i:i + 2]).all():
            continue
        a = np.zeros(len(W))
        a[i], a[i + 1] = -1.0, 1.0
        a /= math.log(W[i + 1] / W[i])
        value = float(a[i:i + 2] @ np.log(values[i:i + 2]))
        if sources is None:
            stderr = math.sqrt(np.sum((a[i:i + 2] * rel[i:i + 2]) ** 2))
        else:
            stderr, _ = log_combination_error(a, values, sources)
        out.append(LocalExponent([float(W[i]), float(W[i + 1])], value, stderr))
    return out


def exponent(W, values, relative_errors, sources: dict | None = None) -> Exponent:
    """The exponent b of n ∝ W^b fitted over the cases, with its error (module docstring).

    Parameters
    ----------
    W : array_like, shape (cases,)
        The gaps, in increasing order.
    values : array_like, shape (cases,)
        The numbers n_i.
    relative_errors : array_like, shape (cases,)
        The DEM's relative standard errors σ_i/n_i, which weight the fit (and are the DEM's errors).
    sources : dict, optional
        Name → (cases,) signed shifts of ``values`` (the theory's band terms, each source independent of the
        others); given, ``values`` are the theory's, b's error is carried from the sources and no χ² is formed.

    Returns
    -------
    Exponent
        Fitted over the gaps with a positive number and error (the others named in ``message``); ``value`` and
        ``stderr`` None, with the reason in ``message``, where fewer than :data:`MIN_GAPS` distinct gaps are left.
    """
    W, values, rel = (np.asarray(v, dtype=float) for v in (W, values, relative_errors))
    local = local_exponents(W, values, rel, sources)
    keep = _has_number(values, rel)
    left_out = (f"; {', '.join(f'W = {w:g}' for w in W[~keep])} left out: no positive number with a positive error"
                if not keep.all() else "")
    W, values, rel = W[keep], values[keep], rel[keep]
    gaps = len(set(W.tolist()))
    if gaps < MIN_GAPS:
        reason = f"{gaps} distinct gap(s) with a number: an exponent needs at least {MIN_GAPS} gaps{left_out}"
        return Exponent(W.tolist(), None, None, None, {}, local, reason)
    if sources is not None:
        kept = {name: np.asarray(shift, dtype=float)[keep] for name, shift in sources.items()}
        kept = {name: shift for name, shift in kept.items() if np.any(shift)}  # a left-out gap's own terms go
        a = slope_weights(W, rel)
        stderr, terms = log_combination_error(a, values, kept)
        return Exponent(W.tolist(), float(a @ np.log(values)), stderr, None, terms, local,
                        f"weighted slope over {gaps} gaps; error from {len(kept)} band source(s){left_out}")
    fit = weighted_least_squares(np.column_stack([np.ones(len(W)), np.log(W)]), np.log(values), rel)
    chi2 = fit.chi2 / fit.dof if fit.dof > 0 else None
    inflated = f", error inflated by the Birge ratio {fit.birge:.3g}" if fit.birge is not None and fit.birge > 1 else ""
    return Exponent(W.tolist(), float(fit.coefficients[1]), float(fit.stderr[1]), chi2, {}, local,
                    f"weighted least squares over {gaps} gaps, chi2/dof = {fmt(chi2, 3)}{inflated}{left_out}")


def variant_exponents(W, relative_errors, values: dict, sources: dict) -> tuple[dict, dict]:
    """Each variant's exponent over the gaps where it has numbers and, where those differ between variants, each
    variant's over the gaps all share.

    Parameters
    ----------
    W, relative_errors : array_like, shape (cases,)
        The gaps in increasing order and the DEM's relative errors, which weight every fit.
    values : dict
        Variant → (cases,) numbers (NaN or 0 where it has none).
    sources : dict
        Variant → its band sources (None: errors from ``relative_errors``, the DEM).

    Returns
    -------
    own : dict
        Variant → :class:`Exponent` over its own gaps.
    common : dict
        Variant → :class:`Exponent` over the shared gaps; empty where every variant has every gap it has.
    """
    W, rel = np.asarray(W, dtype=float), np.asarray(relative_errors, dtype=float)
    has = {v: _has_number(np.asarray(x, dtype=float), rel) for v, x in values.items()}
    shared = np.logical_and.reduce(list(has.values()))
    own = {v: exponent(W, values[v], rel, sources[v]) for v in values}
    if all((h == shared).all() for h in has.values()):
        return own, {}
    return own, {v: exponent(W[shared], np.asarray(values[v], dtype=float)[shared], rel[shared],
                             None if sources[v] is None else {n: x[shared] for n, x in sources[v].items()})
                 for v in values}


def _numbers(prediction, observables, extra_terms: dict | None = None) -> tuple[dict, dict, str]:
    """A prediction's numbers [value, band] and band terms (with ``extra_terms`` added), and a message."""
    if prediction.solution == "none":
        return {k: [None, None] for k in observables}, {}, prediction.error or "no solution"
    terms = {name: {k: shift.get(k) for k in observables}
             for name, shift in {**prediction.band_terms, **(extra_terms or {})}.items()}
    numbers = {k: [prediction.numbers.get(k), math.sqrt(sum((t.get(k) or 0.0) ** 2 for t in terms.values()))]
               for k in observables}
    return numbers, terms, f"{prediction.solution} solution" + (f": {prediction.message}" if prediction.message else "")


def _pooled_mu_w(cases) -> Parameter:
    """μ_w pooled over the cases: the 1/σ²-weighted mean of their measured μ_w, its error Birge-inflated."""
    mu = np.array([c.inputs["mu_w"].value for c in cases], dtype=float)
    sigma = np.array([c.inputs["mu_w"].uncertainty for c in cases], dtype=float)
    fit = weighted_mean(mu, sigma)
    if fit is None:  # no case's μ_w has an error: their plain mean, its spread as the error
        return Parameter(float(mu.mean()), f"pooled: the mean of {len(mu)} cases' measured mu_w (none has an error)",
                         float(mu.std(ddof=1) / math.sqrt(len(mu))) if len(mu) > 1 else 0.0)
    return Parameter(float(fit.coefficients[0]), f"pooled: the 1/sigma^2-weighted mean of {len(mu)} cases' measured "
                     f"mu_w (Birge ratio {fmt(fit.birge, 3)})", float(fit.stderr[0]))


def scaling_study(directory, observables=OBSERVABLES) -> ScalingRecord:
    """The W-scaling of a campaign directory's done, steady cases (module docstring).

    Parameters
    ----------
    directory : path
        A campaign directory.
    observables : sequence of str, optional
        The DEM numbers whose exponents are fitted (default: holdup, flow_rate, depth_paper).

    Returns
    -------
    ScalingRecord
        Cases in increasing W; exponents for ``dem``, ``own`` and ``pooled``.

    Raises
    ------
    InputError
        Where the directory holds no campaign.
    """
    root = Path(directory)
    campaign = load_campaign_directory(root)
    found, excluded = campaign_cases(campaign, root, fit=())
    found = sorted(found, key=lambda c: c.W)
    pooled = _pooled_mu_w(found) if found else Parameter(None, "no case")
    cases, terms = [], {"own": [], "pooled": []}
    for case in found:
        dem = {k: [float(case.dem[k][0]), float(case.dem[k][1])] for k in observables}
        report = ComparisonReport.read(root / case.directory / "report.json")
        own, own_terms, own_message = _numbers(report.theory, observables)
        bed = {BED_TERM: report.theory.band_terms[BED_TERM]} if BED_TERM in report.theory.band_terms else {}
        pooled_numbers, pooled_terms, pooled_message = _numbers(
            predict({**case.inputs, "mu_w": pooled}, case.tan_theta, case.W, full=True), observables, bed)
        terms["own"].append(own_terms)
        terms["pooled"].append(pooled_terms)
        mu = case.inputs["mu_w"]
        cases.append(ScalingCase(case.label, case.directory, case.W, case.tan_theta, float(mu.value),
                                 float(mu.uncertainty), {"dem": dem, "own": own, "pooled": pooled_numbers},
                                 {"own": own_message, "pooled": pooled_message}))
    W = np.array([c.W for c in cases])
    labels = [f"W = {c.W:g}" for c in cases]
    exponents, common = {v: {} for v in VARIANTS}, {v: {} for v in VARIANTS}
    for k in observables:
        dem = np.array([c.numbers["dem"][k][0] for c in cases], dtype=float)
        rel = np.array([c.numbers["dem"][k][1] for c in cases], dtype=float) / dem
        values = {v: np.array([np.nan if c.numbers[v][k][0] is None else c.numbers[v][k][0] for c in cases],
                              dtype=float) for v in VARIANTS}
        sources = {"dem": None, "own": band_sources(terms["own"], k, lambda i, name: coherent_term(name, found[i].inputs),
                                                    labels),
                   "pooled": band_sources(terms["pooled"], k, lambda i, name: coherent_term(
                       name, {**found[i].inputs, "mu_w": pooled}), labels)}
        own, shared = variant_exponents(W, rel, values, sources)
        for v in VARIANTS:
            exponents[v][k] = own[v]
            if v in shared:
                common[v][k] = shared[v]
    return ScalingRecord(campaign.name, list(observables), cases, pooled, exponents,
                         {v: fits for v, fits in common.items() if fits}, excluded)


def exponent_rows(record: ScalingRecord, observable: str) -> list[tuple[str, Exponent]]:
    """One observable's exponents as (label, Exponent): each variant over its own gaps, then, where they differ,
    each over the gaps all share ("<variant>, shared gaps").

    Parameters
    ----------
    record : ScalingRecord
    observable : str

    Returns
    -------
    list of (str, Exponent)
    """
    rows = [(v, record.exponents[v][observable]) for v in VARIANTS]
    return rows + [(f"{v}, shared gaps", record.common[v][observable]) for v in VARIANTS
                   if observable in record.common.get(v, {})]


def markdown_lines(record: ScalingRecord) -> list[str]:
    """``scaling.md``: the cases and the exponents, DEM against both theory variants.

    Parameters
    ----------
    record : ScalingRecord

    Returns
    -------
    list of str
    """
    p = record.pooled_mu_w
    lines = [f"# The W-scaling of campaign `{record.campaign}`", "",
             "Exponent b of n ∝ W^b: the weighted least-squares slope of ln n against ln W (weights from the DEM's "
             "errors, the same for every variant); the theory with each case's own measured inputs (`own`) and "
             f"with one pooled μ_w = {fmt_pm(p.value, p.uncertainty)} (`pooled`; {p.source}). "
             "Errors: the DEM's from its standard errors (Birge-inflated), the theory's from its band's sources "
             "(`analysis.studies.scaling`).", "",
             "| case | W | tan θ | μ_w | " + " | ".join(f"{k}: DEM / own / pooled" for k in record.observables) + " |",
             "|---|---|---|---|" + "---|" * len(record.observables)]
    for c in record.cases:
        cells = []
        for k in record.observables:
            cells.append(" / ".join(fmt_pm(*c.numbers[v][k]) for v in VARIANTS))
        lines.append(f"| {c.label} | {c.W:g} | {c.tan_theta:g} | {fmt_pm(c.mu_w, c.mu_w_uncertainty, 3)} | "
                     + " | ".join(cells) + " |")
    lines += [""] + [f"- {c.label}, {v}: {c.messages[v]}" for c in record.cases for v in ("own", "pooled")
                     if c.messages[v] != "full solution"]
    lines += ["", "| observable | variant | gaps | exponent | local exponents (W₁–W₂: b) | how |",
              "|---|---|---|---|---|---|"]
    for k in record.observables:
        for v, e in exponent_rows(record, k):
            value = fmt_pm(e.value, e.stderr, 3) if e.value is not None else "—"
            local = "; ".join(f"{x.W[0]:g}–{x.W[1]:g}: {fmt_pm(x.value, x.stderr, 3)}" for x in e.local)
            lines.append(f"| {k} | {v} | {', '.join(f'{w:g}' for w in e.gaps)} | {value} | {local or '—'} | "
                         f"{e.message} |")
    if record.excluded:
        lines += excluded_lines(record.excluded)
    return lines


def write_scaling(record: ScalingRecord, directory) -> list[str]:
    """scaling.json and scaling.md, atomically.

    Parameters
    ----------
    record : ScalingRecord
    directory : path
        Made where missing.

    Returns
    -------
    list of str
        The names written.
    """
    return write_with_markdown(record, directory, "scaling", "\n".join(markdown_lines(record)))
