"""Snapshots of a particle store in the formats the visualisation tools of the field open (OVITO among
them): a LAMMPS text dump or extended XYZ, with radius, velocity and species, in SI.

``lammps-dump``: one file ``snapshots.dump`` with every chosen frame (``ITEM: TIMESTEP`` ... ``ITEM:
ATOMS id type x y z vx vy vz radius``; the box from the store, periodic in x, and in z without walls).
``extxyz``: one file ``snapshots.xyz``, a frame per block with ``Lattice`` (the box edges), ``pbc`` and
``Properties=species:I:1:pos:R:3:velo:R:3:radius:R:1``, and the time in ``Time``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from infra.errors import InputError
from infra.files import atomic_path

from .store import ParticleStore

FORMATS = {"lammps-dump": "snapshots.dump", "extxyz": "snapshots.xyz"}


def frame_selection(store: ParticleStore, frames: str | None) -> np.ndarray:
    """Frame indices from ``frames``: None (all), "i" or "start:stop[:step]" (Python slice syntax, the
    end excluded, negative counting from the end)."""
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
    """Write the chosen frames of ``store`` into ``directory`` in ``fmt``; return the file name."""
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


def _lammps(fr: dict, step: int, time: float, periodic_z: bool) -> str:
    L, H, W = fr["edges"]
    rows = np.column_stack([fr["id"], fr["species"], fr["position"], fr["velocity"], fr["radius"]])
    head = (f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{len(rows)}\n"
            f"ITEM: BOX BOUNDS pp ff {'pp' if periodic_z else 'ff'}\n0 {L!r}\n0 {H!r}\n0 {W!r}\n"
            "ITEM: ATOMS id type x y z vx vy vz radius\n")
    body = "\n".join(f"{int(r[0])} {int(r[1])} " + " ".join(repr(float(v)) for v in r[2:]) for r in rows)
    return head + body + "\n"


def _extxyz(fr: dict, step: int, time: float, periodic_z: bool) -> str:
    L, H, W = fr["edges"]
    n = len(fr["id"])
    head = (f"{n}\nLattice=\"{L!r} 0 0 0 {H!r} 0 0 0 {W!r}\" pbc=\"T F {'T' if periodic_z else 'F'}\" "
            f"Properties=species:I:1:pos:R:3:velo:R:3:radius:R:1 Time={time!r} Step={step}\n")
    rows = np.column_stack([fr["species"], fr["position"], fr["velocity"], fr["radius"]])
    body = "\n".join(f"{int(r[0])} " + " ".join(repr(float(v)) for v in r[1:]) for r in rows)
    return head + body + "\n"
