r"""Barrier functions of the robot's reference point, one module per shape.

- :mod:`~cbf_ompl.geometry.barriers.base`: :class:`Barrier` (what a shape
  supplies), :data:`STRICT_FLOOR`, :class:`GradientTerms`;
- :mod:`~cbf_ompl.geometry.barriers.ellipse`: :class:`EllipseBarrier`
  (the paper's obstacles, eq. (11));
- :mod:`~cbf_ompl.geometry.barriers.half_plane`: :class:`HalfPlaneBarrier`
  (the workspace bounds);
- :mod:`~cbf_ompl.geometry.barriers.barrier_set`: :class:`BarrierSet`, the
  stack the safety gate queries.
"""

from .barrier_set import BarrierSet
from .base import STRICT_FLOOR, Barrier, GradientTerms
from .ellipse import EllipseBarrier
from .half_plane import HalfPlaneBarrier

__all__ = [
    "STRICT_FLOOR",
    "Barrier",
    "BarrierSet",
    "EllipseBarrier",
    "GradientTerms",
    "HalfPlaneBarrier",
]
