"""The commands of scenes and their runs: ``scene``, ``render``, ``state``, ``collide``, ``run``."""
from __future__ import annotations

import sys
from pathlib import Path

from .parser import Parser


def add_commands(commands: Parser) -> None:
    """Add the commands ``scene``, ``render``, ``state``, ``collide`` and ``run`` to the top-level parser.

    Parameters
    ----------
    commands : Parser
        The top-level parser (after :meth:`Parser.add_commands`).
    """
    scene = _group(commands, "scene", "the built-in scenes", "list the built-in scenes", _cmd_scene_list)
    show = scene.add_command("show", "print a scene's TOML (built-in name or file)")
    show.add_argument("name")
    show.set_defaults(func=_cmd_scene_show)

    render = commands.add_command("render", "write the LIGGGHTS inputs of a scene")
    render.add_argument("scene", help="a built-in scene name or a scene TOML file")
    render.add_argument("-o", "--output", required=True, help="run directory")
    render.set_defaults(func=_cmd_render)

    state = _group(commands, "state", "stored initial states: flowing piles to start a scene's flow from",
                   "the stored states and what made them", _cmd_state_list)
    save = state.add_command("save", "store the final state of a run (outputs.final_state = true)")
    save.add_argument("run_dir")
    save.add_argument("name", help="the state's name (letters, digits, - and _)")
    save.add_argument("-o", "--output", required=True, help="states directory (built-in: dem_cases/builtin/states)")
    save.set_defaults(func=_cmd_state_save)

    collide = commands.add_command("collide", "binary collisions of a scene's particles in LIGGGHTS: e_n, beta, beta0")
    collide.add_argument("scene", help="a built-in scene name or a scene TOML file")
    collide.add_argument("-o", "--output", required=True, help="directory for collisions.{json,png}")
    collide.set_defaults(func=_cmd_collide)

    run = commands.add_command("run", "render a scene and run it in LIGGGHTS")
    run.add_argument("scene", help="a built-in scene name or a scene TOML file")
    run.add_argument("-o", "--output", required=True, help="run directory")
    run.add_argument("--np", type=int, default=1, help="MPI ranks of the flow stage (default 1)")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.set_defaults(func=_cmd_run)


def _group(commands: Parser, name: str, help_text: str, list_help: str, list_func) -> Parser:
    """A command with subcommands (``scene``, ``state``) and its ``list``; returns its parser."""
    group = commands.add_command(name, help_text)
    group.add_commands(f"{name}_command")
    group.add_command("list", list_help).set_defaults(func=list_func)
    return group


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
