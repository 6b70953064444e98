"""dem_cases: what to simulate — scenes (material, sidewalls, inclination, bed, effects, outputs),
read from TOML and validated (:mod:`dem_cases.scene`), the built-in scenes, the pile sizing
(:mod:`dem_cases.sizing`) and the SI ↔ dimensionless conversion (:mod:`dem_cases.units`)."""
from __future__ import annotations

from importlib import resources
from pathlib import Path

from surfaceflow.infra.errors import InputError

from .scene import SCHEMA, Scene, load_scene, scene_from_mapping

__all__ = ["SCHEMA", "Scene", "builtin_scene_names", "builtin_scene_text", "get_scene", "load_scene",
           "scene_from_mapping"]


def _builtin_dir():
    return resources.files(__package__) / "builtin"


def builtin_scene_names() -> list[str]:
    """The names of the built-in scenes, sorted.

    Returns
    -------
    list of str
    """
    return sorted(p.name[:-5] for p in _builtin_dir().iterdir() if p.name.endswith(".toml"))


def builtin_scene_text(name: str) -> str:
    """The TOML text of a built-in scene, as shipped (comments included).

    Parameters
    ----------
    name : str

    Returns
    -------
    str

    Raises
    ------
    InputError
        For a name that is not a built-in scene.
    """
    if name not in builtin_scene_names():
        raise InputError(f"scene {name!r}: not a built-in scene (built-in: {', '.join(builtin_scene_names())})")
    return (_builtin_dir() / f"{name}.toml").read_text(encoding="utf-8")


def get_scene(name_or_path: str) -> Scene:
    """A built-in scene by name, or a scene TOML file by path (anything ending in .toml).

    Parameters
    ----------
    name_or_path : str
        A name, or a path (ending in .toml or containing "/").

    Returns
    -------
    Scene

    Raises
    ------
    InputError
        For a missing file, an unknown name or an invalid scene.
    """
    if name_or_path.endswith(".toml") or "/" in name_or_path:
        if not Path(name_or_path).is_file():
            raise InputError(f"scene file {name_or_path!r}: no such file")
        return load_scene(name_or_path)
    import tomllib
    return scene_from_mapping(tomllib.loads(builtin_scene_text(name_or_path)))
