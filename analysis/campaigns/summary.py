"""`surfaceflow campaign summary DIR`: one row per finished case, and the paper's figures with DEM points.

``summary.h5``: the group ``/cases`` holds one dataset per column, one row per done case (label,
directory, tan_theta, W, mu_w (the particle–wall friction), e_n, friction; the DEM's holdup, depths,
flow rate, surface velocity, effective wall friction and measured alpha, each with ``<name>_stderr``;
the analytical and the full theory's holdup, depth (ν = 0.1 convention) and q of the case's own report,
with its measured inputs (e mapped, α and μ_w measured, c = 0.5), and ``theory_error`` where the theory
does not apply). Figures: q against tan θ per
W (Fig. 2 style), h/W against q/W^{5/2} (Fig. 3 style) and, where some case does not flow, tan θ_stop
against W (Fig. 4 style); written atomically.
"""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from dem_cases.campaign import Campaign
from surfaceflow.analytical import solve_analytical, stopping_angle
from surfaceflow.infra.errors import InvalidParameter
from surfaceflow.infra.files import atomic_path
from surfaceflow.infra.plotting import new_figure, save_figure
from surfaceflow.parameters import TheoryParameters

from ..records import ComparisonReport, Measurement
from .campaign import case_state

MEASURED = ("holdup", "flow_rate", "surface_velocity", "depth_nu=0.5", "depth_nu=0.1", "depth_paper",
            "effective_wall_friction", "alpha")


def _theory(report: ComparisonReport) -> dict:
    """The report's own predictions (measured inputs): the full solution's holdup, depth (ν = 0.1) and q
    where it was the comparator, the analytical solution's beside; NaN where the theory does not apply,
    with the reason in ``theory_error``."""
    th = report.theory
    full = th.numbers if th.solution == "full" else {}
    out = {"theory_error": th.error or ""}
    for prefix, numbers in (("analytical", th.analytical), ("full", full)):
        out.update({f"{prefix}_holdup": numbers.get("holdup"), f"{prefix}_q": numbers.get("flow_rate"),
                    f"{prefix}_depth": numbers.get("depth_nu=0.1")})
    return out


def summary_rows(campaign: Campaign, root: Path) -> list[dict]:
    """One row per done case: label, directory, scene settings, the DEM's numbers with errors, the theory's.

    The theory's numbers are the report's own predictions (:func:`_theory`).

    Parameters
    ----------
    campaign : Campaign
    root : pathlib.Path

    Returns
    -------
    list of dict
    """
    rows = []
    for case in campaign.cases:
        if case_state(case, root)["state"] != "done":
            continue
        report = ComparisonReport.read(root / case.directory / "report.json")
        scene = case.scene
        row = {"label": case.label, "directory": case.directory, "tan_theta": scene.tan_theta,
               "W": scene["sidewalls.gap"], "mu_w": scene.wall_friction, "e_n": scene["material.restitution"],
               "friction": scene["material.friction"]}
        for name in MEASURED:
            m = report.measured.get(name, Measurement(None, None))
            row[name], row[f"{name}_stderr"] = m.value, m.stderr
        row.update(_theory(report))
        rows.append(row)
    return rows


def write_summary(campaign: Campaign, root) -> list[str]:
    """Write summary.h5 (one dataset per column of :func:`summary_rows`) and the figures under ``root``.

    Parameters
    ----------
    campaign : Campaign
    root : str or path-like

    Returns
    -------
    list of str
        The names written.
    """
    root = Path(root)
    rows = summary_rows(campaign, root)
    columns = sorted({k for r in rows for k in r})
    with atomic_path(root / "summary.h5") as tmp, h5py.File(tmp, "w") as h5:
        g = h5.create_group("cases")
        g.attrs["campaign"] = campaign.name
        g.attrs["units"] = "dimensionless: d, rho_p, g"
        for col in columns:
            values = [r.get(col) for r in rows]
            if all(isinstance(v, str) for v in values):
                g.create_dataset(col, data=np.array(values, dtype=h5py.string_dtype()))
            else:
                g.create_dataset(col, data=np.array([np.nan if v is None else v for v in values], dtype=float))
    return ["summary.h5", *_figures(rows, root)]


def _figures(rows: list[dict], root: Path) -> list[str]:

    written = []
    if not rows:
        return written
    Ws = sorted({r["W"] for r in rows})
    alpha = float(np.nanmean([r["alpha"] for r in rows if r["alpha"] is not None]))
    ref = rows[0]
    fig, ax = new_figure(figsize=(6.5, 4.5))
    for i, W in enumerate(Ws):
        color = f"C{i}"
        sel = [r for r in rows if r["W"] == W]
        ax.errorbar([r["flow_rate"] for r in sel], [r["tan_theta"] for r in sel],
                    xerr=[2 * (r["flow_rate_stderr"] or 0) for r in sel], fmt="o", color=color, label=f"DEM, W = {W:g}")
        try:
            params = TheoryParameters(e=ref["e_n"], alpha=alpha, mu_w=ref["mu_w"], W=W)
            t = np.linspace(float(stopping_angle(params)), max(r["tan_theta"] for r in rows) + 0.05, 200)
            ax.plot(solve_analytical(params, t).q, t, "-", color=color, lw=1)
        except InvalidParameter:
            pass
    ax.set_xscale("log")
    ax.set_xlabel("q (d^{3/2} g^{1/2})")
    ax.set_ylabel(r"$\tan\theta$")
    ax.set_title(f"DEM against the analytical theory (α = {alpha:.3g} measured, μ_w = {ref['mu_w']:g})", fontsize=9)
    ax.legend(fontsize=8)
    written.append(save_figure(fig, root / "flow_rate.png"))

    fig, ax = new_figure(figsize=(6.5, 4.5))
    for i, W in enumerate(Ws):
        sel = [r for r in rows if r["W"] == W]
        ax.plot([r["flow_rate"] / W ** 2.5 for r in sel], [r["depth_nu=0.1"] / W for r in sel], "o", color=f"C{i}",
                label=f"DEM, W = {W:g}")
    try:  # the analytical solution collapses exactly; drawn at the largest W, with the mean measured α
        params = TheoryParameters(e=ref["e_n"], alpha=alpha, mu_w=ref["mu_w"], W=Ws[-1])
        t = np.linspace(float(stopping_angle(params)), max(r["tan_theta"] for r in rows) + 0.05, 200)
        sol = solve_analytical(params, t)
        ax.plot(sol.q / Ws[-1] ** 2.5, sol.depth_at_volume_fraction(0.1) / Ws[-1], "k-", lw=1, label="theory (analytical)")
    except InvalidParameter:
        pass
    ax.set_xscale("log")
    ax.set_xlabel(r"$q / W^{5/2}$")
    ax.set_ylabel(r"$h / W$ (depth to ν = 0.1)")
    ax.set_title("does the DEM collapse with the sidewall scaling?", fontsize=9)
    ax.legend(fontsize=8)
    written.append(save_figure(fig, root / "scaling.png"))
    stopped = [r for r in rows if (r["flow_rate"] or 0) <= 0]
    if stopped:
        fig, ax = new_figure(figsize=(6.5, 4.5))
        ax.plot([r["W"] for r in stopped], [r["tan_theta"] for r in stopped], "o", label="DEM: no flow")
        ax.set_xlabel("W (d)")
        ax.set_ylabel(r"$\tan\theta_{stop}$")
        ax.legend(fontsize=8)
        written.append(save_figure(fig, root / "stopping_angle.png"))
    return written
