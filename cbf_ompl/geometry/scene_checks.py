"""Value checks of scene fields, shared by file parsing and direct construction.

Both paths call the same checks, so an error names the same dotted field
(``obstacles[2].radius``, ``bounds[1]``) and value whichever way the scene
was built. Every failure is a :class:`~cbf_ompl.exceptions.SceneError`.
"""

from __future__ import annotations

import math
import numbers
import stat
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import SceneError

__all__ = [
    "START_LENGTHS",
    "as_pair",
    "check_bounds",
    "check_keys",
    "check_name",
    "check_number",
    "check_regular_file",
    "check_sequence",
    "check_start",
    "check_vector",
    "is_number",
    "plain",
]

#: Accepted lengths of a scene's ``start``: the position, or one robot's whole state.
START_LENGTHS = (2, 3, 4)


def is_number(value: Any) -> bool:
    """Whether ``value`` is a real number (not a bool)."""
    # bool is an int subclass, but `radius = true` is a typo, not a radius.
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def check_number(value: Any, field: str) -> float:
    """``value`` as a finite float; otherwise a :class:`SceneError` on ``field``."""
    if not is_number(value):
        raise SceneError(field, value, f"expected a number, got {type(value).__name__}")
    try:
        out = float(value)
    except (OverflowError, ValueError) as e:
        raise SceneError(field, value, "not representable as a float") from e
    if not math.isfinite(out):
        raise SceneError(field, value, "must be finite")
    return out


def check_sequence(value: Any, field: str, lengths: Sequence[int]) -> Sequence[Any]:
    """``value`` as a list or tuple of one of ``lengths`` entries (a 1-D array is accepted)."""
    if isinstance(value, np.ndarray):
        if value.ndim != 1:
            raise SceneError(field, value.tolist(), f"expected a list, got an array of shape {value.shape}")
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise SceneError(field, value, f"expected a list, got {type(value).__name__}")
    if len(value) not in lengths:
        want = " or ".join(str(n) for n in lengths) if len(lengths) <= 2 else f"{lengths[0]} to {lengths[-1]}"
        raise SceneError(field, plain(value), f"expected a list of length {want}, got length {len(value)}")
    return value


def check_vector(value: Any, field: str, lengths: Sequence[int]) -> tuple[float, ...]:
    """``value`` as a tuple of finite floats of one of ``lengths`` entries; entries are named ``field[i]``."""
    seq = check_sequence(value, field, lengths)
    return tuple(check_number(v, f"{field}[{i}]") for i, v in enumerate(seq))


def plain(value: Any) -> Any:
    """Value for an error message: tuples and arrays shown as lists."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def check_keys(entry: Mapping[str, Any], prefix: str, required: Sequence[str], optional: Sequence[str]) -> None:
    """Every key of ``entry`` is allowed and every required one present; fields are named ``prefix.key``."""
    allowed = set(required) | set(optional)
    for key in entry:
        if key not in allowed:
            field = f"{prefix}.{key}" if prefix else str(key)
            raise SceneError(field, entry[key], f"unknown key; allowed keys are {sorted(allowed)}")
    for key in required:
        if key not in entry:
            field = f"{prefix}.{key}" if prefix else key
            raise SceneError(field, None, "missing required key")


def as_pair(value: ArrayLike, field: str) -> tuple[float, float]:
    """``value`` as a pair (entries unchecked: the dataclass that receives it checks them)."""
    seq = check_sequence(value, field, (2,))
    return (seq[0], seq[1])


def check_bounds(value: Any) -> tuple[tuple[float, float], ...]:
    """A scene's ``bounds``: 2 or 3 ranges ``(lo, hi)`` (x, y[, z]) with ``lo < hi`` and a finite squared width."""
    rows = check_sequence(value, "bounds", (2, 3))
    bounds = []
    for i, row in enumerate(rows):
        lo, hi = check_vector(row, f"bounds[{i}]", (2,))
        if not lo < hi:
            raise SceneError(f"bounds[{i}]", [lo, hi], "lower bound must be strictly below upper bound")
        width = hi - lo
        # Sampling, distances and path lengths all work with the width;
        # a width whose square overflows cannot be a state-space bound.
        if not math.isfinite(width * width):
            raise SceneError(f"bounds[{i}]", [lo, hi], "too large for the state space: the squared width overflows a float")
        bounds.append((lo, hi))
    return tuple(bounds)


def check_start(
    start: Any, start_yaw: Any, start_velocity: Any, dim: int = 2
) -> tuple[tuple[float, ...], float | None, tuple[float, ...] | None]:
    """A ``dim``-D scene's ``start``, ``start_yaw`` and ``start_velocity``, which must not give the yaw or velocity twice.

    ``start`` has ``dim`` entries (in 2-D also the legacy whole states of 3
    or 4 entries); ``start_velocity`` has ``dim``.
    """
    values = check_vector(start, "start", START_LENGTHS if dim == 2 else (dim,))
    yaw = None if start_yaw is None else check_number(start_yaw, "start_yaw")
    velocity = None if start_velocity is None else check_vector(start_velocity, "start_velocity", (dim,))
    if dim != 2:
        return values, yaw, velocity
    if yaw is not None and len(values) == 3:
        reason = "the start already has a yaw (its third entry, in rad); give one of the two"
        raise SceneError("start_yaw", yaw, reason)
    if velocity is not None and len(values) == 4:
        reason = "the start already has a velocity (its last two entries); give one of the two"
        raise SceneError("start_velocity", list(velocity), reason)
    return values, yaw, None if velocity is None else (velocity[0], velocity[1])


def check_name(name: Any) -> None:
    """A scene's ``name``: a string encodable as UTF-8."""
    if not isinstance(name, str):
        raise SceneError("name", name, f"expected a string, got {type(name).__name__}")
    try:
        name.encode("utf-8")
    except UnicodeEncodeError as e:
        raise SceneError("name", name, "not encodable as UTF-8") from e


def check_regular_file(field: str, path: Path, what: str = "file", *, source: str | None = None) -> None:
    """Refuse a path that is missing or not a regular file, before it is opened.

    Opening a FIFO blocks until a writer comes, and a device or socket is
    no scene: each is refused by its kind, without opening it.

    Raises
    ------
    SceneError
        On ``field``, naming the path and what it is.
    """
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise SceneError(field, str(path), f"no such {what}", source=source) from None
    except OSError as e:
        raise SceneError(field, str(path), f"cannot read the {what}: {e.strerror or e}", source=source) from e
    if stat.S_ISREG(mode):
        return
    kind = (
        "a directory" if stat.S_ISDIR(mode)
        else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
        else "a socket" if stat.S_ISSOCK(mode)
        else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
        else "a special file"
    )
    raise SceneError(field, str(path), f"is {kind}, not a regular {what}", source=source)
