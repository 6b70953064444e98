"""Is the control's agreement a compensation of errors? Two theories with one assumption replaced by the DEM.

The constant-μ_w theory's q may agree because its errors cancel (its viscosity, dissipation and wall drag are
each off, in opposite directions: Table I height by height). Two variants test it:

* **measured wall stress**: the x-momentum balance with the DEM's own wall shear stress instead of μ_w p — the
  friction on p as a function of the pressure, μ(p) = τ_w/σ_yy against σ_yy at the flowing-layer heights
  above the bed (held at its end values beyond them), :func:`surfaceflow.full.solve_with_wall_stress`;
* **c from the dissipation**: c fitted by the closures to the DEM's own dissipation (the ``dissipation``
  relation's fit of :mod:`analysis.studies.closures`).

Each is solved at the measured inputs and judged with the right theory's window (the report's bounds): if q
leaves it, the constant-μ_w agreement rested on a compensation. :class:`CompensationRecord` holds the answer.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from surfaceflow.full import solve_with_wall_stress
from surfaceflow.infra.errors import InvalidParameter

from ..judging.origins import not_applicable
from ..judging.prediction import full_solution, theory_numbers_at, theory_parameters
from ..judging.resolution import in_window
from ..judging.theory_numbers import full_numbers
from ..markdown import fmt
from ..profiles.coarse_grain import CoarseGrainResults
from ..records import ComparisonReport, Parameter
from ..study_records import ClosuresRecord, CompensationRecord, CompensationVariant

NUMBERS = ("holdup", "flow_rate", "surface_velocity")
COMPENSATION_FILE = "compensation.json"


def measured_friction_on_p(results: CoarseGrainResults, bed: float, surface: float):
    """μ(p) = τ_w/σ_yy against σ_yy from the flowing layer's heights, as a function of p.

    From the heights bed < y < surface with σ_yy > 0; linear, held at the end values.

    Parameters
    ----------
    results : CoarseGrainResults
    bed : float
    surface : float

    Returns
    -------
    callable or None
        p → μ; None without wall forces or points.
    """
    f, y = results.fields, results.y
    if "wall_shear_stress" not in f:
        return None
    p, tau = f["stress_yy"], f["wall_shear_stress"]
    use = (y > bed) & (y < surface) & np.isfinite(p) & np.isfinite(tau) & (p > 0)
    if use.sum() < 2:
        return None
    order = np.argsort(p[use])
    pp, ratio = p[use][order], (tau[use] / p[use])[order]
    return lambda pressure: np.interp(pressure, pp, ratio)


def _variant(name: str, change: str, numbers: dict | None, report: ComparisonReport, message: str = ""):
    by_name = {c.name: c for c in report.comparisons}
    if numbers is None:
        return CompensationVariant(name=name, change=change, numbers={}, verdicts={}, message=message)
    label = {True: "within", False: "outside", None: "not comparable"}
    verdicts = {k: label[in_window(by_name[k].dem, numbers.get(k), by_name[k].bound) if k in by_name else None]
                for k in NUMBERS}
    return CompensationVariant(name=name, change=change, numbers={k: numbers.get(k) for k in NUMBERS},
                               verdicts=verdicts, message=message)


def compensation_study(results: CoarseGrainResults, report: ComparisonReport,
                       closures: ClosuresRecord | None) -> CompensationRecord | None:
    """The two variants of the module docstring against the right theory's windows.

    Parameters
    ----------
    results : CoarseGrainResults
        The case's profiles (their wall forces give the measured wall stress).
    report : ComparisonReport
        Its comparison, with the right theory.
    closures : ClosuresRecord or None
        Its closures (the fitted c of the dissipation).

    Returns
    -------
    CompensationRecord or None
        None where the report has no full solution or no bed.
    """
    bed, surface = report.measured["bed"].value, report.measured["surface"].value
    if report.theory.solution != "full" or bed is None or surface is None:
        return None
    tan_theta, W = report.tan_theta, report.W
    params = theory_parameters(report.theory.inputs, W)
    variants = []
    friction = measured_friction_on_p(results, bed, surface)
    start = full_solution(params, tan_theta) if friction is not None else None
    if friction is None:
        variants.append(_variant("measured wall stress", "no wall forces", None, report, "no wall forces measured"))
    elif start is None:
        variants.append(_variant("measured wall stress", "tau_w(p) measured replaces mu_w p", None, report,
                                 "no converged constant-mu_w solution to continue from"))
    else:
        sol = solve_with_wall_stress(params, tan_theta, friction, start)
        variants.append(_variant("measured wall stress", "tau_w(p) measured replaces mu_w p",
                                 full_numbers(sol) if sol.success else None, report,
                                 "" if sol.success else sol.message))
    fit = closures.relations["dissipation"].fit if closures is not None and "dissipation" in closures.relations else {}
    c = fit.get("c")
    if c is None:
        variants.append(_variant("c from the dissipation", "no fitted c", None, report,
                                 "the closures fitted no c (no points with L > 1)"))
    else:
        fitted = {**report.theory.inputs, "c": Parameter(float(c), "measured: fitted to the DEM's dissipation")}
        try:
            solved = theory_numbers_at(replace(params, c=float(c)), tan_theta, True)
            numbers, solution, message = solved.numbers, solved.solution, solved.message
        except InvalidParameter as exc:  # a fitted c outside the theory's range is a finding, worded as measured
            numbers, solution, message = None, "none", not_applicable(fitted, exc)
        variants.append(_variant("c from the dissipation", f"c = {c:.3g} (fitted to the DEM's dissipation)",
                                 numbers if solution == "full" else None, report, message))
    right = {c.name: c.verdict for c in report.comparisons if c.name in NUMBERS}
    q_right = report.comparison("flow_rate")
    target = report.criteria.get("resolution_target")
    shifts = {v.name: (v.numbers["flow_rate"] / q_right.theory - 1.0) for v in variants
              if v.numbers.get("flow_rate") is not None and q_right.theory}
    moved = [v.name for v in variants if v.verdicts.get("flow_rate") == "outside"]
    within = in_window(q_right.dem, q_right.theory, q_right.bound) is True
    words = ", ".join(f"{name} {100 * x:+.0f} %" for name, x in shifts.items())
    opposite = (len(shifts) == 2 and np.prod(list(shifts.values())) < 0 and target is not None
                and all(abs(x) > target for x in shifts.values()))
    if not within:
        answer = "the constant-mu_w theory's q is itself outside its window: there is no agreement to explain"
    elif moved:
        answer = (f"compensation: q moves ({words}) out of the window the constant-mu_w theory's q is within, so "
                  "that agreement rests on errors that cancel")
    elif opposite:
        answer = (f"not decided at this window, but each replaced assumption moves q beyond the resolution target "
                  f"and the two in opposite directions ({words}): the pattern of a compensation")
    else:
        answer = f"no compensation shown: q stays within its window with each assumption replaced ({words or 'none'})"
    return CompensationRecord(scene=report.scene, scene_hash=report.scene_hash, right=right,
                              right_numbers={k: report.theory.numbers.get(k) for k in NUMBERS}, variants=variants,
                              q_shift=shifts, answer=answer)


def markdown_lines(record: CompensationRecord) -> list[str]:
    """The report's section on compensation.

    Parameters
    ----------
    record : CompensationRecord

    Returns
    -------
    list of str
    """
    lines = ["## Is the agreement a compensation of errors?", "",
             "The theory with one assumption replaced by the DEM's own measurement, judged with the right theory's "
             "windows (within / outside).", "",
             "| theory | change | holdup | q | u_s | verdicts (holdup / q / u_s) | note |", "|---|---|---|---|---|---|---|",
             f"| constant mu_w (the report's) | — | {fmt(record.right_numbers.get('holdup'))} | "
             f"{fmt(record.right_numbers.get('flow_rate'))} | {fmt(record.right_numbers.get('surface_velocity'))} | "
             + " / ".join(record.right.get(k, "—") for k in NUMBERS) + " | |"]
    for v in record.variants:
        lines.append(f"| {v.name} | {v.change} | {fmt(v.numbers.get('holdup'))} | {fmt(v.numbers.get('flow_rate'))} | "
                     f"{fmt(v.numbers.get('surface_velocity'))} | "
                     + " / ".join(v.verdicts.get(k, "—") for k in NUMBERS) + f" | {v.message[:120]} |")
    return lines + ["", f"**Answer**: {record.answer}.", ""]
