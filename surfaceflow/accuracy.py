"""What the trapezoidal rule costs in accuracy: the analytical solution against the full solution.

For the reference set (W = 57) and angles on both sides of k, the full solution is computed by
continuation at several solver tolerances; each case records its wall time and the relative
difference of the analytical holdup, q and depths (the same conventions: ``DEPTH_LEVELS`` and the
paper's h) from the full solution at the finest tolerance.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from surfaceflow.infra.files import write_text_atomic
from surfaceflow.infra.plotting import new_figure, save_figure

from .analytical import DEPTH_LEVELS, depth_key, solve_analytical
from .branch import sweep_full
from .parameters import TheoryParameters

TOLERANCES = (1e-2, 1e-3, 1e-4)
ANGLES = (0.45, 0.5, 0.55, 0.58, 0.6, 0.65, 0.7, 0.8)


def accuracy_table(params: TheoryParameters = TheoryParameters(), angles=ANGLES, tolerances=TOLERANCES) -> dict:
    """The analytical solution against the full solution at each of ``angles``.

    The full solution is swept at each of ``tolerances`` (timed per case); the smallest tolerance is the reference.

    Parameters
    ----------
    params : TheoryParameters, optional
    angles : sequence of float, optional
        tan θ.
    tolerances : sequence of float, optional

    Returns
    -------
    dict
        ``parameters``, ``reference_tolerance``, ``rows`` (per angle), ``seconds_per_case`` (per tolerance) and
        ``analytical_seconds_per_case``.
    """
    analytical = solve_analytical(params, list(angles))
    runs = {}
    for tol in tolerances:
        start = time.perf_counter()
        sols = sweep_full(params, list(angles), tol=tol)
        runs[tol] = (sols, (time.perf_counter() - start) / len(angles))
    reference = runs[min(tolerances)][0]
    rows = []
    for i, t in enumerate(angles):
        ref = reference[i]
        row = {"tan_theta": t, "regime": analytical.regime_names[i], "converged": ref.success,
               "message": ref.message}
        a_depths = analytical.depths(i)
        if ref.success:
            row["full"] = {"holdup": ref.holdup, "q": ref.q, **{f"depth_{k}": v for k, v in ref.depths.items()
                                                                   if k != "dense_layer"}}
            row["analytical_error"] = {
                "holdup": float(analytical.holdup[i]) / ref.holdup - 1, "q": float(analytical.q[i]) / ref.q - 1,
                **{f"depth_{k}": a_depths[k] / ref.depths[k] - 1 for k in a_depths}}
            row["full_at_tolerance"] = {
                f"{tol:g}": ({"holdup_error": sols[i].holdup / ref.holdup - 1, "q_error": sols[i].q / ref.q - 1}
                             if sols[i].success else {"error": sols[i].message})
                for tol, (sols, _) in runs.items()}
        rows.append(row)
    return {"parameters": params.as_dict(), "reference_tolerance": min(tolerances), "rows": rows,
            "seconds_per_case": {f"{tol:g}": seconds for tol, (_, seconds) in runs.items()},
            "analytical_seconds_per_case": _time_analytical(params)}


def _time_analytical(params) -> float:
    t = np.linspace(0.42, 1.0, 100_000)
    start = time.perf_counter()
    solve_analytical(params, t)
    return (time.perf_counter() - start) / t.size


def markdown(table: dict) -> str:
    """accuracy.md: the relative difference analytical/full − 1 per angle, and the wall times.

    Parameters
    ----------
    table : dict
        Of :func:`accuracy_table`.

    Returns
    -------
    str
    """
    head = ["# The analytical solution against the full solution", "",
            f"Parameters: {', '.join(f'{k}={v:g}' for k, v in table['parameters'].items())}. Relative difference "
            f"analytical/full − 1; full at tolerance {table['reference_tolerance']:g}. Wall time per case: full "
            + ", ".join(f"{s * 1e3:.0f} ms at tol {tol}" for tol, s in table["seconds_per_case"].items())
            + f"; analytical {table['analytical_seconds_per_case'] * 1e9:.0f} ns.", "",
            "| tan θ | regime | holdup | q | " + "".join(f"depth ν={lvl:g} | " for lvl in DEPTH_LEVELS)
            + "depth (paper) |",
            "|---" * (len(DEPTH_LEVELS) + 5) + "|"]
    columns = ("holdup", "q", *(f"depth_{depth_key(lvl)}" for lvl in DEPTH_LEVELS), "depth_paper")
    for r in table["rows"]:
        if not r["converged"]:
            head.append(f"| {r['tan_theta']:g} | {r['regime']} | not converged: {r['message']} |"
                        + " |" * (len(columns) - 1))
            continue
        e = r["analytical_error"]
        head.append(f"| {r['tan_theta']:g} | {r['regime']} | "
                    + " | ".join(f"{100 * e[k]:+.1f} %" for k in columns) + " |")
    return "\n".join(head) + "\n"


def write_accuracy(directory, table: dict) -> list[str]:
    """Write accuracy.json, accuracy.md and accuracy.png in ``directory``.

    Parameters
    ----------
    directory : str or path-like
    table : dict
        Of :func:`accuracy_table`.

    Returns
    -------
    list of str
        The names written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    write_text_atomic(directory / "accuracy.json", json.dumps(table, indent=1, allow_nan=False) + "\n")
    write_text_atomic(directory / "accuracy.md", markdown(table))
    rows = [r for r in table["rows"] if r["converged"]]
    t = [r["tan_theta"] for r in rows]
    fig, ax = new_figure(figsize=(6.5, 4.5))
    for key, style in (("holdup", "o-"), ("q", "s-"), (f"depth_{depth_key(0.1)}", "^--"), ("depth_paper", "v:")):
        ax.plot(t, [100 * r["analytical_error"][key] for r in rows], style, label=key)
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_xlabel(r"$\tan\theta$")
    ax.set_ylabel("analytical / full − 1 (%)")
    ax.set_title("what the trapezoidal rule costs (reference set, W = 57)", fontsize=9)
    ax.legend(fontsize=8)
    return ["accuracy.json", "accuracy.md", save_figure(fig, directory / "accuracy.png")]
