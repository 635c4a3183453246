"""Logging set-up for the command line.

The library itself only creates loggers (``logging.getLogger(__name__)``) and
never installs handlers; an application decides where records go. The CLI calls
:func:`configure_logging` once per invocation, which installs one stderr
handler on the ``cbf_ompl`` logger and sets OMPL's own C++ log level to match.
"""

from __future__ import annotations

import logging
import sys

__all__ = [
    "LOGGER_NAME",
    "configure_logging",
    "python_log_level",
]

#: Name of the package's root logger; every module logs below it.
LOGGER_NAME = "cbf_ompl"

_FORMAT = "cbf-ompl: %(levelname)s: %(name)s: %(message)s"

# Marks the handler this module installed, so a second call replaces it
# instead of stacking a duplicate (the CLI's main() may run many times in one
# process, e.g. under pytest).
_HANDLER_ATTR = "_cbf_ompl_cli_handler"


def python_log_level(verbosity: int) -> int:
    """Map a CLI verbosity to a :mod:`logging` level.

    Parameters
    ----------
    verbosity
        ``-1`` for ``--quiet``, ``0`` by default, ``1`` for ``-v``, ``2`` or
        more for ``-vv``.

    Returns
    -------
    int
        ``ERROR``, ``WARNING``, ``INFO`` or ``DEBUG``.
    """
    if verbosity < 0:
        return logging.ERROR
    if verbosity == 0:
        return logging.WARNING
    if verbosity == 1:
        return logging.INFO
    return logging.DEBUG


def _set_ompl_log_level(verbosity: int) -> None:
    """Set OMPL's C++ log level (``ompl.util.setLogLevel``) for a verbosity.

    OMPL's default level is ``LOG_DEBUG``, which floods the terminal with
    planner chatter; the CLI lowers it to ``LOG_WARN`` unless asked otherwise.
    """
    from ompl import util as ou

    if verbosity < 0:
        level = ou.LOG_ERROR
    elif verbosity == 0:
        level = ou.LOG_WARN
    elif verbosity == 1:
        level = ou.LOG_INFO
    else:
        level = ou.LOG_DEBUG
    ou.setLogLevel(level)


def configure_logging(verbosity: int) -> None:
    """Route ``cbf_ompl`` log records to stderr and set OMPL's log level.

    Parameters
    ----------
    verbosity
        ``-1`` (``--quiet``): errors only, OMPL at ``LOG_ERROR``.
        ``0`` (default): warnings, OMPL at ``LOG_WARN``.
        ``1`` (``-v``): info, OMPL at ``LOG_INFO``.
        ``2`` or more (``-vv``): debug, OMPL at ``LOG_DEBUG``.

    Notes
    -----
    Calling it again replaces the handler installed by the previous call, so
    the handler always writes to the current ``sys.stderr``.
    """
    logger = logging.getLogger(LOGGER_NAME)
    for old in list(logger.handlers):
        if getattr(old, _HANDLER_ATTR, False):
            logger.removeHandler(old)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(_FORMAT))
    setattr(handler, _HANDLER_ATTR, True)
    logger.addHandler(handler)
    logger.setLevel(python_log_level(verbosity))
    _set_ompl_log_level(verbosity)
