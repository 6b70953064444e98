"""The description of a run the suite did not write, as a typed, versioned record (:class:`UserRun` and its
sections), which the particle store keeps beside the dumps it was ingested with: the file, field by field,
docs/usage.md ("Your own LIGGGHTS run"); reading and checking it, :mod:`analysis.particles.user_description`."""
from __future__ import annotations

from dataclasses import dataclass, field

from surfaceflow.infra.records import Record

#: SI value of one unit of each quantity in the units a description (and its dumps) may be in
UNIT_FACTORS = {
    "si": {"length": 1.0, "time": 1.0, "velocity": 1.0, "force": 1.0, "density": 1.0, "stress": 1.0,
           "acceleration": 1.0},
    "cgs": {"length": 1e-2, "time": 1.0, "velocity": 1e-2, "force": 1e-5, "density": 1e3, "stress": 0.1,
            "acceleration": 1e-2},
}


@dataclass(frozen=True)
class UserDumps(Record):
    """``[dumps]``: the glob ``pattern`` of the particle dumps (relative to the description file), their
    ``format`` (text | binary) and, for binary, the dump command's ``columns`` in order."""

    pattern: str
    format: str
    columns: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class UserFrame(Record):
    """``[frame]``: the user's axes (with sign, e.g. "+z") down the slope, normal to the bed (up) and across
    the channel (downslope × normal: the frame is right-handed)."""

    downslope: str
    normal: str
    across: str


@dataclass(frozen=True)
class UserGeometry(Record):
    """``[geometry]``: the sidewalls' positions on the across axis (None: the across axis is periodic), the
    gap (as given, None if not), the floor's position on the normal axis (None: the box's lower bound)."""

    walls: list[float] | None
    gap: float | None = None
    floor: float | None = None


@dataclass(frozen=True)
class UserMaterial(Record):
    """``[material]``: the particles as the user's run had them (None: not given)."""

    density: float
    diameter: float | None = None
    restitution: float | None = None
    friction: float | None = None
    wall_friction: float | None = None
    wall_restitution: float | None = None
    youngs_modulus: float | None = None
    poisson_ratio: float | None = None


@dataclass(frozen=True)
class UserWallForces(Record):
    """``[walls]``: the force of the sidewalls on each particle, as the columns (x, y, z in the user's axes) of the
    wall at the lower (``low``) and at the higher (``high``) across coordinate, or of both at once (``force``,
    split by the side of the channel the particle is on); in the particle dumps, or in their own dumps
    (``pattern``, rows found by the ``id`` column)."""

    low: list[str] = field(default_factory=list)
    high: list[str] = field(default_factory=list)
    force: list[str] = field(default_factory=list)
    pattern: str | None = None
    id: str = "id"


@dataclass(frozen=True)
class UserContacts(Record):
    """``[contacts]``: the ``dump local`` of a ``compute pair/gran/local`` (``pattern``) and its ``columns``, from
    the suite's names (x1 y1 z1 x2 y2 z2 id1 id2 [periodic] fx fy fz [cx cy cz]) to the user's."""

    pattern: str
    columns: dict[str, str]


@dataclass(frozen=True)
class UserRun(Record):
    """A description file, checked: its numbers in its ``units``; ``tan_theta`` and ``gravity`` (the magnitude)
    resolved from ``[inclination]`` or ``[gravity]`` (``inclination_from`` says which field)."""

    LAYOUT = "surfaceflow.user_run"
    LAYOUT_VERSION = 1

    name: str
    units: str
    dumps: UserDumps
    columns: dict[str, str]
    timestep: float
    frame: UserFrame
    geometry: UserGeometry
    tan_theta: float
    gravity: float
    inclination_from: str
    material: UserMaterial
    start_step: int | None = None
    walls: UserWallForces | None = None
    contacts: UserContacts | None = None

    def factor(self, quantity: str) -> float:
        """The SI value of one unit of ``quantity`` in this description's units.

        Parameters
        ----------
        quantity : str

        Returns
        -------
        float
        """
        return UNIT_FACTORS[self.units][quantity]
