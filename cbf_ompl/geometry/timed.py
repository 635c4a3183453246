r"""A scene's free space in time: the numpy math of moving obstacles.

A :class:`~cbf_ompl.geometry.scene.Scene` with :attr:`~cbf_ompl.geometry.scene.Scene.motions`
has obstacles that translate by :math:`o_i(t)`
(:class:`~cbf_ompl.geometry.motion.Motion`). Its barriers at a time are

.. math:: h_i(p, t) = h_{0,i}(p - o_i(t)),

:math:`h_{0,i}` the obstacle's barrier at its :math:`t = 0` place (the
scene's own barrier column, inflated as the scene inflates it); static
obstacles, a map's cover circles and the bounds are the scene's barriers
unchanged. :func:`timed_barriers` builds that stack
(:class:`~cbf_ompl.geometry.barriers.timed_set.TimedBarrierSet`, whose module
states the segment rule: the chord is linear in time, the chord relative to
an obstacle is straight within each piece of its motion, steps are split at
knots, each piece gets the shape's exact segment minimum).

The questions, each batched over ``N`` rows with times ``(N,)`` (or a scalar):

- :func:`barrier_values_at`: every barrier's value, ``(N, K)``;
- :func:`point_free_at`: obstacles above the strict floor, bounds at or
  above 0 (and clear of a map's grid), ``(N,)``;
- :func:`segment_free_at`: the whole step ``(p0, t0) -> (p1, t1)`` is free,
  exactly (no sampling), ``(N,)``;
- :func:`min_clearance_at`: the smallest barrier value, ``(N,)``.

On a scene where nothing moves they are the static questions
(:meth:`Scene.is_free <cbf_ompl.geometry.scene.Scene.is_free>`,
:meth:`Scene.segment_free <cbf_ompl.geometry.scene.Scene.segment_free>`,
:meth:`Scene.min_barrier <cbf_ompl.geometry.scene.Scene.min_barrier>`) at
any time. Plain numpy: the readable reference of the core's
``NativeScene.point_free_at`` / ``segment_free_at``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .barriers.base import as_points
from .barriers.timed_set import TimedBarrierSet
from .motion import Motion

__all__ = [
    "barrier_values_at",
    "column_motions",
    "min_clearance_at",
    "point_free_at",
    "segment_free_at",
    "segment_minimum_at",
    "timed_barriers",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# A scene is frozen, so its timed stack is built once and kept on it (hashing a
# scene, for a dictionary, would cost as much as its obstacles on every query).
_ATTR = "_timed_barrier_set"


def column_motions(scene: Any) -> tuple[Motion | None, ...]:
    """One ``Motion | None`` per column of ``scene.barriers()`` (empty when nothing moves).

    The columns are the scene's: obstacles grouped by shape in slot order
    (a map's cover circles after the ellipse family's file obstacles), then
    the bounds' half-planes.
    """
    if not scene.is_moving:
        return ()
    out: list[Motion | None] = []
    for _, bar, index in scene._shape_barriers:
        if not bar.num_barriers:
            continue
        # Columns past the file obstacles are a map's cover circles: static.
        out.extend(scene.motion(index[k]) if k < len(index) else None for k in range(bar.num_barriers))
    out.extend([None] * scene.bounds_barrier().num_barriers)
    return tuple(out)


def timed_barriers(scene: Any) -> TimedBarrierSet:
    """The scene's barriers in time (:class:`TimedBarrierSet`), built once per scene."""
    timed = getattr(scene, "__dict__", {}).get(_ATTR)
    if timed is None:
        timed = TimedBarrierSet(scene.barriers(), column_motions(scene))
        if hasattr(scene, "__dict__"):
            object.__setattr__(scene, _ATTR, timed)
    return timed


def _points_times(scene: Any, points: ArrayLike, times: ArrayLike) -> tuple[FloatArray, FloatArray]:
    pts = np.ascontiguousarray(as_points(points, scene.dim))
    t = np.asarray(times, dtype=float)
    ts = np.full(len(pts), float(t)) if t.ndim == 0 else t.reshape(-1)
    if ts.shape != (len(pts),):
        raise ValueError(f"times must be a scalar or have shape ({len(pts)},), got {t.shape}")
    return pts, ts


def barrier_values_at(scene: Any, points: ArrayLike, times: ArrayLike) -> FloatArray:
    """Every barrier of ``scene`` at ``(points[i], times[i])``, shape ``(N, K)`` (``scene.barriers()``'s columns)."""
    pts, ts = _points_times(scene, points, times)
    return timed_barriers(scene).compute_barrier_at(pts, ts)


def min_clearance_at(scene: Any, points: ArrayLike, times: ArrayLike) -> FloatArray:
    """The smallest barrier value at each ``(points[i], times[i])``, shape ``(N,)`` (``+inf`` with no barriers)."""
    pts, ts = _points_times(scene, points, times)
    return timed_barriers(scene).min_value_at(pts, ts)


def point_free_at(scene: Any, points: ArrayLike, times: ArrayLike) -> BoolArray:
    """Whether each point is free at its time, shape ``(N,)``.

    Obstacles above the strict floor, bounds at or above 0; on a map scene
    also clear of the (static) grid, as :meth:`Scene.is_free` asks it.
    """
    pts, ts = _points_times(scene, points, times)
    free = timed_barriers(scene).is_safe_at(pts, ts)
    grid = scene.map_free_space()
    if grid is not None:
        free &= grid.points_clear(pts)
    return free


def segment_minimum_at(scene: Any, p0: ArrayLike, t0: ArrayLike, p1: ArrayLike, t1: ArrayLike) -> FloatArray:
    """Exact minimum of every barrier over each step ``(p0, t0) -> (p1, t1)``, shape ``(N, K)``.

    Raises
    ------
    ValueError
        If a step goes back in time (``t1 < t0``) or the shapes disagree.
    """
    a, s0 = _points_times(scene, p0, t0)
    b, s1 = _points_times(scene, p1, t1)
    return timed_barriers(scene).segment_minimum_at(a, s0, b, s1)


def segment_free_at(scene: Any, p0: ArrayLike, t0: ArrayLike, p1: ArrayLike, t1: ArrayLike) -> BoolArray:
    """Whether each whole step ``(p0[i], t0[i]) -> (p1[i], t1[i])`` is free, shape ``(N,)``.

    The chord is straight in space and linear in time; exact per barrier
    (the relative segment of each motion piece, split at knots), not
    sampled; the strict floor as :meth:`Scene.segment_free`. On a map scene
    the robot disc swept along the chord must also miss the grid.

    Raises
    ------
    ValueError
        If a step goes back in time (``t1 < t0``) or the shapes disagree.
    """
    a, s0 = _points_times(scene, p0, t0)
    b, s1 = _points_times(scene, p1, t1)
    if len(a) != len(b):
        raise ValueError(f"p0 and p1 must have the same number of points, got {len(a)} and {len(b)}")
    free = timed_barriers(scene).segment_is_safe_at(a, s0, b, s1)
    grid = scene.map_free_space()
    if grid is not None:
        free &= grid.segments_clear(a, b)
    return free
