"""Snapshots of a particle store in the formats the visualisation tools of the field open (OVITO 3 and
ASE among them): a LAMMPS text dump or extended XYZ, with radius, velocity and species, in SI.

Every number is a plain decimal, the shortest that reads back as the same float64 (never a numpy
repr such as ``np.float64(0.004)``, which neither OVITO nor ASE reads).

``lammps-dump``: one file ``snapshots.dump`` with every chosen frame, as LAMMPS' ``dump custom``
writes it: ``ITEM: TIMESTEP``, ``ITEM: NUMBER OF ATOMS``, ``ITEM: BOX BOUNDS pp ff pp|ff`` (the box from
the store, from 0 to its edges; periodic in x, and in z without walls) with one ``lo hi`` line per axis,
and ``ITEM: ATOMS id type x y z vx vy vz radius``.
``extxyz``: one file ``snapshots.xyz``, a frame per block: the count, then the comment line with
``Lattice`` (the three cell vectors, 9 numbers), ``pbc``, ``Properties=species:S:1:pos:R:3:velo:R:3:
radius:R:1:id:I:1:atom_type:I:1``, ``Time`` (s) and ``Step``. ``species`` is ``X`` (ASE's dummy
element: a grain has no chemical element, and ASE accepts only element symbols there); the LAMMPS atom
type is ``atom_type``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import atomic_path

from .store import ParticleStore

FORMATS = {"lammps-dump": "snapshots.dump", "extxyz": "snapshots.xyz"}


def frame_selection(store: ParticleStore, frames: str | None) -> np.ndarray:
    """Frame indices from ``frames``.

    Parameters
    ----------
    store : ParticleStore
    frames : str or None
        None (all), "i" or "start:stop[:step]" (Python slice syntax, the end excluded, negative counting from the end).

    Returns
    -------
    numpy.ndarray of int

    Raises
    ------
    InputError
        For a malformed selection or an index out of range.
    """
    n = store.time.size
    if frames is None:
        return np.arange(n)
    try:
        parts = [int(p) if p else None for p in frames.split(":")]
    except ValueError:
        raise InputError(f"frames={frames!r}: expected an index or start:stop[:step]", field="frames") from None
    if len(parts) == 1:
        if not -n <= parts[0] < n:
            raise InputError(f"frames={frames!r} is out of range: the store has {n} frames", field="frames")
        return np.array([parts[0] % n])
    if len(parts) > 3 or (len(parts) == 3 and parts[2] == 0):
        raise InputError(f"frames={frames!r}: expected start:stop[:step] with a step other than 0", field="frames")
    chosen = np.arange(n)[slice(*parts)]
    if not chosen.size:
        raise InputError(f"frames={frames!r} selects none of the {n} frames", field="frames")
    return chosen


def export(store: ParticleStore, directory, fmt: str = "lammps-dump", frames: str | None = None) -> str:
    """Write the chosen frames of ``store`` into ``directory`` in ``fmt``.

    Parameters
    ----------
    store : ParticleStore
    directory : str or path-like
    fmt : str, optional
        One of ``FORMATS``.
    frames : str, optional
        As for :func:`frame_selection`.

    Returns
    -------
    str
        The file name.

    Raises
    ------
    InputError
        For an unknown format or a bad frame selection.
    """
    if fmt not in FORMATS:
        raise InputError(f"format={fmt!r}: expected one of {', '.join(FORMATS)}", field="format")
    chosen = frame_selection(store, frames)
    periodic_z = store.run.sidewalls == "none"
    name = FORMATS[fmt]
    elements = ["position", "velocity", "radius", "id", "species"]
    with atomic_path(Path(directory) / name) as tmp, open(tmp, "w") as out:
        for k in chosen:
            fr = store.frames(int(k), int(k) + 1, elements)
            step = int(store.particles["step"][k])
            time = float(store.time[k])
            writer = _lammps if fmt == "lammps-dump" else _extxyz
            out.write(writer({key: v[0] for key, v in fr.items()}, step, time, periodic_z))
    return name


def _num(x) -> str:
    """A number as a plain decimal: the shortest that reads back as the same float64 (Python's float
    formatting, ``0.004``, ``-1.5e-05``; never a numpy repr)."""
    return str(float(x))


def _table(*columns) -> str:
    """The rows of ``columns`` (each (N,) or (N, k)) space-separated: integers as integers, floats as
    :func:`_num`, strings as they are."""
    if not len(columns[0]):
        return ""  # a frame without particles has no rows
    cells = []
    for col in map(np.asarray, columns):
        fmt = _num if np.issubdtype(col.dtype, np.floating) else (lambda v: str(v.item()))
        cells.append([" ".join(map(fmt, row)) for row in col.reshape(len(col), -1)])
    return "".join(" ".join(row) + "\n" for row in zip(*cells))


def _lammps(fr: dict, step: int, time: float, periodic_z: bool) -> str:
    L, H, W = fr["edges"]
    head = (f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{len(fr['id'])}\n"
            f"ITEM: BOX BOUNDS pp ff {'pp' if periodic_z else 'ff'}\n0 {_num(L)}\n0 {_num(H)}\n0 {_num(W)}\n"
            "ITEM: ATOMS id type x y z vx vy vz radius\n")
    return head + _table(fr["id"], fr["species"], fr["position"], fr["velocity"], fr["radius"])


def _extxyz(fr: dict, step: int, time: float, periodic_z: bool) -> str:
    L, H, W = fr["edges"]
    lattice = " ".join((_num(L), "0 0 0", _num(H), "0 0 0", _num(W)))
    head = (f"{len(fr['id'])}\nLattice=\"{lattice}\" pbc=\"T F {'T' if periodic_z else 'F'}\" "
            "Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1:id:I:1:atom_type:I:1 "
            f"Time={_num(time)} Step={step}\n")
    species = np.full(len(fr["id"]), "X")
    return head + _table(species, fr["position"], fr["velocity"], fr["radius"], fr["id"], fr["species"])
