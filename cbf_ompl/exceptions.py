"""The library's exception hierarchy.

Every error the library raises on purpose derives from :class:`CbfOmplError`,
so a caller (and the CLI) can catch one class. Each error names the offending
field and value in its message; errors that wrap a backend's exception chain
it with ``raise ... from e``.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "BackendError",
    "CbfOmplError",
    "Interrupted",
    "ParameterError",
    "SceneError",
]


def _describe(field: str, value: Any, reason: str) -> str:
    return f"{field} = {value!r}: {reason}"


class CbfOmplError(Exception):
    """Base class of every error raised by cbf-ompl on purpose."""


class ParameterError(CbfOmplError, ValueError):
    """A robot, steering, QP or planner parameter is invalid.

    Parameters
    ----------
    field
        Name of the parameter, e.g. ``"v_max"``.
    value
        The rejected value.
    reason
        What is wrong with it and what would be accepted.
    """

    def __init__(self, field: str, value: Any, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(_describe(field, value, reason))


class SceneError(CbfOmplError, ValueError):
    """A scene (file or object) is malformed or inconsistent.

    Parameters
    ----------
    field
        Dotted key of the offending entry, e.g. ``"obstacles[2].radius"``.
    value
        The rejected value (``None`` when the key is missing).
    reason
        What is wrong.
    source
        The file the scene came from, if any.
    line
        1-based line of a syntax error, if known.
    """

    def __init__(
        self,
        field: str,
        value: Any,
        reason: str,
        *,
        source: str | None = None,
        line: int | None = None,
    ) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        self.source = source
        self.line = line
        where = ""
        if source is not None:
            where = f"{source}" + (f":{line}" if line is not None else "") + ": "
        super().__init__(where + _describe(field, value, reason))


class BackendError(CbfOmplError, RuntimeError):
    """A QP backend is unknown, not installed, or failed unexpectedly.

    An *infeasible* QP is not an error: it is reported through
    :attr:`cbf_ompl.qp.QPSolution.found`. This error is for a backend that
    cannot be used at all, or that raised something it should not have.
    """


class Interrupted(KeyboardInterrupt):
    """A long run stopped by a signal (SIGINT or SIGTERM), after saving what it had.

    A :class:`KeyboardInterrupt`, so code that stops on Ctrl-C stops on it
    too. The command line exits with ``128 + signum`` and prints
    :attr:`message`.

    Parameters
    ----------
    signum
        The signal, e.g. ``signal.SIGTERM``.
    message
        One line: what was saved and where (empty while nothing is saved yet).
    summary
        What the interrupted call would have returned, as far as it got.
    """

    def __init__(self, signum: int, message: str = "", summary: dict[str, Any] | None = None) -> None:
        self.signum = int(signum)
        self.message = message
        self.summary = summary or {}
        super().__init__(message or f"stopped by signal {self.signum}")
