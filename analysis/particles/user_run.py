"""Runs the suite did not write: a user's own LIGGGHTS dumps, described by a short TOML file, ingested into the
same H5MD particle store as a suite run, so that coarse-grain, compare, closures, wall-law and export work on
them unchanged (docs/decisions/0008-user-runs.md; the file, field by field: docs/usage.md, "Your own LIGGGHTS
run").

The description says what the dumps cannot: where they are (``[dumps]``), which of their columns is which
quantity, in the user's own axes (``[columns]``), the timestep (``[time]``), which of the user's axes is down
the slope and which normal to the bed (``[frame]``), where the sidewalls are (``[geometry]``), the inclination
(``[inclination]`` or the gravity vector, ``[gravity]``), the particles (``[material]``), and optionally the
sidewall forces on each particle (``[walls]``) and the pair contacts (``[contacts]``). Its numbers are in its
``units`` (``si`` or ``cgs``), as the dumps are. :func:`load_description` checks it whole at load and refuses a
fault in one line naming the user's field, its value and what is allowed (``InputError(field=...)``);
:func:`ingest_user_run` then refuses what the dumps contradict (a column they lack, a particle outside the
walls) in the same way.

Each snapshot is translated into the suite's vocabulary (:func:`analysis.particles.store.write_frames` writes it): the
frame rotated into x down the slope, y normal to the bed (up, from the floor), z across the channel from one
sidewall (z = 0) to the other (z = W), SI; the suite's column names; the sidewall forces split into the
z = 0 and z = W walls. The frame is right-handed (across = downslope × normal), so the rotation is proper and
the angular velocity turns like a vector. What the user did not dump (ω, the total force, the wall forces, the
contacts) is simply absent from the store. The store carries a scene synthesised from the description (its
fields that the description does not fix are listed in the run record's ``plan["unknown"]``) and a run record
of status completed with no steady-state test (coarse-graining starts at t = 0 unless told).
"""
from __future__ import annotations

import difflib
import glob
import json
import math
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from dem_cases.scene import NAME_PATTERN, SCHEMA, scene_from_mapping
from dem_cases.units import STANDARD_GRAVITY, DemUnits
from liggghts_inputs.records import RunRecord
from liggghts_inputs.render import CONTACT_COLUMNS, WALL_FORCE_COLUMNS
from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import atomic_path, read_toml
from surfaceflow.infra.records import Record

from .readers import BinaryDumpReader, ChainedReader, Snapshot, TextDumpReader, snapshot_at
from .store import IngestReport, write_frames, write_provenance

#: the version of the description file this surfaceflow reads (its optional top-level ``version``)
DESCRIPTION_VERSION = 1
#: SI value of one unit of each quantity in the units a description (and its dumps) may be in
UNIT_FACTORS = {
    "si": {"length": 1.0, "time": 1.0, "velocity": 1.0, "force": 1.0, "density": 1.0, "stress": 1.0,
           "acceleration": 1.0},
    "cgs": {"length": 1e-2, "time": 1.0, "velocity": 1e-2, "force": 1e-5, "density": 1e3, "stress": 0.1,
            "acceleration": 1e-2},
}
UNIT_LABELS = {
    "si": {"length": "m", "time": "s", "density": "kg/m^3", "stress": "Pa", "acceleration": "m/s^2"},
    "cgs": {"length": "cm", "time": "s", "density": "g/cm^3", "stress": "dyn/cm^2", "acceleration": "cm/s^2"},
}
#: the quantities a particle dump's columns may hold (in the user's own axes), and those it must
PARTICLE_KEYS = ("id", "type", "x", "y", "z", "vx", "vy", "vz", "omegax", "omegay", "omegaz", "radius", "diameter",
                 "fx", "fy", "fz")
REQUIRED_PARTICLE_KEYS = ("id", "x", "y", "z", "vx", "vy", "vz")
#: quantities given all together or not at all
PARTICLE_GROUPS = (("omegax", "omegay", "omegaz"), ("fx", "fy", "fz"))
#: a contact dump's quantities (compute pair/gran/local pos id force [contactPoint]): the suite's own names
REQUIRED_CONTACT_KEYS = tuple(k for k in CONTACT_COLUMNS if k not in ("periodic", "cx", "cy", "cz"))
TOP_LEVEL = ("version", "name", "units", "dumps", "columns", "time", "frame", "geometry", "inclination", "gravity",
             "material", "walls", "contacts")
AXES = "xyz"
#: a particle centre this far (relative to W) beyond a sidewall or below the floor is outside them
GEOMETRY_TOLERANCE = 1e-9


# -- the record ------------------------------------------------------------------------------------------------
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
        """The SI value of one unit of ``quantity`` in this description's units."""
        return UNIT_FACTORS[self.units][quantity]


# -- reading and checking the description ----------------------------------------------------------------------
def _nearest(name: str, options, prefix: str = "") -> str:
    match = difflib.get_close_matches(name, list(options), n=1, cutoff=0.0)
    return f" (did you mean {prefix}{match[0]}?)" if match else ""


def _table(data: dict, name: str, keys, required: bool, what: str, parent: str = "") -> dict | None:
    """The table ``[name]`` of ``data`` (itself the table ``parent``, "" at the top) with only ``keys`` (None if
    absent and not required)."""
    value = data.get(name)
    dotted = f"{parent}.{name}" if parent else name
    if value is None:
        if required:
            raise InputError(f"[{dotted}] is required: {what}", field=dotted)
        return None
    if not isinstance(value, dict):
        raise InputError(f"{dotted}={value!r}: expected a table [{dotted}] ({what})", field=dotted)
    for key in value:
        if key not in keys:
            raise InputError(f"unknown key {dotted}.{key}{_nearest(key, keys, dotted + '.')}", field=f"{dotted}.{key}")
    return value


def _lookup(table: dict, where: str, key: str, required: bool, what: str):
    """(the field's dotted name, its value, or None where it is absent); a required field that is absent is
    refused naming it (TOML has no null, so None means absent)."""
    dotted = f"{where}.{key}"
    if key not in table and required:
        raise InputError(f"{dotted} is required: {what}", field=dotted)
    return dotted, table.get(key)


def _string(table: dict, where: str, key: str, required: bool, what: str, choices=()) -> str | None:
    dotted, value = _lookup(table, where, key, required, what)
    if value is None:
        return None
    if choices and value not in choices:
        raise InputError(f"{dotted}={value!r}: expected one of {', '.join(repr(c) for c in choices)}", field=dotted)
    if not isinstance(value, str) or not value.strip() or any(c.isspace() for c in value):
        raise InputError(f"{dotted}={value!r}: expected {what} (a string without spaces)", field=dotted)
    return value


def _names(table: dict, where: str, key: str, count: int | None, what: str) -> list[str]:
    """A list of column names (``count`` of them, any number if None); [] if absent."""
    dotted = f"{where}.{key}"
    if key not in table:
        return []
    value = table[key]
    if (not isinstance(value, list) or (count is not None and len(value) != count) or not value
            or not all(isinstance(v, str) and v and not any(c.isspace() for c in v) for v in value)):
        n = f"{count} " if count is not None else ""
        raise InputError(f"{dotted}={value!r}: expected a list of {n}column names ({what})", field=dotted)
    if len(set(value)) != len(value):
        raise InputError(f"{dotted}={value!r}: a column named twice", field=dotted)
    return list(value)


class _Numbers:
    """Number fields of one description, checked in its units against ranges given in SI."""

    def __init__(self, units: str):
        self.units = units

    def __call__(self, table: dict, where: str, key: str, quantity: str | None, low=None, high=None,
                 low_open=False, high_open=False, required=False, what: str = "") -> float | None:
        dotted, value = _lookup(table, where, key, required, what)
        if value is None:
            return None
        factor = UNIT_FACTORS[self.units][quantity] if quantity else 1.0
        label = f" {UNIT_LABELS[self.units].get(quantity, '')}".rstrip() if quantity else ""
        lo = None if low is None else low / factor
        hi = None if high is None else high / factor
        allowed = (f"{'(' if low_open or lo is None else '['}{'-inf' if lo is None else f'{lo:g}'}, "
                   f"{'inf' if hi is None else f'{hi:g}'}{')' if high_open or hi is None else ']'}{label}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"{dotted}={value!r}: expected a number in {allowed}" + (f" ({what})" if what else ""),
                             field=dotted)
        if ((lo is not None and (value <= lo if low_open else value < lo))
                or (hi is not None and (value >= hi if high_open else value > hi))):
            raise InputError(f"{dotted}={value!r} is out of range: allowed {allowed}", field=dotted)
        return float(value)


def _scene_range(section: str, key: str) -> dict:
    """The range of a scene field (``dem_cases.scene.SCHEMA``), for the same quantity in a description."""
    spec = SCHEMA[section][key]
    return {"low": spec.low, "high": spec.high, "low_open": spec.low_open, "high_open": spec.high_open}


def _axis(value, dotted: str) -> np.ndarray:
    """"+x", "-z", "y" → the unit vector of that axis of the user's frame."""
    if not isinstance(value, str) or not re.fullmatch(r"[+-]?[xyz]", value):
        raise InputError(f"{dotted}={value!r}: expected one of the user's axes with a sign, e.g. \"+x\", \"-z\"",
                         field=dotted)
    out = np.zeros(3)
    out[AXES.index(value[-1])] = -1.0 if value.startswith("-") else 1.0
    return out


def _axis_name(vector: np.ndarray) -> str:
    i = int(np.argmax(np.abs(vector)))
    return ("+" if vector[i] > 0 else "-") + AXES[i]


def _frame(data: dict) -> UserFrame:
    what = "which of the user's axes (with sign) points down the slope and which normal to the bed, upwards"
    table = _table(data, "frame", ("downslope", "normal", "across"), True, what)
    for key in ("downslope", "normal"):
        if key not in table:
            raise InputError(f"frame.{key} is required: {what}", field=f"frame.{key}")
    down, normal = _axis(table["downslope"], "frame.downslope"), _axis(table["normal"], "frame.normal")
    if abs(float(down @ normal)) > 0:
        raise InputError(f"frame.normal={table['normal']!r}: the same axis as frame.downslope="
                         f"{table['downslope']!r}; allowed: one of the other two axes", field="frame.normal")
    across = _axis_name(np.cross(down, normal))
    if "across" in table:
        given = _axis(table["across"], "frame.across")
        if _axis_name(given) != across:
            raise InputError(f"frame.across={table['across']!r}: the across axis is downslope x normal = {across!r} "
                             "(a right-handed frame); give that, or leave it out", field="frame.across")
    return UserFrame(downslope=_axis_name(down), normal=_axis_name(normal), across=across)


def _inclination(data: dict, frame: UserFrame, number: _Numbers) -> tuple[float, float, str]:
    """(tan θ, gravity magnitude in the description's units, the field it came from)."""
    incl = _table(data, "inclination", ("tan_theta", "degrees"), False, "tan_theta or degrees") or {}
    grav = _table(data, "gravity", ("magnitude", "vector"), False, "magnitude and vector, as in fix gravity") or {}
    given = [f"inclination.{k}" for k in ("tan_theta", "degrees") if k in incl] + (
        ["gravity.vector"] if "vector" in grav else [])
    if len(given) != 1:
        got = f"; got {', '.join(given)}" if given else ""
        raise InputError("inclination: give exactly one of inclination.tan_theta, inclination.degrees and "
                         f"gravity.vector (the direction of fix gravity){got}", field="inclination")
    magnitude = number(grav, "gravity", "magnitude", "acceleration", 0.0, None, low_open=True,
                       what="the magnitude of fix gravity")
    magnitude = STANDARD_GRAVITY / UNIT_FACTORS[number.units]["acceleration"] if magnitude is None else magnitude
    tan_range = _scene_range("inclination", "tan_theta")
    if given[0] == "inclination.tan_theta":
        return number(incl, "inclination", "tan_theta", None, **tan_range), magnitude, given[0]
    if given[0] == "inclination.degrees":
        degrees = number(incl, "inclination", "degrees", None, **_scene_range("inclination", "degrees"))
        return math.tan(math.radians(degrees)), magnitude, given[0]
    vector = grav["vector"]
    if (not isinstance(vector, list) or len(vector) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in vector)
            or not any(vector)):
        raise InputError(f"gravity.vector={vector!r}: expected 3 numbers, the direction of fix gravity in the "
                         "user's axes", field="gravity.vector")
    g = np.asarray(vector, float) / np.linalg.norm(vector)
    down, normal, across = (float(g @ _axis(getattr(frame, k), k)) for k in ("downslope", "normal", "across"))
    if abs(across) > 1e-6:
        raise InputError(f"gravity.vector={vector!r}: {across:+.3g} of it along the across axis {frame.across!r}; "
                         "allowed: a vector in the plane of frame.downslope and frame.normal", field="gravity.vector")
    if normal >= 0:
        raise InputError(f"gravity.vector={vector!r} does not point into the bed: its component along frame.normal="
                         f"{frame.normal!r} must be negative", field="gravity.vector")
    tan = down / -normal
    low, high = tan_range["low"], tan_range["high"]
    if not low < tan <= high:
        raise InputError(f"gravity.vector={vector!r} gives tan(theta) = {tan:.4g} along frame.downslope="
                         f"{frame.downslope!r}: allowed ({low:g}, {high:g}]", field="gravity.vector")
    return tan, magnitude, given[0]


def _columns(data: dict, dumps: UserDumps) -> dict[str, str]:
    what = "the user's dump column of each quantity, e.g. vx = \"vx\""
    table = _table(data, "columns", PARTICLE_KEYS, True, what)
    out = {k: _string(table, "columns", k, k in REQUIRED_PARTICLE_KEYS,
                      f"the name of the dump column of {k}, in the user's own axes") for k in PARTICLE_KEYS}
    out = {k: v for k, v in out.items() if v is not None}
    for group in PARTICLE_GROUPS:
        given = [k for k in group if k in out]
        if given and len(given) < len(group):
            missing = next(k for k in group if k not in out)
            raise InputError(f"columns.{missing} is required with columns.{given[0]}: give all of "
                             f"{', '.join(group)} or none", field=f"columns.{missing}")
    if "radius" in out and "diameter" in out:
        raise InputError(f"columns.diameter={out['diameter']!r}: give columns.radius or columns.diameter, not both",
                         field="columns.diameter")
    seen = {}
    for key, name in out.items():
        if name in seen:
            raise InputError(f"columns.{key}={name!r}: the same column as columns.{seen[name]}", field=f"columns.{key}")
        seen[name] = key
        if dumps.format == "binary" and name not in dumps.columns:
            raise InputError(f"columns.{key}={name!r}: not among dumps.columns {dumps.columns}", field=f"columns.{key}")
    return out


def _dumps(data: dict) -> UserDumps:
    what = "pattern (a glob of the particle dumps, relative to this file) and, for binary dumps, columns"
    table = _table(data, "dumps", ("pattern", "format", "columns"), True, what)
    pattern = _string(table, "dumps", "pattern", True, "a glob of the particle dump files, e.g. \"dump*.liggghts\"")
    fmt = _string(table, "dumps", "format", False, "text or binary", choices=("text", "binary"))
    fmt = fmt or ("binary" if pattern.endswith(".bin") else "text")
    columns = _names(table, "dumps", "columns", None, "the dump custom command's columns, in order")
    if fmt == "binary" and not columns:
        raise InputError('dumps.columns is required for format = "binary": the dump custom command\'s columns in '
                         "order (a binary dump does not name them)", field="dumps.columns")
    if fmt == "text" and columns:
        raise InputError(f'dumps.columns={columns!r}: only for format = "binary" (a text dump names its columns)',
                         field="dumps.columns")
    return UserDumps(pattern=pattern, format=fmt, columns=columns)


def _geometry(data: dict, number: _Numbers) -> UserGeometry:
    what = 'walls = [lo, hi], the sidewalls\' positions on the across axis, or walls = "periodic"'
    table = _table(data, "geometry", ("walls", "gap", "floor"), True, what)
    if "walls" not in table:
        raise InputError(f"geometry.walls is required: {what}", field="geometry.walls")
    walls = table["walls"]
    gap = number(table, "geometry", "gap", "length", 0.0, None, low_open=True,
                 what="the distance between the sidewalls, or the across period")
    floor = number(table, "geometry", "floor", "length", what="the floor's position on the normal axis")
    if walls == "periodic":
        return UserGeometry(walls=None, gap=gap, floor=floor)
    if (not isinstance(walls, list) or len(walls) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in walls)
            or walls[0] == walls[1]):
        raise InputError(f"geometry.walls={walls!r}: expected {what}", field="geometry.walls")
    walls = sorted(float(v) for v in walls)
    if gap is not None and abs(gap - (walls[1] - walls[0])) > 1e-6 * gap:
        raise InputError(f"geometry.gap={gap!r} disagrees with geometry.walls={walls!r}, {walls[1] - walls[0]:g} "
                         "apart; give one, or both alike", field="geometry.gap")
    return UserGeometry(walls=walls, gap=walls[1] - walls[0] if gap is None else gap, floor=floor)


def _material(data: dict, number: _Numbers, has_walls: bool, columns: dict) -> UserMaterial:
    what = "density (and diameter unless the dumps have a radius or diameter column)"
    table = _table(data, "material", ("density", "diameter", "restitution", "friction", "wall_friction",
                                      "wall_restitution", "youngs_modulus", "poisson_ratio"), True, what)
    values = {
        "density": number(table, "material", "density", "density", **_scene_range("material", "density"),
                          required=True, what="the particles' density"),
        "diameter": number(table, "material", "diameter", "length", **_scene_range("material", "diameter"),
                           required="radius" not in columns and "diameter" not in columns,
                           what="the particles' diameter, since the dumps have no radius or diameter column"),
        "restitution": number(table, "material", "restitution", None, **_scene_range("material", "restitution")),
        "friction": number(table, "material", "friction", None, **_scene_range("material", "friction")),
        "wall_friction": number(table, "material", "wall_friction", None, 0.0, SCHEMA["sidewalls"]["friction"].high,
                                required=has_walls, what="the particle-wall friction coefficient (0: frictionless "
                                                         "walls)"),
        "wall_restitution": number(table, "material", "wall_restitution", None,
                                   **_scene_range("sidewalls", "restitution")),
        "youngs_modulus": number(table, "material", "youngs_modulus", "stress",
                                 **_scene_range("material", "youngs_modulus")),
        "poisson_ratio": number(table, "material", "poisson_ratio", None, **_scene_range("material", "poisson_ratio")),
    }
    if not has_walls:
        for key in ("wall_friction", "wall_restitution"):
            if values[key] is not None:
                raise InputError(f"material.{key}={values[key]!r}: not allowed with geometry.walls = \"periodic\" "
                                 "(no sidewalls)", field=f"material.{key}")
    return UserMaterial(**values)


def _walls(data: dict, has_walls: bool, dumps: UserDumps) -> UserWallForces | None:
    what = "low and high (the x, y, z force columns of each sidewall) or force (of both), and optionally pattern"
    table = _table(data, "walls", ("low", "high", "force", "pattern", "id"), False, what)
    if table is None:
        return None
    if not has_walls:
        raise InputError('[walls] is not allowed with geometry.walls = "periodic" (no sidewalls)', field="walls")
    low, high, both = (_names(table, "walls", k, 3, f"the x, y, z columns of the force of {w} on each particle")
                       for k, w in (("low", "the wall at the lower across coordinate"),
                                    ("high", "the wall at the higher across coordinate"), ("force", "both walls")))
    if both and (low or high):
        raise InputError(f"walls.force={both!r}: give walls.force or walls.low and walls.high, not both",
                         field="walls.force")
    if not both and not (low and high):
        missing = "walls.high" if low else "walls.low"
        raise InputError(f"{missing} is required: {what}", field=missing)
    pattern = _string(table, "walls", "pattern", False, "a glob of the wall-force dumps, relative to this file")
    wid = _string(table, "walls", "id", False, "the id column of the wall-force dumps")
    if wid is not None and pattern is None:
        raise InputError(f"walls.id={wid!r}: only with walls.pattern (the wall forces of a dump of their own)",
                         field="walls.id")
    names = both or low + high
    if pattern is None and dumps.format == "binary":
        for name in names:
            if name not in dumps.columns:
                key = "force" if both else ("low" if name in low else "high")
                raise InputError(f"walls.{key}: {name!r} is not among dumps.columns {dumps.columns}",
                                 field=f"walls.{key}")
    return UserWallForces(low=low, high=high, force=both, pattern=pattern, id=wid or "id")


def _contacts(data: dict) -> UserContacts | None:
    what = "pattern (the dump local of a compute pair/gran/local) and its columns"
    table = _table(data, "contacts", ("pattern", "columns"), False, what)
    if table is None:
        return None
    pattern = _string(table, "contacts", "pattern", True, "a glob of the contact dumps, relative to this file")
    columns = _table(table, "columns", CONTACT_COLUMNS, True,
                     "the contact dump's entry of each of " + " ".join(CONTACT_COLUMNS), parent="contacts")
    out = {k: _string(columns, "contacts.columns", k, k in REQUIRED_CONTACT_KEYS,
                      f"the contact dump's entry of {k}, e.g. \"c_contacts[1]\"") for k in CONTACT_COLUMNS}
    out = {k: v for k, v in out.items() if v is not None}
    given = [k for k in ("cx", "cy", "cz") if k in out]
    if given and len(given) < 3:
        missing = next(k for k in ("cx", "cy", "cz") if k not in out)
        raise InputError(f"contacts.columns.{missing} is required with contacts.columns.{given[0]}: give all of cx, "
                         "cy, cz or none", field=f"contacts.columns.{missing}")
    return UserContacts(pattern=pattern, columns=out)


def parse_description(data: dict, default_name: str = "user_run") -> UserRun:
    """Check a parsed description (the TOML's mapping) whole and return it as a :class:`UserRun`; the first
    fault is one ``InputError`` line naming the field."""
    if not isinstance(data, dict):
        raise InputError("description: expected a TOML table")
    for key in data:
        if key not in TOP_LEVEL:
            raise InputError(f"unknown section or key {key!r}{_nearest(key, TOP_LEVEL)}", field=key)
    version = data.get("version", DESCRIPTION_VERSION)
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= DESCRIPTION_VERSION:
        raise InputError(f"version={version!r}: this surfaceflow reads description files of version "
                         f"1..{DESCRIPTION_VERSION}", field="version")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise InputError(f"name={name!r}: expected 1-64 letters, digits, '-' or '_', starting with a letter or digit",
                         field="name")
    if "units" not in data:
        raise InputError('units is required: "si" or "cgs", as the units command of the run (the dumps and this '
                         "file's numbers are in them)", field="units")
    units = data["units"]
    if units not in UNIT_FACTORS:
        raise InputError(f"units={units!r}: expected one of {', '.join(repr(u) for u in UNIT_FACTORS)}", field="units")
    number = _Numbers(units)
    dumps = _dumps(data)
    columns = _columns(data, dumps)
    time = _table(data, "time", ("timestep", "start_step"), True, "timestep, the run's timestep")
    timestep = number(time, "time", "timestep", "time", 0.0, None, low_open=True, required=True,
                      what="the run's timestep")
    start = time.get("start_step")
    if start is not None and (isinstance(start, bool) or not isinstance(start, int) or start < 0):
        raise InputError(f"time.start_step={start!r}: expected an integer >= 0, the step at which the flow starts",
                         field="time.start_step")
    frame = _frame(data)
    tan_theta, gravity, source = _inclination(data, frame, number)
    geometry = _geometry(data, number)
    has_walls = geometry.walls is not None
    return UserRun(name=name, units=units, dumps=dumps, columns=columns, timestep=timestep, frame=frame,
                   geometry=geometry, tan_theta=tan_theta, gravity=gravity, inclination_from=source,
                   material=_material(data, number, has_walls, columns), start_step=start,
                   walls=_walls(data, has_walls, dumps), contacts=_contacts(data))


def load_description(path) -> UserRun:
    """Read and check a description file (:func:`parse_description`)."""
    path = Path(path)
    data = read_toml(path, "description file")
    stem = re.sub(r"[^A-Za-z0-9_-]", "_", path.stem).lstrip("_-")[:64] or "user_run"
    return parse_description(data, stem)


# -- the dumps -------------------------------------------------------------------------------------------------
def _natural(path: Path):
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", path.name)]


def _first_step(path: Path, binary: bool) -> int | None:
    """The step of a dump file's first snapshot, or None where it does not begin with one."""
    with open(path, "rb") as fh:
        head = fh.read(8 if binary else 256)
    if binary:
        return struct.unpack("<q", head)[0] if len(head) == 8 else None
    match = re.match(rb"\s*ITEM: TIMESTEP\s*\n\s*(-?\d+)", head)
    return int(match.group(1)) if match else None


def dump_files(base: Path, pattern: str, dotted: str, binary: bool) -> list[Path]:
    """The files of ``pattern`` under ``base``, in the order of their first snapshot's step (the file names of
    ``dump ... file*.ext`` sort by the step only as numbers)."""
    paths = sorted((Path(p) for p in glob.glob(str(base / pattern))), key=_natural)
    paths = [p for p in paths if p.is_file()]
    if not paths:
        raise InputError(f"{dotted}={pattern!r}: no file matches in {base}", field=dotted)
    steps = {p: _first_step(p, binary) for p in paths}
    seen = {}
    for p, step in steps.items():
        if step is not None and step in seen:
            raise InputError(f"{dotted}={pattern!r}: {seen[step].name} and {p.name} both begin at step {step} (files "
                             "of one snapshot per processor, '%' in the dump's name, are not read: write one file)",
                             field=dotted)
        seen[step] = p
    return sorted(paths, key=lambda p: (math.inf if steps[p] is None else steps[p], _natural(p)))


@dataclass
class UserIngestReport(IngestReport):
    """:class:`IngestReport` with ``notes``: what the store lacks because the dumps did, and how the run was read."""

    notes: list = field(default_factory=list)


class _Translator:
    """The user's snapshots in the suite's frame, column names and SI units (module docstring). The origin, the
    diameter and the box are fixed by the first snapshot ingested (:meth:`begin`)."""

    def __init__(self, run: UserRun):
        self.run = run
        down, normal, across = (_axis(getattr(run.frame, k), k) for k in ("downslope", "normal", "across"))
        self.axes = tuple(int(np.argmax(np.abs(v))) for v in (down, normal, across))
        self.signs = tuple(float(v[i]) for v, i in zip((down, normal, across), self.axes))
        self.length_si = run.factor("length")
        self.columns = run.columns
        self.walls = run.walls

    def vector(self, data: dict, names, factor: float) -> list[np.ndarray]:
        """The suite's x, y, z components of the user's vector columns ``names`` (the user's x, y, z)."""
        return [self.signs[a] * data[names[self.axes[a]]] * factor for a in range(3)]

    def begin(self, snap: Snapshot, source: str) -> None:
        """The origin (suite frame, SI), the diameter d, the period L, the gap W from the first snapshot, checked."""
        run, f = self.run, self.length_si
        self.require(snap, source)
        box = snap.box * f
        lo = [min(self.signs[a] * box[self.axes[a]]) for a in range(3)]
        floor = run.geometry.floor
        origin_y = self.signs[1] * floor * f if floor is not None else lo[1]
        if run.geometry.walls is not None:
            a, b = (self.signs[2] * w * f for w in run.geometry.walls)
            origin_z, self.width = min(a, b), abs(b - a)
        else:
            origin_z, self.width = lo[2], float(np.ptp(box[self.axes[2]]))
            gap = run.geometry.gap
            if gap is not None and abs(gap * f - self.width) > 1e-6 * self.width:
                raise InputError(f"geometry.gap={gap!r} disagrees with the box across ({run.frame.across!r}): "
                                 f"{self.width / f:g} in {source}", field="geometry.gap")
        self.origin = np.array([lo[0], origin_y, origin_z])
        self.period = float(np.ptp(box[self.axes[0]]))
        cols = self.columns
        if run.material.diameter is not None:
            self.diameter = run.material.diameter * f
        else:
            sizes = snap.data[cols["radius"]] * 2.0 if "radius" in cols else snap.data[cols["diameter"]]
            self.diameter = float(np.mean(sizes)) * f
        n = len(snap)
        low = SCHEMA["geometry"]["particles"].low
        if n < low:
            raise InputError(f"dumps.pattern={run.dumps.pattern!r}: {n} particles in {source}; the suite needs at "
                             f"least {low}", field="dumps.pattern")
        d = self.diameter
        length = _scene_range("geometry", "length")
        if not length["low"] <= self.period / d <= length["high"]:
            raise InputError(f"frame.downslope={run.frame.downslope!r}: the box is {self.period / d:.3g} d long along "
                             f"it in {source} (d = {d / f:g}); the suite's period is {length['low']:g} to "
                             f"{length['high']:g} d", field="frame.downslope")
        gap = _scene_range("sidewalls", "gap")
        if not gap["low"] <= self.width / d <= gap["high"]:
            where = "geometry.walls" if run.geometry.walls is not None else "geometry.gap"
            value = run.geometry.walls if run.geometry.walls is not None else self.width / f
            raise InputError(f"{where}={value!r}: a gap of {self.width / d:.3g} d (d = {d / f:g}); allowed "
                             f"[{gap['low']:g}, {gap['high']:g}] d", field=where)

    def require(self, snap: Snapshot, source: str) -> None:
        """Refuse a snapshot that lacks a column the description names."""
        have = set(snap.columns)
        names = [("columns." + k, v) for k, v in self.columns.items()]
        if self.walls is not None and self.walls.pattern is None:
            names += [(f"walls.{k}", v) for k in ("low", "high", "force") for v in getattr(self.walls, k)]
        for dotted, name in names:
            if name not in have:
                raise InputError(f"{dotted}={name!r}: no such column in {source} (its columns: "
                                 f"{' '.join(snap.columns)})", field=dotted)

    def particles(self, snapshots, wall_snapshots=None):
        """The suite's snapshots of the user's particle ``snapshots`` (with the wall forces of ``wall_snapshots``
        where they are a dump of their own)."""
        run, cols, f = self.run, self.columns, self.length_si
        start = run.start_step
        wall_iter = iter(wall_snapshots) if wall_snapshots is not None else None
        for snap in snapshots:
            if start is not None and snap.step < start:
                continue
            self.require(snap, f"the snapshot of step {snap.step}")
            data = snap.data
            n = len(snap)
            pos = self.vector(data, (cols["x"], cols["y"], cols["z"]), f)
            pos = [p - o for p, o in zip(pos, self.origin)]
            self.check_inside(pos, snap.step)
            out = {"id": data[cols["id"]], "type": data[cols["type"]] if "type" in cols else np.ones(n)}
            out.update(zip(("x", "y", "z"), pos))
            out.update(zip(("vx", "vy", "vz"), self.vector(data, (cols["vx"], cols["vy"], cols["vz"]),
                                                              run.factor("velocity"))))
            if "omegax" in cols:  # a proper rotation: ω turns like a vector
                spin = self.vector(data, (cols["omegax"], cols["omegay"], cols["omegaz"]), 1.0 / run.factor("time"))
                out.update(zip(("omegax", "omegay", "omegaz"), spin))
            if "fx" in cols:
                out.update(zip(("fx", "fy", "fz"), self.vector(data, (cols["fx"], cols["fy"], cols["fz"]),
                                                               run.factor("force"))))
            if "radius" in cols:
                out["radius"] = data[cols["radius"]] * f
            elif "diameter" in cols:
                out["radius"] = 0.5 * data[cols["diameter"]] * f
            else:
                out["radius"] = np.full(n, 0.5 * self.diameter)
            if self.walls is not None:
                source = data if self.walls.pattern is None else self.wall_rows(wall_iter, snap.step, out["id"])
                out.update(self.wall_forces(source, pos[2]))
            top = max(self.signs[1] * snap.box[self.axes[1]] * f) - self.origin[1]
            box = np.array([[0.0, self.period], [0.0, top], [0.0, self.width]])
            yield Snapshot(snap.step, box, tuple(out), out)

    def check_inside(self, pos, step: int) -> None:
        run, f = self.run, self.length_si
        tol = GEOMETRY_TOLERANCE * self.width
        if run.geometry.walls is not None and pos[2].size and (pos[2].min() < -tol or pos[2].max() > self.width + tol):
            k = int(np.argmax(np.maximum(-pos[2], pos[2] - self.width)))
            user = (self.signs[2] * (pos[2][k] + self.origin[2])) / f
            raise InputError(f"geometry.walls={run.geometry.walls!r}: a particle centre at {run.frame.across[-1]} = "
                             f"{user:.6g} in the snapshot of step {step} lies outside them: the walls are not where "
                             "the description puts them", field="geometry.walls")
        if pos[1].size and pos[1].min() < -tol:
            k = int(np.argmin(pos[1]))
            user = (self.signs[1] * (pos[1][k] + self.origin[1])) / f
            floor = run.geometry.floor
            raise InputError(f"geometry.floor={floor!r}: a particle centre at {run.frame.normal[-1]} = {user:.6g} in "
                             f"the snapshot of step {step} lies below it", field="geometry.floor")

    def wall_rows(self, wall_iter, step: int, ids: np.ndarray) -> dict:
        """The wall-force columns of the wall dumps' snapshot of ``step``, row for row with ``ids`` (zero where a
        particle is not in it)."""
        walls = self.walls
        snap = snapshot_at(wall_iter, step)
        if snap is None:
            raise InputError(f"walls.pattern={walls.pattern!r}: no wall-force snapshot of step {step}, which the "
                             "particle dumps have: dump both at the same steps", field="walls.pattern")
        names = walls.force or walls.low + walls.high
        for dotted, name in [("walls.id", walls.id)] + [(f"walls.{'force' if walls.force else 'low/high'}", v)
                                                         for v in names]:
            if name not in snap.data:
                raise InputError(f"{dotted}: {name!r} is no column of the wall-force dump of step {step} (its columns: "
                                 f"{' '.join(snap.columns)})", field=dotted)
        order = np.argsort(ids)
        k = np.searchsorted(ids, snap.data[walls.id], sorter=order)
        k = np.clip(k, 0, ids.size - 1)
        rows = order[k]
        if not np.all(ids[rows] == snap.data[walls.id]):
            raise InputError(f"walls.id={walls.id!r}: the wall-force dump of step {step} has ids that are no "
                             "particle's", field="walls.id")
        out = {}
        for name in names:
            column = np.zeros(ids.size)
            column[rows] = snap.data[name]
            out[name] = column
        return out

    def wall_forces(self, data: dict, z: np.ndarray) -> dict:
        """The suite's wall-force columns: the force of the z = 0 and of the z = W wall on each particle."""
        walls, factor = self.walls, self.run.factor("force")
        if walls.force:
            both = self.vector(data, walls.force, factor)
            near_lo = z < 0.5 * self.width
            lo = [np.where(near_lo, c, 0.0) for c in both]
            hi = [np.where(near_lo, 0.0, c) for c in both]
        else:
            low, high = self.vector(data, walls.low, factor), self.vector(data, walls.high, factor)
            # the wall at the lower user coordinate is at z = 0 when the across axis is the user's, else at z = W
            lo, hi = (low, high) if self.signs[2] > 0 else (high, low)
        return dict(zip(WALL_FORCE_COLUMNS, lo + hi))

    def contacts(self, snapshots):
        """The suite's contact snapshots (entries ``c_contacts[k]`` of ``CONTACT_COLUMNS``) of the user's."""
        run, cols, f = self.run, self.run.contacts.columns, self.length_si
        start = run.start_step
        for snap in snapshots:
            if start is not None and snap.step < start:
                continue
            for key, name in cols.items():
                if name not in snap.data:
                    raise InputError(f"contacts.columns.{key}={name!r}: no such entry in the contact dump of step "
                                     f"{snap.step} (its entries: {' '.join(snap.columns)})",
                                     field=f"contacts.columns.{key}")
            data = snap.data
            out = {}

            def put(keys, values):
                for key, value in zip(keys, values):
                    out[f"c_contacts[{CONTACT_COLUMNS.index(key) + 1}]"] = value

            for keys in (("x1", "y1", "z1"), ("x2", "y2", "z2")) + ((("cx", "cy", "cz"),) if "cx" in cols else ()):
                put(keys, [p - o for p, o in zip(self.vector(data, [cols[k] for k in keys], f), self.origin)])
            put(("fx", "fy", "fz"), self.vector(data, [cols[k] for k in ("fx", "fy", "fz")], run.factor("force")))
            put(("id1", "id2"), (data[cols["id1"]], data[cols["id2"]]))
            if "periodic" in cols:
                put(("periodic",), (data[cols["periodic"]],))
            yield Snapshot(snap.step, snap.box, tuple(out), out)


def _reader(paths, binary: bool, columns):
    return ChainedReader(BinaryDumpReader(p, columns) if binary else TextDumpReader(p) for p in paths)


def ingest_user_run(description, output, dumps=None) -> UserIngestReport:
    """Read the dumps of a run the suite did not write, as ``description`` (a file, :func:`load_description`)
    describes them, into the H5MD particle store ``output`` (atomically). The description's patterns are
    relative to ``dumps`` when given, else to the description file's directory."""
    description = Path(description)
    run = load_description(description)
    base = Path(dumps) if dumps is not None else description.parent
    if not base.is_dir():
        raise InputError(f"{base}: not a directory (where the dumps of the description are)")
    binary = run.dumps.format == "binary"
    paths = dump_files(base, run.dumps.pattern, "dumps.pattern", binary)
    translator = _Translator(run)
    first = next((s for s in _reader(paths, binary, run.dumps.columns)
                  if run.start_step is None or s.step >= run.start_step), None)
    if first is None:
        after = f" from time.start_step={run.start_step}" if run.start_step is not None else ""
        raise InputError(f"dumps.pattern={run.dumps.pattern!r}: no readable snapshot{after} in {len(paths)} file(s) "
                         f"({paths[0].name}, ...)", field="dumps.pattern")
    translator.begin(first, f"the snapshot of step {first.step}")
    origin_step = first.step if run.start_step is None else run.start_step
    reader = _reader(paths, binary, run.dumps.columns)
    wall_reader = contact_reader = None
    if run.walls is not None and run.walls.pattern is not None:
        wall_reader = _reader(dump_files(base, run.walls.pattern, "walls.pattern", False), False, ())
    if run.contacts is not None:
        contact_reader = _reader(dump_files(base, run.contacts.pattern, "contacts.pattern", False), False, ())
    contact_names = None
    if run.contacts is not None:
        contact_names = {"position_i", "position_j", "id_i", "id_j", "force"} | (
            {"periodic"} if "periodic" in run.contacts.columns else set()) | (
            {"contact_point"} if "cx" in run.contacts.columns else set())
    dt = run.timestep * run.factor("time")

    def count_changed(step, n, before):
        if n > before:
            raise InputError(f"time.start_step={run.start_step!r}: the snapshot of step {step} has {n} particles, "
                             f"{before} before it (particles were still being inserted): give time.start_step, a "
                             "step from which the count stays", field="time.start_step")

    def missing_contacts(step):
        return InputError(f"contacts.pattern={run.contacts.pattern!r}: no contact snapshot of step {step}, which the "
                          "particle dumps have: dump both at the same steps", field="contacts.pattern")

    report = UserIngestReport()
    with atomic_path(output) as tmp, h5py.File(tmp, "w") as h5:
        write_frames(h5, translator.particles(reader, wall_reader), translator.contacts(contact_reader)
                     if contact_reader is not None else None, dt, run.geometry.walls is None, report,
                     missing_contacts, origin_step=origin_step, contact_names=contact_names,
                     count_changed=count_changed)
        for r in (reader, wall_reader, contact_reader):
            report.problems += r.problems if r is not None else []
        if report.frames == 0:
            raise InputError(f"dumps.pattern={run.dumps.pattern!r}: no readable snapshot "
                             f"({'; '.join(report.problems) or 'empty files'})", field="dumps.pattern")
        times = h5["particles/all/time"][()]
        scene, record, unknown = synthesised_run(run, translator, report.particles, times, description,
                                                 [c for c in first.columns], contact_reader is not None)
        header = (f"# synthesised by surfaceflow from the description {description.name} of a run the suite did not "
                  "write (analysis.particles.user_run)\n"
                  + (f"# not known from the description (placeholders): {', '.join(unknown)}\n" if unknown else ""))
        write_provenance(h5, record, header + scene.to_toml(), user_run=run.to_json(indent=None),
                         ingest_problems=json.dumps(report.problems))
    report.notes = _notes(run, translator, unknown)
    return report


def synthesised_run(run: UserRun, translator: _Translator, particles: int, times: np.ndarray, description: Path,
                    file_columns: list, has_contacts: bool) -> tuple:
    """(scene, run record, unknown scene fields) of a user run: the scene in the suite's units (lengths in d,
    times in (d/g)^½) with the description's material and geometry; its material fields the description does
    not give are the scene's defaults, listed as unknown (compare does not map e from them)."""
    mat = run.material
    d, g = translator.diameter, run.gravity * run.factor("acceleration")
    units = DemUnits(d, mat.density * run.factor("density"), g)
    unknown = [f"material.{k}" for k in ("youngs_modulus", "poisson_ratio", "restitution", "friction")
               if getattr(mat, k) is None]
    material = {"diameter": d, "density": units.density}
    material.update((k, getattr(mat, k)) for k in ("restitution", "friction", "poisson_ratio") if getattr(mat, k) is not None)
    if mat.youngs_modulus is not None:
        material["youngs_modulus"] = mat.youngs_modulus * run.factor("stress")
    has_walls = run.geometry.walls is not None
    if not has_walls:
        sidewalls = {"kind": "none"}
    elif mat.wall_friction > 0:
        sidewalls = {"kind": "frictional", "friction": mat.wall_friction}
    else:
        sidewalls = {"kind": "frictionless"}
    sidewalls["gap"] = translator.width / d
    if mat.wall_restitution is not None:
        sidewalls["restitution"] = mat.wall_restitution
    t = units.from_si("time", times)
    interval = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    every, duration = SCHEMA["outputs"]["snapshot_interval"], SCHEMA["numerics"]["flow_time"]
    interval = min(max(interval, every.low), every.high)
    flow_time = min(max(duration.low, float(t[-1]) + interval), duration.high)
    start = min(max(0.0, float(t[0])), flow_time - interval)
    scene = scene_from_mapping({
        "name": run.name, "material": material, "sidewalls": sidewalls,
        "geometry": {"length": translator.period / d, "particles": particles},
        "inclination": {"tan_theta": run.tan_theta},
        "numerics": {"steady_state": False, "flow_time": flow_time},
        "outputs": {"snapshots": True, "snapshot_interval": interval, "snapshot_start": max(0.0, start),
                    "snapshot_format": run.dumps.format, "contacts": has_contacts,
                    "wall_forces": run.walls is not None}})
    files = {"particles": run.dumps.pattern}
    if run.walls is not None and run.walls.pattern is not None:
        files["wall_force_dumps"] = run.walls.pattern
    if run.contacts is not None:
        files["contacts"] = run.contacts.pattern
    record = RunRecord(
        status="completed", reason=None, scene_name=scene.name, scene_hash=scene.scene_hash(), scene=scene.as_dict(),
        plan={"source": "a run the suite did not write (analysis.particles.user_run)", "description": str(description),
              "user_run": run.to_dict(), "unknown": unknown, "diameter": d, "density": units.density, "gravity": g,
              "timestep": {"timestep": run.timestep * run.factor("time")}, "files": files,
              "particle_columns": file_columns, "pile": {"particles": particles}},
        np=0, liggghts_version=None, started="unknown", steady=None)
    return scene, record, unknown


def _notes(run: UserRun, translator: _Translator, unknown: list) -> list[str]:
    """What the store lacks because the dumps did, and how the run was read, a line each."""
    d = translator.diameter
    f = run.frame
    notes = [f"frame: downslope {f.downslope}, normal {f.normal}, across {f.across}; tan(theta) = {run.tan_theta:.6g} "
             f"(from {run.inclination_from}); d = {d:.6g} m, L = {translator.period / d:.4g} d, "
             f"W = {translator.width / d:.4g} d" + (" (across periodic)" if run.geometry.walls is None else "")]
    if "omegax" not in run.columns:
        notes.append("no angular velocity (columns.omegax, omegay, omegaz): the slip of the wall contact points is "
                     "not measured")
    if run.walls is None and run.geometry.walls is not None:
        notes.append("no sidewall forces ([walls]): the wall stresses and mu_w are not measured; compare needs mu_w "
                     "given")
    if run.contacts is None:
        notes.append("no contacts ([contacts]): the stresses are kinetic only (no contact stress; s/p and alpha need "
                     "the contacts of a dense flow)")
    if unknown:
        notes.append(f"not given: {', '.join(unknown)}" + (
            "; e is not mapped: compare needs e given" if {"material.restitution", "material.friction"} & set(unknown)
            else ""))
    return notes
