"""Reading and checking the description file of a run the suite did not write (docs/decisions/0008-user-runs.md;
the file, field by field: docs/usage.md, "Your own LIGGGHTS run").

The description says what the dumps cannot: where they are (``[dumps]``), which of their columns is which
quantity, in the user's own axes (``[columns]``), the timestep (``[time]``), which of the user's axes is down
the slope and which normal to the bed (``[frame]``), where the sidewalls are (``[geometry]``), the inclination
(``[inclination]`` or the gravity vector, ``[gravity]``), the particles (``[material]``), and optionally the
sidewall forces on each particle (``[walls]``) and the pair contacts (``[contacts]``). Its numbers are in its
``units`` (``si`` or ``cgs``), as the dumps are. :func:`load_description` checks it whole at load and refuses a
fault in one line naming the user's field, its value and what is allowed (``InputError(field=...)``), and
returns it as a :class:`~analysis.particles.user_records.UserRun`.
"""
from __future__ import annotations

import difflib
import math
import re
from pathlib import Path

import numpy as np

from dem_cases.scene import NAME_PATTERN, SCHEMA
from dem_cases.units import STANDARD_GRAVITY
from liggghts_inputs.render import CONTACT_COLUMNS
from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import read_toml

from .user_records import (
    UNIT_FACTORS,
    UserContacts,
    UserDumps,
    UserFrame,
    UserGeometry,
    UserMaterial,
    UserRun,
    UserWallForces,
)

#: the version of the description file this surfaceflow reads (its optional top-level ``version``)
DESCRIPTION_VERSION = 1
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


def scene_range(section: str, key: str) -> dict:
    """The range of a scene field, for the same quantity in a description.

    Parameters
    ----------
    section, key : str
        The field of ``dem_cases.scene.SCHEMA``.

    Returns
    -------
    dict
        ``low``, ``high``, ``low_open``, ``high_open``, as :class:`_Numbers` takes them.
    """
    spec = SCHEMA[section][key]
    return {"low": spec.low, "high": spec.high, "low_open": spec.low_open, "high_open": spec.high_open}


def axis(value, dotted: str) -> np.ndarray:
    """The unit vector of one of the user's axes.

    Parameters
    ----------
    value : str
        The axis with an optional sign: "+x", "-z", "y".
    dotted : str
        The description's field that gave it.

    Returns
    -------
    ndarray, shape (3,)

    Raises
    ------
    InputError
        Naming ``dotted``, where ``value`` is no axis.
    """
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
    down, normal = axis(table["downslope"], "frame.downslope"), axis(table["normal"], "frame.normal")
    if abs(float(down @ normal)) > 0:
        raise InputError(f"frame.normal={table['normal']!r}: the same axis as frame.downslope="
                         f"{table['downslope']!r}; allowed: one of the other two axes", field="frame.normal")
    across = _axis_name(np.cross(down, normal))
    if "across" in table:
        given = axis(table["across"], "frame.across")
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
    tan_range = scene_range("inclination", "tan_theta")
    if given[0] == "inclination.tan_theta":
        return number(incl, "inclination", "tan_theta", None, **tan_range), magnitude, given[0]
    if given[0] == "inclination.degrees":
        degrees = number(incl, "inclination", "degrees", None, **scene_range("inclination", "degrees"))
        return math.tan(math.radians(degrees)), magnitude, given[0]
    vector = grav["vector"]
    if (not isinstance(vector, list) or len(vector) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in vector)
            or not any(vector)):
        raise InputError(f"gravity.vector={vector!r}: expected 3 numbers, the direction of fix gravity in the "
                         "user's axes", field="gravity.vector")
    g = np.asarray(vector, float) / np.linalg.norm(vector)
    down, normal, across = (float(g @ axis(getattr(frame, k), k)) for k in ("downslope", "normal", "across"))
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
        "density": number(table, "material", "density", "density", **scene_range("material", "density"),
                          required=True, what="the particles' density"),
        "diameter": number(table, "material", "diameter", "length", **scene_range("material", "diameter"),
                           required="radius" not in columns and "diameter" not in columns,
                           what="the particles' diameter, since the dumps have no radius or diameter column"),
        "restitution": number(table, "material", "restitution", None, **scene_range("material", "restitution")),
        "friction": number(table, "material", "friction", None, **scene_range("material", "friction")),
        "wall_friction": number(table, "material", "wall_friction", None, 0.0, SCHEMA["sidewalls"]["friction"].high,
                                required=has_walls, what="the particle-wall friction coefficient (0: frictionless "
                                                         "walls)"),
        "wall_restitution": number(table, "material", "wall_restitution", None,
                                   **scene_range("sidewalls", "restitution")),
        "youngs_modulus": number(table, "material", "youngs_modulus", "stress",
                                 **scene_range("material", "youngs_modulus")),
        "poisson_ratio": number(table, "material", "poisson_ratio", None, **scene_range("material", "poisson_ratio")),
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
    """Check a parsed description whole.

    Parameters
    ----------
    data : dict
        The description file's TOML, parsed.
    default_name : str
        The run's name where the description gives none.

    Returns
    -------
    UserRun

    Raises
    ------
    InputError
        The first fault, one line naming the user's field (``field``), its value and what is allowed.
    """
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
    """Read and check a description file.

    Parameters
    ----------
    path : path
        The TOML file; its stem names the run where it gives no name.

    Returns
    -------
    UserRun

    Raises
    ------
    InputError
        An unreadable file, or a fault of :func:`parse_description`.
    """
    path = Path(path)
    data = read_toml(path, "description file")
    stem = re.sub(r"[^A-Za-z0-9_-]", "_", path.stem).lstrip("_-")[:64] or "user_run"
    return parse_description(data, stem)
