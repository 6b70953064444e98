"""The ``cost`` command: what accuracy costs in time."""
from __future__ import annotations

import sys
from pathlib import Path

from analysis.criteria import COST_TOLERANCE

from .parser import Parser


def add_commands(commands: Parser) -> None:
    """Add the commands ``cost`` to the top-level parser.

    Parameters
    ----------
    commands : Parser
        The top-level parser (after :meth:`Parser.add_commands`).
    """
    cost = commands.add_command("cost", "what accuracy costs in time: DEM numerics, averaging, coarse-graining, theory")
    cost.add_argument("scene", nargs="?", default="default", help="built-in scene or TOML file (default: default)")
    cost.add_argument("-o", "--output", required=True, help="directory for cost.{json,md,png} and the runs (dem/)")
    cost.add_argument("--np", type=int, default=1, help="MPI ranks of each flow stage (default 1)")
    cost.add_argument("--quick", action="store_true", help="the study on the smoke scene (seconds per run)")
    cost.add_argument("--tolerance", type=float, default=None,
                      help=f"relative error a setting may make (default {COST_TOLERANCE:g}), in (0, 1)")
    cost.set_defaults(func=_cmd_cost)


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
