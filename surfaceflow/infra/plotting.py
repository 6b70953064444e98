"""Figures without global matplotlib state: :func:`new_figure` builds a ``matplotlib.figure.Figure``
directly (no pyplot, so no backend is chosen and nothing needs closing), :func:`save_figure` writes it
atomically. The one figure writer of the suite."""
from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from .errors import InvalidParameter
from .files import atomic_path

SUPPORTED_FORMATS = ("png", "pdf", "svg")


def new_figure(nrows: int = 1, ncols: int = 1, figsize=(6, 4.5), **subplot_kw):
    """A figure and axes like ``pyplot.subplots``, with constrained layout.

    Parameters
    ----------
    nrows, ncols : int, optional
    figsize : tuple of float, optional
    **subplot_kw
        Go to ``Figure.subplots`` (``sharey``, ``squeeze``, ...).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : matplotlib.axes.Axes or numpy.ndarray of Axes
    """
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, ncols, **subplot_kw)


def save_figure(fig: Figure, path) -> str:
    """Save ``fig`` atomically in the format the suffix of ``path`` names (png, pdf or svg).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or path-like

    Returns
    -------
    str
        The file name.

    Raises
    ------
    InvalidParameter
        For a suffix other than the supported formats.
    """
    fmt = str(path).rsplit(".", 1)[-1].lower() if "." in Path(path).name else ""
    if fmt not in SUPPORTED_FORMATS:
        raise InvalidParameter("path", str(path), "a file name ending in " + ", ".join(f".{f}" for f in SUPPORTED_FORMATS))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=150, bbox_inches="tight")
    return Path(path).name
