"""The ``surfaceflow`` command line (also ``python -m surfaceflow``), on top of every stage.

Each command group lives in its own module, its options next to its handlers: :mod:`.theory` (predict,
figure, accuracy), :mod:`.scenes` (scene, render, state, collide, run), :mod:`.data` (ingest, export,
coarse-grain), :mod:`.verify` (compare, closures, wall-law, verify), :mod:`.cost` and :mod:`.campaign`;
:mod:`.parser` is the parser they are built on. Nothing but ``surfaceflow/__main__.py`` imports this
package, and it is the only place that knows flags.

Bad input (a parameter out of range, a malformed option) prints one line on stderr,
``surfaceflow: error: ...``, and exits with status 2, without a traceback.
"""
from __future__ import annotations

import errno
import os
import sys

from surfaceflow.infra.errors import InputError

from . import campaign, cost, data, scenes, theory, verify
from .parser import Parser, UsageError, flags_of, in_flags

EXIT_BAD_INPUT = 2
EXIT_NO_SPACE = 1
#: the reader of the output left before the command ended (`surfaceflow ... | head`)
EXIT_BROKEN_PIPE = 1

#: the command groups, in the order their commands are listed
GROUPS = (theory, scenes, data, verify, cost, campaign)


def build_parser() -> Parser:
    """The ``surfaceflow`` command-line parser, with every group's commands.

    Returns
    -------
    Parser
    """
    parser = Parser(prog="surfaceflow", description="DEM verification of granular surface flows "
                    "against the Berzi & Jenkins (2011) kinetic theory.")
    parser.add_commands("command")
    for group in GROUPS:
        group.add_commands(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the ``surfaceflow`` command line.

    A usage error or an :class:`InputError` is printed as one line on stderr (the field named by the flag the user
    typed); a full disk likewise, nothing being left half-written.

    Parameters
    ----------
    argv : list of str, optional
        Default: ``sys.argv[1:]``.

    Returns
    -------
    int
        The command's exit status; ``EXIT_BAD_INPUT`` for bad input, ``EXIT_NO_SPACE`` for a full disk,
        ``EXIT_BROKEN_PIPE`` where the output's reader left.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        code = args.func(args)
        sys.stdout.flush()  # a reader gone (`| head`) is met here, not at the interpreter's exit
        return code
    except BrokenPipeError:  # the reader left: stop quietly, as a pipeline's tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except UsageError as exc:
        print(f"surfaceflow: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except InputError as exc:
        print(f"surfaceflow: error: {in_flags(exc, flags_of(parser, argv))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        # the atomic writers have removed their temporaries: nothing half-written is left
        print(f"surfaceflow: error: no space left on the device writing {exc.filename or 'a result'}; "
              "nothing was left half-written", file=sys.stderr)
        return EXIT_NO_SPACE
