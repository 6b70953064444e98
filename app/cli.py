"""The ``surfaceflow`` command line.

Bad input (a parameter out of range, a malformed option) prints one line on stderr,
``surfaceflow: error: ...``, and exits with status 2, without a traceback.
"""
from __future__ import annotations

import argparse
import dataclasses
import errno
import json
import math
import sys
from pathlib import Path

import numpy as np

from analysis.criteria import COST_TOLERANCE
from analysis.kernels import DEFAULT_KERNEL
from infra.errors import InputError
from surfaceflow.analytical import REGIMES, solve_analytical, stopping_angle, stopping_height
from surfaceflow.parameters import RANGES, TheoryParameters

EXIT_BAD_INPUT = 2
EXIT_NO_SPACE = 1


class UsageError(Exception):
    """Bad command-line input; the message is printed as one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise UsageError(message)


def _range(name: str) -> str:
    low, high = RANGES[name]
    return f"{low:g} <= {name} <= {high:g}"


def _add_theory_parameters(p: argparse.ArgumentParser) -> None:
    ref = TheoryParameters()
    p.add_argument("--e", type=float, default=ref.e, help=f"effective restitution, 0 < e < 1 (default {ref.e})")
    p.add_argument("--alpha", type=float, default=ref.alpha,
                   help=f"stress ratio at the bed, {RANGES['alpha'][0]:g} <= alpha < k(e) (default {ref.alpha})")
    p.add_argument("--c", type=float, default=ref.c, help=f"correlation-length coefficient, {_range('c')} (default {ref.c})")
    p.add_argument("--mu-w", type=float, default=ref.mu_w, help=f"sidewall friction, {_range('mu_w')} (default {ref.mu_w})")
    p.add_argument("--W", type=float, default=ref.W, help=f"gap between the sidewalls in d, {_range('W')} (default {ref.W:g})")


def _theory_parameters(args) -> TheoryParameters:
    return TheoryParameters(e=args.e, alpha=args.alpha, c=args.c, mu_w=args.mu_w, W=args.W)


def _group(sub, name: str, help_text: str, list_help: str, list_func):
    """A command with subcommands (``scene``, ``state``) and its ``list``; returns its subparsers."""
    group = sub.add_parser(name, help=help_text).add_subparsers(dest=f"{name}_command", required=True,
                                                                 parser_class=_Parser)
    group.add_parser("list", help=list_help).set_defaults(func=list_func)
    return group


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="surfaceflow", description="DEM verification of granular surface flows "
                     "against the Berzi & Jenkins (2011) kinetic theory.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    predict = sub.add_parser("predict", help="the theory's prediction for given inclinations")
    predict.add_argument("--tan-theta", type=float, nargs="+", required=True, metavar="T",
                         help="inclinations tan(theta) >= 0")
    _add_theory_parameters(predict)
    predict.add_argument("--method", choices=("analytical", "full"), default="analytical",
                         help="the paper's approximate analytical solution, or the full boundary-value solution")
    predict.add_argument("--density-gradient-flux", action="store_true",
                         help="with --method full: add the Garzó–Dufty -lambda dnu/dy to the energy flux "
                              "(off, as in the paper)")
    predict.add_argument("--wall-law", type=float, nargs=4, default=None, metavar=("MU_MAX", "XI_0", "N", "K"),
                         help="with --method full: the sidewall friction K MU_MAX [1 - exp(-(xi/XI_0)^N)], "
                              "xi = u/T^1/2, instead of the constant --mu-w (surfaceflow wall-law measures it)")
    predict.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    predict.set_defaults(func=_cmd_predict)

    figure = sub.add_parser("figure", help="draw the theory side of the paper's Figs. 2-4")
    figure.add_argument("name", choices=("fig2", "fig3", "fig4"))
    figure.add_argument("-o", "--output", required=True, help="output file (.png, .pdf or .svg)")
    _add_theory_parameters(figure)
    figure.set_defaults(func=_cmd_figure)

    accuracy = sub.add_parser("accuracy", help="the analytical solution against the full solution")
    accuracy.add_argument("-o", "--output", required=True, help="directory for accuracy.{json,md,png}")
    accuracy.set_defaults(func=_cmd_accuracy)

    scene_sub = _group(sub, "scene", "the built-in scenes", "list the built-in scenes", _cmd_scene_list)
    show = scene_sub.add_parser("show", help="print a scene's TOML (built-in name or file)")
    show.add_argument("name")
    show.set_defaults(func=_cmd_scene_show)

    render = sub.add_parser("render", help="write the LIGGGHTS inputs of a scene")
    render.add_argument("scene", help="a built-in scene name or a scene TOML file")
    render.add_argument("-o", "--output", required=True, help="run directory")
    render.set_defaults(func=_cmd_render)

    state_sub = _group(sub, "state", "stored initial states: flowing piles to start a scene's flow from",
                       "the stored states and what made them", _cmd_state_list)
    save = state_sub.add_parser("save", help="store the final state of a run (outputs.final_state = true)")
    save.add_argument("run_dir")
    save.add_argument("name", help="the state's name (letters, digits, - and _)")
    save.add_argument("-o", "--output", required=True, help="states directory (built-in: dem_cases/builtin/states)")
    save.set_defaults(func=_cmd_state_save)

    collide = sub.add_parser("collide", help="binary collisions of a scene's particles in LIGGGHTS: e_n, beta, beta0")
    collide.add_argument("scene", help="a built-in scene name or a scene TOML file")
    collide.add_argument("-o", "--output", required=True, help="directory for collisions.{json,png}")
    collide.set_defaults(func=_cmd_collide)

    run = sub.add_parser("run", help="render a scene and run it in LIGGGHTS")
    run.add_argument("scene", help="a built-in scene name or a scene TOML file")
    run.add_argument("-o", "--output", required=True, help="run directory")
    run.add_argument("--np", type=int, default=1, help="MPI ranks of the flow stage (default 1)")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.set_defaults(func=_cmd_run)

    ingest = sub.add_parser("ingest", help="DEM output of a run directory -> HDF5 particle store (H5MD)")
    ingest.add_argument("run_dir", help="a run directory of 'surfaceflow run', or a user run's description file (.toml)")
    ingest.add_argument("-o", "--output", required=True, help="particle store, e.g. particles.h5")
    ingest.set_defaults(func=_cmd_ingest)
    _add_user_run_ingest(ingest)

    export = sub.add_parser("export", help="particle store -> snapshots OVITO opens (LAMMPS dump or extended XYZ)")
    export.add_argument("store", help="particle store written by 'surfaceflow ingest'")
    export.add_argument("-o", "--output", required=True, help="directory for snapshots.dump or snapshots.xyz")
    export.add_argument("--format", default="lammps-dump", help="lammps-dump | extxyz (default lammps-dump)")
    export.add_argument("--frames", default=None, help="an index or start:stop[:step] (default: all)")
    export.set_defaults(func=_cmd_export)

    cg = sub.add_parser("coarse-grain", help="particle store -> profiles against y with standard errors")
    cg.add_argument("store", help="particle store written by 'surfaceflow ingest'")
    cg.add_argument("-o", "--output", required=True, help="profile file, e.g. profiles.h5")
    cg.add_argument("--kernel", default=DEFAULT_KERNEL, help=f"heaviside (bins) | gauss | lucy (default {DEFAULT_KERNEL})")
    cg.add_argument("--width", type=float, default=None,
                    help="heaviside: half the bin width; gauss: standard deviation; lucy: half-support; in d "
                         "(defaults 0.5, 0.5, 1.0)")
    cg.add_argument("--t-start", type=float, default=None,
                    help="first time averaged, (d/g)^1/2 of the flow stage (default: when the run became steady)")
    cg.set_defaults(func=_cmd_coarse_grain)

    compare = sub.add_parser("compare", help="coarse-grained DEM profiles against the theory; report + figures")
    compare.add_argument("profiles", help="profile file written by 'surfaceflow coarse-grain'")
    compare.add_argument("-o", "--output", required=True, help="report directory")
    _add_given_theory(compare)
    compare.add_argument("--collisions", default=None,
                         help="collisions.json of 'surfaceflow collide' (default: collide/collisions.json beside the "
                              "profiles, as verify writes it)")
    compare.add_argument("--json", action="store_true", help="print report.json to stdout")
    compare.set_defaults(func=_cmd_compare)

    _profile_study(sub, "closures", "Table I height by height: equation of state, viscosity, energy balance",
                   "closures.json and closure_*.png", _cmd_closures, with_c=True)
    _profile_study(sub, "wall-law", "the sidewall friction law on the particles, fed back into the theory",
                   "wall_law.json and wall_law.png", _cmd_wall_law)

    verify = sub.add_parser("verify", help="run a scene in LIGGGHTS and verify it against the theory")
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
    cost = sub.add_parser("cost", help="what accuracy costs in time: DEM numerics, averaging, coarse-graining, theory")
    cost.add_argument("scene", nargs="?", default="default", help="built-in scene or TOML file (default: default)")
    cost.add_argument("-o", "--output", required=True, help="directory for cost.{json,md,png} and the runs (dem/)")
    cost.add_argument("--np", type=int, default=1, help="MPI ranks of each flow stage (default 1)")
    cost.add_argument("--quick", action="store_true", help="the study on the smoke scene (seconds per run)")
    cost.add_argument("--tolerance", type=float, default=None,
                      help=f"relative error a setting may make (default {COST_TOLERANCE:g}), in (0, 1)")
    cost.set_defaults(func=_cmd_cost)

    campaign = sub.add_parser("campaign", help="sweeps of scenes: plan, run, status")
    csub = campaign.add_subparsers(dest="campaign_command", required=True, parser_class=_Parser)
    cplan = csub.add_parser("plan", help="list the cases of a campaign with their cost before anything runs")
    cplan.add_argument("file", help="a built-in campaign name (scaling) or a campaign TOML file")
    cplan.set_defaults(func=_cmd_campaign_plan)
    crun = csub.add_parser("run", help="run the cases not done yet (verify per case)")
    crun.add_argument("file", help="a built-in campaign name (scaling) or a campaign TOML file")
    crun.add_argument("-o", "--output", required=True, help="campaign directory")
    crun.add_argument("--jobs", type=int, default=None,
                      help="cases at a time (default: fill the machine's cores, one rank per case)")
    crun.add_argument("--np", type=int, default=None,
                      help="MPI ranks per case (default: the cores the jobs leave, at least 1); jobs x np <= cores")
    crun.set_defaults(func=_cmd_campaign_run)
    cslurm = csub.add_parser("slurm", help="write (and with --submit, sbatch) a SLURM job array of the cases")
    cslurm.add_argument("file", help="a built-in campaign name or a campaign TOML file")
    cslurm.add_argument("-o", "--output", required=True, help="campaign directory")
    cslurm.add_argument("--np", type=int, default=1, help="MPI ranks (SLURM tasks) per case")
    cslurm.add_argument("--partition", default=None)
    cslurm.add_argument("--time", default=None, help="time limit per case, e.g. 02:00:00")
    cslurm.add_argument("--submit", action="store_true", help="submit with sbatch")
    cslurm.set_defaults(func=_cmd_campaign_slurm)
    csummary = csub.add_parser("summary", help="summary.h5 and the scaling figures of the done cases")
    csummary.add_argument("directory")
    csummary.set_defaults(func=_cmd_campaign_summary)
    cstatus = csub.add_parser("status", help="done / running / failed / pending cases of a campaign directory")
    cstatus.add_argument("directory")
    cstatus.set_defaults(func=_cmd_campaign_status)
    ccal = csub.add_parser("calibrate", help="one set of the theory's inputs fitted to every steady case "
                                             "(calibration.json, calibration.md, figures)")
    ccal.add_argument("directory")
    ccal.add_argument("--fit", default="e,c",
                      help="inputs fitted as one value for all cases, of e, c, alpha, mu_w (default e,c; the others "
                           "keep each case's measured value)")
    ccal.add_argument("--workers", type=int, default=None, help="processes solving cases (default: the cores)")
    ccal.add_argument("-o", "--output", default=None, help="directory for the results (default: the campaign's)")
    ccal.set_defaults(func=_cmd_campaign_calibrate)
    cwall = csub.add_parser("wall-law", help="one sidewall friction law fitted to every steady case, and each case's "
                                             "theory with it (campaign_wall_law.{json,md,png})")
    cwall.add_argument("directory")
    cwall.add_argument("-o", "--output", default=None, help="directory for the results (default: the campaign's)")
    cwall.set_defaults(func=_cmd_campaign_wall_law)
    return parser


#: Library field names that the command line spells differently from its option's dest.
_FIELD_DEST = {"np_ranks": "np", "time_limit": "time", "path": "output"}


def _flag_of(parser: argparse.ArgumentParser, argv) -> dict:
    """{dest: flag} of the (sub)command that ``argv`` invokes, e.g. {"mu_w": "--mu-w", "output": "-o"}."""
    flags = {}
    while True:
        sub = None
        for action in parser._actions:
            if action.option_strings:
                flags[action.dest] = min(action.option_strings, key=len) if action.dest == "output" else max(
                    action.option_strings, key=len)
            elif isinstance(action, argparse._SubParsersAction):
                sub = action
        word = next((a for a in argv if sub is not None and a in sub.choices), None)
        if word is None:
            return flags
        parser, argv = sub.choices[word], argv[argv.index(word) + 1:]


def _in_flags(exc: InputError, flags: dict) -> str:
    """The error's one line, its leading field name replaced by the flag the user typed."""
    text = " ".join(str(exc).split())
    flag = flags.get(_FIELD_DEST.get(exc.field, exc.field)) if exc.field else None
    if flag and text.startswith(exc.field):
        text = flag + text[len(exc.field):]
    return text


def _add_given_theory(p: argparse.ArgumentParser) -> None:
    p.add_argument("--e", type=float, default=None,
                   help="theory restitution (default: mapped from the particles' e_n, beta0 and friction)")
    p.add_argument("--e-mapping", default="seed",
                   help="seed | chialvo-sundaresan | normal: how the particles' restitution and friction map to e "
                        "(default seed, with beta0 from surfaceflow collide)")
    p.add_argument("--alpha", type=float, default=None, help="bed stress ratio (default: measured from the DEM)")
    p.add_argument("--c", type=float, default=None, help="correlation-length coefficient (default 0.5)")
    p.add_argument("--mu-w", type=float, default=None,
                   help="sidewall friction (default: measured, integral of tau_w over integral of sigma_yy where the walls slide)")


def _profile_study(sub, name: str, help_text: str, outputs: str, func, with_c: bool = False) -> None:
    """A command that studies one profile file with the mapped (or given) e: closures, wall-law."""
    p = sub.add_parser(name, help=help_text)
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


def _given_theory(args) -> dict:
    return {"e": args.e, "alpha": args.alpha, "c": args.c, "mu_w": args.mu_w, "e_mapping": args.e_mapping}


def _prediction(params: TheoryParameters, tan_theta) -> dict:
    sol = solve_analytical(params, tan_theta)
    rows = [
        {"tan_theta": float(sol.tan_theta[i]), "regime": REGIMES[sol.regime[i]],
         **{name: float(getattr(sol, name)[i]) for name in ("H", "h", "p_0", "p_H", "G_bar", "u_H", "q_H", "q")}}
        for i in range(sol.tan_theta.size)
    ]
    return {"parameters": params.as_dict(), "k": sol.k,
            "h_stop": float(stopping_height(params.e, params.alpha)),
            "tan_theta_stop": float(stopping_angle(params)), "solutions": rows}


def _format_table(result: dict) -> str:
    par = result["parameters"]
    lines = [
        f"Berzi & Jenkins (2011) {'full boundary-value' if result.get('method') == 'full' else 'analytical'} "
        "solution (units: d, rho_p, g)",
        "parameters: " + ", ".join(f"{k}={v:g}" for k, v in par.items()),
        f"k = {result['k']:.4f}   h_stop = {result['h_stop']:.4f}   tan(theta_stop) = {result['tan_theta_stop']:.4f}"
        f"   (theta_stop = {math.degrees(math.atan(result['tan_theta_stop'])):.2f} deg)",
        "",
    ]
    cols = ("tan_theta", "H", "h", "p_0", "p_H", "u_H", "q_H", "q")
    lines.append(f"{'tan_theta':>9} {'deg':>6} {'regime':>13} " + " ".join(f"{c:>11}" for c in cols[1:]))
    for row in result["solutions"]:
        lines.append(f"{row['tan_theta']:9.4f} {math.degrees(math.atan(row['tan_theta'])):6.2f} {row['regime']:>13} "
                     + " ".join(f"{row[c]:11.5g}" if row[c] is not None else f"{'failed':>11}" for c in cols[1:]))
    return "\n".join(lines)


def _full_prediction(params: TheoryParameters, tan_theta, density_gradient_flux: bool = False, wall_law=None) -> dict:
    """The JSON of ``predict --method full``: the analytical keys from the full solution (H: top of the
    dense algebraic layer, where L reaches 1; h: the paper's depth applied to it), with status and
    message per angle and the profiles; no_flow below the analytical stopping angle (Eq. 24);
    ``"effects"`` records the optional Garzó–Dufty flux and wall-friction law (each angle's law solution
    continued from its constant-μ_w one)."""
    from surfaceflow.full import solve_with_wall_law, sweep_full

    result = _prediction(params, tan_theta)
    flowing = [i for i, row in enumerate(result["solutions"]) if row["regime"] != "no_flow"]
    angles = [result["solutions"][i]["tan_theta"] for i in flowing]
    sols = sweep_full(params, angles, density_gradient_flux=density_gradient_flux)
    if wall_law is not None:
        sols = [solve_with_wall_law(params, t, wall_law, sol, density_gradient_flux=density_gradient_flux)
                if sol.success else sol for t, sol in zip(angles, sols)]
    for row in result["solutions"]:
        row.update({k: 0.0 for k in ("H", "h", "p_0", "p_H", "u_H", "q_H", "q")}, G_bar=None, status=0,
                   message="below the stopping angle", profiles=None)
    for i, sol in zip(flowing, sols):
        row = result["solutions"][i]
        if not sol.success:
            row.update({k: None for k in ("H", "h", "p_0", "p_H", "u_H", "q_H", "q")}, status=sol.status,
                       message=sol.message)
            continue
        pr = sol.profiles
        row.update(H=sol.depths["dense_layer"], h=sol.depths["paper"], p_0=sol.p_0, p_H=sol.p_H, u_H=sol.u_H,
                   q_H=sol.q_H, q=sol.q, status=0, message=sol.message,
                   depths={k: v for k, v in sol.depths.items()}, holdup=sol.holdup,
                   profiles={k: pr[k].tolist() for k in ("y", "p", "u", "nu", "T", "stress_ratio", "L")})
    result["method"] = "full"
    result["effects"] = {"density_gradient_flux": density_gradient_flux,
                         "wall_friction_law": None if wall_law is None else dataclasses.asdict(wall_law)}
    return result


def _cmd_predict(args) -> int:
    params = _theory_parameters(args)
    tan_theta = np.asarray(args.tan_theta)
    for flag, given in (("--density-gradient-flux", args.density_gradient_flux), ("--wall-law", args.wall_law)):
        if given and args.method != "full":
            raise InputError(f"{flag} is out of range: allowed only with --method full")
    law = None
    if args.wall_law is not None:
        from surfaceflow.wall_law import WallFrictionLaw
        law = WallFrictionLaw(*args.wall_law)
    result = (_full_prediction(params, tan_theta, args.density_gradient_flux, law) if args.method == "full"
              else _prediction(params, tan_theta))
    if args.json:
        print(json.dumps(result, allow_nan=False))
    else:
        print(_format_table(result))
    return 0


def _cmd_figure(args) -> int:
    from infra.plotting import save_figure  # matplotlib is imported only for the commands that draw
    from surfaceflow import figures

    params = _theory_parameters(args)
    if args.name == "fig2":
        fig = figures.figure2(params)
    elif args.name == "fig3":
        from surfaceflow.mu_i import MuIRheology
        fig = figures.figure3(params, MuIRheology(mu_w=params.mu_w, W=params.W))
    else:
        fig = figures.figure4(params)
    save_figure(fig, args.output)
    print(f"wrote {args.output}")
    return 0


def _cmd_accuracy(args) -> int:
    from surfaceflow.accuracy import accuracy_table, write_accuracy

    written = write_accuracy(args.output, accuracy_table())
    print((Path(args.output) / "accuracy.md").read_text(), end="")
    print(f"wrote {args.output}/{{{','.join(written)}}}")
    return 0


def _cmd_scene_list(args) -> int:
    from dem_cases import builtin_scene_names, builtin_scene_text

    for name in builtin_scene_names():
        first = builtin_scene_text(name).splitlines()[0]
        print(f"{name:20s} {first.lstrip('# ') if first.startswith('#') else ''}")
    return 0


def _cmd_scene_show(args) -> int:
    from dem_cases import builtin_scene_names, builtin_scene_text, get_scene

    if args.name in builtin_scene_names():
        print(builtin_scene_text(args.name), end="")
    else:
        print(get_scene(args.name).to_toml(), end="")
    return 0


def _cmd_render(args) -> int:
    from dem_cases import get_scene
    from liggghts_inputs.render import render
    from liggghts_inputs.run import write_inputs

    scene = get_scene(args.scene)
    rendered = render(scene)
    write_inputs(rendered, scene, Path(args.output))
    plan = rendered.plan
    inputs = "scene.toml,flow.in" if rendered.prepare is None else "scene.toml,prepare.in,flow.in"
    start = f"from the stored state {plan.initial_state!r}, " if plan.initial_state else ""
    print(f"wrote {args.output}/{{{inputs}}}: {plan.pile.particles} particles, {start}"
          f"timestep {plan.timestep['timestep']:.4g} s, {plan.settle_steps} + {plan.flow_steps} steps")
    return 0


def _cmd_collide(args) -> int:
    from dem_cases import get_scene
    from liggghts_inputs.collisions import run_collisions

    record = run_collisions(get_scene(args.scene), args.output)
    for kind, s in record.summary.items():
        slide = "none slid" if s["sliding_friction"] is None else f"sliding friction {s['sliding_friction']:.3f}"
        print(f"{kind:>5} impacts: e_n = {s['normal_restitution']:.4f} (set {s['set']['restitution']:g}), "
              f"beta0 = {s['beta0']:.3f}, {slide} (set {s['set']['friction']:g})")
    print(f"wrote {args.output}/{{collisions.json,collisions.png}}")
    return 0


def _cmd_state_list(args) -> int:
    from dem_cases.states import load_state, state_names

    for name in state_names():
        st = load_state(name)
        stiff = " then ".join(f"{h['flow_time']:g} at E = {h['youngs_modulus']:.3g} Pa" for h in st.history)
        print(f"{name:20s} scene {st.scene['name']}, {st.particles} particles, flowed {st.flow_time:g} (d/g)^1/2 "
              f"({stiff})")
    return 0


def _cmd_state_save(args) -> int:
    from liggghts_inputs.run import save_final_state

    written = save_final_state(args.run_dir, args.name, args.output)
    print(f"wrote {args.output}/{{{','.join(written)}}}")
    return 0


def _cmd_run(args) -> int:
    from dem_cases import get_scene
    from liggghts_inputs.run import run_scene

    record = run_scene(get_scene(args.scene), args.output, np_ranks=args.np, progress=not args.quiet)
    if not record.completed:
        print(f"surfaceflow: run failed: {record.reason} (see {args.output}/run.json)", file=sys.stderr)
        return 1
    print(f"run completed in {record.wall_time_s:.1f} s ({record.atom_steps_per_s:.3g} atom-steps/s); "
          f"{record.stop_reason or record.steady.message}; wrote {args.output}/run.json")
    return 0


# -- user runs (issue 32): ingest a run the suite did not write, from its dumps and a description file --------
def _add_user_run_ingest(ingest: argparse.ArgumentParser) -> None:
    """``ingest DESCRIPTION.toml`` or ``ingest DUMP_DIR --description FILE`` (analysis.user_run)."""
    ingest.add_argument("--description", default=None,
                        help="a run the suite did not write: its description file (TOML, docs/usage.md); its patterns "
                             "are relative to RUN_DIR (then the dumps' directory). RUN_DIR may be the description file "
                             "itself, its patterns then relative to it")


def _cmd_ingest_user_run(args) -> int:
    from analysis.user_run import ingest_user_run

    description, dumps = (args.description, args.run_dir) if args.description else (args.run_dir, None)
    report = ingest_user_run(description, args.output, dumps=dumps)
    for problem in report.problems:
        print(f"surfaceflow: warning: {problem}", file=sys.stderr)
    for note in report.notes:
        print(f"surfaceflow: note: {note}", file=sys.stderr)
    print(f"wrote {args.output}: {report.frames} snapshots of {report.particles} particles, "
          f"{report.contacts} contacts (a run the suite did not write, as {description} describes it)")
    return 0
# -- end of user runs ------------------------------------------------------------------------------------------


def _cmd_ingest(args) -> int:
    from analysis.store import ingest_run

    if args.description is not None or Path(args.run_dir).suffix == ".toml":  # a user run (block above)
        return _cmd_ingest_user_run(args)
    report = ingest_run(args.run_dir, args.output)
    for problem in report.problems:
        print(f"surfaceflow: warning: {problem}", file=sys.stderr)
    print(f"wrote {args.output}: {report.frames} snapshots of {report.particles} particles, "
          f"{report.contacts} contacts")
    return 0


def _cmd_export(args) -> int:
    from analysis.export import export
    from analysis.store import ParticleStore

    with ParticleStore(args.store) as store:
        name = export(store, args.output, args.format, args.frames)
    print(f"wrote {args.output}/{name}")
    return 0


def _cmd_coarse_grain(args) -> int:
    from analysis.coarse_grain import CoarseGrainer, write_profiles
    from analysis.store import ParticleStore

    with ParticleStore(args.store) as store:
        results = CoarseGrainer(store, args.kernel, args.width, args.t_start).run().results
        write_profiles(results, store, args.output)
    m = results.meta
    print(f"wrote {args.output}: {results.y.size} points ({m.kernel}, width {m.width:g} d), "
          f"{m.snapshots} snapshots from t = {m.t_start:.4g}, {m.blocks} blocks of {m.block_snapshots} "
          f"(correlation time {m.correlation_time:.3g} (d/g)^1/2)")
    return 0


def _collisions(args):
    """The collision record for ``compare``, ``closures`` and ``wall-law`` (so that they map e as ``verify``
    did): the one named, or verify's beside the profiles, or None."""
    from liggghts_inputs.collisions import COLLISIONS_FILE, CollisionRecord

    path = Path(args.collisions) if args.collisions else Path(args.profiles).parent / "collide" / COLLISIONS_FILE
    if args.collisions is None and not path.exists():
        return None
    return CollisionRecord.read(path)


def _cmd_compare(args) -> int:
    from analysis.coarse_grain import read_profiles
    from analysis.compare import check_inputs, compare
    from analysis.report import write_report
    from analysis.verify import summary_lines

    check_inputs(**_given_theory(args))
    report = compare(read_profiles(args.profiles), **_given_theory(args), collisions=_collisions(args))
    written = write_report(report, args.output)
    if args.json:
        print(report.to_json(indent=None))
    else:
        print("\n".join(summary_lines(report)))
        print(f"wrote {args.output}/{{{','.join(written)}}}")
    return 0


def _print_study(args, record, written: list[str], lines: list[str]) -> int:
    if args.json:
        print(record.to_json(indent=None))
    else:
        print("\n".join(lines))
        print(f"wrote {args.output}/{{{','.join(written)}}}")
    return 0


def _cmd_closures(args) -> int:
    from analysis.closures import closures, markdown_lines, write_closures
    from analysis.coarse_grain import read_profiles
    from analysis.compare import check_inputs

    check_inputs(e=args.e, c=args.c, e_mapping=args.e_mapping)
    record = closures(read_profiles(args.profiles), args.e, args.c, args.e_mapping, _collisions(args))
    return _print_study(args, record, write_closures(record, args.output), markdown_lines(record))


def _cmd_wall_law(args) -> int:
    from analysis.coarse_grain import read_profiles
    from analysis.compare import check_inputs
    from analysis.wall_law import markdown_lines, wall_law_study, write_wall_law

    check_inputs(e=args.e, e_mapping=args.e_mapping)
    record = wall_law_study(read_profiles(args.profiles), args.e, args.e_mapping, _collisions(args))
    return _print_study(args, record, write_wall_law(record, args.output), markdown_lines(record))


def _cmd_verify(args) -> int:
    from analysis.verify import summary_lines, verify
    from dem_cases import get_scene

    scene = get_scene("smoke" if args.quick else args.scene)
    if args.replicas is not None:
        from analysis.compare import DEFAULT_MAPPING
        from analysis.replicas import summary_lines as replica_lines
        from analysis.replicas import verify_replicas
        from dem_cases.campaign import replica_campaign

        given = [f"--{k.replace('_', '-')}" for k, v in _given_theory(args).items() if v is not None and k != "e_mapping"]
        changed = [flag for flag, v in (("--kernel", args.kernel != DEFAULT_KERNEL or None), ("--width", args.width),
                                        ("--t-start", args.t_start)) if v is not None]
        if given or changed or args.e_mapping != DEFAULT_MAPPING:
            raise InputError(f"--replicas with {', '.join(given + changed) or '--e-mapping'}: the replicas are verified "
                             "as the scene is; compare a replica's profiles with other settings by 'surfaceflow compare'")
        replica_campaign(scene, args.replicas)  # bad input refused before anything runs
        summary = verify_replicas(scene, args.output, args.replicas, np_ranks=args.np, jobs=args.jobs)
        print("\n".join(replica_lines(summary)))
        print(f"report: {args.output}/replicas.md")
        return 0 if summary.done == args.replicas else 1
    if args.jobs is not None:
        raise InputError("--jobs: allowed only with --replicas")
    report = verify(scene, args.output, np_ranks=1 if args.np is None else args.np, kernel=args.kernel, width=args.width,
                    t_start=args.t_start, theory=_given_theory(args))
    print("\n".join(summary_lines(report)))
    print(f"report: {args.output}/report.md")
    return 0


def _cmd_cost(args) -> int:
    from analysis.cost import CostSettings, CostStudy
    from dem_cases import get_scene
    from liggghts_inputs.run import check_ranks

    settings = CostSettings() if args.tolerance is None else CostSettings(tolerance=args.tolerance)
    check_ranks(args.np)
    scene = get_scene("smoke" if args.quick else args.scene)
    CostStudy(scene, args.output, np_ranks=args.np, settings=settings,
              progress=lambda text: print(text, file=sys.stderr, flush=True)).run()
    print((Path(args.output) / "cost.md").read_text(), end="")
    return 0


def _cmd_campaign_plan(args) -> int:
    from analysis.campaign import plan_rows
    from dem_cases.campaign import load_campaign

    campaign = load_campaign(args.file)
    rows = plan_rows(campaign)
    print(f"campaign {campaign.name}: {len(rows)} cases, {sum(r['atom_steps'] for r in rows):.3e} atom-steps in all")
    print(f"{'case directory':48s} {'particles':>9} {'steps':>10} {'atom-steps':>12}")
    for r in rows:
        print(f"{r['directory']:48s} {r['particles']:9d} {r['steps']:10d} {r['atom_steps']:12.3e}")
    return 0


def _print_status(result: dict) -> None:
    for directory, state in result["cases"].items():
        print(f"{directory:48s} {state['state']:8s} {state['reason'] or ''}")
    print(", ".join(f"{n} {k}" for k, n in sorted(result["counts"].items())))


def _cmd_campaign_run(args) -> int:
    from analysis.campaign import run_campaign
    from dem_cases.campaign import campaign_text, load_campaign

    campaign = load_campaign(args.file)
    result = run_campaign(campaign, campaign_text(args.file), args.output, jobs=args.jobs, np_ranks=args.np)
    _print_status(result)
    if result["case_time_s"] > 0:
        print(f"campaign wall time {result['wall_time_s']:.0f} s for {result['case_time_s']:.0f} s of case time "
              f"({result['case_time_s'] / result['wall_time_s']:.2f}x; {result['layout']['jobs']} job(s) x "
              f"{result['layout']['np']} rank(s) on {result['layout']['cores']} cores)")
    return 0 if set(result["counts"]) <= {"done"} else 1


def _cmd_campaign_slurm(args) -> int:
    from analysis.campaign import submit, write_slurm
    from dem_cases.campaign import campaign_text, load_campaign

    script = write_slurm(load_campaign(args.file), campaign_text(args.file), args.output, args.np,
                         args.partition, args.time)
    if script is None:
        print("every case is done: nothing to submit")
        return 0
    print(f"wrote {script}")
    if args.submit:
        print(f"submitted job {submit(script)}")
    return 0


def _campaign_of(directory: str):
    from dem_cases.campaign import load_campaign

    path = Path(directory) / "campaign.toml"
    if not path.is_file():
        raise InputError(f"{directory}: not a campaign directory (no campaign.toml)")
    return load_campaign(path)


def _cmd_campaign_summary(args) -> int:
    from analysis.summary import summary_rows, write_summary

    campaign = _campaign_of(args.directory)
    written = write_summary(campaign, Path(args.directory))
    rows = summary_rows(campaign, Path(args.directory))
    def num(row, key):
        value = row.get(key)
        return float("nan") if value is None else value

    print(f"{'case':36s} {'holdup':>8} {'theory':>8} {'full':>8} {'q':>9} {'theory':>9} {'full':>9} {'mu_w eff':>8}")
    for r in rows:
        print(f"{r['label']:36s} {num(r, 'holdup'):8.3f} {num(r, 'analytical_holdup'):8.3f} {num(r, 'full_holdup'):8.3f} "
              f"{num(r, 'flow_rate'):9.3f} {num(r, 'analytical_q'):9.3f} {num(r, 'full_q'):9.3f} "
              f"{num(r, 'effective_wall_friction'):8.3f}")
    print(f"wrote {args.directory}/{{{','.join(written)}}}")
    return 0


def _cmd_campaign_calibrate(args) -> int:
    from analysis.calibration import calibrate, campaign_cases, check_fit, write_calibration
    from infra.errors import check_positive_int

    fit = check_fit([name.strip() for name in args.fit.split(",")])
    if args.workers is not None:
        check_positive_int("workers", args.workers)
    campaign = _campaign_of(args.directory)
    cases, excluded = campaign_cases(campaign, Path(args.directory), fit)
    record = calibrate(cases, fit, args.workers, campaign.name, excluded)
    output = args.output or args.directory
    written = write_calibration(record, output)
    for name, p in record.parameters.items():
        print(f"{name} = {p.value:.3f} " + (f"± {p.stderr:.2g} (scaled ± {p.stderr_scaled:.2g})" if p.stderr is not None
                                             else "(not constrained by the cases)")
              + (" on its bound" if p.at_bound else ""))
    print(f"{record.meaning}; {len(record.cases)} case(s), {len(record.excluded)} excluded; {record.message}; "
          f"{record.solves} full solutions in {record.wall_time_s:.1f} s")
    for t in record.trends:
        if t.significant:
            print(f"trend left over: DEM/theory {t.observable} changes by {t.change:+.3g} across the campaign's "
                  f"{t.variable}")
    print(f"wrote {output}/{{{','.join(written)}}}")
    return 0


def _cmd_campaign_wall_law(args) -> int:
    from analysis.wall_law import campaign_wall_law, write_campaign_wall_law

    record = campaign_wall_law(_campaign_of(args.directory), Path(args.directory))
    output = args.output or args.directory
    written = write_campaign_wall_law(record, output)
    p = record.pooled
    print(f"one law for {len(record.cases)} case(s) ({len(record.excluded)} excluded): xi_0 = {p.xi_0:.3g} ± "
          f"{p.xi_0_stderr:.2g}, n = {p.n:.3g} ± {p.n_stderr:.2g}, chi2/dof = {p.chi2_per_dof:.3g}")
    for label, case in record.cases.items():
        agree = [sum(c.verdict == "agree" for c in side) for side in (case.constant, case.law)]
        print(f"  {label}: chi2/N under the pooled law {record.chi2_per_dof[label]:.3g}; agreements: constant mu_w "
              f"{agree[0]}, pooled law {agree[1]} of {len(case.constant)}")
    print(f"wrote {output}/{{{','.join(written)}}}")
    return 0


def _cmd_campaign_status(args) -> int:
    from analysis.campaign import status

    _print_status(status(_campaign_of(args.directory), Path(args.directory)))
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except UsageError as exc:
        print(f"surfaceflow: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except InputError as exc:
        print(f"surfaceflow: error: {_in_flags(exc, _flag_of(parser, argv))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        # the atomic writers have removed their temporaries: nothing half-written is left
        print(f"surfaceflow: error: no space left on the device writing {exc.filename or 'a result'}; "
              "nothing was left half-written", file=sys.stderr)
        return EXIT_NO_SPACE


if __name__ == "__main__":
    sys.exit(main())
