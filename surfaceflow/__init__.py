"""surfaceflow: the Berzi & Jenkins (2011) kinetic theory of surface flows between sidewalls.

The theory is dimensionless (particle diameter d, particle density ρ_p, gravity g). Frame: x down
the slope, y normal to the free surface (upwards, y = 0 at the bed), z across the channel.

Two subpackages are not the theory: :mod:`surfaceflow.infra`, the shared infrastructure below it and
below every stage, and :mod:`surfaceflow.cli`, the command line on top of every stage (``python -m
surfaceflow``), which nothing here imports.
"""
from surfaceflow.infra.errors import InvalidParameter

from .analytical import (
    DEPTH_LEVELS,
    AnalyticalSolution,
    critical_stress_ratio,
    depth_key,
    solve_analytical,
    stopping_angle,
    stopping_height,
)
from .mu_i import MuIRheology
from .parameters import TheoryParameters

__all__ = ["DEPTH_LEVELS", "AnalyticalSolution", "InvalidParameter", "MuIRheology", "TheoryParameters",
           "critical_stress_ratio", "depth_key", "solve_analytical", "stopping_angle", "stopping_height"]
