"""When did the flow become steady? From the thermo series of the flow stage."""
from __future__ import annotations

import numpy as np

#: Defaults: windows of 10 (d/g)^½, steady when the window means of the kinetic energy and of the
#: mean velocity change by less than 5 % between each of 3 consecutive pairs of windows.
WINDOW = 10.0
TOLERANCE = 0.05
CONSECUTIVE = 3


def steady_time(time, kinetic_energy, mean_velocity, window: float = WINDOW, tolerance: float = TOLERANCE,
                consecutive: int = CONSECUTIVE) -> float | None:
    """The start time of the first window from which the flow stays steady to the end, or None.

    ``time`` (n,), in any unit consistent with ``window``; the series are cut into windows of that
    length; window means m_i are steady from window j on when |m_{i+1} − m_i| ≤ tolerance·|m_i| for
    both series for every i ≥ j, and at least ``consecutive`` such pairs exist.
    """
    time = np.asarray(time, dtype=float)
    if time.size < 2:
        return None
    index = np.floor((time - time[0]) / window).astype(int)
    n = index.max()  # the last window is partial: left out
    if n < consecutive + 1:
        return None
    counts = np.bincount(index, minlength=n + 1)[:n]
    means = [np.bincount(index, weights=np.asarray(s, float), minlength=n + 1)[:n] / counts
             for s in (kinetic_energy, mean_velocity)]
    ok = np.ones(n - 1, dtype=bool)
    for m in means:
        ok &= np.abs(np.diff(m)) <= tolerance * np.abs(m[:-1])
    # the last run of True that reaches the end
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    first = bad[-1] + 1 if bad.size else 0
    if n - 1 - first < consecutive:
        return None
    return float(time[0] + first * window)
