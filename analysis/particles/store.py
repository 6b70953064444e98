"""The HDF5 particle store: a run directory's dumps in the H5MD 1.1 layout.

Layout (SI units, ``unit`` attributes on every value and time dataset)::

    /h5md                     version = [1, 1]; /h5md/author (name), /h5md/creator (name, version)
    /particles/all/box        dimension = 3, boundary = [periodic, none, none|periodic]
        edges/{step,time,value}          value (frames, 3): box lengths; the box starts at 0 in x, y, z
    /particles/all/<element>/{step,time,value} for element in
        position (frames, N, 3) m, velocity (frames, N, 3) m s-1, angular_velocity (frames, N, 3) s-1,
        force (frames, N, 3) N, radius (frames, N) m, id (frames, N), species (frames, N) (atom type;
        2.. would be walls, never particles), and with sidewall forces wall_force_lo / wall_force_hi
        (frames, N, 3) N: the force of the z = 0 / z = W wall on each particle.
    /contacts/all             particle-particle contacts (a surfaceflow group, not H5MD's)
        step (frames,), time (frames,), offset (frames + 1,): the contacts of frame k are rows
        offset[k]:offset[k+1] of position_i, position_j (M, 3) m, id_i, id_j (M,), periodic (M,)
        (1 where the pair crosses a periodic boundary), force (M, 3) N (the force on i from j),
        contact_point (M, 3) m; periodic and contact_point are absent where a user run's contact dump
        had neither (analysis.particles.user_run).
    /observables/wall_force/{step,time,value}   value (rows, 2, 3) N: the total force of the
        z = 0 and z = W walls on the particles, one row per thermo interval.
    /parameters/surfaceflow   attributes: layout_version, scene_toml, scene_hash, run_json,
        liggghts_version, diameter, density, gravity (SI), timestep; for a run the suite did not write
        (:mod:`analysis.particles.user_run`) also user_run, the description it was ingested with (JSON), and a
        scene synthesised from it.

Of the particle elements, position, velocity, radius, id and species are always there; a user run
lacks what its dumps lacked (angular_velocity, force, the wall forces).

All time-dependent groups of /particles/all share one step and one time dataset (hard links).
Datasets are chunked one frame at a time and LZF-compressed (fast; gzip cost more
time than parsing the text). The file is written
under a temporary name beside the target and renamed when complete.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from dem_cases.units import DemUnits
from liggghts_inputs.records import RunRecord
from liggghts_inputs.render import CONTACT_COLUMNS, WALL_FORCE_COLUMNS, chunk_file
from liggghts_inputs.run import RUN_FILE
from surfaceflow.infra import VERSION
from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import atomic_path

from .readers import (
    BinaryDumpReader,
    ChainedReader,
    Snapshot,
    TextDumpReader,
    prefetch,
    read_chained_wall_forces,
    snapshot_at,
)

LAYOUT_VERSION = 3  # 2: run_json is a typed RunRecord (liggghts_inputs.records); 3: user runs (elements,
#                      contact fields and angular_velocity beside wall forces may be absent)
COMPRESSION = dict(compression="lzf")  # shuffle cost 20 % of the ingest time and saved nothing
#: dump column(s) → H5MD element, unit
ELEMENTS = {
    "position": (("x", "y", "z"), "m"),
    "velocity": (("vx", "vy", "vz"), "m s-1"),
    "angular_velocity": (("omegax", "omegay", "omegaz"), "s-1"),
    "force": (("fx", "fy", "fz"), "N"),
    "radius": (("radius",), "m"),
    "id": (("id",), ""),
    "species": (("type",), ""),
    "wall_force_lo": (WALL_FORCE_COLUMNS[:3], "N"),
    "wall_force_hi": (WALL_FORCE_COLUMNS[3:], "N"),
}
INTEGER_ELEMENTS = {"id": np.int64, "species": np.int32}


@dataclass
class IngestReport:
    frames: int = 0
    particles: int = 0
    contacts: int = 0
    problems: list = field(default_factory=list)


def _completed_run(run_dir: Path) -> RunRecord:
    if not (run_dir / RUN_FILE).exists():
        raise InputError(f"{run_dir}: no {RUN_FILE} (not a surfaceflow run directory)")
    record = RunRecord.read(run_dir / RUN_FILE)
    if not record.completed:
        raise InputError(f"{run_dir}: the run is {record.status!r}, not 'completed' "
                         f"({record.reason or 'no reason recorded'}); nothing to ingest")
    if "particles" not in record.plan.get("files", {}):
        raise InputError(f"{run_dir}: the scene wrote no particle snapshots (outputs.snapshots=false)")
    return record


def _time_dependent(group: h5py.Group, name: str, shape: tuple, dtype, unit: str, step, time) -> h5py.Dataset:
    g = group.create_group(name)
    g["step"] = step
    g["time"] = time
    value = g.create_dataset("value", shape=(0, *shape), maxshape=(None, *shape), dtype=dtype,
                             chunks=(1, *shape) if shape else (4096,), **COMPRESSION)
    if unit:
        value.attrs["unit"] = unit
    return value


def _append(dataset: h5py.Dataset, row) -> None:
    n = dataset.shape[0]
    dataset.resize(n + 1, axis=0)
    dataset[n] = row


class _ContactWriter:
    """Appends the contacts of each frame to /contacts/all."""

    NAMES = {"position_i": ((0, 1, 2), "m"), "position_j": ((3, 4, 5), "m"), "id_i": ((6,), ""),
             "id_j": ((7,), ""), "periodic": ((8,), ""), "force": ((9, 10, 11), "N"),
             "contact_point": ((12, 13, 14), "m")}

    def __init__(self, root: h5py.File, names=None):
        """``names``: the datasets written (default: all of ``NAMES``; a user run's contact dump may lack
        periodic and contact_point)."""
        g = root.create_group("contacts/all")
        g.attrs["description"] = ("particle-particle contacts of each frame: rows offset[k]:offset[k+1]; "
                                  "force is the force on particle i from particle j")
        self.step = g.create_dataset("step", (0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
        self.time = g.create_dataset("time", (0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
        self.time.attrs["unit"] = "s"
        self.offset = g.create_dataset("offset", (1,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
        self.data = {}
        for name, (cols, unit) in self.NAMES.items():
            if names is not None and name not in names:
                continue
            shape = (len(cols),) if len(cols) > 1 else ()
            dtype = np.int64 if name.startswith("id") else (np.int8 if name == "periodic" else np.float64)
            ds = g.create_dataset(name, (0, *shape), maxshape=(None, *shape), dtype=dtype,
                                  chunks=(8192, *shape), **COMPRESSION)
            if unit:
                ds.attrs["unit"] = unit
            self.data[name] = (ds, cols)
        self.total = 0

    def append(self, snap: Snapshot, time: float) -> None:
        table = [snap.data.get(f"c_contacts[{i + 1}]") for i in range(len(CONTACT_COLUMNS))]
        m = len(snap)
        for ds, cols in self.data.values():
            ds.resize(self.total + m, axis=0)
            values = np.stack([table[c] for c in cols], axis=1) if len(cols) > 1 else table[cols[0]]
            ds[self.total:] = values
        self.total += m
        _append(self.step, snap.step)
        _append(self.time, time)
        _append(self.offset, self.total)


def ingest_run(run_dir, output) -> IngestReport:
    """Read the dumps of a completed run directory into an H5MD file ``output`` (atomically).

    Parameters
    ----------
    run_dir : str or path-like
    output : str or path-like

    Returns
    -------
    IngestReport

    Raises
    ------
    InputError
        Where ``run_dir`` is not a surfaceflow run directory, its run is not completed, or its scene wrote no particle
        snapshots.
    """
    run_dir = Path(run_dir)
    record = _completed_run(run_dir)
    plan = record.plan
    files = plan["files"]
    dt = plan["timestep"]["timestep"]
    columns = plan["particle_columns"]
    chunks = range(1, record.flow_chunks + 1)
    paths = [run_dir / chunk_file(files["particles"], k) for k in chunks]
    reader = ChainedReader(BinaryDumpReader(path, columns) if path.suffix == ".bin" else TextDumpReader(path)
                           for path in paths)
    contact_reader = (ChainedReader(TextDumpReader(run_dir / chunk_file(files["contacts"], k)) for k in chunks)
                      if "contacts" in files else None)
    report = IngestReport()
    with atomic_path(output) as tmp, h5py.File(tmp, "w") as h5:
        _write_metadata(h5, record, run_dir)
        write_frames(h5, reader, contact_reader, dt, record.sidewalls == "none", report,
                     lambda step: InputError(f"{run_dir}: no contact snapshot for step {step}; the dumps disagree"))
        report.problems += reader.problems + (contact_reader.problems if contact_reader else [])
        if report.frames == 0:
            raise InputError(f"{paths[0]}: no readable snapshot ({'; '.join(report.problems) or 'empty file'})")
        if "wall_forces" in files:
            _write_wall_forces(h5, read_chained_wall_forces(run_dir / chunk_file(files["wall_forces"], k)
                                                            for k in chunks), dt)
        h5["parameters/surfaceflow"].attrs["ingest_problems"] = json.dumps(report.problems)
    return report


def write_frames(h5: h5py.File, snapshots, contact_snapshots, dt: float, z_periodic: bool, report: IngestReport,
                 missing_contacts, origin_step: int = 0, contact_names=None, count_changed=None) -> None:
    """Append the particle snapshots (in the suite's frame and column names, SI) to /particles/all of ``h5``.

    With ``contact_snapshots`` each one's contacts go to /contacts/all. A snapshot with another number of particles
    ends the ingest (a problem in ``report``) unless ``count_changed(step, n, before)`` raises.

    Parameters
    ----------
    h5 : h5py.File
    snapshots : iterable
        The particle snapshots.
    contact_snapshots : iterable or None
    dt : float
        The timestep; the time of a step is (step − ``origin_step``) × ``dt``.
    z_periodic : bool
    report : IngestReport
        Collects the problems.
    missing_contacts : callable
        ``missing_contacts(step)`` is the error raised when a snapshot has no contacts.
    origin_step : int, optional
    contact_names : iterable of str, optional
        The contact datasets (default all).
    count_changed : callable, optional
        ``count_changed(step, n, before)``.
    """
    particles = h5.create_group("particles/all")
    step = particles.create_dataset("step", (0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
    time = particles.create_dataset("time", (0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
    time.attrs["unit"] = "s"
    box = particles.create_group("box")
    box.attrs["dimension"] = 3
    box.attrs["boundary"] = np.array(["periodic", "none", "periodic" if z_periodic else "none"],
                                     dtype=h5py.string_dtype())
    edges = _time_dependent(box, "edges", (3,), np.float64, "m", step, time)
    values = {}
    contacts = _ContactWriter(h5, contact_names) if contact_snapshots is not None else None
    contact_iter = prefetch(contact_snapshots) if contact_snapshots is not None else None
    for snap in prefetch(snapshots):
        n = len(snap)
        if not values:
            present = {name: spec for name, spec in ELEMENTS.items() if all(c in snap.data for c in spec[0])}
            for name, (cols, unit) in present.items():
                shape = (n, len(cols)) if len(cols) > 1 else (n,)
                values[name] = (_time_dependent(particles, name, shape, INTEGER_ELEMENTS.get(name, np.float64),
                                                unit, step, time), cols)
            report.particles = n
        elif n != report.particles:
            if count_changed is not None:
                count_changed(snap.step, n, report.particles)
            report.problems.append(f"snapshot at step {snap.step}: {n} particles, {report.particles} before; "
                                   "ingest stopped there")
            break
        order = np.argsort(snap.data["id"], kind="stable")
        for ds, cols in values.values():
            row = np.stack([snap.data[c][order] for c in cols], axis=1) if len(cols) > 1 else snap.data[cols[0]][order]
            _append(ds, row)
        _append(edges, snap.box[:, 1] - snap.box[:, 0])
        _append(step, snap.step)
        _append(time, (snap.step - origin_step) * dt)
        if contacts is not None:
            csnap = snapshot_at(contact_iter, snap.step)
            if csnap is None:
                raise missing_contacts(snap.step)
            contacts.append(csnap, (snap.step - origin_step) * dt)
        report.frames += 1
    if contacts is not None:
        report.contacts = contacts.total


def _write_metadata(h5: h5py.File, record: RunRecord, run_dir: Path) -> None:
    write_provenance(h5, record, (run_dir / "scene.toml").read_text())


def write_provenance(h5: h5py.File, record: RunRecord, scene_toml: str, **extra) -> None:
    """Write /h5md and /parameters/surfaceflow: the scene, the run record and the units.

    Parameters
    ----------
    h5 : h5py.File
    record : RunRecord
    scene_toml : str
    **extra
        More attributes.
    """
    meta = h5.create_group("h5md")
    meta.attrs["version"] = np.array([1, 1], dtype=np.int32)
    meta.create_group("author").attrs["name"] = "surfaceflow"
    creator = meta.create_group("creator")
    creator.attrs["name"] = "surfaceflow"
    creator.attrs["version"] = VERSION
    params = h5.require_group("parameters/surfaceflow")
    plan = record.plan
    params.attrs.update({
        "layout_version": LAYOUT_VERSION, "scene_toml": scene_toml,
        "scene_hash": record.scene_hash, "run_json": record.to_json(indent=None),
        "liggghts_version": record.liggghts_version or "unknown",
        "diameter": plan["diameter"], "density": plan["density"], "gravity": plan["gravity"],
        "timestep": plan["timestep"]["timestep"], **extra})


def _write_wall_forces(h5: h5py.File, table: dict, dt: float) -> None:
    g = h5.create_group("observables/wall_force")
    g["step"] = table["step"].astype(np.int64)
    g["time"] = table["step"] * dt
    g["time"].attrs["unit"] = "s"
    value = np.stack([np.stack([table[f"{w}_{c}"] for c in "xyz"], axis=1) for w in ("lo", "hi")], axis=1)
    g.create_dataset("value", data=value, **COMPRESSION).attrs["unit"] = "N"
    g.attrs["description"] = "total force of the z = 0 (index 0) and z = W (index 1) walls on the particles"


class ParticleStore:
    """Read access to a surfaceflow H5MD file; refuses files that are not one, or of a newer layout."""

    def __init__(self, path):
        self.path = Path(path)
        try:
            self.file = h5py.File(self.path, "r")
        except (OSError, FileNotFoundError) as exc:
            raise InputError(f"{path}: not an HDF5 file ({' '.join(str(exc).split())[:80]})") from None
        try:
            if "h5md" not in self.file or "parameters/surfaceflow" not in self.file:
                raise InputError(f"{path}: not a surfaceflow particle store (no /h5md or /parameters/surfaceflow)")
            attrs = self.file["parameters/surfaceflow"].attrs
            version = int(attrs.get("layout_version", -1))
            if version > LAYOUT_VERSION:
                raise InputError(f"{path}: layout_version={version} is newer than this surfaceflow reads "
                                 f"(<= {LAYOUT_VERSION}); update surfaceflow")
            if version < 1:
                raise InputError(f"{path}: layout_version={version}: allowed 1..{LAYOUT_VERSION}")
        except BaseException:
            self.file.close()
            raise
        self.run = RunRecord.from_json(attrs["run_json"], f"{path}: /parameters/surfaceflow run_json")
        self.diameter, self.density, self.gravity = (float(attrs[k]) for k in ("diameter", "density", "gravity"))
        self.particles = self.file["particles/all"]

    @property
    def units(self) -> DemUnits:
        """The SI ↔ dimensionless conversion of this store's particles."""
        return DemUnits(self.diameter, self.density, self.gravity)

    def close(self) -> None:
        """Close the store's HDF5 file.
        """
        self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def time(self) -> np.ndarray:
        """(frames,) SI seconds."""
        return self.particles["time"][()]

    @property
    def elements(self) -> list[str]:
        return [k for k in self.particles if k not in ("step", "time", "box")]

    def frames(self, start: int, stop: int, elements) -> dict[str, np.ndarray]:
        """The arrays of frames start..stop−1 for the named elements (SI).

        Parameters
        ----------
        start, stop : int
        elements : iterable of str

        Returns
        -------
        dict of str to numpy.ndarray
            Shape (F, N[, 3]) each, plus 'edges' (F, 3).
        """
        out = {name: self.particles[name]["value"][start:stop] for name in elements}
        out["edges"] = self.particles["box/edges/value"][start:stop]
        return out

    @property
    def has_contacts(self) -> bool:
        """Whether the run wrote particle–particle contacts."""
        return "contacts/all" in self.file

    def contacts(self, k: int) -> dict[str, np.ndarray] | None:
        """The contacts of frame k (SI).

        Parameters
        ----------
        k : int

        Returns
        -------
        dict of str to numpy.ndarray or None
            None when the run wrote none.
        """
        if not self.has_contacts:
            return None
        g = self.file["contacts/all"]
        lo, hi = g["offset"][k], g["offset"][k + 1]
        return {name: g[name][lo:hi] for name in _ContactWriter.NAMES if name in g}
