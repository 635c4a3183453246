"""The registry of ``cbf-ompl`` subcommands, the program name and the exit codes.

Every subcommand is a :class:`Command` in :data:`COMMANDS`: a name, a
one-line help, a function that adds its options to its argparse sub-parser,
and a function that runs it and returns the exit code. The built-in
commands register themselves in :mod:`cbf_ompl.app.cli_commands`; the
parser and ``main`` (:mod:`cbf_ompl.app.cli`) read the registry. Kept apart
from both so that neither imports the other in a cycle.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass

__all__ = [
    "COMMANDS",
    "Command",
    "EXIT_CRASHED",
    "EXIT_ERROR",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_TERMINATED",
    "PROG",
    "register",
]

#: Program name used in help, usage and error lines.
PROG = "cbf-ompl"

EXIT_OK = 0
#: Usage errors (argparse) and every :class:`CbfOmplError`.
EXIT_ERROR = 2
#: A bench finished, but a worker died in some runs (recorded as crashed runs).
EXIT_CRASHED = 3
#: Interrupted by Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: Stopped by SIGTERM (128 + SIGTERM).
EXIT_TERMINATED = 143


@dataclass(frozen=True)
class Command:
    """One subcommand of the CLI.

    Parameters
    ----------
    name
        The word typed after ``cbf-ompl``.
    help
        One line shown in ``cbf-ompl --help``.
    add_arguments
        Adds the subcommand's own options to its sub-parser.
    run
        Runs the subcommand with the parsed arguments and returns the exit
        code. It may raise :class:`CbfOmplError`; :func:`main` reports it.
    description
        Longer text for ``cbf-ompl NAME --help``; defaults to ``help``.
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str | None = None


#: Registered subcommands, in the order they appear in ``--help``.
COMMANDS: dict[str, Command] = {}


def register(command: Command) -> Command:
    """Add a subcommand to :data:`COMMANDS`.

    Parameters
    ----------
    command
        The subcommand; its name must not be registered yet.

    Returns
    -------
    Command
        ``command`` itself.

    Raises
    ------
    ValueError
        If a subcommand of that name is already registered.
    """
    if command.name in COMMANDS:
        raise ValueError(f"subcommand {command.name!r} is already registered")
    COMMANDS[command.name] = command
    return command

