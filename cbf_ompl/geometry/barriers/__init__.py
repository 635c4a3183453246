"""Barrier functions of the robot's reference point (split into one module per shape next)."""

from .barrier_set import STRICT_FLOOR, Barrier, BarrierSet, EllipseBarrier, GradientTerms, HalfPlaneBarrier

__all__ = [
    "STRICT_FLOOR",
    "Barrier",
    "BarrierSet",
    "EllipseBarrier",
    "GradientTerms",
    "HalfPlaneBarrier",
]
