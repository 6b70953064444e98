"""calibration.md and the calibration's figures: each case against the calibrated theory and its
leave-one-out prediction, and the fitted parameters' covariance ellipses."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from surfaceflow.infra.plotting import new_figure, save_figure

from ..criteria import CONFIDENCE
from ..markdown import fmt, write_with_markdown
from ..study_records import CalibrationRecord
from .calibration_cases import excluded_lines
from .calibration_fit import chance_trend

CALIBRATION_FILE = "calibration.json"


LABELS = {"holdup": "holdup", "flow_rate": "q", "depth_paper": "depth"}


def _cell(x, digits: int = 4) -> str:
    """A number of calibration.md: blank where it is missing or not finite."""
    return fmt(x if x is not None and np.isfinite(x) else None, digits, missing="")


def model_error_sentence(record: CalibrationRecord) -> str:
    """What the fitted model error says: how good the theory is for each observable across the campaign.

    Parameters
    ----------
    record : CalibrationRecord

    Returns
    -------
    str
        One sentence with each ε, its 68.3 % interval and the test of ε = 0; '' where none was fitted.
    """
    if not record.model_error:
        return ""
    parts = [f"its {LABELS[k]} to {100 * e.value:.3g} % ({100 * e.lower:.2g}–{100 * e.upper:.2g} %; ε = 0 "
             f"{'rejected' if e.p_zero < 1 - CONFIDENCE else 'not rejected'}, p = {e.p_zero:.2g})"
             for k, e in record.model_error.items()]
    return f"Across campaign {record.campaign} the theory is good to a fraction: " + ", ".join(parts) + \
        " (the fitted model error, 68.3 % profile-likelihood intervals)"


def markdown_lines(record: CalibrationRecord) -> list[str]:
    """calibration.md.

    Parameters
    ----------
    record : CalibrationRecord

    Returns
    -------
    list of str
        The lines: the fit, its χ² and the model error, each case against it and against its leave-one-out
        prediction, the trends, the excluded cases.
    """
    lines = [f"# Calibration of campaign {record.campaign}", "",
             f"{record.message}. Fitted to every case at once: {', '.join(record.fitted)}; measured per case: "
             f"{', '.join(record.measured)}; {len(record.cases)} case(s), numbers {', '.join(record.observables)} "
             f"({record.solves} full solutions on {record.workers} worker(s) in {record.wall_time_s:.1f} s, "
             f"{record.passes} pass(es) of the covariance).", "",
             f"**{record.meaning}.**", ""]
    if record.model_error:
        dof = record.dof
        lines += [f"**{model_error_sentence(record)}.** With the stated errors alone χ²/dof would be "
                  f"{_cell(record.chi2_stated / dof if dof > 0 else None, 3) or 'undefined'} at this fit.", "",
                  "| observable | model error ε | 68.3 % interval | p (ε = 0) |", "|---|---|---|---|"]
        lines += [f"| {LABELS[k]} | {e.value:.3g} | {e.lower:.3g}–{e.upper:.3g} | {e.p_zero:.2g} |"
                  for k, e in record.model_error.items()]
        lines += ["", "| parameter | value | ± (the stated errors and the model error) | start |", "|---|---|---|---|"]
    else:
        if record.model_error_note:
            lines += [f"The theory's model error: {record.model_error_note}.", ""]
        lines += ["| parameter | value | ± (errors as stated) | ± (scaled by √(χ²/dof) where above 1) | start |",
                  "|---|---|---|---|---|"]
    for name, p in record.parameters.items():
        if p.at_bound:
            errors = "not defined (on its bound)" + ("" if record.model_error else " | not defined")
        else:
            errors = f"{_cell(p.stderr, 2) or 'not constrained'}" + (
                "" if record.model_error else f" | {_cell(p.stderr_scaled, 2)}")
        lines.append(f"| {name} | {p.value:.4g}{' (on its bound)' if p.at_bound else ''} | {errors} | {p.start:.4g} |")
    if len(record.fitted) > 1:
        lines += ["", "Correlation of the fitted parameters: " + "; ".join(
            f"{a}–{b} {_cell(record.correlation[i][j], 2) or 'undefined'}" for i, a in enumerate(record.fitted)
            for j, b in enumerate(record.fitted) if j > i) + "."]
    R = np.array([c.dem_correlation for c in record.cases], dtype=float)
    pairs = [(i, j) for i in range(len(record.observables)) for j in range(i + 1, len(record.observables))]
    lines += ["", "Correlation of each case's DEM numbers (one run gives all three; in the fit's covariance), mean "
              "over the cases (range): " + "; ".join(
                  f"{LABELS[record.observables[i]]}–{LABELS[record.observables[j]]} {R[:, i, j].mean():.2f} "
                  f"({R[:, i, j].min():.2f} to {R[:, i, j].max():.2f})" for i, j in pairs) + "."]
    lines += ["", "Each case: DEM ± σ, the calibrated theory ± band (pull), and the case predicted by the fit to "
              "the others (pull; that fit linearised: one Gauss–Newton step from the fit to all, exact for a "
              "linear model)" + ("; the bands include the model error." if record.model_error else "."), "",
              "| case | W | tan θ | friction | " + " | ".join(f"{LABELS[k]} DEM | theory | pull | left out | pull"
                                                   for k in record.observables) + " |",
              "|---|---|---|---|" + "---|" * (5 * len(record.observables))]
    for c in record.cases:
        cells = []
        for k in record.observables:
            n = c.numbers[k]
            cells += [f"{n.dem:.4g} ± {n.dem_stderr:.2g}", f"{_cell(n.theory)} ± {_cell(n.theory_band, 2)}",
                      _cell(n.pull, 2), f"{_cell(n.loo_theory)} ± {_cell(n.loo_band, 2)}", _cell(n.loo_pull, 2)]
        mark = "" if c.solution == "full" else f" ({c.solution})"
        if c.loo_solution != "full":
            mark += f" (left out: {c.loo_solution})"
        friction = "" if c.friction is None else f"{c.friction:g}"
        lines.append(f"| {c.label}{mark} | {c.W:g} | {c.tan_theta:g} | {friction} | " + " | ".join(cells) + " |")
    tested = sum(t.slope is not None for t in record.trends)
    chance = (f"so one of the {tested} tested is by chance in up to {100 * chance_trend(tested):.0f} % of "
              "campaigns" if tested else "none of them tested")
    lines += ["", f"Trends left over (DEM / theory against each variable, its error the DEM's and the measured "
              f"inputs'; each slope significant at the {100 * CONFIDENCE:.0f} % level, {chance}):", ""]
    for t in record.trends:
        if t.slope is None:
            values = {getattr(c, t.variable) for c in record.cases}
            why = (f"{t.variable} not known for every case" if None in values else
                   f"one value of {t.variable} only" if len(values) < 2 else "fewer than three cases with a ratio")
            lines.append(f"- {LABELS[t.observable]} against {t.variable}: not tested ({why})")
        else:
            lines.append(f"- {LABELS[t.observable]} against {t.variable}: the ratio changes by {t.change:+.3g} across "
                         f"the range (slope {t.slope:.3g} ± {t.stderr:.2g}){': **significant**' if t.significant else ''}")
    return lines + excluded_lines(record.excluded)


def write_calibration(record: CalibrationRecord, directory) -> list[str]:
    """calibration.json, calibration.md and the figures, atomically.

    Parameters
    ----------
    record : CalibrationRecord
    directory : path
        Made where missing.

    Returns
    -------
    list of str
        The names written.
    """
    directory = Path(directory)
    written = write_with_markdown(record, directory, CALIBRATION_FILE.removesuffix(".json"),
                                  "\n".join(markdown_lines(record)))
    return [*written, _cases_figure(record, directory), _correlation_figure(record, directory)]


def _cases_figure(record: CalibrationRecord, directory: Path) -> str:
    """Every case's DEM number against the calibrated theory (band) and its leave-one-out prediction."""
    fig, axes = new_figure(1, len(record.observables), figsize=(4.2 * len(record.observables), 4.2), squeeze=False)
    for ax, k in zip(axes[0], record.observables):
        dem = np.array([c.numbers[k].dem for c in record.cases])
        err = np.array([c.numbers[k].dem_stderr for c in record.cases])
        for attr, band, style, label in (("theory", "theory_band", "o", "calibrated"),
                                         ("loo_theory", "loo_band", "s", "left out")):
            th = np.array([np.nan if getattr(c.numbers[k], attr) is None else getattr(c.numbers[k], attr)
                           for c in record.cases])
            bd = np.array([np.nan if getattr(c.numbers[k], band) is None else getattr(c.numbers[k], band)
                           for c in record.cases])
            ax.errorbar(th, dem, xerr=bd, yerr=err, fmt=style, ms=4, capsize=2, label=label,
                        mfc="none" if attr == "loo_theory" else None)
        finite = np.concatenate([dem[np.isfinite(dem)], [0.0]])
        top = 1.1 * float(np.max(finite)) if finite.size else 1.0
        ax.plot([0, top], [0, top], "k:", lw=1)
        ax.set_xlabel(f"theory {LABELS[k]}")
        ax.set_ylabel(f"DEM {LABELS[k]}")
        ax.legend(fontsize=7)
    fig.suptitle(f"{record.campaign}: fitted {', '.join(record.fitted)}; chi2/dof = {_cell(record.chi2_per_dof, 3)}")
    return save_figure(fig, directory / "calibration_cases.png")


def _correlation_figure(record: CalibrationRecord, directory: Path) -> str:
    """The fitted parameters' joint 68.3 % and 95.4 % covariance ellipses (Δχ² = 2.30 and 6.18 for two
    parameters), pairwise (one panel per pair; one parameter: its value and 1σ interval)."""
    names = record.fitted
    pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))] or [(0, 0)]
    fig, axes = new_figure(1, len(pairs), figsize=(4.2 * len(pairs), 4.0), squeeze=False)
    cov = np.array(record.covariance)
    for ax, (i, j) in zip(axes[0], pairs):
        pi, pj = record.parameters[names[i]], record.parameters[names[j]]
        if pi.stderr is None or pj.stderr is None:
            ax.set_title("not constrained by the cases", fontsize=8)
            continue
        if i == j:
            ax.errorbar([0], [pi.value], yerr=[pi.stderr], fmt="o", capsize=3)
            ax.set_ylabel(names[i])
            continue
        sub = cov[np.ix_([i, j], [i, j])]
        vals, vecs = np.linalg.eigh(sub)
        angle = np.linspace(0, 2 * np.pi, 200)
        for level, delta_chi2 in (("68.3 %", 2.30), ("95.4 %", 6.18)):
            circle = np.stack([np.cos(angle), np.sin(angle)]) * np.sqrt(delta_chi2 * np.maximum(vals, 0))[:, None]
            x, y = vecs @ circle
            ax.plot(pi.value + x, pj.value + y, "-", lw=1, label=level)
        ax.plot([pi.value], [pj.value], "k+")
        ax.set_xlabel(names[i])
        ax.set_ylabel(names[j])
        ax.legend(fontsize=7)
    return save_figure(fig, directory / "calibration_correlation.png")
