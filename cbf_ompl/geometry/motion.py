r"""How an obstacle moves: :class:`Motion`, a piecewise-linear translation in time.

A moving obstacle is a shape whose centre is a function of time; its
orientation and size stay fixed. Every motion the scene format has is one
piecewise-linear law of the *offset* of the centre from its place at
:math:`t = 0`:

.. math::

   o(t) = \begin{cases}
     o_0 & t \le t_0 \\
     o_i + \frac{t - t_i}{t_{i+1} - t_i}(o_{i+1} - o_i) & t_i \le t \le t_{i+1} \\
     o_{M-1} + (t - t_{M-1})\, v_\text{tail} & t \ge t_{M-1}
   \end{cases}

with knot times :math:`t_0 < \dots < t_{M-1}`, knot offsets :math:`o_i` and a
tail velocity :math:`v_\text{tail}`:

- ``velocity = [vx, vy(, vz)]`` (constant velocity from ``center`` at
  :math:`t = 0`): one knot :math:`(0, 0)` and :math:`v_\text{tail} = v`;
- ``path = [[t, x, y(, z)], ...]`` (waypoints, linear in between, held before
  the first and after the last): the knots are the waypoints minus the
  position at :math:`t = 0`, and :math:`v_\text{tail} = 0`.

Between two consecutive knots the obstacle moves on a straight line at
constant speed. That is what makes the safety gate exact for moving
obstacles: over a step in which no knot falls, the robot's chord *relative
to the obstacle* is again a straight segment, so the static segment minimum
and tube bound apply to it unchanged (steps that straddle a knot are split at
it, :meth:`Motion.knots_between`).

The velocity :math:`\dot o(t)` is taken right-continuous (the velocity of the
piece that starts at :math:`t`); the CBF rows use it for
:math:`\partial h / \partial t = -\nabla h \cdot \dot o`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import SceneError

__all__ = ["MOTION_KEYS", "Motion", "parse_motion"]

#: The obstacle keys that make an obstacle move (at most one of them).
MOTION_KEYS: tuple[str, ...] = ("path", "velocity")

FloatArray = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class Motion:
    """The offset :math:`o(t)` of an obstacle's centre from its place at :math:`t = 0`.

    Parameters
    ----------
    times
        Knot times :math:`t_i` [s], strictly increasing, at least one.
    offsets
        Knot offsets :math:`o_i` [m], one ``dim``-tuple per knot.
    tail_velocity
        :math:`v_\\text{tail}` [m/s]: the velocity after the last knot (zero for a ``path``).
    """

    times: tuple[float, ...]
    offsets: tuple[tuple[float, ...], ...]
    tail_velocity: tuple[float, ...]

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        o = np.asarray(self.offsets, dtype=float)
        v = np.asarray(self.tail_velocity, dtype=float)
        if t.ndim != 1 or t.size < 1 or o.shape != (t.size, v.size) or v.size not in (2, 3):
            raise ValueError(f"Motion: times {t.shape}, offsets {o.shape}, tail_velocity {v.shape} do not fit")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(o)) and np.all(np.isfinite(v))):
            raise ValueError("Motion: non-finite knot or velocity")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError(f"Motion: knot times must increase strictly, got {t.tolist()}")

    # ---------------------------------------------------------------- build

    @classmethod
    def constant_velocity(cls, velocity: Sequence[float]) -> Motion:
        """Constant velocity from the centre at :math:`t = 0`."""
        v = tuple(float(x) for x in velocity)
        return cls((0.0,), (tuple(0.0 for _ in v),), v)

    @classmethod
    def waypoints(cls, times: Sequence[float], points: ArrayLike) -> Motion:
        """Absolute waypoints (positions of the centre), held before the first and after the last.

        The offsets are taken from the position at :math:`t = 0`
        (:meth:`origin_of`), which becomes the obstacle's ``center``.
        """
        pts = np.asarray(points, dtype=float)
        origin = cls.origin_of(times, pts)
        return cls(
            tuple(float(x) for x in times),
            tuple(tuple(float(x) for x in row - origin) for row in pts),
            tuple(0.0 for _ in origin),
        )

    @staticmethod
    def origin_of(times: Sequence[float], points: ArrayLike) -> FloatArray:
        """The position of a waypoint path at :math:`t = 0`."""
        t = np.asarray(times, dtype=float)
        pts = np.asarray(points, dtype=float)
        return np.array([np.interp(0.0, t, pts[:, i]) for i in range(pts.shape[1])])

    # ---------------------------------------------------------------- query

    @property
    def dim(self) -> int:
        """Workspace dimension."""
        return len(self.tail_velocity)

    @property
    def is_static(self) -> bool:
        """Whether the offset is zero at every time."""
        return not any(self.tail_velocity) and not any(any(o) for o in self.offsets)

    def offset(self, t: ArrayLike) -> FloatArray:
        """:math:`o(t)`, shape ``(N, dim)`` for ``N`` times (``(dim,)`` for a scalar)."""
        tt = np.asarray(t, dtype=float)
        ts = np.atleast_1d(tt)
        knots = np.asarray(self.times)
        off = np.asarray(self.offsets)
        out = np.empty((ts.size, self.dim))
        for i in range(self.dim):
            out[:, i] = np.interp(ts, knots, off[:, i])
        after = ts > knots[-1]
        if np.any(after):
            out[after] = off[-1] + (ts[after] - knots[-1])[:, None] * np.asarray(self.tail_velocity)
        return out[0] if tt.ndim == 0 else out

    def velocity(self, t: ArrayLike) -> FloatArray:
        """The right-continuous :math:`\\dot o(t)`, shape as :meth:`offset`."""
        tt = np.asarray(t, dtype=float)
        ts = np.atleast_1d(tt)
        knots = np.asarray(self.times)
        off = np.asarray(self.offsets)
        out = np.zeros((ts.size, self.dim))
        piece = np.searchsorted(knots, ts, side="right")  # knots[piece-1] <= t < knots[piece]
        inner = (piece >= 1) & (piece < knots.size)
        if np.any(inner):
            j = piece[inner]
            out[inner] = (off[j] - off[j - 1]) / (knots[j] - knots[j - 1])[:, None]
        out[piece >= knots.size] = np.asarray(self.tail_velocity)
        return out[0] if tt.ndim == 0 else out

    def knots_between(self, t0: float, t1: float) -> FloatArray:
        """The knot times strictly inside ``(t0, t1)``, ascending: where a step must be split."""
        knots = np.asarray(self.times)
        return knots[(knots > t0) & (knots < t1)]

    def max_speed(self) -> float:
        """The largest speed of the centre over all time [m/s]."""
        knots = np.asarray(self.times)
        off = np.asarray(self.offsets)
        speeds = [float(np.linalg.norm(self.tail_velocity))]
        if knots.size > 1:
            speeds.extend(np.linalg.norm(np.diff(off, axis=0), axis=1) / np.diff(knots))
        return max(speeds)

    def native_row(self) -> FloatArray:
        """The flat layout the core's ``Motion<D>::from_row`` reads.

        ``[M, t_0..t_{M-1}, o_0 (dim), ..., o_{M-1} (dim), v_tail (dim)]``.
        """
        return np.concatenate(
            [[float(len(self.times))], np.asarray(self.times), np.asarray(self.offsets).ravel(), self.tail_velocity]
        )

    def to_entry(self, center: Sequence[float]) -> dict[str, Any]:
        """The motion as scene-file keys for an obstacle whose centre at :math:`t = 0` is ``center``."""
        if len(self.times) == 1 and self.times[0] == 0.0 and not any(self.offsets[0]):
            return {"velocity": list(self.tail_velocity)}
        c = np.asarray(center, dtype=float)
        return {"path": [[t, *(c + np.asarray(o)).tolist()] for t, o in zip(self.times, self.offsets, strict=True)]}


def parse_motion(entry: Mapping[str, Any], dim: int, prefix: str) -> tuple[Motion | None, tuple[float, ...] | None]:
    """The motion keys of one obstacle entry: ``(motion, center)``.

    ``center`` is the centre a ``path`` implies (its position at :math:`t = 0`),
    or None. Returns ``(None, None)`` for a static obstacle.

    Raises
    ------
    SceneError
        On ``prefix.velocity`` / ``prefix.path``: both given, wrong lengths,
        non-finite values, waypoint times that do not increase; and on
        ``prefix.center`` when it disagrees with a ``path``.
    """
    given = [k for k in MOTION_KEYS if k in entry]
    if len(given) > 1:
        raise SceneError(f"{prefix}.velocity", entry["velocity"], "give either velocity or path, not both")
    if not given:
        return None, None
    if given[0] == "velocity":
        v = _floats(entry["velocity"], f"{prefix}.velocity", dim, "[vx, vy" + (", vz]" if dim == 3 else "]"))
        return Motion.constant_velocity(v), None
    return _parse_path(entry, dim, prefix)


def _parse_path(entry: Mapping[str, Any], dim: int, prefix: str) -> tuple[Motion, tuple[float, ...]]:
    raw = entry["path"]
    field = f"{prefix}.path"
    if isinstance(raw, (str, bytes, Mapping)) or not isinstance(raw, Sequence) or len(raw) == 0:
        raise SceneError(field, raw, "expected a non-empty array of waypoints [t, x, y" + (", z]" if dim == 3 else "]"))
    rows = [
        _floats(w, f"{field}[{i}]", dim + 1, "[t, x, y" + (", z]" if dim == 3 else "]")) for i, w in enumerate(raw)
    ]
    times = [r[0] for r in rows]
    for i in range(1, len(times)):
        if not times[i] > times[i - 1]:
            raise SceneError(f"{field}[{i}]", list(rows[i]), f"waypoint times must increase; {times[i]} follows {times[i - 1]}")
    points = np.array([r[1:] for r in rows])
    origin = tuple(float(x) for x in Motion.origin_of(times, points))
    if "center" in entry:
        given = entry["center"]
        ok = isinstance(given, Sequence) and not isinstance(given, (str, bytes)) and len(given) == dim
        if not ok or not all(_close(float(g), o) for g, o in zip(given, origin, strict=True)):
            raise SceneError(f"{prefix}.center", given, f"disagrees with the path's position at t = 0, {list(origin)}; leave it out")
    return Motion.waypoints(times, points), origin


def _floats(value: Any, field: str, n: int, shape: str) -> tuple[float, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence) or len(value) != n:
        raise SceneError(field, value, f"expected {shape} ({n} numbers)")
    out = []
    for x in value:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise SceneError(field, value, "expected finite numbers")
        out.append(float(x))
    return tuple(out)


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))
