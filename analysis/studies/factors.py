"""What each axis of a campaign does: to the DEM, to the theory and to their agreement, one field at a time.

Two done, steady cases form a pair when their scenes differ in one field alone and no other case lies between
them along it; the ``sizing`` table (it only sizes the pile), ``outputs`` (only what is written) and the name
are not counted, every field of the material, walls, geometry, inclination and numerics is. For each observable
the pair gives the second case's number over the first's for the DEM, D_b/D_a, for the theory with each
case's own measured inputs (its report's theory), T_b/T_a, and for the agreement r = D/T,
r_b/r_a = (D_b/D_a)/(T_b/T_a): what the field does to the flow, what the theory says it does, and how far the
theory follows. With ``material.friction`` and ``inclination.tan_theta`` crossed (the ``friction-angle``
campaign) this separates the effect of friction at a fixed angle from that of the angle at a fixed friction.
The pile each case's sizing made is recorded (its particles), since a friction pair sized at two e differs in
depth too.

Errors are first order. The DEM's of two runs are independent. The theory's ratio carries its band term by
term (:func:`analysis.judging.propagation.log_combination_error`): a term common to the two cases (the bed
definition, an input not measured from the run: :func:`analysis.judging.measured.coherent_term`) shifts both
together, a measured input each alone; a report without terms gives its whole band, taken as independent. A
theory ratio between two solvers (full and analytical) is not formed. Within one case D/T takes D and T as
independent: T's measured inputs come from the same run, but the DEM's noise is far below the theory's band.
"""
from __future__ import annotations

from pathlib import Path

from ..campaigns.campaign import load_campaign_directory
from ..judging.measured import coherent_term
from ..judging.propagation import band_sources, log_combination_error
from ..judging.statistics import ratio
from ..markdown import fmt, fmt_pm, write_with_markdown
from ..study_records import FactorCase, FactorEffect, FactorPair, FactorsRecord
from .calibration_cases import excluded_lines, steady_cases

#: the numbers compared: holdup, q, u_s and the paper's depth
OBSERVABLES = ("holdup", "flow_rate", "surface_velocity", "depth_paper")
#: scene tables that size, name or output a case, not what it simulates
NOT_PHYSICAL = ("name", "sizing", "outputs")


def _flat(table: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _physical(fields: dict) -> dict:
    """``fields`` without those of :data:`NOT_PHYSICAL` tables."""
    return {k: v for k, v in fields.items() if k.split(".")[0] not in NOT_PHYSICAL}


def varying_fields(scenes: dict) -> dict:
    """The physical fields that take more than one value over the cases, at each case's value.

    Parameters
    ----------
    scenes : dict
        Label → the scene's tables (:meth:`dem_cases.scene.Scene.as_dict`).

    Returns
    -------
    dict
        Label → {dotted field → value}.
    """
    flat = {label: _physical(_flat(tables)) for label, tables in scenes.items()}
    keys = sorted({k for fields in flat.values() for k in fields})
    varying = [k for k in keys if len({repr(fields.get(k)) for fields in flat.values()}) > 1]
    return {label: {k: fields.get(k) for k in varying} for label, fields in flat.items()}


def one_field_pairs(fields: dict) -> list[tuple[str, str, str]]:
    """The pairs of cases that differ in one physical field alone, neighbours along it.

    Parameters
    ----------
    fields : dict
        Label → {dotted field → value}; fields of :data:`NOT_PHYSICAL` tables are not counted.

    Returns
    -------
    list of (str, str, str)
        (label at the lower value, label at the next higher one, field): numbers in their order, other values
        after them by their text; a case without the field is in no pair along it.
    """
    physical = {label: _physical(f) for label, f in fields.items()}
    keys = sorted({k for f in physical.values() for k in f})
    pairs = []
    for key in keys:
        groups: dict = {}
        for label, f in physical.items():  # the cases with every other field the same, along this one
            rest = tuple((k, repr(f.get(k))) for k in keys if k != key)
            groups.setdefault(rest, []).append(label)
        for labels in groups.values():
            present = [label for label in labels if physical[label].get(key) is not None]
            ordered = sorted(present, key=lambda label: _order(physical[label][key]))
            pairs += [(a, b, key) for a, b in zip(ordered, ordered[1:])
                      if physical[a][key] != physical[b][key]]
    return pairs


def _order(value) -> tuple:
    """A total order over a field's values: numbers by value, anything else after them by its text."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (0, value, "")
    return (1, 0, repr(value))


def factors_study(directory, observables=OBSERVABLES) -> FactorsRecord:
    """What each axis of a campaign directory's done, steady cases does (module docstring).

    Parameters
    ----------
    directory : path
        A campaign directory.
    observables : sequence of str, optional

    Returns
    -------
    FactorsRecord

    Raises
    ------
    InputError
        Where the directory holds no campaign.
    """
    root = Path(directory)
    campaign = load_campaign_directory(root)
    chosen, excluded = steady_cases(campaign, root)
    fields = varying_fields({case.label: case.scene.as_dict() for case, _ in chosen})
    cases, reports = [], {}
    for case, report in chosen:
        by_name = {c.name: c for c in report.comparisons}
        numbers = {}
        for k in observables:
            c = by_name.get(k)
            dem = [None, None] if c is None else [c.dem, c.dem_stderr]
            theory = [report.theory.numbers.get(k), report.theory.band.get(k)]
            numbers[k] = {"dem": dem, "theory": theory, "agreement": ratio(dem, theory)}
        particles = (report.run or {}).get("particles")
        cases.append(FactorCase(case.label, case.directory, fields[case.label], numbers, report.theory.solution,
                                None if particles is None else int(particles), report.order))
        reports[case.label] = report
    by_label = {c.label: c for c in cases}
    pairs = []
    for a, b, key in one_field_pairs(fields):
        first, second = by_label[a], by_label[b]
        same_solver = first.solution == second.solution
        note = "" if same_solver else (f"the theory by its {first.solution} solution in {a} and its {second.solution} "
                                       f"solution in {b}: no theory or agreement ratio across two solvers")
        effects = [_effect(k, first.numbers[k], second.numbers[k], reports[a].theory, reports[b].theory, [a, b],
                           same_solver) for k in observables]
        pairs.append(FactorPair(key, fields[a][key], fields[b][key], [a, b], effects, note))
    return FactorsRecord(campaign.name, list(observables), cases, pairs, excluded)


def theory_ratio(k: str, first, second, labels) -> list[float | None]:
    """The theory's T_b/T_a of one observable with its error carried term by term (module docstring).

    Parameters
    ----------
    k : str
        The observable.
    first, second : Prediction
        The two cases' theories (:attr:`analysis.records.ComparisonReport.theory`).
    labels : sequence of two str

    Returns
    -------
    list
        [ratio, 1σ]; [None, None] where a number is missing or not positive, [ratio, None] without a band.
    """
    (ta, sa), (tb, sb) = [first.numbers.get(k), first.band.get(k)], [second.numbers.get(k), second.band.get(k)]
    if ta is None or tb is None or not (ta > 0 and tb > 0):
        return [None, None]
    if first.band_terms and second.band_terms:
        inputs = [first.inputs, second.inputs]
        sources = band_sources([first.band_terms, second.band_terms], k,
                               lambda i, name: coherent_term(name, inputs[i]), labels)
        relative, _ = log_combination_error([-1.0, 1.0], [ta, tb], sources)
        return [tb / ta, tb / ta * relative]
    return ratio([tb, sb], [ta, sa])


def _effect(k: str, first: dict, second: dict, theory_a, theory_b, labels, same_solver: bool) -> FactorEffect:
    dem = ratio(second["dem"], first["dem"])
    theory = theory_ratio(k, theory_a, theory_b, labels) if same_solver else [None, None]
    return FactorEffect(k, dem, theory, ratio(dem, theory))  # the two runs' DEM independent of the theory's band


def markdown_lines(record: FactorsRecord) -> list[str]:
    """``factors.md``: the cases, then each pair's ratios.

    Parameters
    ----------
    record : FactorsRecord

    Returns
    -------
    list of str
    """
    varying = sorted({k for c in record.cases for k in c.fields})
    lines = [f"# What each axis of campaign `{record.campaign}` does", "",
             "Each observable as DEM / theory (the theory with the case's measured inputs, its 1σ band) and their "
             "ratio, the agreement; then, for two cases that differ in one field alone, the second's over the "
             "first's: DEM runs independent, the theory's band carried term by term, a term common to the two "
             "cases shifting both (`analysis.studies.factors`).", "",
             "| case | " + " | ".join(varying) + " | particles | " + " | ".join(f"{k}: DEM / theory / DEM÷theory"
                                                                         for k in record.observables) + " | order |",
             "|---|" + "---|" * (len(varying) + len(record.observables) + 2)]
    for c in record.cases:
        cells = [" / ".join(fmt_pm(*c.numbers[k][v]) for v in ("dem", "theory", "agreement")) for k in record.observables]
        order = c.order.message if c.order is not None else "not measured"
        lines.append(f"| {c.label} | " + " | ".join(fmt(c.fields[k]) if isinstance(c.fields[k], float)
                                                    else str(c.fields[k]) for k in varying)
                     + f" | {fmt(c.particles)} | " + " | ".join(cells) + f" | {order} |")
    lines.append("")
    if not record.pairs:
        return lines + ["No two cases differ in one field alone."] + excluded_lines(record.excluded)
    lines += ["| field | from → to | cases | observable | DEM ratio | theory ratio | agreement ratio |",
              "|---|---|---|---|---|---|---|"]
    for p in record.pairs:
        for e in p.effects:
            lines.append(f"| {p.field} | {p.low} → {p.high} | {p.cases[0]} → {p.cases[1]} | {e.observable} | "
                         f"{fmt_pm(*e.dem)} | {fmt_pm(*e.theory)} | {fmt_pm(*e.agreement)} |")
    lines += [f"- {p.cases[0]} → {p.cases[1]}: {p.note}" for p in record.pairs if p.note]
    return lines + excluded_lines(record.excluded)


def write_factors(record: FactorsRecord, directory) -> list[str]:
    """factors.json and factors.md, atomically.

    Parameters
    ----------
    record : FactorsRecord
    directory : path
        Made where missing.

    Returns
    -------
    list of str
        The names written.
    """
    return write_with_markdown(record, directory, "factors", "\n".join(markdown_lines(record)))
