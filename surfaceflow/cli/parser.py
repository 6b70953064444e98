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
        raise UsageError(message)

    def add_argument(self, *args, **kwargs):
        action = super().add_argument(*args, **kwargs)
        if action.option_strings:
            pick = min if action.dest == "output" else max
            self.option_flags[action.dest] = pick(action.option_strings, key=len)
        return action

    def add_commands(self, dest: str) -> None:
        """Give the parser required subcommands, their name stored in ``dest``."""
        self.command_action = self.add_subparsers(dest=dest, required=True, parser_class=Parser)

    def add_command(self, name: str, help_text: str) -> Parser:
        """A subcommand (after :meth:`add_commands`); returns its parser."""
        parser = self.command_action.add_parser(name, help=help_text)
        self.commands[name] = parser
        return parser


def flags_of(parser: Parser, argv) -> dict:
    """{dest: flag} of the (sub)command that ``argv`` invokes, e.g. {"mu_w": "--mu-w", "output": "-o"}:
    the options of each parser on the way down, a subcommand's overriding its parent's."""
    flags = {}
    while True:
        flags.update(parser.option_flags)
        word = next((a for a in argv if a in parser.commands), None)
        if word is None:
            return flags
        parser, argv = parser.commands[word], argv[argv.index(word) + 1:]


def in_flags(exc: InputError, flags: dict) -> str:
    """The error's one line, its leading field name replaced by the flag the user typed."""
    text = " ".join(str(exc).split())
    flag = flags.get(FIELD_DEST.get(exc.field, exc.field)) if exc.field else None
    if flag and text.startswith(exc.field):
        text = flag + text[len(exc.field):]
    return text
