"""The one number format of every Markdown table and sentence analysis writes (report.md, its sections,
replicas.md, calibration.md): shared by the studies and the pipeline, importing nothing of analysis."""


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
