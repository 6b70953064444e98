"""The commands that judge DEM against the theory: ``compare``, ``closures``, ``wall-law`` (one profile
file each) and ``verify`` (the whole pipeline of a scene, or of its replicas)."""
from __future__ import annotations

from analysis.profiles.kernels import DEFAULT_KERNEL
from surfaceflow.infra.errors import InputError

from .parser import Parser


def add_commands(commands: Parser) -> None:
    """Add the commands ``compare`` and ``verify`` to the top-level parser.

    Parameters
    ----------
    commands : Parser
        The top-level parser (after :meth:`Parser.add_commands`).
    """
    compare = commands.add_command("compare", "coarse-grained DEM profiles against the theory; report + figures")
    compare.add_argument("profiles", help="profile file written by 'surfaceflow coarse-grain'")
    compare.add_argument("-o", "--output", required=True, help="report directory")
    _add_given_theory(compare)
    compare.add_argument("--collisions", default=None,
                         help="collisions.json of 'surfaceflow collide' (default: collide/collisions.json beside the "
                              "profiles, as verify writes it)")
    compare.add_argument("--json", action="store_true", help="print report.json to stdout")
    compare.set_defaults(func=_cmd_compare)

    _profile_study(commands, "closures", "Table I height by height: equation of state, viscosity, energy balance",
                   "closures.json and closure_*.png", _cmd_closures, with_c=True)
    _profile_study(commands, "wall-law", "the sidewall friction law on the particles, fed back into the theory",
                   "wall_law.json and wall_law.png", _cmd_wall_law)

    verify = commands.add_command("verify", "run a scene in LIGGGHTS and verify it against the theory")
    verify.add_argument("scene", nargs="?", default="default", help="built-in scene or TOML file (default: default)")
    verify.add_argument("-o", "--output", required=True, help="output directory")
    verify.add_argument("--np", type=int, default=None,
                        help="MPI ranks of the flow stage (default 1; with --replicas: the cores left per replica)")
    verify.add_argument("--quick", action="store_true", help="run the smoke scene for a fast look")
    verify.add_argument("--kernel", default=DEFAULT_KERNEL,
                        help=f"coarse-graining kernel: heaviside | gauss | lucy (default {DEFAULT_KERNEL})")
    verify.add_argument("--width", type=float, default=None, help="kernel width in d")
    verify.add_argument("--t-start", type=float, default=None, help="averaging start (default: steady time)")
    verify.add_argument("--replicas", type=int, default=None,
                        help="N >= 2 independent realisations (seeds s, s+1, ...), each verified in OUTPUT/seed-*, "
                             "and OUTPUT/replicas.{json,md}: the verdicts' counts and the replica spread (resumable)")
    verify.add_argument("--jobs", type=int, default=None, help="with --replicas: replicas run at a time")
    _add_given_theory(verify)
    verify.set_defaults(func=_cmd_verify)


def _add_given_theory(p: Parser) -> None:
    p.add_argument("--e", type=float, default=None,
                   help="theory restitution (default: mapped from the particles' e_n, beta0 and friction)")
    p.add_argument("--e-mapping", default="seed",
                   help="seed | chialvo-sundaresan | normal: how the particles' restitution and friction map to e "
                        "(default seed, with beta0 from surfaceflow collide)")
    p.add_argument("--alpha", type=float, default=None, help="bed stress ratio (default: measured from the DEM)")
    p.add_argument("--c", type=float, default=None, help="correlation-length coefficient (default 0.5)")
    p.add_argument("--mu-w", type=float, default=None,
                   help="sidewall friction (default: measured, integral of tau_w over integral of sigma_yy where the walls slide)")


def _given_theory(args) -> dict:
    return {"e": args.e, "alpha": args.alpha, "c": args.c, "mu_w": args.mu_w, "e_mapping": args.e_mapping}


def _profile_study(commands: Parser, name: str, help_text: str, outputs: str, func, with_c: bool = False) -> None:
    """A command that studies one profile file with the mapped (or given) e: closures, wall-law."""
    p = commands.add_command(name, help_text)
    p.add_argument("profiles", help="profile file written by 'surfaceflow coarse-grain'")
    p.add_argument("-o", "--output", required=True, help=f"directory for {outputs}")
    p.add_argument("--e", type=float, default=None,
                   help="theory restitution (default: mapped from the particles, as compare maps it)")
    p.add_argument("--e-mapping", default="seed", help="seed | chialvo-sundaresan | normal (default seed)")
    if with_c:
        p.add_argument("--c", type=float, default=None, help="correlation-length coefficient (default 0.5)")
    p.add_argument("--collisions", default=None,
                   help="collisions.json of 'surfaceflow collide' (default: collide/collisions.json beside the profiles)")
    p.add_argument("--json", action="store_true", help=f"print {outputs.split()[0]} to stdout")
    p.set_defaults(func=func)


def _print_study(args, record, written: list[str], lines: list[str]) -> int:
    if args.json:
        print(record.to_json(indent=None))
    else:
        print("\n".join(lines))
        print(f"wrote {args.output}/{{{','.join(written)}}}")
    return 0


def _cmd_compare(args) -> int:
    from analysis.judging.compare import compare
    from analysis.judging.measured import check_inputs
    from analysis.pipeline.report import write_report
    from analysis.pipeline.verify import summary_lines
    from analysis.profiles.profile_file import read_profiles
    from liggghts_inputs.collisions import collision_record

    check_inputs(**_given_theory(args))
    report = compare(read_profiles(args.profiles), **_given_theory(args),
                     collisions=collision_record(args.profiles, args.collisions))
    written = write_report(report, args.output)
    if args.json:
        print(report.to_json(indent=None))
    else:
        print("\n".join(summary_lines(report)))
        print(f"wrote {args.output}/{{{','.join(written)}}}")
    return 0


def _cmd_closures(args) -> int:
    from analysis.judging.measured import check_inputs
    from analysis.profiles.profile_file import read_profiles
    from analysis.studies.closures import closures, markdown_lines, write_closures
    from liggghts_inputs.collisions import collision_record

    check_inputs(e=args.e, c=args.c, e_mapping=args.e_mapping)
    record = closures(read_profiles(args.profiles), args.e, args.c, args.e_mapping,
                      collision_record(args.profiles, args.collisions))
    return _print_study(args, record, write_closures(record, args.output), markdown_lines(record))


def _cmd_wall_law(args) -> int:
    from analysis.judging.measured import check_inputs
    from analysis.profiles.profile_file import read_profiles
    from analysis.studies.wall_law import markdown_lines, wall_law_study, write_wall_law
    from liggghts_inputs.collisions import collision_record

    check_inputs(e=args.e, e_mapping=args.e_mapping)
    record = wall_law_study(read_profiles(args.profiles), args.e, args.e_mapping,
                            collision_record(args.profiles, args.collisions))
    return _print_study(args, record, write_wall_law(record, args.output), markdown_lines(record))


def _cmd_verify(args) -> int:
    from analysis.pipeline.verify import summary_lines, verify
    from dem_cases import get_scene

    scene = get_scene("smoke" if args.quick else args.scene)
    if args.replicas is not None:
        return _verify_replicas(args, scene)
    if args.jobs is not None:
        raise InputError("--jobs: allowed only with --replicas")
    report = verify(scene, args.output, np_ranks=1 if args.np is None else args.np, kernel=args.kernel, width=args.width,
                    t_start=args.t_start, theory=_given_theory(args))
    print("\n".join(summary_lines(report)))
    print(f"report: {args.output}/report.md")
    return 0


def _verify_replicas(args, scene) -> int:
    """``verify --replicas N``: the replicas are verified as the scene is, so no setting of the theory or
    the coarse-graining may be given; exit status 1 unless every replica is done."""
    from analysis.judging.measured import DEFAULT_MAPPING
    from analysis.studies.replicas import summary_lines, verify_replicas
    from dem_cases.campaign import replica_campaign

    given = [f"--{k.replace('_', '-')}" for k, v in _given_theory(args).items() if v is not None and k != "e_mapping"]
    changed = [flag for flag, v in (("--kernel", args.kernel != DEFAULT_KERNEL or None), ("--width", args.width),
                                    ("--t-start", args.t_start)) if v is not None]
    if given or changed or args.e_mapping != DEFAULT_MAPPING:
        raise InputError(f"--replicas with {', '.join(given + changed) or '--e-mapping'}: the replicas are verified "
                         "as the scene is; compare a replica's profiles with other settings by 'surfaceflow compare'")
    replica_campaign(scene, args.replicas)  # bad input refused before anything runs
    summary = verify_replicas(scene, args.output, args.replicas, np_ranks=args.np, jobs=args.jobs)
    print("\n".join(summary_lines(summary)))
    print(f"report: {args.output}/replicas.md")
    return 0 if summary.done == args.replicas else 1
