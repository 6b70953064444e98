"""The theory side of the paper's Figs. 2, 3 and 4, drawn with matplotlib (no screen needed)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from surfaceflow.infra.plotting import new_figure

from .analytical import solve_analytical, stopping_angle
from .mu_i import MuIRheology
from .parameters import TheoryParameters

#: The variations of Fig. 2's four panels: (field, label, dot-dashed value, dashed value).
FIG2_PANELS = (("e", "e", 0.4, 0.8), ("c", "c", 0.75, 1.00),
               ("mu_w", r"\mu_w", 0.15, 0.35), ("alpha", r"\alpha", 0.35, 0.45))
TAN_THETA_MAX = 1.0


def _flow_curve(params: TheoryParameters, n: int = 400):
    """(q, tan θ) over the flowing range tan θ_stop ≤ tan θ ≤ 1."""
    t = np.linspace(float(stopping_angle(params)), TAN_THETA_MAX, n)
    return solve_analytical(params, t).q, t


def figure2(params: TheoryParameters):
    """Fig. 2: sensitivity of q(tan θ) to e, c, μ_w and α at the gap of ``params`` (57 in the paper).

    Parameters
    ----------
    params : TheoryParameters

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_figure(2, 2, figsize=(9, 7.5), sharey=True)
    for ax, (field, label, low, high), tag in zip(axes.flat, FIG2_PANELS, "abcd"):
        for value, style in ((getattr(params, field), "-"), (low, "-."), (high, "--")):
            q, t = _flow_curve(replace(params, **{field: value}))
            ax.plot(q, t, style, color="k", label=f"${label} = {value:g}$")
        ax.set_xscale("log")
        ax.set_title(f"({tag}) sensitivity to ${label}$", fontsize=10)
        ax.legend(fontsize=8, loc="lower right")
    for ax in axes[:, 0]:
        ax.set_ylabel(r"$\tan\theta$")
    for ax in axes[1]:
        ax.set_xlabel("q (flow rate per unit width, $d^{3/2} g^{1/2}$)")
    fig.suptitle(f"Berzi & Jenkins (2011) analytical solution, W = {params.W:g}")
    return fig


def figure3(params: TheoryParameters, rheology: MuIRheology):
    """Fig. 3: h/W against q/W^{5/2}, the kinetic theory beside the μ(I) solution of Jop et al.

    Parameters
    ----------
    params : TheoryParameters
    rheology : MuIRheology

    Returns
    -------
    matplotlib.figure.Figure
    """
    q, t = _flow_curve(params)
    sol = solve_analytical(params, t)
    fig, ax = new_figure(figsize=(6, 4.5))
    ax.plot(q / params.W ** 2.5, sol.h / params.W, "-", color="k", label="kinetic theory (Berzi & Jenkins)")
    t_mu = np.linspace(rheology.mu_s, rheology.mu_2, 400)[1:-1]
    ax.plot(rheology.flow_rate(t_mu) / rheology.W ** 2.5, rheology.flowing_depth(t_mu) / rheology.W,
            "--", color="k", label=r"$\mu(I)$ (Jop et al. 2005)")
    ax.axhline((sol.k - params.alpha) / params.mu_w, color="0.6", lw=0.8)
    ax.text(1e-4, (sol.k - params.alpha) / params.mu_w,
            r" $(k-\alpha)/\mu_w$: a diffuse layer above", va="bottom", fontsize=8, color="0.4")
    ax.set_xscale("log")
    ax.set_xlim(1e-4, None)
    ax.set_xlabel(r"$q / W^{5/2}$")
    ax.set_ylabel(r"$h / W$")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(f"e={params.e:g}, α={params.alpha:g}, c={params.c:g}, μ_w={params.mu_w:g}", fontsize=9)
    return fig


def figure4(params: TheoryParameters):
    """Fig. 4: the stopping angle θ_stop (Eq. 24) against the gap W.

    Parameters
    ----------
    params : TheoryParameters

    Returns
    -------
    matplotlib.figure.Figure
    """
    W = np.geomspace(2.0, 200.0, 300)
    fig, ax = new_figure(figsize=(6, 4.5))
    tan_stop = np.array([float(stopping_angle(replace(params, W=w))) for w in W])
    ax.plot(W, np.degrees(np.arctan(tan_stop)), "-", color="k", label=r"Eq. (24)")
    ax.axhline(np.degrees(np.arctan(params.alpha)), color="0.6", lw=0.8, label=r"$\arctan\alpha$ (W → ∞)")
    ax.set_xscale("log")
    ax.set_xlabel("W (gap between the sidewalls, d)")
    ax.set_ylabel(r"$\theta_{stop}$ (degrees)")
    ax.legend(fontsize=8)
    ax.set_title(f"e={params.e:g}, α={params.alpha:g}, μ_w={params.mu_w:g}", fontsize=9)
    return fig
