"""The theory's prediction for given inclinations as one JSON-able mapping (what ``surfaceflow predict``
prints with ``--json``), and the same as a readable table.

:func:`analytical_prediction` holds the paper's approximate analytical solution at each angle;
:func:`full_prediction` the same keys from the full boundary-value solution (:mod:`surfaceflow.full`),
with its status, message, depths, holdup and profiles per angle. Units: d, ρ_p, g.
"""
from __future__ import annotations

import dataclasses
import math

from .analytical import REGIMES, solve_analytical, stopping_angle, stopping_height
from .branch import sweep_full
from .full import solve_with_wall_law
from .parameters import TheoryParameters

#: the numbers of a solution row besides its angle and regime
NUMBERS = ("H", "h", "p_0", "p_H", "u_H", "q_H", "q")


def analytical_prediction(params: TheoryParameters, tan_theta) -> dict:
    """The analytical solution at each inclination.

    Parameters
    ----------
    params : TheoryParameters
    tan_theta : float or array_like

    Returns
    -------
    dict
        ``{"parameters", "k", "h_stop", "tan_theta_stop", "solutions"}``: one row of H, h, p_0, p_H, G_bar, u_H, q_H,
        q and the regime per angle.

    Raises
    ------
    InvalidParameter
        As :func:`surfaceflow.analytical.solve_analytical`.
    """
    sol = solve_analytical(params, tan_theta)
    rows = [
        {"tan_theta": float(sol.tan_theta[i]), "regime": REGIMES[sol.regime[i]],
         **{name: float(getattr(sol, name)[i]) for name in ("H", "h", "p_0", "p_H", "G_bar", "u_H", "q_H", "q")}}
        for i in range(sol.tan_theta.size)
    ]
    return {"parameters": params.as_dict(), "k": sol.k,
            "h_stop": float(stopping_height(params.e, params.alpha)),
            "tan_theta_stop": float(stopping_angle(params)), "solutions": rows}


def full_prediction(params: TheoryParameters, tan_theta, density_gradient_flux: bool = False, wall_law=None,
                    **options) -> dict:
    """The analytical keys from the full solution, with status and message per angle and the profiles.

    H is the top of the dense algebraic layer, where L reaches 1; h the paper's depth applied to it; no_flow below the
    analytical stopping angle (Eq. 24).

    Parameters
    ----------
    params : TheoryParameters
    tan_theta : float or array_like
    density_gradient_flux : bool, optional
        The optional Garzó–Dufty flux.
    wall_law : WallFrictionLaw, optional
        The wall-friction law (:class:`surfaceflow.wall_law.WallFrictionLaw`; each angle's law solution continued
        from its constant-μ_w one).
    **options
        Go to the sweep and the wall law's continuation (:func:`surfaceflow.branch.sweep_full`,
        :func:`surfaceflow.full.solve_with_wall_law`: ``tol``, ``max_nodes``, ``max_solves``); the defaults are
        theirs.

    Returns
    -------
    dict
        ``"effects"`` records the flux and the law; a converged row also holds ``solutions``, ``holdup_spread``,
        ``q_spread`` and ``branch`` (the record of the branch's continuation, :mod:`surfaceflow.branch`; None for
        collocation).
    """
    result = analytical_prediction(params, tan_theta)
    flowing = [i for i, row in enumerate(result["solutions"]) if row["regime"] != "no_flow"]
    angles = [result["solutions"][i]["tan_theta"] for i in flowing]
    sols = sweep_full(params, angles, density_gradient_flux=density_gradient_flux, **options)
    if wall_law is not None:
        sols = [solve_with_wall_law(params, t, wall_law, sol, density_gradient_flux=density_gradient_flux, **options)
                if sol.success else sol for t, sol in zip(angles, sols)]
    for row in result["solutions"]:
        row.update({k: 0.0 for k in NUMBERS}, G_bar=None, status=0, message="below the stopping angle",
                   profiles=None)
    for i, sol in zip(flowing, sols):
        row = result["solutions"][i]
        if not sol.success:
            row.update({k: None for k in NUMBERS}, status=sol.status, message=sol.message)
            continue
        pr = sol.profiles
        row.update(H=sol.depths["dense_layer"], h=sol.depths["paper"], p_0=sol.p_0, p_H=sol.p_H, u_H=sol.u_H,
                   q_H=sol.q_H, q=sol.q, status=0, message=sol.message,
                   depths={k: v for k, v in sol.depths.items()}, holdup=sol.holdup,
                   solutions=sol.solutions, holdup_spread=sol.holdup_spread, q_spread=sol.q_spread,
                   branch=None if sol.branch is None else dataclasses.asdict(sol.branch),
                   profiles={k: pr[k].tolist() for k in ("y", "p", "u", "nu", "T", "stress_ratio", "L")})
    result["method"] = "full"
    result["effects"] = {"density_gradient_flux": density_gradient_flux,
                         "wall_friction_law": None if wall_law is None else dataclasses.asdict(wall_law)}
    return result


def prediction_table(result: dict) -> str:
    """A prediction of :func:`analytical_prediction` or :func:`full_prediction` as a text table.

    Parameters
    ----------
    result : dict

    Returns
    -------
    str
    """
    par = result["parameters"]
    lines = [
        f"Berzi & Jenkins (2011) {'full boundary-value' if result.get('method') == 'full' else 'analytical'} "
        "solution (units: d, rho_p, g)",
        "parameters: " + ", ".join(f"{k}={v:g}" for k, v in par.items()),
        f"k = {result['k']:.4f}   h_stop = {result['h_stop']:.4f}   tan(theta_stop) = {result['tan_theta_stop']:.4f}"
        f"   (theta_stop = {math.degrees(math.atan(result['tan_theta_stop'])):.2f} deg)",
        "",
    ]
    cols = ("tan_theta", "H", "h", "p_0", "p_H", "u_H", "q_H", "q")
    lines.append(f"{'tan_theta':>9} {'deg':>6} {'regime':>13} " + " ".join(f"{c:>11}" for c in cols[1:]))
    for row in result["solutions"]:
        lines.append(f"{row['tan_theta']:9.4f} {math.degrees(math.atan(row['tan_theta'])):6.2f} {row['regime']:>13} "
                     + " ".join(f"{row[c]:11.5g}" if row[c] is not None else f"{'failed':>11}" for c in cols[1:]))
    failed = [row for row in result["solutions"] if row.get("status") not in (None, 0)]
    if failed:  # what cannot be solved says why: the solver's status and message
        lines += [""] + [f"tan_theta = {row['tan_theta']:.4f}: not solved (status {row['status']}): {row['message']}"
                         for row in failed]
    branch = [row for row in result["solutions"] if row.get("branch")]
    if branch:  # solved past collocation's limit, through the branch's folds: how, and how many solutions
        lines += [""] + [f"tan_theta = {row['tan_theta']:.4f}: {row['message']}" for row in branch]
    return "\n".join(lines)
