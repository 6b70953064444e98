"""The commands of the DEM data: ``ingest`` (run → particle store), ``export`` (store → snapshots),
``coarse-grain`` (store → profiles)."""
from __future__ import annotations

import sys
from pathlib import Path

from analysis.profiles.kernels import DEFAULT_KERNEL

from .parser import Parser


def add_commands(commands: Parser) -> None:
    """Add the commands ``ingest``, ``export`` and ``coarse-grain`` to the top-level parser.

    Parameters
    ----------
    commands : Parser
        The top-level parser (after :meth:`Parser.add_commands`).
    """
    ingest = commands.add_command("ingest", "DEM output of a run directory -> HDF5 particle store (H5MD)")
    ingest.add_argument("run_dir", help="a run directory of 'surfaceflow run', or a user run's description file (.toml)")
    ingest.add_argument("-o", "--output", required=True, help="particle store, e.g. particles.h5")
    ingest.add_argument("--description", default=None,
                        help="a run the suite did not write: its description file (TOML, docs/usage.md); its patterns "
                             "are relative to RUN_DIR (then the dumps' directory). RUN_DIR may be the description file "
                             "itself, its patterns then relative to it")
    ingest.set_defaults(func=_cmd_ingest)

    export = commands.add_command("export", "particle store -> snapshots OVITO opens (LAMMPS dump or extended XYZ)")
    export.add_argument("store", help="particle store written by 'surfaceflow ingest'")
    export.add_argument("-o", "--output", required=True, help="directory for snapshots.dump or snapshots.xyz")
    export.add_argument("--format", default="lammps-dump", help="lammps-dump | extxyz (default lammps-dump)")
    export.add_argument("--frames", default=None, help="an index or start:stop[:step] (default: all)")
    export.set_defaults(func=_cmd_export)

    cg = commands.add_command("coarse-grain", "particle store -> profiles against y with standard errors")
    cg.add_argument("store", help="particle store written by 'surfaceflow ingest'")
    cg.add_argument("-o", "--output", required=True, help="profile file, e.g. profiles.h5")
    cg.add_argument("--kernel", default=DEFAULT_KERNEL, help=f"heaviside (bins) | gauss | lucy (default {DEFAULT_KERNEL})")
    cg.add_argument("--width", type=float, default=None,
                    help="heaviside: half the bin width; gauss: standard deviation; lucy: half-support; in d "
                         "(defaults 0.5, 0.5, 1.0)")
    cg.add_argument("--t-start", type=float, default=None,
                    help="first time averaged, (d/g)^1/2 of the flow stage (default: when the run became steady)")
    cg.set_defaults(func=_cmd_coarse_grain)


def _cmd_ingest_user_run(args) -> int:
    """``ingest DESCRIPTION.toml`` or ``ingest DUMP_DIR --description FILE`` (:mod:`analysis.particles.user_run`)."""
    from analysis.particles.user_run import ingest_user_run

    description, dumps = (args.description, args.run_dir) if args.description else (args.run_dir, None)
    report = ingest_user_run(description, args.output, dumps=dumps)
    for note in report.notes:
        print(f"surfaceflow: note: {note}", file=sys.stderr)
    return _ingested(report, args.output, f" (a run the suite did not write, as {description} describes it)")


def _cmd_ingest(args) -> int:
    from analysis.particles.store import ingest_run

    if args.description is not None or Path(args.run_dir).suffix == ".toml":  # a user run
        return _cmd_ingest_user_run(args)
    return _ingested(ingest_run(args.run_dir, args.output), args.output)


def _ingested(report, output, what: str = "") -> int:
    """The lines of an ingest: its problems as warnings, then what it wrote."""
    for problem in report.problems:
        print(f"surfaceflow: warning: {problem}", file=sys.stderr)
    print(f"wrote {output}: {report.frames} snapshots of {report.particles} particles, {report.contacts} contacts{what}")
    return 0


def _cmd_export(args) -> int:
    from analysis.particles.export import export
    from analysis.particles.store import ParticleStore

    with ParticleStore(args.store) as store:
        name = export(store, args.output, args.format, args.frames)
    print(f"wrote {args.output}/{name}")
    return 0


def _cmd_coarse_grain(args) -> int:
    from analysis.particles.store import ParticleStore
    from analysis.profiles.coarse_grain import CoarseGrainer
    from analysis.profiles.profile_file import write_profiles

    with ParticleStore(args.store) as store:
        results = CoarseGrainer(store, args.kernel, args.width, args.t_start).run().results
        write_profiles(results, store, args.output)
    m = results.meta
    print(f"wrote {args.output}: {results.y.size} points ({m.kernel}, width {m.width:g} d), "
          f"{m.snapshots} snapshots from t = {m.t_start:.4g}, {m.blocks} blocks of {m.block_snapshots} "
          f"(correlation time {m.correlation_time:.3g} (d/g)^1/2)")
    return 0
