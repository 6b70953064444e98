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
    """(figure, axes) like ``pyplot.subplots`` with constrained layout; ``subplot_kw`` go to
    ``Figure.subplots`` (``sharey``, ``squeeze``, ...)."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, ncols, **subplot_kw)


def save_figure(fig: Figure, path) -> str:
    """Save ``fig`` atomically in the format the suffix of ``path`` names (png, pdf or svg); return
    the file name."""
    fmt = str(path).rsplit(".", 1)[-1].lower() if "." in Path(path).name else ""
    if fmt not in SUPPORTED_FORMATS:
        raise InvalidParameter("path", str(path), "a file name ending in " + ", ".join(f".{f}" for f in SUPPORTED_FORMATS))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=150, bbox_inches="tight")
    return Path(path).name
