"""Scenes: what one DEM heap-flow simulation is, read from TOML and validated.

A scene has the sections ``material``, ``sidewalls``, ``geometry``, ``inclination``, ``numerics``,
``outputs`` and ``sizing`` (every key of each is listed in ``SCHEMA`` with its unit, range and default)
and a top-level ``name``. Lengths are in particle diameters d and times in (d/g)^½, except the
material, which is in SI; :mod:`dem_cases.units` converts, in one place.

Validation is strict: an unknown key is rejected with the nearest valid name, every number is
checked against its range, and every error is one line naming the field (``InputError``). No free
text of a scene ever reaches a LIGGGHTS input: the only string fields are the name (letters, digits,
``-`` and ``_``) and choices from fixed lists.
"""
from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
from dataclasses import dataclass

from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import read_toml
from surfaceflow.parameters import RANGES as THEORY_RANGES

from .states import check_compatible, load_state

REQUIRED = object()
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


@dataclass(frozen=True)
class Field:
    """One scene key: its type (float, int, bool, choice, name), range, default, unit and meaning."""

    kind: str
    default: object = REQUIRED  # REQUIRED, None (optional: absent unless given) or a value
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()
    unit: str = ""
    doc: str = ""

    def allowed(self) -> str:
        """What the field allows, in words (for messages).

        Returns
        -------
        str
        """
        if self.kind == "bool":
            return "true or false"
        if self.kind == "choice":
            return "one of " + ", ".join(f'"{c}"' for c in self.choices)
        if self.kind == "name":
            return "a name of letters, digits, '-' and '_'"
        left = "(" if self.low_open or self.low is None else "["
        right = ")" if self.high_open or self.high is None else "]"
        low = "-inf" if self.low is None else f"{self.low:g}"
        high = "inf" if self.high is None else f"{self.high:g}"
        kind = "an integer" if self.kind == "int" else "a number"
        return f"{kind} in {left}{low}, {high}{right}" + (f" {self.unit}" if self.unit else "")

    def check(self, where: str, value):
        """Validate one value of the field.

        Parameters
        ----------
        where : str
            The dotted key, named in the message.
        value : object

        Returns
        -------
        object
            The validated value.

        Raises
        ------
        InputError
            Naming ``where``.
        """
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise InputError(f"{where}={value!r}: expected {self.allowed()}")
            return value
        if self.kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                raise InputError(f"{where}={value!r}: expected {self.allowed()}")
            return value
        if self.kind == "name":
            if not isinstance(value, str) or not NAME_PATTERN.match(value):
                raise InputError(f"{where}={value!r}: expected {self.allowed()}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{where}={value!r}: expected {self.allowed()}")
        if self.kind == "int":
            if not isinstance(value, int):
                raise InputError(f"{where}={value!r}: expected {self.allowed()}")
        elif not math.isfinite(value):
            raise InputError(f"{where}={value!r} is out of range: allowed {self.allowed()}")
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            raise InputError(f"{where}={value!r} is out of range: allowed {self.allowed()}")
        if self.high is not None and (value >= self.high if self.high_open else value > self.high):
            raise InputError(f"{where}={value!r} is out of range: allowed {self.allowed()}")
        return float(value) if self.kind == "float" else value


def _f(default=REQUIRED, low=None, high=None, *, lo_open=False, hi_open=False, unit="", doc=""):
    return Field("float", default, low, high, lo_open, hi_open, unit=unit, doc=doc)


def _i(default=REQUIRED, low=None, high=None, *, unit="", doc=""):
    return Field("int", default, low, high, unit=unit, doc=doc)


SIDEWALL_KINDS = ("frictional", "frictionless", "none")
#: The shortest flow stage in which the steady-state detector (windows of 10 (d/g)^½, 3 steady pairs)
#: can ever report a steady state: four whole windows.
MIN_STEADY_FLOW_TIME = 40.0
SNAPSHOT_FORMATS = ("text", "binary")
#: polydispersity: the diameters are SIZE_CLASSES equally numerous classes (a discrete distribution
#: LIGGGHTS inserts from templates), their number mean the scene's d; a spread below MAX_SIZE_SPREAD
#: keeps the smallest class above half the mean diameter (1 − √2 · 0.3 = 0.58)
SIZE_CLASSES = 5
MAX_SIZE_SPREAD = 0.3

#: Every section and key of a scene. Lengths in d and times in (d/g)^½ unless the unit says SI.
SCHEMA: dict[str, dict[str, Field]] = {
    "material": {
        "diameter": _f(1e-3, 1e-6, 1.0, unit="m", doc="particle diameter d (1 micrometre to 1 m)"),
        "density": _f(2500.0, 1.0, 1e5, unit="kg/m^3", doc="particle density rho_p"),
        # default: the stiffest setting of `surfaceflow cost default` (docs/cost/default.md): at 5e6 Pa the
        # holdup is 5 % and q 7 % below it
        "youngs_modulus": _f(5e7, 1e4, 1e12, unit="Pa", doc="Young's modulus of the Hertz contact"),
        "poisson_ratio": _f(0.45, 0.0, 0.5, lo_open=True, hi_open=True, doc="Poisson ratio"),
        "restitution": _f(0.6, 0.0, 1.0, lo_open=True, doc="normal coefficient of restitution e_n"),
        "friction": _f(0.5, 0.0, 10.0, doc="particle-particle Coulomb friction coefficient"),
        "rolling_friction": _f(None, 0.0, 10.0, doc="rolling friction coefficient (model cdt); absent: none"),
        "size_spread": _f(None, 0.0, MAX_SIZE_SPREAD, hi_open=True,
                          doc="relative standard deviation of the diameter (polydispersity), realised as "
                              f"{SIZE_CLASSES} equally numerous sizes about the mean d; absent: monodisperse"),
    },
    "sidewalls": {
        "kind": Field("choice", "frictional", choices=SIDEWALL_KINDS,
                      doc="frictional walls, frictionless walls, or none (z periodic)"),
        "gap": _f(REQUIRED, 2.0, 1000.0, unit="d", doc="W, the distance between the sidewalls (or the z period)"),
        "friction": _f(None, 0.0, 10.0, lo_open=True, doc="particle-wall friction; required for frictional walls only"),
        "restitution": _f(None, 0.0, 1.0, lo_open=True, doc="particle-wall restitution; default: the material's"),
        "rolling_friction": _f(None, 0.0, 10.0, doc="particle-wall rolling friction (model cdt), on wall contacts "
                                                      "only unless the material has its own; absent: none"),
    },
    "geometry": {
        "length": _f(20.0, 3.0, 1000.0, unit="d", doc="period of the box along the flow direction x"),
        "base_thickness": _f(2.0, 1.0, 10.0, unit="d", doc="thickness of the rough base of frozen particles"),
        "depth": _f(None, 3.0, 1000.0, unit="d", doc="pile depth; absent: sized from the theory"),
        "particles": _i(None, 10, 10_000_000, doc="number of particles; absent: from the depth"),
        "bed_margin": _f(10.0, 0.0, 1000.0, unit="d", doc="creeping bed kept below the predicted flowing depth"),
    },
    "inclination": {
        "tan_theta": _f(None, 0.0, 1.5, lo_open=True, doc="tan of the inclination (give this or degrees)"),
        "degrees": _f(None, 0.0, math.degrees(math.atan(1.5)), lo_open=True, unit="deg",
                      doc="inclination in degrees (give this or tan_theta)"),
    },
    "numerics": {
        "timestep_fraction": _f(0.15, 0.0, 0.25, lo_open=True,
                                doc="timestep as a fraction of the collision time min(Rayleigh, Hertz)"),
        "skin": _f(0.25, 0.05, 2.0, unit="d", doc="neighbour-list skin (0.25 d: fastest in bench/liggghts.py)"),
        "seed": _i(1, 1, 1_000_000, doc="random seed (mapped to LIGGGHTS' prime seeds)"),
        "settle_time": _f(40.0, 1.0, 1e5, unit="(d/g)^1/2", doc="settling under normal gravity"),
        "flow_time": _f(300.0, 1.0, 1e6, unit="(d/g)^1/2", doc="duration of the inclined flow stage"),
        "steady_state": Field("bool", True, doc="the flow stage must be long enough for a steady state to be "
                                                "detected (false for smoke tests and benchmarks)"),
        "steady_tolerance": _f(0.02, 0.0, 0.5, lo_open=True,
                               doc="largest relative drift of an observable across a steady window"),
        "thermo_interval": _f(0.5, 0.001, 100.0, unit="(d/g)^1/2", doc="interval of thermo output"),
        "max_flow_time": _f(None, 1.0, 1e6, unit="(d/g)^1/2",
                            doc="continue the flow in chunks of flow_time until it is steady (and, with target_stderr, "
                                "precise enough), up to this much flow in all (absent: one stage of flow_time)"),
        "target_stderr": _f(None, 0.0, 0.5, lo_open=True,
                            doc="with max_flow_time: continue until the relative standard error of the mean of the "
                                "kinetic energy and of the mean velocity over the steady window is at most this"),
        "min_steady_window": _f(None, MIN_STEADY_FLOW_TIME, 1e6, unit="(d/g)^1/2",
                                doc="with max_flow_time: continue until the steady window is at least this long, so "
                                    "that the slow observables (the bed, the wall friction) are averaged over it "
                                    f"(absent: {MIN_STEADY_FLOW_TIME:g})"),
        "resolution_target": _f(None, 0.0, 10.0, lo_open=True,
                                doc="the widest acceptance window, relative to the theory, at which a verdict may "
                                    "say agree; wider ones are inconclusive (absent: 0.1)"),
        "initial_state": Field("name", None,
                               doc="start the flow from this stored flowing pile (dem_cases/builtin/states) "
                                   "instead of a freshly settled one"),
    },
    "outputs": {
        "snapshots": Field("bool", True, doc="particle snapshots (dump custom)"),
        "snapshot_interval": _f(1.0, 0.001, 1e4, unit="(d/g)^1/2", doc="interval between snapshots"),
        "snapshot_start": _f(0.0, 0.0, 1e6, unit="(d/g)^1/2", doc="flow time of the first snapshot"),
        "snapshot_format": Field("choice", "text", choices=SNAPSHOT_FORMATS, doc="dump custom as text or binary"),
        "contacts": Field("bool", False, doc="contact forces (needed for contact stresses)"),
        "wall_forces": Field("bool", False, doc="sidewall forces (needed for the wall-friction check)"),
        "final_state": Field("bool", False, doc="save the flowing pile at the end (state.restart), to store "
                                                "as an initial state with 'surfaceflow state save'"),
    },
    "sizing": {
        "e": _f(0.6, 0.0, 1.0, lo_open=True, hi_open=True, doc="theory restitution used to size the pile"),
        "alpha": _f(0.4, THEORY_RANGES["alpha"][0], 2.0, doc="theory bed stress ratio used to size the pile"),
        "c": _f(0.5, THEORY_RANGES["c"][0], 10.0, doc="theory correlation-length coefficient used to size the pile"),
        "wall_mobilisation": _f(0.5, 0.0, 1.0, lo_open=True,
                                doc="mu_w used for sizing = this x the particle-wall friction"),
    },
}


@dataclass(frozen=True)
class Scene:
    """A validated scene: ``values[section][key]`` for every key of ``SCHEMA`` (None where absent)."""

    name: str
    values: dict

    def __getitem__(self, dotted: str):
        section, key = dotted.split(".")
        return self.values[section][key]

    @property
    def tan_theta(self) -> float:
        incl = self.values["inclination"]
        return incl["tan_theta"] if incl["tan_theta"] is not None else math.tan(math.radians(incl["degrees"]))

    @property
    def wall_friction(self) -> float:
        """Particle-wall friction coefficient: 0 for frictionless walls and no walls."""
        walls = self.values["sidewalls"]
        return walls["friction"] if walls["kind"] == "frictional" else 0.0

    @property
    def size_classes(self) -> tuple[float, ...]:
        """The particles' diameters in units of d: SIZE_CLASSES equally numerous classes
        d (1 + a (k − 2)), k = 0..4, with a = size_spread/√2 so that their number mean is d and their
        relative standard deviation size_spread; (1.0,) for a monodisperse material."""
        spread = self.values["material"]["size_spread"]
        if not spread:
            return (1.0,)
        a = spread / math.sqrt(2.0)
        half = (SIZE_CLASSES - 1) // 2
        return tuple(1.0 + a * (k - half) for k in range(SIZE_CLASSES))

    @property
    def mean_particle_volume(self) -> float:
        """The number mean of (diameter / d)³ over :attr:`size_classes`: the mean volume in π d³/6."""
        return sum(x ** 3 for x in self.size_classes) / len(self.size_classes)

    @property
    def has_rolling_friction(self) -> bool:
        """Whether any contact (particle pairs or particle-wall) resists rolling (sidewalls.rolling_friction
        is refused for walls without friction, so its presence means frictional walls)."""
        return self["material.rolling_friction"] is not None or self["sidewalls.rolling_friction"] is not None

    @property
    def wall_rolling_friction(self) -> float:
        """Particle-wall rolling friction: the sidewalls' own, else the material's, else 0."""
        own = self["sidewalls.rolling_friction"]
        if own is not None:
            return own
        return self["material.rolling_friction"] or 0.0

    @property
    def wall_restitution(self) -> float:
        walls = self.values["sidewalls"]
        return walls["restitution"] if walls["restitution"] is not None else self.values["material"]["restitution"]

    def as_dict(self) -> dict:
        """The scene as plain data (absent optional keys left out), as it would be written in TOML.

        Returns
        -------
        dict
        """
        return {"name": self.name, **{s: {k: v for k, v in sec.items() if v is not None}
                                      for s, sec in self.values.items()}}

    def scene_hash(self) -> str:
        """A stable hash of the resolved scene (sorted canonical JSON).

        Returns
        -------
        str
            16 hex digits.
        """
        text = json.dumps(self.as_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def to_toml(self) -> str:
        """The scene as TOML text (:func:`dump_toml` of :meth:`as_dict`).

        Returns
        -------
        str
        """
        return dump_toml(self.as_dict())


def _nearest(name: str, options, prefix: str = "") -> str:
    match = difflib.get_close_matches(name, list(options), n=1, cutoff=0.0)
    return f" (did you mean {prefix}{match[0]}?)" if match else ""


def scene_from_mapping(data: dict) -> Scene:
    """Validate a parsed TOML mapping into a :class:`Scene`.

    Parameters
    ----------
    data : dict

    Returns
    -------
    Scene

    Raises
    ------
    InputError
        On the first fault.
    """
    if not isinstance(data, dict):
        raise InputError("scene: expected a TOML table")
    for key in data:
        if key != "name" and key not in SCHEMA:
            raise InputError(f"unknown section or key {key!r}{_nearest(key, ['name', *SCHEMA])}")
    name = data.get("name", "scene")
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise InputError(f"name={name!r}: expected 1-64 letters, digits, '-' or '_', starting with a letter or digit")
    values = {}
    for section, fields in SCHEMA.items():
        given = data.get(section, {})
        if not isinstance(given, dict):
            raise InputError(f"{section}={given!r}: expected a table [{section}]")
        for key in given:
            if key not in fields:
                raise InputError(f"unknown key {section}.{key}{_nearest(key, fields, f'{section}.')}")
        resolved = {}
        for key, spec in fields.items():
            where = f"{section}.{key}"
            if key in given:
                resolved[key] = spec.check(where, given[key])
            elif spec.default is REQUIRED:
                raise InputError(f"{where} is required: {spec.allowed()}")
            else:
                resolved[key] = spec.default
        values[section] = resolved
    _check_consistency(values)
    return Scene(name=name, values=values)


def _check_consistency(v: dict) -> None:
    incl = v["inclination"]
    if (incl["tan_theta"] is None) == (incl["degrees"] is None):
        raise InputError("inclination: give exactly one of inclination.tan_theta (0, 1.5] or inclination.degrees")
    walls = v["sidewalls"]
    if walls["kind"] == "frictional" and walls["friction"] is None:
        raise InputError('sidewalls.friction is required for sidewalls.kind="frictional": a number in (0, 10]')
    if walls["kind"] != "frictional" and walls["friction"] is not None:
        raise InputError(f'sidewalls.friction is not allowed for sidewalls.kind="{walls["kind"]}" '
                         '(use kind="frictional")')
    if walls["kind"] == "none" and walls["restitution"] is not None:
        raise InputError('sidewalls.restitution is not allowed for sidewalls.kind="none" (no walls)')
    if walls["kind"] != "frictional" and walls["rolling_friction"] is not None:
        raise InputError(f'sidewalls.rolling_friction is not allowed for sidewalls.kind="{walls["kind"]}" '
                         '(use kind="frictional": a wall without friction exerts no rolling torque)')
    geo = v["geometry"]
    if geo["depth"] is not None and geo["particles"] is not None:
        raise InputError("geometry: give at most one of geometry.depth and geometry.particles")
    if geo["depth"] is not None and geo["depth"] <= geo["base_thickness"] + 1.0:
        raise InputError(f"geometry.depth={geo['depth']!r} is out of range: allowed "
                         f"> geometry.base_thickness + 1 = {geo['base_thickness'] + 1.0:g} d")
    if walls["kind"] != "frictional" and geo["depth"] is None and geo["particles"] is None:
        raise InputError(f'geometry.depth or geometry.particles is required for sidewalls.kind="{walls["kind"]}": '
                         "without wall friction the theory's flowing depth is unbounded")
    out, num = v["outputs"], v["numerics"]
    if num["steady_state"] and num["flow_time"] < MIN_STEADY_FLOW_TIME:
        raise InputError(f"numerics.flow_time={num['flow_time']!r} is too short to reach and detect a steady state: "
                         f"allowed >= {MIN_STEADY_FLOW_TIME:g} (d/g)^1/2 (or numerics.steady_state = false)")
    if out["snapshot_start"] >= num["flow_time"] and out["snapshots"]:
        raise InputError(f"outputs.snapshot_start={out['snapshot_start']!r} is out of range: allowed "
                         f"[0, numerics.flow_time={num['flow_time']:g})")
    if out["contacts"] and not out["snapshots"]:
        raise InputError("outputs.contacts=true needs outputs.snapshots=true (contacts are written with the snapshots)")
    if out["wall_forces"] and walls["kind"] == "none":
        raise InputError('outputs.wall_forces=true needs sidewalls: not allowed with sidewalls.kind="none"')
    if num["target_stderr"] is not None and num["max_flow_time"] is None:
        raise InputError(f"numerics.target_stderr={num['target_stderr']!r} needs numerics.max_flow_time, the cap on "
                         "the flow time spent reaching it")
    if num["max_flow_time"] is not None:
        if num["max_flow_time"] < num["flow_time"]:
            raise InputError(f"numerics.max_flow_time={num['max_flow_time']!r} is out of range: allowed >= "
                             f"numerics.flow_time={num['flow_time']:g} (its first chunk)")
        if not num["steady_state"]:
            raise InputError("numerics.max_flow_time needs numerics.steady_state=true: the flow continues until the "
                             "steady-state test passes")
    if num["min_steady_window"] is not None and (num["max_flow_time"] is None
                                                 or num["min_steady_window"] > num["max_flow_time"]):
        raise InputError(f"numerics.min_steady_window={num['min_steady_window']!r} needs numerics.max_flow_time at "
                         "least as long (the run continues in chunks until its steady window is this long)")
    if num["initial_state"] is not None:
        check_compatible(v, load_state(num["initial_state"]))


def load_scene(path) -> Scene:
    """Read and validate a scene TOML file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    Scene

    Raises
    ------
    InputError
        For an unreadable file, bad TOML or an invalid scene.
    """
    return scene_from_mapping(read_toml(path, "scene file"))


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def dump_toml(data: dict) -> str:
    """Write a scene mapping (top-level scalars, then one level of tables of scalars) as TOML.

    Parameters
    ----------
    data : dict

    Returns
    -------
    str
    """
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for section, table in data.items():
        if isinstance(table, dict):
            lines += ["", f"[{section}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"
