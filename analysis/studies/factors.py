"""What each axis of a campaign does: to the DEM, to the theory and to their agreement, one field at a time.

Two done, steady cases form a pair when their scenes differ in one physical field alone (the ``sizing`` table
only sizes the pile and is not counted) and no other case lies between them along it. For each observable the
pair gives the second case's number over the first's for the DEM, D_b/D_a, for the theory with each case's own
measured inputs (its report's theory), T_b/T_a, and for the agreement r = D/T, r_b/r_a = (D_b/D_a)/(T_b/T_a):
what the field does to the flow, what the theory says it does, and how far the theory follows. With
``material.friction`` and ``inclination.tan_theta`` crossed (the ``friction-angle`` campaign) this separates the
effect of friction at a fixed angle from that of the angle at a fixed friction.

Errors are first order (:func:`analysis.judging.statistics.ratio`), the two cases independent: the DEM's
standard errors, the theory's 1σ bands (each case measures its own inputs; a bed-definition term common to the
two would cancel in T_b/T_a, so treating it as independent overstates that error).
"""
from __future__ import annotations

from pathlib import Path

from ..campaigns.campaign import load_campaign_directory
from ..judging.statistics import ratio
from ..markdown import fmt, write_with_markdown
from ..study_records import FactorCase, FactorEffect, FactorPair, FactorsRecord
from .calibration_cases import excluded_lines, steady_cases

#: the numbers compared: holdup, q, u_s and the paper's depth
OBSERVABLES = ("holdup", "flow_rate", "surface_velocity", "depth_paper")
#: scene tables that size or name a case, not its physics
NOT_PHYSICAL = ("name", "sizing")


def _flat(table: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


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
    flat = {label: {k: v for k, v in _flat(tables).items() if k.split(".")[0] not in NOT_PHYSICAL}
            for label, tables in scenes.items()}
    keys = sorted({k for fields in flat.values() for k in fields})
    varying = [k for k in keys if len({repr(fields.get(k)) for fields in flat.values()}) > 1]
    return {label: {k: fields.get(k) for k in varying} for label, fields in flat.items()}


def one_field_pairs(fields: dict) -> list[tuple[str, str, str]]:
    """The pairs of cases that differ in one physical field alone, neighbours along it.

    Parameters
    ----------
    fields : dict
        Label → {dotted field → value}; fields of the ``sizing`` table are not counted.

    Returns
    -------
    list of (str, str, str)
        (label at the lower value, label at the next higher one, field).
    """
    physical = {label: {k: v for k, v in f.items() if k.split(".")[0] not in NOT_PHYSICAL}
                for label, f in fields.items()}
    keys = sorted({k for f in physical.values() for k in f})
    pairs = []
    for key in keys:
        groups: dict = {}
        for label, f in physical.items():  # the cases with every other field the same, along this one
            rest = tuple((k, repr(f.get(k))) for k in keys if k != key)
            groups.setdefault(rest, []).append(label)
        for labels in groups.values():
            ordered = sorted(labels, key=lambda label: physical[label].get(key))
            pairs += [(a, b, key) for a, b in zip(ordered, ordered[1:])
                      if physical[a].get(key) != physical[b].get(key)]
    return pairs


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
    cases = []
    for case, report in chosen:
        by_name = {c.name: c for c in report.comparisons}
        numbers = {}
        for k in observables:
            c = by_name.get(k)
            dem = [None, None] if c is None else [c.dem, c.dem_stderr]
            theory = [None, None] if c is None else [c.theory, c.theory_band]
            numbers[k] = {"dem": dem, "theory": theory, "agreement": ratio(dem, theory)}
        cases.append(FactorCase(case.label, case.directory, fields[case.label], numbers, report.order))
    by_label = {c.label: c for c in cases}
    pairs = []
    for a, b, key in one_field_pairs(fields):
        first, second = by_label[a].numbers, by_label[b].numbers
        effects = [FactorEffect(k, ratio(second[k]["dem"], first[k]["dem"]),
                                ratio(second[k]["theory"], first[k]["theory"]),
                                ratio(second[k]["agreement"], first[k]["agreement"])) for k in observables]
        pairs.append(FactorPair(key, fields[a][key], fields[b][key], [a, b], effects))
    return FactorsRecord(campaign.name, list(observables), cases, pairs, excluded)


def _pm(pair) -> str:
    return f"{fmt(pair[0], 4)} ± {fmt(pair[1], 2)}"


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
             "ratio, the agreement; then, for two cases that differ in one physical field alone, the second's over "
             "the first's, errors first order with the cases independent (`analysis.studies.factors`).", "",
             "| case | " + " | ".join(varying) + " | " + " | ".join(f"{k}: DEM / theory / DEM÷theory"
                                                         for k in record.observables) + " | order |",
             "|---|" + "---|" * (len(varying) + len(record.observables) + 1)]
    for c in record.cases:
        cells = [" / ".join(_pm(c.numbers[k][v]) for v in ("dem", "theory", "agreement")) for k in record.observables]
        order = c.order.message if c.order is not None else "not measured"
        lines.append(f"| {c.label} | " + " | ".join(f"{c.fields[k]:g}" if isinstance(c.fields[k], float)
                                                    else str(c.fields[k]) for k in varying)
                     + " | " + " | ".join(cells) + f" | {order} |")
    lines += ["", "| field | from → to | cases | observable | DEM ratio | theory ratio | agreement ratio |",
              "|---|---|---|---|---|---|---|"]
    for p in record.pairs:
        for e in p.effects:
            lines.append(f"| {p.field} | {p.low} → {p.high} | {p.cases[0]} → {p.cases[1]} | {e.observable} | "
                         f"{_pm(e.dem)} | {_pm(e.theory)} | {_pm(e.agreement)} |")
    if record.excluded:
        lines += excluded_lines(record.excluded)
    return lines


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
