"""The one place where SI (LIGGGHTS) and the theory's dimensionless units meet.

Scales: length d, time (d/g)^½, velocity (g d)^½, mass ρ_p d³, force ρ_p g d³, stress ρ_p g d,
energy ρ_p g d⁴, energy flux ρ_p (g d)^{3/2}. A dimensionless value times its scale is the SI value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

STANDARD_GRAVITY = 9.81  # m/s², the value rendered into every LIGGGHTS input

_DIMENSIONS = {  # quantity -> (powers of d, ρ_p, g) of its scale
    "length": (1, 0, 0), "time": (0.5, 0, -0.5), "velocity": (0.5, 0, 0.5), "mass": (3, 1, 0),
    "force": (3, 1, 1), "stress": (1, 1, 1), "energy": (4, 1, 1), "angular_velocity": (-0.5, 0, 0.5),
    "flow_rate": (1.5, 0, 0.5),  # volume flow rate per unit width, d^{3/2} g^{1/2}
    "temperature": (1, 0, 1),  # granular temperature, g d
    "energy_flux": (1.5, 1, 1.5),  # flux of fluctuation energy, ρ_p (g d)^{3/2}
}


@dataclass(frozen=True)
class DemUnits:
    """Particle diameter d (m), particle density ρ_p (kg/m³) and gravity g (m/s²)."""

    diameter: float
    density: float
    gravity: float = STANDARD_GRAVITY

    @classmethod
    def of_scene(cls, scene) -> "DemUnits":
        """The units of a scene: its ``material.diameter`` and ``material.density``.

        Parameters
        ----------
        scene : Scene

        Returns
        -------
        DemUnits
        """
        return cls(scene["material.diameter"], scene["material.density"])

    def scale(self, quantity: str) -> float:
        """The SI value of one dimensionless unit of ``quantity``.

        Parameters
        ----------
        quantity : str
            A key of the table above.

        Returns
        -------
        float
        """
        a, b, c = _DIMENSIONS[quantity]
        return self.diameter ** a * self.density ** b * self.gravity ** c

    def to_si(self, quantity: str, value):
        """``value`` of ``quantity`` from dimensionless to SI.

        Parameters
        ----------
        quantity : str
        value : float or numpy.ndarray

        Returns
        -------
        float or numpy.ndarray
        """
        return value * self.scale(quantity)

    def from_si(self, quantity: str, value):
        """``value`` of ``quantity`` from SI to dimensionless.

        Parameters
        ----------
        quantity : str
        value : float or numpy.ndarray

        Returns
        -------
        float or numpy.ndarray
        """
        return value / self.scale(quantity)

    @property
    def particle_volume(self) -> float:
        """π d³/6 in m³."""
        return math.pi * self.diameter ** 3 / 6.0
