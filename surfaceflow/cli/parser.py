"""The parser every command is built on: argparse's, with one-line errors and its own registry of what
was added to it (each option's flag by its dest, each subcommand's parser by its name), so that an
:class:`~surfaceflow.infra.errors.InputError` about a library field can be printed with the flag the user
typed (:func:`flags_of`, :func:`in_flags`) without reading argparse's internals."""
from __future__ import annotations

import argparse

from surfaceflow.infra.errors import InputError

#: Library field names that the command line spells differently from its option's dest.
FIELD_DEST = {"np_ranks": "np", "time_limit": "time", "path": "output"}


class UsageError(Exception):
    """Bad command-line input; the message is printed as one line."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors raise :class:`UsageError` (one line, exit 2, no usage dump).

    ``option_flags`` maps the dest of every option added to it (``-h`` too) to the flag an error names:
    the shortest of its strings for ``output`` (``-o``), the longest otherwise (``--mu-w``).
    ``commands`` maps each subcommand added by :meth:`add_command` to its parser.
    """

    def __init__(self, *args, **kwargs):
        self.option_flags: dict[str, str] = {}
        self.commands: dict[str, Parser] = {}
        self.command_action = None
        super().__init__(*args, **kwargs)  # adds -h/--help through add_argument

    def error(self, message):
        """Raise a usage error instead of exiting.

        Parameters
        ----------
        message : str

        Raises
        ------
        UsageError
            Always, with ``message``.
        """
        raise UsageError(message)

    def add_argument(self, *args, **kwargs):
        """``ArgumentParser.add_argument``, recording the option's flag.

        For each option its longest flag is recorded (the shortest for ``output``), for :func:`flags_of`.

        Parameters
        ----------
        *args, **kwargs
            As for ``ArgumentParser.add_argument``.

        Returns
        -------
        argparse.Action
        """
        action = super().add_argument(*args, **kwargs)
        if action.option_strings:
            pick = min if action.dest == "output" else max
            self.option_flags[action.dest] = pick(action.option_strings, key=len)
        return action

    def add_commands(self, dest: str) -> None:
        """Give the parser required subcommands, their name stored in ``dest``.

        Parameters
        ----------
        dest : str
        """
        self.command_action = self.add_subparsers(dest=dest, required=True, parser_class=Parser)

    def add_command(self, name: str, help_text: str) -> Parser:
        """A subcommand (after :meth:`add_commands`).

        Parameters
        ----------
        name : str
        help_text : str

        Returns
        -------
        Parser
            Its parser.
        """
        parser = self.command_action.add_parser(name, help=help_text)
        self.commands[name] = parser
        return parser


def flags_of(parser: Parser, argv) -> dict:
    """The flags of the (sub)command that ``argv`` invokes, by destination.

    The options of each parser on the way down, a subcommand's overriding its parent's.

    Parameters
    ----------
    parser : Parser
    argv : list of str

    Returns
    -------
    dict of str to str
        {dest: flag}, e.g. {"mu_w": "--mu-w", "output": "-o"}.
    """
    flags = {}
    while True:
        flags.update(parser.option_flags)
        word = next((a for a in argv if a in parser.commands), None)
        if word is None:
            return flags
        parser, argv = parser.commands[word], argv[argv.index(word) + 1:]


def in_flags(exc: InputError, flags: dict) -> str:
    """The error's one line, its leading field name replaced by the flag the user typed.

    Parameters
    ----------
    exc : InputError
    flags : dict of str to str
        Of :func:`flags_of`.

    Returns
    -------
    str
    """
    text = " ".join(str(exc).split())
    flag = flags.get(FIELD_DEST.get(exc.field, exc.field)) if exc.field else None
    if flag and text.startswith(exc.field):
        text = flag + text[len(exc.field):]
    return text
