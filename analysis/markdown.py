"""The one number format of every Markdown table and sentence analysis writes (report.md, its sections,
replicas.md, calibration.md), and the one way a record is written beside its Markdown: shared by the studies
and the pipeline, importing nothing of analysis."""
from __future__ import annotations

from pathlib import Path

from surfaceflow.infra.files import write_text_atomic


def fmt(x, digits: int = 4, missing: str = "—") -> str:
    """``x`` to ``digits`` significant digits (``f"{x:.4g}"``).

    Parameters
    ----------
    x : float, str or None
        A string is already a cell and passes through.
    digits : int, optional
    missing : str, optional
        Where there is no number (None).

    Returns
    -------
    str
    """
    if x is None:
        return missing
    if isinstance(x, str):
        return x
    return f"{x:.{digits}g}"


def fmt_pm(value, stderr, digits: int = 4, error_digits: int = 2) -> str:
    """``value ± stderr``, each by :func:`fmt` (``—`` for a missing one).

    Parameters
    ----------
    value, stderr : float or None
    digits, error_digits : int, optional

    Returns
    -------
    str
    """
    return f"{fmt(value, digits)} ± {fmt(stderr, error_digits)}"


def write_with_markdown(record, directory, name: str, markdown: str) -> list[str]:
    """``record`` as ``<name>.json`` and ``markdown`` as ``<name>.md`` in ``directory``, each atomically.

    Parameters
    ----------
    record : surfaceflow.infra.records.Record
    directory : path
        Made where missing.
    name : str
        The files' stem.
    markdown : str
        The Markdown text (a final newline is added where missing).

    Returns
    -------
    list of str
        The two names written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    record.write(directory / f"{name}.json")
    write_text_atomic(directory / f"{name}.md", markdown if markdown.endswith("\n") else markdown + "\n")
    return [f"{name}.json", f"{name}.md"]
