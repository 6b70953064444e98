"""The theory's commands: ``predict``, ``figure``, ``accuracy``."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from surfaceflow.infra.errors import InputError
from surfaceflow.parameters import RANGES, TheoryParameters

from .parser import Parser


def add_commands(commands: Parser) -> None:
    """Add the commands ``predict``, ``figure`` and ``accuracy`` to the top-level parser.

    Parameters
    ----------
    commands : Parser
        The top-level parser (after :meth:`Parser.add_commands`).
    """
    predict = commands.add_command("predict", "the theory's prediction for given inclinations")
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

    figure = commands.add_command("figure", "draw the theory side of the paper's Figs. 2-4")
    figure.add_argument("name", choices=("fig2", "fig3", "fig4"))
    figure.add_argument("-o", "--output", required=True, help="output file (.png, .pdf or .svg)")
    _add_theory_parameters(figure)
    figure.set_defaults(func=_cmd_figure)

    accuracy = commands.add_command("accuracy", "the analytical solution against the full solution")
    accuracy.add_argument("-o", "--output", required=True, help="directory for accuracy.{json,md,png}")
    accuracy.set_defaults(func=_cmd_accuracy)


def _range(name: str) -> str:
    low, high = RANGES[name]
    return f"{low:g} <= {name} <= {high:g}"


def _add_theory_parameters(p: Parser) -> None:
    ref = TheoryParameters()
    p.add_argument("--e", type=float, default=ref.e, help=f"effective restitution, 0 < e < 1 (default {ref.e})")
    p.add_argument("--alpha", type=float, default=ref.alpha,
                   help=f"stress ratio at the bed, {RANGES['alpha'][0]:g} <= alpha < k(e) (default {ref.alpha})")
    p.add_argument("--c", type=float, default=ref.c, help=f"correlation-length coefficient, {_range('c')} (default {ref.c})")
    p.add_argument("--mu-w", type=float, default=ref.mu_w, help=f"sidewall friction, {_range('mu_w')} (default {ref.mu_w})")
    p.add_argument("--W", type=float, default=ref.W, help=f"gap between the sidewalls in d, {_range('W')} (default {ref.W:g})")


def _theory_parameters(args) -> TheoryParameters:
    return TheoryParameters(e=args.e, alpha=args.alpha, c=args.c, mu_w=args.mu_w, W=args.W)


def _cmd_predict(args) -> int:
    from surfaceflow.prediction import analytical_prediction, full_prediction, prediction_table

    params = _theory_parameters(args)
    tan_theta = np.asarray(args.tan_theta)
    for flag, given in (("--density-gradient-flux", args.density_gradient_flux), ("--wall-law", args.wall_law)):
        if given and args.method != "full":
            raise InputError(f"{flag} is out of range: allowed only with --method full")
    law = None
    if args.wall_law is not None:
        from surfaceflow.wall_law import WallFrictionLaw
        law = WallFrictionLaw(*args.wall_law)
    result = (full_prediction(params, tan_theta, args.density_gradient_flux, law) if args.method == "full"
              else analytical_prediction(params, tan_theta))
    if args.json:
        print(json.dumps(result, allow_nan=False))
    else:
        print(prediction_table(result))
    return 0


def _cmd_figure(args) -> int:
    from surfaceflow import figures
    from surfaceflow.infra.plotting import save_figure  # matplotlib is imported only for the commands that draw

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
