"""The free-space queries of the OMPL edge: one point, one straight segment of the reference point.

The validity checker and the exact motion validator the setups install ask
these millions of times per stock-planner run. Two implementations, chosen
per scene by :func:`free_space_queries`:

- **planar ellipses** (a 2-D scene whose obstacles are all circles and
  ellipses, with or without a map): the scene's own scalar Python closed
  forms (:meth:`~cbf_ompl.geometry.scene.Scene.validity_checker`, and the
  motion validator's segment minimum), about 4 µs a segment, equal to the
  batched numpy tests bit for bit;
- **every other scene** (3-D, boxes, cylinders): the native core's
  ``FreeSpace`` / ``FreeSpace3D`` (``native/src/bind_free_space.cpp``) over
  the scene's barrier rows, the same shape headers the steering gate
  evaluates, so a state the core's planner returns is free for the checker
  by the same arithmetic. A scene with a barrier the core does not have
  falls back to the batched numpy :meth:`~cbf_ompl.geometry.scene.Scene.is_free`
  and :meth:`~cbf_ompl.geometry.scene.Scene.segment_free` for one point.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..geometry.scene import Scene
from ..geometry.shapes.ellipse import EllipseBarrier
from ..native import _core
from ..native.steering import barrier_rows

__all__ = [
    "FreeSpaceQueries",
    "free_space_queries",
    "planar_ellipses",
]

PointTest = Callable[[Sequence[float]], bool]
SegmentTest = Callable[[Sequence[float], Sequence[float]], bool]


def planar_ellipses(scene: Scene) -> bool:
    """Whether the scene is 2-D with only the ellipse family's obstacles (the scalar Python closed forms apply)."""
    bar = scene.obstacle_barrier()
    others = [b for b in scene.obstacle_barriers() if b is not bar and b.num_barriers]
    return scene.dim == 2 and isinstance(bar, EllipseBarrier) and not others


class FreeSpaceQueries:
    """``point_free(p)`` and ``segment_free(p0, p1)`` for reference points given as ``D`` floats.

    Attributes
    ----------
    native
        Whether the core's ``FreeSpace`` answers (else the batched numpy tests).
    """

    def __init__(self, scene: Scene) -> None:
        rows = None if scene.map is not None else barrier_rows(scene.barriers())
        self.native = rows is not None
        if rows is not None:
            core = (_core.FreeSpace3D if scene.dim == 3 else _core.FreeSpace)(rows)
            self.point_free: PointTest = core.point_free
            self.segment_free: SegmentTest = core.segment_free
        else:
            self.point_free = lambda p: bool(scene.is_free(np.asarray(p, dtype=float)[None, :])[0])
            self.segment_free = lambda a, b: bool(
                scene.segment_free(np.asarray(a, dtype=float)[None, :], np.asarray(b, dtype=float)[None, :])[0]
            )


def free_space_queries(scene: Scene) -> FreeSpaceQueries:
    """The queries for a scene that is not :func:`planar_ellipses` (see the module docstring)."""
    return FreeSpaceQueries(scene)
