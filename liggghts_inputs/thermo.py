"""Reading LIGGGHTS logs: the thermo table, the version line, and the reasons a run failed."""
from __future__ import annotations

import re

import numpy as np

VERSION_PATTERN = re.compile(r"LIGGGHTS \(Version ([^)]*)\)")
#: Log lines that make a run ``failed`` whatever the exit status, with the reason they give.
FAILURE_PATTERNS = (
    (re.compile(r"^ERROR.*$", re.M), "LIGGGHTS error"),
    (re.compile(r"^.*Lost atoms.*$", re.M), "lost particles"),
    (re.compile(r"^WARNING: Particle insertion: Less insertions than requested.*$", re.M),
     "fewer particles inserted than requested"),
    (re.compile(r"^WARNING:.*time[- ]?step.*$", re.M | re.I), "timestep check"),
)


def liggghts_version(text: str) -> str | None:
    """The LIGGGHTS version a log names, or None.

    Parameters
    ----------
    text : str

    Returns
    -------
    str or None
    """
    m = VERSION_PATTERN.search(text)
    return m.group(1) if m else None


def failure_reason(text: str) -> str | None:
    """The first failure a log reports, as 'reason: the log line', or None.

    Parameters
    ----------
    text : str

    Returns
    -------
    str or None
    """
    found = []
    for pattern, reason in FAILURE_PATTERNS:
        m = pattern.search(text)
        if m:
            found.append((m.start(), f"{reason}: {m.group(0).strip()}"))
    return min(found)[1] if found else None


def thermo_table(text: str) -> dict[str, np.ndarray]:
    """Every thermo row of a log as columns keyed by the header names (Step, Atoms, KinEng, ...).

    A header is a line starting with 'Step'; rows are the lines of numbers that follow it. Rows of all runs of a log
    are concatenated in order; a repeated step (the row each run starts and ends with) is kept once.

    Parameters
    ----------
    text : str

    Returns
    -------
    dict of str to numpy.ndarray
    """
    columns: list[str] | None = None
    rows: list[list[float]] = []
    for line in text.splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] == "Step":
            columns = words
            continue
        if columns is None or len(words) != len(columns):
            continue
        try:
            values = [float(w) for w in words]
        except ValueError:
            continue
        if rows and values[0] == rows[-1][0]:
            rows[-1] = values
        else:
            rows.append(values)
    if columns is None:
        return {}
    data = np.array(rows, dtype=float).reshape(-1, len(columns))
    return {name: data[:, i] for i, name in enumerate(columns)}



def join_on_step(tables, key: str = "Step") -> dict[str, np.ndarray]:
    """Column tables of consecutive runs joined in order, each ``key`` once.

    The rows of a later table whose ``key`` is not past the last one kept are dropped (a continuation from a restart
    repeats the last step of the run before it).

    Parameters
    ----------
    tables : iterable of dict
        name → (n,).
    key : str, optional

    Returns
    -------
    dict of str to numpy.ndarray
    """
    tables = list(tables)
    out = tables[0]
    for table in tables[1:]:
        later = table[key] > (out[key][-1] if out[key].size else -np.inf)
        out = {name: np.concatenate([out[name], table[name][later]]) for name in out}
    return out
