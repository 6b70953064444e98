"""Stored initial states: a flowing pile saved at the end of a run (``outputs.final_state``), from which
another run of the same scene starts its flow instead of from a freshly settled pile at rest.

A state is two files in a states directory (the built-in ones in ``dem_cases/builtin/states/``):
``<name>.restart.gz``, the LIGGGHTS restart file (gzip; the timestep counter reset to 0, the groups
``base`` and ``flow`` inside), and ``<name>.json``, its :class:`StateRecord`: the scene that made it,
how long the pile had flowed, the history of stiffnesses it flowed with, the steady-state test of the
run that saved it, and the SHA-256 of the restart.

A scene that starts from a state (``numerics.initial_state``) must be the state's scene in everything
that shapes the pile and its flow; only what :data:`MAY_DIFFER` lists may change (the contact stiffness,
so a pile spun up with soft contacts can continue with the scene's own, the numerics of the flow stage,
and the outputs). The first differing field is named in a one-line error.
"""
from __future__ import annotations

import gzip
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import atomic_path
from surfaceflow.infra.records import Record

STATES_DIR = Path(__file__).parent / "builtin" / "states"
#: (section, key) pairs, or whole sections as (section, "*"), that a scene may change against its state.
MAY_DIFFER = {("name", "*"), ("outputs", "*"), ("material", "youngs_modulus"), ("numerics", "timestep_fraction"),
              ("numerics", "skin"), ("numerics", "seed"), ("numerics", "settle_time"), ("numerics", "flow_time"),
              ("numerics", "steady_state"), ("numerics", "steady_tolerance"), ("numerics", "thermo_interval"),
              ("numerics", "initial_state"), ("numerics", "max_flow_time"), ("numerics", "target_stderr"),
              ("numerics", "min_steady_window")}


@dataclass(frozen=True)
class StateRecord(Record):
    """``<name>.json`` of a stored state. ``history``: one entry per run the pile flowed through,
    oldest first (``youngs_modulus`` in Pa, ``flow_time`` in (d/g)^½, the run's ``scene_hash``);
    ``flow_time``: their sum; ``steady``: the steady-state record of the last run."""

    LAYOUT = "surfaceflow.state"
    LAYOUT_VERSION = 1

    name: str
    scene: dict
    particles: int
    flow_time: float
    history: list[dict]
    restart: str
    sha256: str
    liggghts_version: str | None
    steady: dict | None = None
    notes: list[str] = field(default_factory=list)


def state_names(directory: Path | None = None) -> tuple[str, ...]:
    """The names of the states stored in ``directory`` (default: the built-in ones), sorted.

    Parameters
    ----------
    directory : pathlib.Path, optional

    Returns
    -------
    tuple of str
    """
    return tuple(sorted(p.name[: -len(".json")] for p in Path(directory or STATES_DIR).glob("*.json")))


def load_state(name: str, directory: Path | None = None) -> StateRecord:
    """The stored state ``name``.

    Parameters
    ----------
    name : str
    directory : pathlib.Path, optional
        Default: the built-in states.

    Returns
    -------
    StateRecord

    Raises
    ------
    InputError
        Where no state of that name is stored.
    """
    directory = Path(directory or STATES_DIR)
    path = directory / f"{name}.json"
    if not path.is_file():
        raise InputError(f"numerics.initial_state={name!r}: no stored state of that name (known: "
                         f"{', '.join(state_names(directory)) or 'none'})", field="initial_state")
    return StateRecord.read(path)


def restart_bytes(state: StateRecord, directory: Path | None = None) -> bytes:
    """The state's LIGGGHTS restart file, checked against its SHA-256.

    Parameters
    ----------
    state : StateRecord
    directory : pathlib.Path, optional
        Default: the built-in states.

    Returns
    -------
    bytes

    Raises
    ------
    InputError
        Where the file is unreadable or does not match its recorded SHA-256.
    """
    path = Path(directory or STATES_DIR) / state.restart
    try:
        data = gzip.decompress(path.read_bytes())
    except (OSError, EOFError) as exc:
        raise InputError(f"stored state {state.name!r}: {path.name} is unreadable ({exc.__class__.__name__})") from None
    if hashlib.sha256(data).hexdigest() != state.sha256:
        raise InputError(f"stored state {state.name!r}: {state.restart} does not match its recorded SHA-256 "
                         "(damaged or replaced)")
    return data


def check_compatible(values: dict, state: StateRecord) -> None:
    """Refuse a scene that differs from the state's scene outside :data:`MAY_DIFFER`.

    Keys the state's scene does not have (newer than the state) are not compared.

    Parameters
    ----------
    values : dict
        The scene's ``values[section][key]``.
    state : StateRecord

    Raises
    ------
    InputError
        Naming the first key that differs.
    """
    for section, table in values.items():
        if not isinstance(table, dict) or (section, "*") in MAY_DIFFER:
            continue
        theirs = state.scene.get(section, {})
        for key, value in table.items():
            if (section, key) in MAY_DIFFER or key not in theirs:
                continue
            if theirs[key] != value:
                raise InputError(f"numerics.initial_state={state.name!r}: {section}.{key}={value!r}, but the stored "
                                 f"state was made with {section}.{key}={theirs[key]!r}; only the stiffness, the "
                                 "numerics of the flow stage and the outputs may differ", field="initial_state")


def save_state(state: StateRecord, restart: bytes, directory) -> list[str]:
    """Write ``<name>.restart.gz`` and ``<name>.json`` into ``directory`` atomically.

    Parameters
    ----------
    state : StateRecord
    restart : bytes
        The LIGGGHTS restart file.
    directory : str or path-like

    Returns
    -------
    list of str
        Their names.
    """
    directory = Path(directory)
    with atomic_path(directory / state.restart) as tmp:
        tmp.write_bytes(gzip.compress(restart, mtime=0))
    state.write(directory / f"{state.name}.json")
    return [state.restart, f"{state.name}.json"]
