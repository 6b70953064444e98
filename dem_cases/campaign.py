"""Campaigns: a base scene swept along axes of scene fields, as a grid or zipped.

A campaign TOML::

    name = "scaling"
    base = "default"                  # a built-in scene (names only: no paths)
    combine = "grid"                  # or "zip" (axes of equal length, taken together)
    drop = ["numerics.initial_state"] # optional: fields of the base left at their defaults
    [overrides.numerics]              # optional: fields changed for every case
    flow_time = 200.0
    [[axes]]
    field = "sidewalls.gap"
    values = [6.0, 10.0, 14.0]
    [[axes]]
    field = "inclination.tan_theta"
    values = [0.6, 0.65, 0.7]

Each case is the base scene with the overrides and one value per axis, validated like any scene; it
is named ``<campaign>-<label>`` and lives in the directory ``<label>-<hash>``, with the label made
of the axis keys and values (``gap-10_tan_theta-0p65``) and the hash the first 8 hex digits of the
resolved scene's hash — stable, so that a rerun finds its cases again.
"""
from __future__ import annotations

import copy
import itertools
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import parse_toml

from . import builtin_scene_names, builtin_scene_text
from .scene import NAME_PATTERN, SCHEMA, Scene, _nearest, scene_from_mapping
from .states import load_state

COMBINATIONS = ("grid", "zip")
MAX_CASES = 10_000


@dataclass(frozen=True)
class Case:
    label: str
    scene: Scene

    @property
    def directory(self) -> str:
        return f"{self.label}-{self.scene.scene_hash()[:8]}"


@dataclass(frozen=True)
class Campaign:
    name: str
    cases: tuple


def _label_value(value) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return text.replace(".", "p").replace("-", "m").replace("+", "")


def campaign_from_mapping(data: dict) -> Campaign:
    """Validate a parsed campaign TOML.

    Parameters
    ----------
    data : dict

    Returns
    -------
    Campaign

    Raises
    ------
    InputError
        Every fault is one line naming the key.
    """
    allowed = {"name", "base", "combine", "overrides", "axes", "drop"}
    for key in data:
        if key not in allowed:
            raise InputError(f"unknown campaign key {key!r}{_nearest(key, allowed)}")
    name = data.get("name", "campaign")
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise InputError(f"name={name!r}: expected 1-64 letters, digits, '-' or '_', starting with a letter or digit")
    base = data.get("base")
    if not isinstance(base, str) or base not in builtin_scene_names():
        raise InputError(f"base={base!r}: expected a built-in scene name ({', '.join(builtin_scene_names())})")
    combine = data.get("combine", "grid")
    if combine not in COMBINATIONS:
        raise InputError(f"combine={combine!r}: expected one of {', '.join(COMBINATIONS)}")
    scene_data = tomllib.loads(builtin_scene_text(base))
    drop = data.get("drop", [])
    if not isinstance(drop, list):
        raise InputError("drop: expected a list of scene fields (section.key)")
    for field in drop:
        section, _, key = str(field).partition(".")
        if section not in SCHEMA or key not in SCHEMA[section]:
            options = [f"{s}.{k}" for s in SCHEMA for k in SCHEMA[s]]
            raise InputError(f"drop: {field!r} is not a scene field{_nearest(str(field), options)}")
        scene_data.get(section, {}).pop(key, None)
    overrides = data.get("overrides", {})
    if not isinstance(overrides, dict):
        raise InputError("overrides: expected tables [overrides.<section>]")
    for section, table in overrides.items():
        if section not in SCHEMA or not isinstance(table, dict):
            raise InputError(f"overrides.{section}: expected a scene section{_nearest(section, SCHEMA)}")
        scene_data.setdefault(section, {}).update(table)
    axes = data.get("axes", [])
    if not isinstance(axes, list) or not axes:
        raise InputError("axes: expected at least one [[axes]] table with field and values")
    fields, values = [], []
    for i, axis in enumerate(axes):
        if not isinstance(axis, dict) or set(axis) != {"field", "values"}:
            raise InputError(f"axes[{i}]: expected exactly the keys field and values")
        field, vals = axis["field"], axis["values"]
        section, _, key = str(field).partition(".")
        if section not in SCHEMA or key not in SCHEMA[section]:
            options = [f"{s}.{k}" for s in SCHEMA for k in SCHEMA[s]]
            raise InputError(f"axes[{i}].field={field!r}: not a scene field{_nearest(str(field), options)}")
        if not isinstance(vals, list) or not vals:
            raise InputError(f"axes[{i}].values: expected a non-empty list")
        fields.append((section, key))
        values.append(vals)
    if combine == "zip" and len({len(v) for v in values}) != 1:
        raise InputError(f"combine=\"zip\" needs axes of equal length; got {[len(v) for v in values]}")
    combos = list(zip(*values)) if combine == "zip" else list(itertools.product(*values))
    if len(combos) > MAX_CASES:
        raise InputError(f"{len(combos)} cases: allowed at most {MAX_CASES}")
    cases = []
    for combo in combos:
        case_data = copy.deepcopy(scene_data)
        label = "_".join(f"{key}-{_label_value(v)}" for (_, key), v in zip(fields, combo))
        for (section, key), v in zip(fields, combo):
            case_data.setdefault(section, {})[key] = v
        case_data["name"] = f"{name}-{label}"[:64]
        try:
            scene = scene_from_mapping(case_data)
        except InputError as exc:
            raise InputError(f"case {label}: {exc}") from None
        cases.append(Case(label, scene))
    if len({c.directory for c in cases}) != len(cases):
        raise InputError("two cases resolve to the same scene: check the axes for repeated values")
    return Campaign(str(name), tuple(cases))


#: what a replica of a scene that starts from a stored pile takes from the pile's own recipe: its spin-up
RESPUN = (("material", "youngs_modulus"), ("numerics", "timestep_fraction"), ("numerics", "settle_time"),
          ("numerics", "flow_time"), ("numerics", "max_flow_time"), ("numerics", "target_stderr"),
          ("numerics", "min_steady_window"), ("numerics", "seed"))


def replica_campaign(scene: Scene, replicas: int) -> Campaign:
    """``replicas`` independent realisations of ``scene``.

    The same scene with ``numerics.seed`` = s, s + 1, … (s the scene's own seed), so the packing, the sizes and the
    velocities start from independent random draws. The first replica is the scene itself (same hash: a plain
    ``verify`` of it is reused). A scene that starts from a stored pile (``numerics.initial_state``) draws nothing at
    random, so its replicas are re-spun: each prepares its own pile from rest and flows as the stored pile's recipe did
    (its stiffness, timestep, settling, chunks and seed, :data:`RESPUN`, from the state's scene), seeds counted from
    the recipe's, so that the first replica repeats the spin-up of the stored pile itself.

    Parameters
    ----------
    scene : Scene
    replicas : int

    Returns
    -------
    Campaign

    Raises
    ------
    InputError
        For a pile whose recipe started from another stored pile, ``replicas`` out of range, or seeds beyond their
        range.
    """
    data = scene.as_dict()
    if scene["numerics.initial_state"] is not None:
        name = scene["numerics.initial_state"]
        recipe = load_state(name).scene
        if recipe.get("numerics", {}).get("initial_state"):
            raise InputError(f"replicas: numerics.initial_state={name!r} was itself spun up from the stored pile "
                             f"{recipe['numerics']['initial_state']!r}: a replica cannot repeat that chain from rest",
                             field="replicas")
        data["numerics"].pop("initial_state")
        for section, key in RESPUN:
            if key in recipe.get(section, {}):
                data[section][key] = recipe[section][key]
            else:
                data[section].pop(key, None)
        scene = scene_from_mapping(data)
    low, high = SCHEMA["numerics"]["seed"].low, SCHEMA["numerics"]["seed"].high
    if not isinstance(replicas, int) or isinstance(replicas, bool) or not 2 <= replicas <= high - low + 1:
        raise InputError(f"replicas={replicas!r} is out of range: allowed an integer in [2, {high - low + 1}]",
                         field="replicas")
    first = scene["numerics.seed"]
    if first + replicas - 1 > high:
        raise InputError(f"replicas={replicas}: numerics.seed = {first} + {replicas - 1} exceeds the seeds' range "
                         f"[{low}, {high}]", field="replicas")
    cases = []
    for seed in range(first, first + replicas):
        data = scene.as_dict()
        data["numerics"]["seed"] = seed
        cases.append(Case(f"seed-{seed}", scene_from_mapping(data)))
    return Campaign(f"{scene.name}-replicas", tuple(cases))


def builtin_campaign_names() -> list[str]:
    """The names of the built-in campaigns, sorted.

    Returns
    -------
    list of str
    """
    folder = resources.files(__package__) / "builtin" / "campaigns"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def campaign_text(name_or_path: str) -> str:
    """The TOML text of a built-in campaign (by name) or of a campaign file (a path).

    Parameters
    ----------
    name_or_path : str

    Returns
    -------
    str

    Raises
    ------
    InputError
        For an unknown built-in name or an unreadable file.
    """
    if not name_or_path.endswith(".toml") and "/" not in name_or_path:
        if name_or_path not in builtin_campaign_names():
            raise InputError(f"campaign {name_or_path!r}: not a built-in campaign "
                             f"(built-in: {', '.join(builtin_campaign_names())})")
        return (resources.files(__package__) / "builtin" / "campaigns" / f"{name_or_path}.toml").read_text()
    try:
        return Path(name_or_path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"campaign file {name_or_path!r}: cannot read ({exc.__class__.__name__})") from None


def load_campaign(name_or_path) -> Campaign:
    """A built-in campaign by name, or a campaign TOML file by path.

    Parameters
    ----------
    name_or_path : str or path-like

    Returns
    -------
    Campaign

    Raises
    ------
    InputError
        For an unknown name, an unreadable file, bad TOML or an invalid campaign.
    """
    text = campaign_text(str(name_or_path))
    return campaign_from_mapping(parse_toml(text, f"campaign {str(name_or_path)!r}"))
