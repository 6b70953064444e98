"""A theory solution as the numbers a DEM case is compared on: holdup, flow_rate, surface_velocity
(u where ν = ``SURFACE_NU``) and the depths, under the names of :mod:`analysis.profiles.observables`."""
from __future__ import annotations

import numpy as np

from surfaceflow import DEPTH_LEVELS, depth_key
from surfaceflow.analytical import AnalyticalSolution

from ..criteria import SURFACE_NU


def analytical_numbers(sol: AnalyticalSolution, i: int = 0) -> dict:
    """The comparable numbers of angle ``i`` of an analytical solution.

    Parameters
    ----------
    sol : AnalyticalSolution
    i : int, optional
        The angle's index.

    Returns
    -------
    dict
        holdup, flow_rate, surface_velocity (u where ν = ``SURFACE_NU`` in its linear diffuse layer) and the depths
        (``depth_<key>``).
    """
    prof = sol.profiles(n_dense=400, n_diffuse=100)
    depths = {f"depth_{key}": value for key, value in sol.depths(i).items()}
    surface = float(sol.depth_at_volume_fraction(SURFACE_NU)[i])
    return {"holdup": float(sol.holdup[i]), "flow_rate": float(sol.q[i]),
            "surface_velocity": float(np.interp(surface, prof.y[i], prof.u[i])), **depths}


def full_numbers(sol) -> dict:
    """The comparable numbers of a converged :class:`surfaceflow.full.FullSolution`.

    Parameters
    ----------
    sol : FullSolution

    Returns
    -------
    dict
        Same keys as :func:`analytical_numbers`.
    """
    order = np.argsort(sol.profiles["y"])  # the solution runs from the surface down
    y, u = sol.profiles["y"][order], sol.profiles["u"][order]
    depths = {f"depth_{key}": float(sol.depths[key]) for key in (*map(depth_key, DEPTH_LEVELS), "paper")}
    return {"holdup": float(sol.holdup), "flow_rate": float(sol.q),
            "surface_velocity": float(np.interp(sol.depths[depth_key(SURFACE_NU)], y, u)), **depths}
