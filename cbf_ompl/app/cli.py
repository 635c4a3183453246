"""The ``cbf-ompl`` command line: the argument parser and :func:`main`.

The subcommands are the :class:`~cbf_ompl.app.cli_registry.Command` entries
of :data:`COMMANDS` (the built-in ones register themselves in
:mod:`cbf_ompl.app.cli_commands`, imported below); this module builds the
parser from them, adds the global options and turns every error into one
line and an exit code.

Exit codes: ``0`` success, ``2`` a usage error or a
:class:`~cbf_ompl.exceptions.CbfOmplError` (printed as one
``cbf-ompl: error: ...`` line on stderr), ``3`` a bench that finished but
recorded crashed runs (a worker died), ``130`` interrupted (SIGINT),
``143`` stopped by SIGTERM (``plan`` and ``bench`` save what they have first).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import traceback
from collections.abc import Sequence
from typing import Any, NoReturn

from .._logging import configure_logging
from ..exceptions import CbfOmplError
from . import cli_commands  # noqa: F401  (registers the built-in subcommands)
from .cli_registry import (
    COMMANDS,
    EXIT_CRASHED,
    EXIT_ERROR,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    PROG,
    Command,
    register,
)

# The registry's names are part of this module's API (tests and plug-ins
# reach them as ``cli.COMMANDS``, ``cli.register``, ``cli.EXIT_ERROR``).
__all__ = [
    "COMMANDS",
    "Command",
    "EXIT_CRASHED",
    "EXIT_ERROR",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_TERMINATED",
    "PROG",
    "build_parser",
    "main",
    "register",
]

_log = logging.getLogger(__name__)


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("cbf-ompl")
    except metadata.PackageNotFoundError:
        import cbf_ompl

        return str(getattr(cbf_ompl, "__version__", "0+unknown"))


class _UsageError(Exception):
    """A usage error of the command line (argparse's), carrying the parser that found it."""

    def __init__(self, prog: str, message: str) -> None:
        super().__init__(message)
        self.prog = prog
        self.message = message


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (no usage block), like every other error."""

    def error(self, message: str) -> NoReturn:
        # argparse prints the whole usage block and exits; the README
        # promises one "cbf-ompl: error:" line, so main prints it.
        raise _UsageError(self.prog, message)


def _add_verbosity_options(parser: argparse.ArgumentParser, *, suppress: bool) -> None:
    # The same options are accepted before and after the subcommand. On the
    # sub-parsers the defaults are suppressed, so an option given only before
    # the subcommand is not reset by the sub-parser.
    default_verbose: Any = argparse.SUPPRESS if suppress else 0
    default_quiet: Any = argparse.SUPPRESS if suppress else False
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=default_verbose,
        help="log more: -v for progress (INFO), -vv for debugging (DEBUG, with tracebacks)",
    )
    group.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=default_quiet,
        help="log errors only (the command's own output is still printed)",
    )


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser from :data:`COMMANDS`.

    Returns
    -------
    argparse.ArgumentParser
        A parser whose namespace has ``command`` (the subcommand's name),
        ``verbose`` (a count), ``quiet`` and the subcommand's own options.
    """
    parser = _Parser(
        prog=PROG,
        description=(
            "CBF-RRT* and Adaptive CBF-RRT* motion planning on OMPL: every tree "
            "edge is dynamically feasible and collision-free by construction."
        ),
        epilog=(
            "exit codes: 0 success, 2 usage or input error, 3 bench with crashed runs, "
            "130 interrupted (SIGINT), 143 stopped (SIGTERM)"
        ),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    _add_verbosity_options(parser, suppress=False)
    subparsers = parser.add_subparsers(
        dest="command",
        metavar="COMMAND",
        required=True,
        title="commands",
    )
    for command in COMMANDS.values():
        sub = subparsers.add_parser(
            command.name,
            help=command.help,
            description=command.description or command.help,
        )
        _add_verbosity_options(sub, suppress=True)
        command.add_arguments(sub)
    return parser


def _exit_code(code: object) -> int:
    """Turn a :class:`SystemExit` code into an int, as the interpreter would."""
    if code is None:
        return EXIT_OK
    if isinstance(code, int):
        return code
    # A string code is printed by the interpreter and means failure.
    print(code, file=sys.stderr)
    return 1


def _error_line(message: str) -> None:
    one_line = " ".join(message.split()) or "unknown error"
    print(f"{PROG}: error: {one_line}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv
        The arguments after the program name; ``None`` reads ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit code: ``0`` on success, ``2`` for a usage error or a
        :class:`CbfOmplError`, ``130`` when interrupted.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except SystemExit as exc:  # --help and --version
        return _exit_code(exc.code)
    except _UsageError as exc:
        _error_line(f"{exc.message} (see '{exc.prog} --help')")
        return EXIT_ERROR

    verbosity = -1 if args.quiet else int(args.verbose)
    try:
        configure_logging(verbosity)
        _log.debug("running %r with %r", args.command, vars(args))
        return COMMANDS[args.command].run(args)
    except CbfOmplError as exc:
        if verbosity >= 2:
            traceback.print_exc()
        _error_line(str(exc))
        return EXIT_ERROR
    except OSError as exc:
        # An I/O failure the command did not anticipate (disk full, a path
        # that vanished): still one line, never a traceback.
        if verbosity >= 2:
            traceback.print_exc()
        _error_line(f"{type(exc).__name__}: {exc}")
        return EXIT_ERROR
    except KeyboardInterrupt as exc:
        # Ctrl-C, or cbf_ompl.exceptions.Interrupted (SIGINT or SIGTERM)
        # carrying one line on what was saved.
        if verbosity >= 2:
            traceback.print_exc()
        print(f"{PROG}: {getattr(exc, 'message', '') or 'interrupted'}", file=sys.stderr)
        return 128 + int(getattr(exc, "signum", signal.SIGINT))


