r"""Barrier functions of the robot's reference point, and their stack.

- :mod:`~cbf_ompl.geometry.barriers.base`: :class:`Barrier` (what a shape
  supplies), :data:`STRICT_FLOOR`, :class:`GradientTerms`;
- :mod:`~cbf_ompl.geometry.barriers.half_plane`: :class:`HalfPlaneBarrier`
  (the workspace bounds);
- :mod:`~cbf_ompl.geometry.barriers.barrier_set`: :class:`BarrierSet`, the
  stack the safety gate queries.

The obstacle shapes' barriers live with their shapes, one module each, in
:mod:`cbf_ompl.geometry.shapes` (e.g.
:class:`~cbf_ompl.geometry.shapes.ellipse.EllipseBarrier`).
"""

from .barrier_set import BarrierSet
from .base import STRICT_FLOOR, Barrier, GradientTerms
from .half_plane import HalfPlaneBarrier

__all__ = [
    "STRICT_FLOOR",
    "Barrier",
    "BarrierSet",
    "GradientTerms",
    "HalfPlaneBarrier",
]
