r"""Barrier functions of the robot's reference point, and their stack.

- :mod:`~cbf_ompl.geometry.barriers.base`: :class:`Barrier` (what a shape
  supplies), :data:`STRICT_FLOOR`, :class:`GradientTerms`;
- :mod:`~cbf_ompl.geometry.barriers.half_plane`: :class:`HalfPlaneBarrier`
  (the workspace bounds);
- :mod:`~cbf_ompl.geometry.barriers.barrier_set`: :class:`BarrierSet`, the
  stack the safety gate queries;
- :mod:`~cbf_ompl.geometry.barriers.timed_set`: :class:`TimedBarrierSet`,
  the stack in time (moving obstacles: :math:`h_0(p - o(t))`, the gate on
  relative chords split at the motions' knots).

The obstacle shapes' barriers live with their shapes, one module each, in
:mod:`cbf_ompl.geometry.shapes` (e.g.
:class:`~cbf_ompl.geometry.shapes.ellipse.EllipseBarrier`).
"""

from .barrier_set import BarrierSet
from .base import STRICT_FLOOR, Barrier, GradientTerms
from .half_plane import HalfPlaneBarrier
from .timed_set import TimedBarrierSet

__all__ = [
    "STRICT_FLOOR",
    "Barrier",
    "BarrierSet",
    "GradientTerms",
    "HalfPlaneBarrier",
    "TimedBarrierSet",
]
