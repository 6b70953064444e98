"""What a verdict could have detected: its acceptance window, the window's budget, and the rule that calls a
verdict too wide to tell ``inconclusive``.

A verdict accepts |DEM − theory| ≤ t σ_DEM + z σ_theory (:mod:`analysis.judging.compare`). Its resolution is that
bound relative to the theory, ``window`` = bound / |theory|: a theory wrong by less than the window passes
unseen. The window's budget splits its variance (t σ_DEM)² + z² Σ_i δ_i² into the DEM's noise and the
theory's terms δ_i (:attr:`analysis.records.Prediction.band_terms`: each input, and the discretisation),
each input's term split again into its named parts (``Parameter.components``: statistical, a definition's
spread) in proportion to their variances.

The rule (:func:`judged`): a verdict whose window is wider than the scene's ``numerics.resolution_target``
(absent: ``DEFAULT_RESOLUTION_TARGET``), or whose band lacks a term, cannot say ``agree``; where the averaging
window could hide a drift (the steady-state test's ``detectable`` drift of that number) of more than half the
window, ``agree`` cannot be said, nor ``disagree`` unless the difference exceeds the window and that drift
together. Such verdicts become ``inconclusive``, with the reason in the resolution.
"""
from __future__ import annotations

import numpy as np

from ..criteria import DEFAULT_RESOLUTION_TARGET, THEORY_Z
from ..records import Prediction, Resolution
from .prediction import DISCRETISATION

INCONCLUSIVE = "inconclusive"
DEM_NOISE = "DEM noise"
DISCRETISATION_TERM = "theory discretisation"


def resolution_target(scene) -> float:
    """The scene's ``numerics.resolution_target``, or ``DEFAULT_RESOLUTION_TARGET`` where it has none.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    float
    """
    target = scene["numerics.resolution_target"]
    return DEFAULT_RESOLUTION_TARGET if target is None else float(target)


def theory_variances(theory: Prediction, shifts: dict) -> dict:
    """The variance z² δ² that each named part of the theory's band adds to a window.

    An input's term is split over its ``components`` in proportion to their variances; the discretisation is one part.

    Parameters
    ----------
    theory : Prediction
    shifts : dict
        Per band term, the signed shift δ of one number (a float) or of a profile (an array, NaN where undefined);
        None entries are skipped.

    Returns
    -------
    dict
        Part name → variance (float or array, as the shifts).
    """
    out = {}
    for term, delta in shifts.items():
        if delta is None:
            continue
        variance = (THEORY_Z * np.nan_to_num(np.asarray(delta, float))) ** 2
        parts = theory.inputs[term].components if term in theory.inputs else {}
        total = sum(v * v for v in parts.values())
        if total > 0:
            for part, sigma in parts.items():
                out[f"{term}: {part}"] = out.get(f"{term}: {part}", 0.0) + variance * sigma * sigma / total
        else:
            key = DISCRETISATION_TERM if term == DISCRETISATION else term
            out[key] = out.get(key, 0.0) + variance
    return out


def resolution(bound: float | None, theory: float | None, statistical: float, variances: dict[str, float],
               target: float, detectable: float | None, incomplete=()) -> Resolution:
    """The resolution of one verdict.

    Parameters
    ----------
    bound : float or None
        Its allowed |DEM − theory|.
    theory : float or None
        The theory's value.
    statistical : float
        The DEM's part of the bound (t σ_DEM).
    variances : dict of str to float
        The theory's parts (:func:`theory_variances`).
    target : float
        The resolution target.
    detectable : float or None
        The drift the steady-state test could have missed (relative; None where the number is not tested).
    incomplete : sequence of str, optional
        The band terms that could not be solved (the window then is a lower bound: not conclusive).

    Returns
    -------
    Resolution
        Without a window (not conclusive) where there is no bound or no non-zero finite theory value.
    """
    budget = {DEM_NOISE: float(statistical) ** 2, **{k: float(v) for k, v in variances.items()}}
    total = sum(budget.values())
    shares = {k: v / total for k, v in budget.items()} if total > 0 else {}
    dominant = max(shares, key=shares.get) if shares else None
    if bound is None or theory is None or not np.isfinite(theory) or theory == 0.0:
        return Resolution(window=None, target=target, detectable_drift=detectable, budget=shares, dominant=dominant,
                          conclusive=False, reason="no theory value to measure the window against")
    window = float(bound / abs(theory))
    return _resolved(window, target, detectable, shares, dominant, incomplete)


def profile_resolution(bound, theory, counted, statistical, variances: dict[str, np.ndarray],
                       target: float) -> Resolution:
    """The resolution of a profile verdict.

    The window is the median over its counted points of bound / |theory|, the budget averaged over those points.

    Parameters
    ----------
    bound : array_like
    theory : array_like
        The theory's profile.
    counted : array_like of bool
        The points the verdict counted.
    statistical : array_like
        The DEM's part of the bound, on the same grid.
    variances : dict of str to numpy.ndarray
        The theory's parts, on the same grid.
    target : float

    Returns
    -------
    Resolution
    """
    theory = np.asarray(theory, float)
    ok = np.asarray(counted, bool) & np.isfinite(theory) & (theory != 0.0)
    if not ok.any():
        return Resolution(window=None, target=target, detectable_drift=None, budget={}, dominant=None,
                          conclusive=False, reason="no counted point to measure the window at")
    budget = {DEM_NOISE: np.asarray(statistical, float)[ok] ** 2,
              **{k: np.nan_to_num(np.asarray(v, float)[ok]) for k, v in variances.items()}}
    total = sum(budget.values())
    positive = total > 0
    shares = ({k: float(np.mean(v[positive] / total[positive])) for k, v in budget.items()} if positive.any() else {})
    dominant = max(shares, key=shares.get) if shares else None
    window = float(np.median(np.asarray(bound, float)[ok] / np.abs(theory[ok])))
    return _resolved(window, target, None, shares, dominant)


def _resolved(window, target, detectable, shares, dominant, incomplete=()) -> Resolution:
    reasons = []
    if incomplete:
        reasons.append(f"its band lacks the term(s) {', '.join(incomplete)} (their solves failed): the window is a "
                       "lower bound")
    if window > target:
        reasons.append(f"its window ±{100 * window:.3g} % is wider than the resolution target {100 * target:.3g} %")
    if detectable is not None and detectable > 0.5 * window:
        reasons.append(f"the steady-state test could miss a drift of {100 * detectable:.3g} %, more than half the "
                       f"window")
    return Resolution(window=window, target=target, detectable_drift=detectable, budget=shares, dominant=dominant,
                      conclusive=not reasons, reason="; ".join(reasons) if reasons else
                      f"window ±{100 * window:.3g} % within the target {100 * target:.3g} %")


def judged(verdict: str, res: Resolution | None, difference: float | None = None) -> str:
    """The verdict the resolution allows.

    ``agree`` only where the window is within the target and a missed drift could not hide a disagreement;
    ``disagree`` unless ``difference`` is within the window widened by the drift the steady-state test could miss;
    otherwise ``inconclusive``.

    Parameters
    ----------
    verdict : str
    res : Resolution or None
    difference : float, optional
        |DEM − theory| / |theory|.

    Returns
    -------
    str
    """
    if res is None or verdict not in ("agree", "disagree"):
        return verdict
    drift = res.detectable_drift is not None and res.window is not None and res.detectable_drift > 0.5 * res.window
    if verdict == "agree" and (drift or not res.conclusive):
        return INCONCLUSIVE
    if verdict == "disagree" and drift and (difference is None or difference <= res.window + res.detectable_drift):
        return INCONCLUSIVE
    return verdict


def in_window(dem, theory, bound) -> bool | None:
    """Whether |DEM − theory| ≤ ``bound``: another theory's number judged with a verdict's window.

    Parameters
    ----------
    dem, theory, bound : float or None

    Returns
    -------
    bool or None
        None where a side or the bound is missing.
    """
    if dem is None or theory is None or bound is None or not np.isfinite(theory):
        return None
    return bool(abs(dem - theory) <= bound)


def relative_difference(dem, theory) -> float | None:
    """|DEM − theory| / |theory|.

    Parameters
    ----------
    dem, theory : float or None

    Returns
    -------
    float or None
        None where either is missing or the theory is 0.
    """
    if dem is None or theory is None or not np.isfinite(dem) or not np.isfinite(theory) or theory == 0:
        return None
    return float(abs(dem - theory) / abs(theory))


def statistical_share(res: Resolution) -> float:
    """The share of a window's variance that falls as 1/T with the averaging time T.

    The DEM's noise and each input's statistical part (the definitions' spreads, the mapping and the discretisation
    stay).

    Parameters
    ----------
    res : Resolution

    Returns
    -------
    float
    """
    return float(sum(v for k, v in res.budget.items() if k == DEM_NOISE or k.endswith(": statistical")))


def averaging_for(res: Resolution, averaged: float, window: float) -> float | None:
    """The averaging time at which the verdict's window would be ``window``.

    From ``averaged`` with the statistical share s of its variance w² falling as 1/T and the rest staying:
    T = averaged · s w² / (window² − (1 − s) w²). The spread between realisations is counted with the DEM's noise,
    though averaging does not shrink it, so the time is a lower bound.

    Parameters
    ----------
    res : Resolution
    averaged : float
        The time it averaged.
    window : float
        The window wanted.

    Returns
    -------
    float or None
        None where the staying part alone is wider than ``window`` or the verdict has no window.
    """
    if res.window is None:
        return None
    share = statistical_share(res)
    fixed = (1.0 - share) * res.window ** 2
    if window ** 2 <= fixed:
        return None
    return float(averaged * share * res.window ** 2 / (window ** 2 - fixed))
