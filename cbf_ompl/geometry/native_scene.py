"""The native core's view of a barrier set: its rows, and the core's free-space checks built from them.

:func:`barrier_rows` gives the ``{slot name: (K, P) rows}`` dictionary the
core's ``make_scene<D>`` reads (``native/src/bind_scene.hpp``), the same for
the steering objects and for :func:`native_scene`, whose object answers
``is_free(points)`` / ``segment_free(p0, p1)`` (arrays in, arrays out) and
``point_free(p)`` / ``segment_free_one(p0, p1)`` (one point or segment, for
OMPL's per-state callbacks). So OMPL's validity checker, the motion
validator and the steering gate decide with the same C++ arithmetic.

**Moving obstacles** (issue 25). A moving scene's barriers carry their
obstacles' motions: :class:`~cbf_ompl.geometry.scene.Scene` attaches them to
its own barrier objects when it is built (:func:`attach_scene_motions`), and
:func:`barrier_motions` reads them back for any barrier set made of those
objects, in the layout the core's ``add_motions<D>`` reads
(``native/src/bind_scene.hpp``): ``{slot name: [(row index, Motion.native_row()),
...]}``, the row index counting that slot's rows as :func:`barrier_rows` stacks
them. :func:`native_scene` and the steering core
(:func:`cbf_ompl.native.steering.native_core`) always pass them, so a native
scene or steerer built from a moving scene's barriers cannot be static by
mistake; its time-less checks (``is_free``, ``segment_free``, ``point_free``,
``segment_free_one``) raise ``ValueError``, and the timed ones answer:
``point_free_at(p, t)``, ``is_free_at(points, times)``,
``segment_free_at(p0, t0, p1, t1)`` (one space-time segment, straight in
space and linear in time; exact) and ``segments_free_at(p0, t0, p1, t1)``
(arrays). The barrier of a moving obstacle at time ``t`` is its ``t = 0``
barrier at ``p - o(t)``.
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING, Any

import numpy as np

from ..native import _core
from .barriers import BarrierSet
from .barriers.base import Barrier
from .shapes import SHAPE_SLOTS

if TYPE_CHECKING:
    from .scene import Scene

__all__ = ["attach_scene_motions", "barrier_motions", "barrier_rows", "native_scene"]

_SCENES = {2: _core.NativeScene2D, 3: _core.NativeScene3D}

#: Motions per barrier object: id -> (weak reference, [(column, motion row)]);
#: an entry goes with its barrier (weakref.finalize).
_MOTIONS: dict[int, tuple[weakref.ref[Barrier], list[tuple[int, np.ndarray]]]] = {}

MotionRows = dict[str, list[tuple[int, np.ndarray]]]


def attach_scene_motions(scene: Scene) -> None:
    """Attach a moving scene's motions to its obstacle barriers (per column), so that they travel with them.

    Column ``k`` of the barrier of shape slot ``s`` is obstacle
    ``scene.obstacle_index(s, k)`` (None for a map's cover circle, which never
    moves). A static scene attaches nothing.
    """
    if not scene.is_moving:
        return
    for bar in scene.obstacle_barriers():
        slot = bar.native_name
        cols = []
        for k in range(bar.num_barriers):
            i = scene.obstacle_index(slot, k)
            m = None if i is None else scene.motion(i)
            if m is not None:
                cols.append((k, np.ascontiguousarray(m.native_row(), dtype=float)))
        if cols:
            key = id(bar)
            _MOTIONS[key] = (weakref.ref(bar), cols)
            weakref.finalize(bar, _MOTIONS.pop, key, None)


def _motions_of(bar: Barrier) -> list[tuple[int, np.ndarray]]:
    entry = _MOTIONS.get(id(bar))
    return entry[1] if entry is not None and entry[0]() is bar else []


def barrier_motions(barriers: BarrierSet) -> MotionRows | None:
    """The motions of a barrier set's moving barriers as the core reads them, or None if none moves.

    ``{slot name: [(row index, motion row), ...]}``, the row index into that
    slot's rows of :func:`barrier_rows` (the slot's barriers concatenated in
    the set's order).
    """
    out: MotionRows = {}
    seen: dict[str, int] = {}
    for b in barriers.barriers:
        name = b.native_name
        base = seen.get(name, 0)
        for k, row in _motions_of(b):
            out.setdefault(name, []).append((base + k, row))
        seen[name] = base + b.num_barriers
    return out or None


def barrier_rows(barriers: BarrierSet) -> dict[str, np.ndarray] | None:
    """The barriers as the core reads them, ``{slot name: (K, P) rows}``, or None if one is not native.

    Barriers of one slot are concatenated in the set's order; the core stacks
    the slots in :data:`~cbf_ompl.geometry.shapes.SHAPE_SLOTS` order (a
    scene's own order).
    """
    if type(barriers) is not BarrierSet:
        return None
    parts: dict[str, list[np.ndarray]] = {}
    for b in barriers.barriers:
        name = b.native_name
        # Only the class that declares the slot: a subclass (which does not
        # declare it again) may override methods the core does not see.
        if name not in SHAPE_SLOTS or "native_name" not in type(b).__dict__:
            return None
        parts.setdefault(name, []).append(b.native_rows())
    return {name: np.ascontiguousarray(np.concatenate(rows), dtype=float) for name, rows in parts.items()}


def native_scene(barriers: BarrierSet) -> Any | None:
    """The core's free-space checks of ``barriers`` (``NativeScene2D``/``3D``), or None if one is not native.

    With the barriers' motions (:func:`barrier_motions`), if any.
    """
    rows = barrier_rows(barriers)
    if rows is None:
        return None
    return _SCENES[barriers.dim](rows, barrier_motions(barriers))
