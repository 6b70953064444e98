"""Is the flow steady? Trend tests on the observables a verdict uses.

For every observable the relative drift across the window (least-squares slope × window length / |mean|,
:func:`surfaceflow.infra.timeseries.relative_drift`) is tested. A window is *drifting* when some observable's drift
is both beyond ``tolerance`` (the scene's ``numerics.steady_tolerance``, 2 % by default: the drift that
matters) and beyond its noise (|drift| > t·σ at the family-wise ``CONFIDENCE``, Bonferroni over the
observables: a drift that is real), or when a drift is beyond ``GROSS_DRIFT`` tolerances whatever its noise
(a window across which an observable changes by more than 8 % does not stand for a steady state, and a
transient that ends inside the window — a ramp, then a plateau — inflates its own error); it is *steady*
otherwise, and each drift carries ``detectable``, min(max(tolerance, t·σ), GROSS_DRIFT·tolerance), the
smallest drift this window would have caught, which the message reports where the noise makes it larger
than the tolerance: a window drifts exactly when some |drift| exceeds its ``detectable``. A window without an
error for some drift (fewer than 3 blocks) cannot be judged and is drifting.

Why both, and why 99 %: the false-alarm rate of a stationary flow must be known. With the tolerance alone
a window whose drift error is comparable to the tolerance (the positive control's 290-windows: σ of 1–2 %)
fails by chance most of the time (99 % of stationary AR(1) windows like the main job's, six observables);
with significance at a nominal 95 % it still fails 12 % of them, because a drift error read from 10–30
blocks is too often low. At a nominal 99 %, with the gross limit, the rate measured on such windows is
0–5 % where the drift errors are at most the tolerance and 9 % where they reach twice it
(``tests/test_steady_thermo.py``), so a stationary flow is called drifting about 5 % of the time, while a
drift of 4× the tolerance that its noise resolves is always caught.

The run stage tests the thermo series (kinetic energy, mean downslope velocity of the flowing particles)
on windows [t₀, end] with t₀ on a grid of ``WINDOW`` and at least ``MIN_WINDOW`` long, and reports the t₀
whose window holds the most effectively independent values among those that pass (:func:`steady_state`:
the earliest passing t₀ would keep the end of a transient that the lenient test lets through); the
analysis tests the averaging window itself on the observables of the verdict (:mod:`analysis.judging.compare`).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from dem_cases.scene import MIN_STEADY_FLOW_TIME, SCHEMA
from surfaceflow.infra.timeseries import blocked_stderr, relative_drift

from .records import DriftRecord, SteadyState

STEADY_TOLERANCE = SCHEMA["numerics"]["steady_tolerance"].default
#: family-wise confidence of the trend test: a stationary flow is called drifting ≲ 5 % of the time (above)
CONFIDENCE = 0.99
#: the false-alarm rate that CONFIDENCE and GROSS_DRIFT give a stationary flow (measured in the tests)
FALSE_ALARM_RATE = 0.05
#: a drift beyond this many tolerances is drifting whatever its noise (above)
GROSS_DRIFT = 4.0
#: candidate starts of the steady window, every WINDOW (d/g)^½ of the flow stage
WINDOW = 10.0
#: the shortest window a steady state is judged on, (d/g)^½ (the scene's shortest steady flow stage)
MIN_WINDOW = MIN_STEADY_FLOW_TIME


def steady_window(scene) -> float:
    """The shortest steady window a scene's chunked run stops on: numerics.min_steady_window, else ``MIN_WINDOW``.

    Parameters
    ----------
    scene : dem_cases.scene.Scene

    Returns
    -------
    float
        (d/g)^½.
    """
    return scene["numerics.min_steady_window"] or MIN_WINDOW


def window_state(time, series: dict, tolerance: float = STEADY_TOLERANCE,
                 confidence: float = CONFIDENCE) -> SteadyState:
    """The trend test of the window time[0]..time[-1] on each series of ``series``.

    Parameters
    ----------
    time : array_like, shape (n,)
    series : dict of str to array_like
        name → (n,).
    tolerance : float, optional
    confidence : float, optional
        Shared by the series (per series 1 − (1 − confidence)/count).

    Returns
    -------
    SteadyState
    """
    time = np.asarray(time, dtype=float)
    drifts = {name: relative_drift(time, np.asarray(x, dtype=float)) for name, x in series.items()}
    per_test = 1.0 - (1.0 - confidence) / max(len(drifts), 1)
    # beyond the tolerance and beyond t·σ, or beyond the gross limit: beyond what the window can detect
    detectable = {name: min(max(tolerance, d.threshold(per_test)), GROSS_DRIFT * tolerance) for name, d in drifts.items()}
    failing = [name for name, d in drifts.items() if not math.isfinite(d.stderr) or abs(d.relative) > detectable[name]]
    criterion = {"tolerance": tolerance, "confidence": confidence, "per_observable_confidence": per_test,
                 "gross_drift": GROSS_DRIFT, "window": [float(time[0]), float(time[-1])], "unit": "(d/g)^1/2"}
    record = {name: DriftRecord(relative=d.relative, stderr=d.stderr, dof=d.dof, detectable=detectable[name])
              for name, d in drifts.items()}
    span = f"t = {time[0]:g}..{time[-1]:g} (d/g)^1/2"
    if failing:
        worst = max(failing, key=lambda n: abs(drifts[n].relative))
        d = drifts[worst]
        if not math.isfinite(d.stderr):
            why = f"{worst} has too few blocks across {span} for its drift to have an error"
        else:
            why = f"{worst} changes by {100 * d.relative:+.1f} ± {100 * d.stderr:.1f} % across {span}"
        return SteadyState(steady=False, since=None, verdict="drifting", drift=record, criterion=criterion,
                           message=f"drifting: {why} (allowed {100 * tolerance:g} %, or within its noise)")
    coarsest = max(detectable, key=detectable.get)
    resolution = "" if detectable[coarsest] <= tolerance else \
        f"; {coarsest}'s noise hides drifts up to {100 * detectable[coarsest]:.1f} %"
    return SteadyState(steady=True, since=float(time[0]), verdict="steady", drift=record, criterion=criterion,
                       message=f"steady from t = {time[0]:g} (d/g)^1/2 (no drift beyond {100 * tolerance:g} % "
                               f"and its noise{resolution})")


def effective_samples(series: dict) -> float:
    """The number of effectively independent values in the least informative of ``series``.

    var(x) / SE², SE the blocked standard error of the mean (Chodera, J. Chem. Theory Comput. 12, 1799, 2016:
    N_eff = n / g, g the statistical inefficiency).

    Parameters
    ----------
    series : dict of str to numpy.ndarray
        name → (n,).

    Returns
    -------
    float
        0 without series.
    """
    counts = []
    for x in series.values():
        error = blocked_stderr(x)
        variance = float(np.var(x, ddof=1)) if x.size > 1 else 0.0
        counts.append(float(x.size) if error.stderr == 0.0 or variance == 0.0 else
                      0.0 if not math.isfinite(error.stderr) else variance / error.stderr ** 2)
    return min(counts) if counts else 0.0


def steady_state(time, series: dict, tolerance: float = STEADY_TOLERANCE, confidence: float = CONFIDENCE,
                 window: float = WINDOW, min_window: float = MIN_WINDOW) -> SteadyState:
    """The steady window [t₀, end].

    Among the starts t₀ on a grid of ``window`` that leave at least ``min_window``, the one whose window holds the
    most effectively independent values (:func:`effective_samples`: a transient kept in the window inflates the
    statistical inefficiency more than its length adds, so it is cut where it ends, and the mean is then the most
    precise the run allows) that passes :func:`window_state`, trying the starts in order of that number; if none
    passes, the drifting state of the most informative window (or of the whole series when it is shorter than
    ``min_window``).

    Parameters
    ----------
    time : array_like, shape (n,)
    series : dict of str to array_like
        name → (n,).
    tolerance : float, optional
    confidence : float, optional
    window : float, optional
        The grid of starts.
    min_window : float, optional

    Returns
    -------
    SteadyState
    """
    time = np.asarray(time, dtype=float)
    series = {name: np.asarray(x, dtype=float) for name, x in series.items()}
    if time.size < 4 or time[-1] - time[0] < min_window:
        state = window_state(time, series, tolerance, confidence) if time.size >= 4 else None
        message = f"not steady: the flow stage ({time[-1] - time[0] if time.size else 0:g} (d/g)^1/2) is shorter than " \
                  f"the {min_window:g} (d/g)^1/2 a steady state is judged on"
        return SteadyState(steady=False, since=None, verdict="drifting", drift=state.drift if state else {},
                           criterion={"tolerance": tolerance, "confidence": confidence, "min_window": min_window},
                           message=message)
    starts = time[0] + window * np.arange(int((time[-1] - time[0] - min_window + 1e-9) // window) + 1)
    windows = [time >= start - 1e-9 for start in starts]
    sliced = [{n: x[keep] for n, x in series.items()} for keep in windows]
    information = [effective_samples(w) for w in sliced]
    order = sorted(range(len(starts)), key=lambda k: (-information[k], k))
    tried = []
    for k in order:
        tried.append(window_state(time[windows[k]], sliced[k], tolerance, confidence))
        if tried[-1].steady:
            break
    state = tried[-1] if tried[-1].steady else tried[0]
    criterion = {**state.criterion, "window_grid": window, "min_window": min_window,
                 "start": "most effectively independent values"}
    return state.replace(criterion=criterion)


class ChunkDecision(NamedTuple):
    """What a chunked run does next: ``action`` stop | continue | fail, the steady state of the flow so
    far, and why (the run's ``stop_reason``)."""

    action: str
    steady: SteadyState
    reason: str


def relative_precision(time, series: dict, since: float) -> tuple[str, float]:
    """The least precise of ``series`` over t ≥ ``since`` and its relative standard error of the mean.

    Blocked on its plateau, :func:`surfaceflow.infra.timeseries.blocked_stderr`.

    Parameters
    ----------
    time : array_like, shape (n,)
    series : dict of str to array_like
    since : float

    Returns
    -------
    name : str
    relative : float
        inf for a zero mean.
    """
    keep = np.asarray(time) >= since - 1e-9
    relative = {}
    for name, x in series.items():
        error = blocked_stderr(np.asarray(x)[keep])
        relative[name] = error.stderr / abs(error.mean) if error.mean else math.inf
    worst = max(relative, key=relative.get)
    return worst, relative[worst]


def chunk_decision(time, series: dict, tolerance: float, target: float | None, flown: float, cap: float,
                   min_chunk: float, chunks: int, min_window: float = MIN_WINDOW) -> ChunkDecision:
    """numerics.max_flow_time: whether to stop, continue or fail after a chunk of flow.

    Stop when the flow is steady over a window of at least ``min_window`` (:func:`steady_state`;
    numerics.min_steady_window) and, with a ``target``, the relative standard error of every series over the steady
    window is at most it; else continue, unless less than ``min_chunk`` is left of the ``cap``: then a flow that is
    not steady fails, and a steady one stops, short of its target.

    Parameters
    ----------
    time : array_like
    series : dict
    tolerance : float
    target : float or None
    flown : float
        (d/g)^½ of flow so far.
    cap : float
    min_chunk : float
    chunks : int
        Chunks so far.
    min_window : float, optional

    Returns
    -------
    ChunkDecision
    """
    steady = steady_state(time, series, tolerance, min_window=min_window)
    worst, relative = relative_precision(time, series, steady.since) if steady.steady else (None, math.inf)
    flow = f"after {flown:.4g} (d/g)^1/2 of flow in {chunks} chunk(s)"
    at_cap = cap - flown < min_chunk
    if steady.steady and (target is None or relative <= target):
        precision = "" if target is None else f"; {worst} known to {100 * relative:.2g} % (target {100 * target:g} %)"
        return ChunkDecision("stop", steady, f"{steady.message}{precision}, {flow}")
    if not at_cap:
        why = steady.message if not steady.steady else f"{worst} known to {100 * relative:.2g} % only"
        return ChunkDecision("continue", steady, f"continuing {flow}: {why}")
    if not steady.steady:
        return ChunkDecision("fail", steady, f"not steady within numerics.max_flow_time={cap:.4g}, {flow}: "
                                             f"{steady.message}")
    return ChunkDecision("stop", steady, f"numerics.max_flow_time={cap:.4g} reached {flow}: steady, but {worst} is "
                                         f"known to {100 * relative:.2g} %, above numerics.target_stderr={target:g}")
