"""The native core's view of a barrier set: its rows, and the core's free-space checks built from them.

:func:`barrier_rows` gives the ``{slot name: (K, P) rows}`` dictionary the
core's ``make_scene<D>`` reads (``native/src/bind_scene.hpp``), the same for
the steering objects and for :func:`native_scene`, whose object answers
``is_free(points)`` / ``segment_free(p0, p1)`` (arrays in, arrays out) and
``point_free(p)`` / ``segment_free_one(p0, p1)`` (one point or segment, for
OMPL's per-state callbacks). So OMPL's validity checker, the motion
validator and the steering gate decide with the same C++ arithmetic.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..native import _core
from .barriers import BarrierSet
from .shapes import SHAPE_SLOTS

__all__ = ["barrier_rows", "native_scene"]

_SCENES = {2: _core.NativeScene2D, 3: _core.NativeScene3D}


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
    """The core's free-space checks of ``barriers`` (``NativeScene2D``/``3D``), or None if one is not native."""
    rows = barrier_rows(barriers)
    if rows is None:
        return None
    return _SCENES[barriers.dim](rows)
