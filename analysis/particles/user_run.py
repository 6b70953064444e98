"""Runs the suite did not write: a user's own LIGGGHTS dumps, described by a short TOML file, ingested into the
same H5MD particle store as a suite run, so that coarse-grain, compare, closures, wall-law and export work on
them unchanged (docs/decisions/0008-user-runs.md; the file, field by field: docs/usage.md, "Your own LIGGGHTS
run").

The description (:mod:`analysis.particles.user_description`, its record :mod:`analysis.particles.user_records`)
says what the dumps cannot; it is checked whole at load, and :func:`ingest_user_run` then refuses what the
dumps contradict (a column they lack, a particle outside the walls) in the same way: one line naming the
user's field.

Each snapshot is translated into the suite's vocabulary (:mod:`analysis.particles.user_dumps`) and
:func:`analysis.particles.store.write_frames` writes it. What the user did not dump (ω, the total force, the
wall forces, the contacts) is simply absent from the store. The store carries a scene synthesised from the description (its
fields that the description does not fix are listed in the run record's ``plan["unknown"]``) and a run record
of status completed with no steady-state test (coarse-graining starts at t = 0 unless told).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from dem_cases.scene import SCHEMA, scene_from_mapping
from dem_cases.units import DemUnits
from liggghts_inputs.records import RunRecord
from surfaceflow.infra.errors import InputError
from surfaceflow.infra.files import atomic_path

from .store import IngestReport, write_frames, write_provenance
from .user_description import load_description
from .user_dumps import Translator, dump_files, read_dumps
from .user_records import UserRun


@dataclass
class UserIngestReport(IngestReport):
    """:class:`IngestReport` with ``notes``: what the store lacks because the dumps did, and how the run was read."""

    notes: list = field(default_factory=list)


def ingest_user_run(description, output, dumps=None) -> UserIngestReport:
    """Read the dumps of a run the suite did not write into the H5MD particle store ``output`` (atomically).

    Parameters
    ----------
    description : path
        The description file (:func:`~analysis.particles.user_description.load_description`).
    output : path
        The particle store to write.
    dumps : path, optional
        The directory the description's patterns are relative to (default: the description file's).

    Returns
    -------
    UserIngestReport
        The frames and particles written, the problems met reading, and the notes on what the store lacks.

    Raises
    ------
    InputError
        One line naming the user's field: a fault of the description, or what the dumps contradict in it.
    """
    description = Path(description)
    run = load_description(description)
    base = Path(dumps) if dumps is not None else description.parent
    if not base.is_dir():
        raise InputError(f"{base}: not a directory (where the dumps of the description are)")
    binary = run.dumps.format == "binary"
    paths = dump_files(base, run.dumps.pattern, "dumps.pattern", binary)
    translator = Translator(run)
    first = next((s for s in read_dumps(paths, binary, run.dumps.columns)
                  if run.start_step is None or s.step >= run.start_step), None)
    if first is None:
        after = f" from time.start_step={run.start_step}" if run.start_step is not None else ""
        raise InputError(f"dumps.pattern={run.dumps.pattern!r}: no readable snapshot{after} in {len(paths)} file(s) "
                         f"({paths[0].name}, ...)", field="dumps.pattern")
    translator.begin(first, f"the snapshot of step {first.step}")
    origin_step = first.step if run.start_step is None else run.start_step
    reader = read_dumps(paths, binary, run.dumps.columns)
    wall_reader = contact_reader = None
    if run.walls is not None and run.walls.pattern is not None:
        wall_reader = read_dumps(dump_files(base, run.walls.pattern, "walls.pattern", False), False, ())
    if run.contacts is not None:
        contact_reader = read_dumps(dump_files(base, run.contacts.pattern, "contacts.pattern", False), False, ())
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


def synthesised_run(run: UserRun, translator: Translator, particles: int, times: np.ndarray, description: Path,
                    file_columns: list, has_contacts: bool) -> tuple:
    """The scene and run record a user run is stored with.

    The scene is in the suite's units (lengths in d, times in (d/g)^½) with the description's material and
    geometry; its material fields the description does not give are the scene's defaults, listed as unknown
    (compare does not map e from them).

    Parameters
    ----------
    run : UserRun
        The description.
    translator : Translator
        The translation of the dumps, begun (its diameter, period and gap).
    particles : int
        The particles stored.
    times : ndarray
        The stored snapshots' times, SI.
    description : Path
        The description file.
    file_columns : list of str
        The particle dumps' columns.
    has_contacts : bool
        Contacts were stored.

    Returns
    -------
    scene : Scene
    record : RunRecord
        Completed, without a steady-state test.
    unknown : list of str
        The scene fields the description does not fix.
    """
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


def _notes(run: UserRun, translator: Translator, unknown: list) -> list[str]:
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
