r"""The barrier base class: a batch of scalar functions of the reference point.

A barrier is a batch of :math:`K` scalar functions :math:`h_k(p)` of the
reference point :math:`p \in \mathbb{R}^D` (:math:`D` = 2 or 3, the
workspace dimension) whose safe set is
:math:`\{p : h_k(p) \ge 0\}` (or :math:`h_k(p) > \epsilon` for a *strict*
barrier, :data:`STRICT_FLOOR`). Every
method is batched over :math:`N` points, so a planner evaluates all
obstacles at all states of a lockstep batch in one call.

A shape subclasses :class:`Barrier` and supplies its value, gradient,
Hessian (what relative degree 2 needs) and exact segment minimum; a closed-form
tube bound and interior minimum are optional refinements (the defaults are
correct, and conservative). The built-in shapes are
:class:`~cbf_ompl.geometry.shapes.ellipse.EllipseBarrier` (one module per
shape in :mod:`cbf_ompl.geometry.shapes`) and
:class:`~cbf_ompl.geometry.barriers.half_plane.HalfPlaneBarrier`;
:class:`~cbf_ompl.geometry.barriers.barrier_set.BarrierSet` stacks barriers
for the safety gate.

**The strict floor.** A strict barrier counts as satisfied only above
:data:`STRICT_FLOOR` (1e-9), not merely above zero. A planner can press a
robot against an obstacle for hundreds of steps; the CBF lets ``h`` decay
geometrically, and a soak run ended a path at ``h = 2.2e-16`` (seed
1408925986, ``clutter``, unicycle). That is outside the obstacle in this
module's arithmetic but on its boundary (clearance 0) in any other
evaluation, such as :func:`cbf_ompl.app.verify.verify_path`'s. With the floor
every accepted state is at least ~1e-9 / ``|grad h|`` metres clear, far beyond
the rounding of any evaluation, so an independent check agrees.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "STRICT_FLOOR",
    "Barrier",
    "FloatArray",
    "GradientTerms",
    "as_points",
    "norm_last",
]

FloatArray = NDArray[np.float64]

#: A strict barrier's value must exceed this (not just zero) for a point or segment to be safe.
STRICT_FLOOR = 1e-9


class GradientTerms(NamedTuple):
    r"""Stacked barrier gradients at a batch of points, with their norms.

    Computed once per lockstep step
    (:meth:`~cbf_ompl.geometry.barriers.barrier_set.BarrierSet.gradient_terms`) and
    shared by the HOCBF rows and the safety gate's tube bound, which both
    need :math:`\nabla h` at the same states.
    """

    #: :math:`\nabla h_k(p_i)`, shape ``(N, K, D)``.
    grad: FloatArray
    #: :math:`\|\nabla h\|`, shape ``(N, K)``, evaluated exactly as :meth:`Barrier.tube_lower_bound` does.
    norm: FloatArray

    def rows(self, index: ArrayLike) -> GradientTerms:
        """The terms of some points (rows) only."""
        return GradientTerms(self.grad[index], self.norm[index])


def as_points(p: ArrayLike, dim: int | None = None) -> FloatArray:
    """``p`` as an ``(N, D)`` float array (one point ``(D,)`` becomes ``(1, D)``).

    ``dim`` is the workspace dimension the caller expects; None accepts 2 or 3.
    """
    arr = np.asarray(p, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    dims = (2, 3) if dim is None else (dim,)
    if arr.ndim != 2 or arr.shape[1] not in dims:
        want = "D" if dim is None else str(dim)
        raise ValueError(f"points must have shape (N, {want}), got {arr.shape}")
    return arr


def norm_last(v: FloatArray) -> FloatArray:
    """Euclidean norm over the last axis, as an explicit left-to-right sum of squares.

    Written out (not ``np.linalg.norm``, whose summation order is not
    specified) so the value is the native core's ``norm<D>`` expression.
    """
    s = v[..., 0] * v[..., 0]
    for i in range(1, v.shape[-1]):
        s = s + v[..., i] * v[..., i]
    return np.sqrt(s)


class Barrier(ABC):
    """A batch of barrier functions :math:`h_k(p)`, :math:`k = 1..K`.

    Subclasses implement the value, gradient and Hessian (the Hessian is
    what relative degree 2 needs: :math:`L_f^2 h = v^\\top \\nabla^2 h\\, v`
    for a double integrator) and the exact minimum along a segment.
    """

    #: Whether the safe set is ``h > 0`` (True) or ``h >= 0`` (False).
    strict: bool = False
    #: Name of the native core's shape slot that evaluates this barrier
    #: (``native/src/shapes/<name>.hpp``), or None for a Python-only barrier.
    native_name: str | None = None
    #: Whether :math:`h` can be smaller inside a segment than at both ends
    #: (False for affine barriers, whose minimum is always at an end).
    has_interior_minimum: bool = True

    @property
    @abstractmethod
    def num_barriers(self) -> int:
        """Number :math:`K` of scalar barriers in this batch."""

    @abstractmethod
    def compute_barrier(self, p: ArrayLike) -> FloatArray:
        """Values :math:`h_k(p_i)`, shape ``(N, K)``."""

    @abstractmethod
    def compute_gradient(self, p: ArrayLike) -> FloatArray:
        """Gradients :math:`\\nabla h_k(p_i)`, shape ``(N, K, D)``."""

    @abstractmethod
    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        """Hessians :math:`\\nabla^2 h_k(p_i)`, shape ``(N, K, D, D)``."""

    @abstractmethod
    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        """Exact :math:`\\min_{s \\in [0, 1]} h_k(p_0 + s (p_1 - p_0))`, shape ``(N, K)``."""

    def native_rows(self) -> FloatArray:
        """The parameters, one ``(K, P)`` row per barrier, in the layout the native shape's ``from_row`` reads.

        Raises
        ------
        NotImplementedError
            For a barrier the native core has no shape for (the steering
            then keeps the numpy reference path).
        """
        raise NotImplementedError(f"{type(self).__name__} has no native rows")

    def tube_lower_bound(
        self, p0: FloatArray, p1: FloatArray, seg_min: FloatArray, deviation: FloatArray
    ) -> FloatArray:
        r"""A lower bound of :math:`h` on every point within ``deviation`` of the segment.

        The robot's continuous motion over a step is not the straight chord
        between the two samples (a unicycle drives an arc, a double
        integrator a parabola) but stays within a known distance
        :math:`\delta` of it (:meth:`~cbf_ompl.robots.Robot.chord_deviation`);
        the safety gate checks the whole tube. ``seg_min`` is the exact
        :meth:`segment_minimum`, ``deviation`` has shape ``(N,)``. The default,
        for barriers without a bound, gives ``-inf`` wherever ``deviation > 0``
        (such steps are refused: conservative).
        """
        return np.where(deviation[:, None] > 0.0, -np.inf, seg_min)

    def segment_interior_minimum(self, p0: FloatArray, p1: FloatArray) -> FloatArray:
        """Like :meth:`segment_minimum` but may leave out the two end points.

        The safety gate already has :math:`h` at both ends, so it only needs
        the part of the minimum that comes from inside the segment. The
        default returns the full minimum, which is always correct.
        """
        return self.segment_minimum(p0, p1)
