"""Sizing the pile: its depth and number of particles, from the scene or from the theory.

When neither ``geometry.depth`` nor ``geometry.particles`` is given, the depth is the rough base,
plus the theory's predicted flowing depth h (never less than the stopping height), plus
``geometry.bed_margin`` of creeping bed, so the flow never reaches the base and no more particles are
simulated than needed. The theory parameters for this come from ``[sizing]``; the sidewall friction
of the theory is ``sizing.wall_mobilisation`` times the particle-wall friction, because the friction
mobilised at DEM sidewalls is well below the contact coefficient (about half of it, LIGGGHTS.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from surfaceflow.analytical import solve_analytical, stopping_height
from surfaceflow.infra.errors import InputError, InvalidParameter
from surfaceflow.parameters import TheoryParameters

#: Solid fraction of the settled pile used to turn a depth into a number of particles and back.
PILE_PACKING = 0.58


@dataclass(frozen=True)
class PileSize:
    """depth (d, base included), particles, and where they came from ('given' or 'theory');
    predicted_flowing_depth is the theory's h (d), None when the depth was given."""

    depth: float
    particles: int
    source: str
    predicted_flowing_depth: float | None


def sizing_theory(scene) -> TheoryParameters:
    """The theory's parameters of the scene's ``sizing`` section.

    μ_w is ``sizing.wall_mobilisation`` times the scene's wall friction; W the sidewall gap.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    TheoryParameters
    """
    s = scene.values["sizing"]
    return TheoryParameters(e=s["e"], alpha=s["alpha"], c=s["c"], mu_w=s["wall_mobilisation"] * scene.wall_friction,
                            W=scene["sidewalls.gap"])


def size_pile(scene) -> PileSize:
    """The pile's depth and number of particles.

    Given (``geometry.particles`` or ``geometry.depth``), or from the theory: the base thickness, the analytical
    flowing depth h at the scene's slope (at least the stopping height) and the bed margin.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    PileSize

    Raises
    ------
    InputError
        Where the sizing theory's parameters are out of range (named ``sizing.<key>``).
    """
    geo = scene.values["geometry"]
    area = geo["length"] * scene["sidewalls.gap"]  # in d²
    per_depth = PILE_PACKING * area / (math.pi / 6.0 * scene.mean_particle_volume)  # particles per d of depth
    if geo["particles"] is not None:
        return PileSize(geo["particles"] / per_depth, geo["particles"], "given", None)
    if geo["depth"] is not None:
        return PileSize(geo["depth"], max(1, round(geo["depth"] * per_depth)), "given", None)
    try:
        params = sizing_theory(scene)
        h = float(solve_analytical(params, [scene.tan_theta]).h[0])
    except InvalidParameter as exc:
        raise InputError(f"sizing.{exc}") from None  # e.g. "sizing.e=0.95 is out of range: ..."
    h = max(h, float(stopping_height(params.e, params.alpha)))
    depth = geo["base_thickness"] + h + geo["bed_margin"]
    return PileSize(depth, round(depth * per_depth), "theory", h)
