"""The dumps of a run the suite did not write, found in the order of their steps (:func:`dump_files`), read
(text or binary) and translated snapshot by snapshot into the suite's vocabulary (:class:`Translator`): the frame
rotated into x down the slope, y normal to the bed (up, from the floor), z across the channel from one sidewall
(z = 0) to the other (z = W), SI; the suite's column names; the sidewall forces split into the z = 0 and z = W
walls. The frame is right-handed (across = downslope × normal), so the rotation is proper and the angular
velocity turns like a vector."""
from __future__ import annotations

import glob
import math
import re
import struct
from pathlib import Path

import numpy as np

from dem_cases.scene import SCHEMA
from liggghts_inputs.render import CONTACT_COLUMNS, WALL_FORCE_COLUMNS
from surfaceflow.infra.errors import InputError

from .readers import BinaryDumpReader, ChainedReader, Snapshot, TextDumpReader, snapshot_at
from .user_description import axis, scene_range
from .user_records import UserRun

#: a particle centre this far (relative to W) beyond a sidewall or below the floor is outside them
GEOMETRY_TOLERANCE = 1e-9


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
    """The dump files of a glob, in the order of their first snapshot's step.

    The file names of ``dump ... file*.ext`` sort by the step only as numbers; a file that does not begin with
    a snapshot goes last.

    Parameters
    ----------
    base : Path
        The directory the pattern is relative to.
    pattern : str
        The glob.
    dotted : str
        The description's field that gave it, for the errors.
    binary : bool
        Binary dumps (their first 8 bytes are the step) rather than text.

    Returns
    -------
    list of Path

    Raises
    ------
    InputError
        Where no file matches, or two files begin at the same step (one file per processor).
    """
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


class Translator:
    """The user's snapshots in the suite's frame, column names and SI units (module docstring). The origin, the
    diameter and the box are fixed by the first snapshot ingested (:meth:`begin`)."""

    def __init__(self, run: UserRun):
        self.run = run
        down, normal, across = (axis(getattr(run.frame, k), k) for k in ("downslope", "normal", "across"))
        self.axes = tuple(int(np.argmax(np.abs(v))) for v in (down, normal, across))
        self.signs = tuple(float(v[i]) for v, i in zip((down, normal, across), self.axes))
        self.length_si = run.factor("length")
        self.columns = run.columns
        self.walls = run.walls

    def vector(self, data: dict, names, factor: float) -> list[np.ndarray]:
        """The suite's x, y, z components of the user's vector columns ``names``.

        Parameters
        ----------
        data : dict
            The snapshot's columns.
        names : sequence of str
            The user's x, y, z columns.
        factor : float
            To SI.

        Returns
        -------
        list of numpy.ndarray
        """
        return [self.signs[a] * data[names[self.axes[a]]] * factor for a in range(3)]

    def begin(self, snap: Snapshot, source: str) -> None:
        """Take the origin, the diameter d, the period L and the gap W from the first snapshot, checked.

        The origin is in the suite's frame, SI.

        Parameters
        ----------
        snap : Snapshot
        source : str
            Where the snapshot is from, for messages.

        Raises
        ------
        InputError
            Where the snapshot lacks a column the description names, the described gap disagrees with the box, there
            are too few particles, or the box's length or the gap is outside what the suite allows.
        """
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
        length = scene_range("geometry", "length")
        if not length["low"] <= self.period / d <= length["high"]:
            raise InputError(f"frame.downslope={run.frame.downslope!r}: the box is {self.period / d:.3g} d long along "
                             f"it in {source} (d = {d / f:g}); the suite's period is {length['low']:g} to "
                             f"{length['high']:g} d", field="frame.downslope")
        gap = scene_range("sidewalls", "gap")
        if not gap["low"] <= self.width / d <= gap["high"]:
            where = "geometry.walls" if run.geometry.walls is not None else "geometry.gap"
            value = run.geometry.walls if run.geometry.walls is not None else self.width / f
            raise InputError(f"{where}={value!r}: a gap of {self.width / d:.3g} d (d = {d / f:g}); allowed "
                             f"[{gap['low']:g}, {gap['high']:g}] d", field=where)

    def require(self, snap: Snapshot, source: str) -> None:
        """Refuse a snapshot that lacks a column the description names.

        Parameters
        ----------
        snap : Snapshot
        source : str
            Where the snapshot is from, for the message.

        Raises
        ------
        InputError
            Naming the missing column.
        """
        have = set(snap.columns)
        names = [("columns." + k, v) for k, v in self.columns.items()]
        if self.walls is not None and self.walls.pattern is None:
            names += [(f"walls.{k}", v) for k in ("low", "high", "force") for v in getattr(self.walls, k)]
        for dotted, name in names:
            if name not in have:
                raise InputError(f"{dotted}={name!r}: no such column in {source} (its columns: "
                                 f"{' '.join(snap.columns)})", field=dotted)

    def particles(self, snapshots, wall_snapshots=None):
        """The suite's snapshots of the user's particle ``snapshots``.

        Parameters
        ----------
        snapshots : iterable of Snapshot
        wall_snapshots : iterable of Snapshot, optional
            The wall forces, where they are a dump of their own.

        Yields
        ------
        Snapshot
            In the suite's frame and columns, SI.

        Raises
        ------
        InputError
            Where a snapshot lacks a named column, a particle lies outside the described geometry, or the wall dumps
            do not match.
        """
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
        """Refuse particle centres outside the described walls or below the floor.

        Parameters
        ----------
        pos : sequence of numpy.ndarray
            The suite's x, y, z of the centres.
        step : int

        Raises
        ------
        InputError
            Where a centre lies outside ``geometry.walls`` or below ``geometry.floor``.
        """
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
        """The wall-force columns of the wall dumps' snapshot of ``step``, row for row with ``ids``.

        Parameters
        ----------
        wall_iter : iterator of Snapshot
        step : int
        ids : numpy.ndarray
            The particles' ids.

        Returns
        -------
        dict
            Zero where a particle is not in it.

        Raises
        ------
        InputError
            Where there is no wall-force snapshot of ``step`` or it lacks a named column.
        """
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
        """The suite's wall-force columns: the force of the z = 0 and of the z = W wall on each particle.

        Parameters
        ----------
        data : dict
            The snapshot's columns.
        z : numpy.ndarray
            The suite's z of the centres.

        Returns
        -------
        dict of str to numpy.ndarray
            ``WALL_FORCE_COLUMNS``.
        """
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
        """The suite's contact snapshots (entries ``c_contacts[k]`` of ``CONTACT_COLUMNS``) of the user's.

        Parameters
        ----------
        snapshots : iterable of Snapshot

        Yields
        ------
        Snapshot

        Raises
        ------
        InputError
            Where a contact dump lacks a named entry.
        """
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


def read_dumps(paths, binary: bool, columns):
    """One reader of several dump files in order.

    Parameters
    ----------
    paths : iterable of Path
        The files, in order (:func:`dump_files`).
    binary : bool
        Binary dumps rather than text.
    columns : sequence of str
        A binary dump's columns, in order (unused for text dumps, which name theirs).

    Returns
    -------
    ChainedReader
    """
    return ChainedReader(BinaryDumpReader(p, columns) if binary else TextDumpReader(p) for p in paths)
