"""The cases a campaign study sees: the done, steady cases of a campaign directory (:func:`steady_cases`),
each as the calibration fits it (:class:`CaseData`, :func:`campaign_cases`), and the calibration's control,
cases the full solution itself made (:func:`theory_cases`)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dem_cases.campaign import Campaign
from surfaceflow.infra.errors import InputError, InvalidParameter
from surfaceflow.infra.timeseries import blocked_correlation
from surfaceflow.parameters import TheoryParameters

from ..campaigns.campaign import case_state
from ..judging.origins import outside_range
from ..judging.prediction import theory_numbers_at
from ..profiles.profile_file import read_profiles
from ..records import ComparisonReport, Parameter

#: the inputs that may be fitted, in TheoryParameters' names
INPUTS = ("e", "c", "alpha", "mu_w")
DEFAULT_FIT = ("e", "c")
#: the DEM numbers the fit uses
OBSERVABLES = ("holdup", "flow_rate", "depth_paper")


@dataclass(frozen=True)
class CaseData:
    """One case as the fit sees it: ``dem`` maps each observable to (value, stderr); ``inputs`` the
    case's measured :class:`Parameter`s (e, alpha, c, mu_w); ``dem_correlation`` (3, 3) the correlation
    of its DEM numbers, in ``OBSERVABLES`` order (one run gives all three; None: independent); ``friction`` the
    particles' (material.friction; None where no scene says)."""

    label: str
    directory: str
    tan_theta: float
    W: float
    dem: dict
    inputs: dict
    dem_correlation: np.ndarray | None = None
    friction: float | None = None


def steady_cases(campaign: Campaign, root) -> tuple[list, dict[str, str]]:
    """The done cases of a campaign directory whose averaging window is steady.

    Parameters
    ----------
    campaign : Campaign
        The campaign the directory holds.
    root : path
        The campaign directory.

    Returns
    -------
    chosen : list of (case, ComparisonReport)
        The steady done cases with their ``report.json``.
    excluded : dict
        Label → why each other case is left out (not done, an unreadable report, not steady).
    """
    root = Path(root)
    chosen, excluded = [], {}
    for case in campaign.cases:
        state = case_state(case, root)
        if state["state"] != "done":
            excluded[case.label] = f"not done ({state['state']}{': ' + state['reason'] if state['reason'] else ''})"
            continue
        try:
            report = ComparisonReport.read(root / case.directory / "report.json")
        except InputError as exc:
            excluded[case.label] = f"report.json unreadable ({exc})"
            continue
        if not report.steady_state.steady:
            excluded[case.label] = f"not steady ({report.steady_state.message})"
            continue
        chosen.append((case, report))
    return chosen, excluded


def campaign_cases(campaign: Campaign, root, fit=DEFAULT_FIT) -> tuple[list[CaseData], dict[str, str]]:
    """The done, steady cases of a campaign directory as the calibration fits them.

    An input the fit does not fit must be measured; a fitted one that is not starts from the theory's
    reference value. Each case's DEM numbers' correlation comes from their series in its ``profiles.h5``.

    Parameters
    ----------
    campaign : Campaign
        The campaign the directory holds.
    root : path
        The campaign directory.
    fit : sequence of str
        The inputs the calibration fits.

    Returns
    -------
    cases : list of CaseData
    excluded : dict
        Label → why each other case is left out.
    """
    chosen, excluded = steady_cases(campaign, root)
    cases = []
    for case, report in chosen:
        dem = {c.name: (c.dem, c.dem_stderr) for c in report.comparisons if c.name in OBSERVABLES}
        missing = [k for k in OBSERVABLES if k not in dem or dem[k][0] is None or not dem[k][1]]
        if missing:
            excluded[case.label] = f"no DEM {', '.join(missing)} with a standard error"
            continue
        inputs = {k: report.parameters.get(k) for k in INPUTS}
        unmeasured = [k for k, p in inputs.items() if p is None or p.value is None]
        if [k for k in unmeasured if k not in fit]:
            excluded[case.label] = f"no measured {', '.join(k for k in unmeasured if k not in fit)}"
            continue
        outside = outside_range(inputs, [k for k in INPUTS if k not in fit])
        if outside is not None:  # a measured input the theory cannot take: the case's finding, named
            excluded[case.label] = outside
            continue
        reference = TheoryParameters()
        inputs.update({k: Parameter(getattr(reference, k), "not measured: the theory's reference value, to start from")
                       for k in unmeasured})
        try:
            series = read_profiles(root / case.directory / "profiles.h5").series
            correlation = blocked_correlation([series[k] for k in OBSERVABLES])
        except (InputError, KeyError) as exc:
            excluded[case.label] = f"no DEM series to correlate its numbers ({exc})"
            continue
        cases.append(CaseData(case.label, case.directory, float(report.tan_theta), float(case.scene["sidewalls.gap"]),
                              dem, inputs, correlation, float(case.scene["material.friction"])))
    return cases, excluded


def theory_cases(grid, inputs_of, truth: dict, relative_error: float = 0.01, factor=None) -> list[CaseData]:
    """The calibration's control: cases whose DEM numbers are the full solution's own.

    Parameters
    ----------
    grid : iterable of (float, float)
        The cases' (W, tan θ).
    inputs_of : callable
        ``inputs_of(W, tan θ)``: the case's measured inputs, a dict of :class:`Parameter` (e, alpha, c, mu_w).
    truth : dict
        The inputs the numbers are solved at instead of the measured ones (e.g. {"e": 0.7, "c": 0.6}).
    relative_error : float
        Each DEM number's standard error, relative to it.
    factor : callable, optional
        ``factor(W, tan θ, name)`` multiplies the number ``name`` of a case (a planted disagreement or
        model error).

    Returns
    -------
    list of CaseData
        In ``grid``'s order, labelled ``W<W>_tan<tan θ>``, without a DEM correlation.

    Raises
    ------
    InputError
        Where the full solution does not solve a case at ``truth`` (``field="truth"``).
    """
    cases = []
    for W, tan_theta in grid:
        inputs = inputs_of(W, tan_theta)
        values = {**{k: p.value for k, p in inputs.items()}, **truth}
        solved = theory_numbers_at(TheoryParameters(W=W, **values), tan_theta, True)
        if solved.solution != "full":
            raise InputError(f"W={W:g}, tan_theta={tan_theta:g}: no full solution at {truth} ({solved.message})",
                             field="truth")
        dem = {k: solved.numbers[k] * (factor(W, tan_theta, k) if factor else 1.0) for k in OBSERVABLES}
        cases.append(CaseData(f"W{W:g}_tan{tan_theta:g}", f"W{W:g}_tan{tan_theta:g}", float(tan_theta), float(W),
                              {k: (v, relative_error * abs(v)) for k, v in dem.items()}, inputs))
    return cases


def check_fit(fit) -> tuple[str, ...]:
    """The names to fit, validated.

    Parameters
    ----------
    fit : iterable of str
        The names asked for.

    Returns
    -------
    tuple of str
        Their distinct names, in order.

    Raises
    ------
    InvalidParameter
        Where ``fit`` is empty or names anything but ``INPUTS``.
    """
    names = tuple(dict.fromkeys(fit))
    unknown = [n for n in names if n not in INPUTS]
    if not names or unknown:
        raise InvalidParameter("fit", ",".join(fit), f"one or more of {', '.join(INPUTS)}")
    return names


def excluded_summary(excluded: dict[str, str]) -> str:
    """The excluded cases and why, in one parenthesis for a one-line error.

    Parameters
    ----------
    excluded : dict
        Label → why.

    Returns
    -------
    str
        '' when none.
    """
    return f" ({'; '.join(f'{k}: {v}' for k, v in excluded.items())})" if excluded else ""


def excluded_lines(excluded: dict[str, str]) -> list[str]:
    """The markdown list of a campaign study's excluded cases and why.

    Parameters
    ----------
    excluded : dict
        Label → why.

    Returns
    -------
    list of str
        No lines when none.
    """
    return ["", "Excluded cases:", "", *[f"- {k}: {v}" for k, v in excluded.items()]] if excluded else []
