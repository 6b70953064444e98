"""Synthetic run directories in LIGGGHTS' own formats, whose exact fields are known.

Positions and velocities are given in the theory's units (d, (g d)^½, ρ_p g d³ for forces) and
written in SI, as LIGGGHTS would, through :class:`dem_cases.units.DemUnits`."""
import tomllib

import numpy as np

from analysis.records import ProfilesMeta
from dem_cases import builtin_scene_text, scene_from_mapping
from dem_cases.units import DemUnits
from liggghts_inputs.records import RunRecord, SteadyState
from liggghts_inputs.render import CONTACT_COLUMNS, PARTICLE_COLUMNS, WALL_FORCE_COLUMNS

UNITS = DemUnits(1e-3, 2500.0, 9.81)
DT = 1e-5  # s


def _fmt(a):
    return "\n".join(" ".join(f"{v:.10g}" for v in row) + " " for row in a) + "\n"


def write_run(path, frames, box, walls="frictional", contacts=None, steady_since=None, every=1000):
    """frames: list of dicts with 'position' (N, 3), 'velocity' (N, 3) and optionally 'radius' (N,),
    'wall_lo'/'wall_hi' (N, 3) forces; box: (L, H, W) in d; contacts: list (one per frame) of dicts
    with 'i', 'j' (indices into the frame), 'force' (M, 3) on i from j, and 'periodic' (M,)."""
    path.mkdir(parents=True, exist_ok=True)
    data = tomllib.loads(builtin_scene_text("smoke"))
    data["sidewalls"]["kind"] = walls
    if walls != "frictional":
        data["sidewalls"].pop("friction")
        data["sidewalls"].pop("rolling_friction", None)  # rolling friction needs frictional walls
        data["outputs"]["wall_forces"] = False
    scene = scene_from_mapping(data)
    has_walls = "wall_lo" in frames[0]
    columns = PARTICLE_COLUMNS + (WALL_FORCE_COLUMNS if has_walls else ())
    L, H, W = (UNITS.to_si("length", v) for v in box)
    dump, local = [], []
    for k, fr in enumerate(frames):
        n = len(fr["position"])
        pos = UNITS.to_si("length", np.asarray(fr["position"], float))
        vel = UNITS.to_si("velocity", np.asarray(fr["velocity"], float))
        radius = UNITS.to_si("length", np.asarray(fr.get("radius", np.full(n, 0.5)), float))
        omega = np.asarray(fr.get("omega", np.zeros((n, 3))), float) / UNITS.scale("time")
        table = np.column_stack([np.arange(1, n + 1), np.ones(n), pos, vel, omega, radius,
                                 np.zeros((n, 3))]
                                + ([UNITS.to_si("force", fr["wall_lo"]), UNITS.to_si("force", fr["wall_hi"])]
                                   if has_walls else []))
        head = (f"ITEM: TIMESTEP\n{k * every}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp fm ff\n"
                f"0 {L!r}\n0 {H!r}\n0 {W!r}\nITEM: ATOMS {' '.join(columns)} \n")
        dump.append(head + _fmt(table))
        if contacts is not None:
            c = contacts[k]
            i, j = np.asarray(c["i"]), np.asarray(c["j"])
            rows = np.column_stack([pos[i], pos[j], i + 1, j + 1, c["periodic"], UNITS.to_si("force", c["force"]),
                                    0.5 * (pos[i] + pos[j])]) if len(i) else np.empty((0, 15))
            entries = " ".join(f"c_contacts[{q + 1}]" for q in range(len(CONTACT_COLUMNS)))
            local.append(f"ITEM: TIMESTEP\n{k * every}\nITEM: NUMBER OF ENTRIES\n{len(i)}\nITEM: BOX BOUNDS pp fm ff\n"
                         f"0 {L!r}\n0 {H!r}\n0 {W!r}\nITEM: ENTRIES {entries} \n" + (_fmt(rows) if len(i) else ""))
    (path / "particles.dump").write_text("".join(dump))
    files = {"particles": "particles.dump"}
    if contacts is not None:
        (path / "contacts.dump").write_text("".join(local))
        files["contacts"] = "contacts.dump"
    (path / "scene.toml").write_text(scene.to_toml())
    record = RunRecord(
        status="completed", reason=None, scene_name=scene.name, scene_hash=scene.scene_hash(), scene=scene.as_dict(),
        plan={"diameter": UNITS.diameter, "density": UNITS.density, "gravity": UNITS.gravity,
              "timestep": {"timestep": DT}, "files": files, "particle_columns": list(columns),
              "pile": {"particles": len(frames[0]["position"])}},
        np=1, liggghts_version="synthetic", started="synthetic",
        steady=SteadyState(steady=steady_since is not None, since=steady_since,
                           verdict="steady" if steady_since is not None else "drifting", drift={}, criterion={},
                           message="synthetic"))
    record.write(path / "run.json")
    return path



def profiles_meta(scene, **changes):
    """The metadata of a profile set built by a test rather than coarse-grained from a run of ``scene``."""
    record = RunRecord(status="completed", reason=None, scene_name=scene.name, scene_hash=scene.scene_hash(),
                       scene=scene.as_dict(), plan={}, np=1, liggghts_version="synthetic", started="synthetic")
    meta = ProfilesMeta(kernel="heaviside", width=0.25, grid_spacing=0.5, t_start=0.0, t_end=1.0, snapshots=10,
                        snapshots_in_blocks=10, block_snapshots=1, blocks=10, correlation_time=0.1,
                        snapshot_interval=0.1, area=1.0, length=1.0, width_z=1.0, source="synthetic",
                        scene_hash=scene.scene_hash(), scene_toml=scene.to_toml(), run_json=record.to_json(indent=None))
    return meta.replace(**changes)


def campaign_directory(root, campaign_text: str, cases=None, drifting_label=None):
    """A campaign directory whose cases are done, each with a real ``report.json`` (the comparison of the
    stored `default` profiles) whose tan θ, measured inputs and DEM holdup, q and depth are replaced by
    those of ``cases`` (:class:`analysis.studies.calibration_cases.CaseData`, in the campaign's case order; None keeps
    the template's), with the template's profiles.h5; the case labelled ``drifting_label`` gets a drifting
    window. Returns ``root``."""
    import shutil
    from dataclasses import replace
    from pathlib import Path

    from analysis.judging.compare import compare
    from analysis.profiles.profile_file import read_profiles
    from dem_cases.campaign import campaign_from_mapping
    from liggghts_inputs.collisions import CollisionRecord

    data_dir = Path(__file__).parent / "data"
    template = compare(read_profiles(data_dir / "frictional_profiles.h5"),
                       collisions=CollisionRecord.read(data_dir / "frictional_collisions.json"), wrong_theories=False)
    campaign = campaign_from_mapping(tomllib.loads(campaign_text))
    root = Path(root)
    root.mkdir(parents=True)
    (root / "campaign.toml").write_text(campaign_text)
    for i, case in enumerate(campaign.cases):
        steady = template.steady_state
        if case.label == drifting_label:
            steady = replace(steady, steady=False, verdict="drifting", message="drifting: planted")
        report = replace(template, scene_hash=case.scene.scene_hash(), tan_theta=case.scene.tan_theta,
                         steady_state=steady)
        if cases is not None:
            data = cases[i]
            assert (case.scene["sidewalls.gap"], case.scene.tan_theta) == (data.W, data.tan_theta)
            report = replace(report, parameters=data.inputs,
                             comparisons=[replace(c, dem=data.dem[c.name][0], dem_stderr=data.dem[c.name][1])
                                          if c.name in data.dem else c for c in template.comparisons])
        (root / case.directory).mkdir()
        report.write(root / case.directory / "report.json")
        shutil.copyfile(data_dir / "frictional_profiles.h5", root / case.directory / "profiles.h5")
    return root
