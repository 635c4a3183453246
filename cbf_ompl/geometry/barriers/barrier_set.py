r"""Several barriers stacked: the safety gate's questions.

:class:`BarrierSet` answers what the steering gate and the validity checker
ask: is a point safe, is a straight segment (and the tube around it) safe,
and what is the smallest barrier value. The safe set is the intersection of
its barriers' (strict ones above :data:`~cbf_ompl.geometry.barriers.base.STRICT_FLOOR`,
the others at or above zero). Plain numpy over each barrier's own methods,
in any dimension: the readable reference the native core is compared with.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .base import STRICT_FLOOR, Barrier, FloatArray, GradientTerms, as_points, norm_last

__all__ = ["BarrierSet"]


class BarrierSet:
    """Several barriers stacked: the safe set is the intersection of theirs.

    Parameters
    ----------
    barriers
        The barriers, all of one dimension; empty batches are allowed and ignored.
    """

    def __init__(self, barriers: Iterable[Barrier]) -> None:
        given = tuple(barriers)
        dims = {int(getattr(b, "dim", 2)) for b in given}
        if len(dims) > 1:
            raise ValueError(f"barriers of different dimensions in one set: {sorted(dims)}")
        #: Workspace dimension (2 when the set is empty).
        self.dim = dims.pop() if dims else 2
        self.barriers: tuple[Barrier, ...] = tuple(b for b in given if b.num_barriers > 0)
        self.num_barriers = sum(b.num_barriers for b in self.barriers)
        self._strict = np.concatenate(
            [np.full(b.num_barriers, b.strict) for b in self.barriers] or [np.zeros(0, bool)]
        )
        self._threshold = np.where(self._strict, STRICT_FLOOR, -np.nextafter(0.0, 1.0))
        bounds = np.cumsum([0] + [b.num_barriers for b in self.barriers])
        self._slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]

    @property
    def strict_mask(self) -> NDArray[np.bool_]:
        """Per stacked barrier, whether its safe set is ``h > 0``."""
        return self._strict

    def _stack(self, parts: Sequence[FloatArray], n: int, tail: tuple[int, ...] = ()) -> FloatArray:
        if not parts:
            return np.zeros((n, 0, *tail))
        return np.concatenate(parts, axis=1)

    def _points(self, p: ArrayLike) -> FloatArray:
        return as_points(p, self.dim)

    def compute_barrier(self, p: ArrayLike) -> FloatArray:
        """Stacked values, shape ``(N, K_total)``."""
        pts = self._points(p)
        return self._stack([b.compute_barrier(pts) for b in self.barriers], len(pts))

    def compute_gradient(self, p: ArrayLike) -> FloatArray:
        """Stacked gradients, shape ``(N, K_total, D)``."""
        pts = self._points(p)
        return self._stack([b.compute_gradient(pts) for b in self.barriers], len(pts), (self.dim,))

    def gradient_terms(self, p: ArrayLike) -> GradientTerms:
        """Stacked gradients ``(N, K_total, D)`` with their norms ``(N, K_total)``."""
        g = self.compute_gradient(p)
        return GradientTerms(g, norm_last(g))

    def hessian_terms(self, p: ArrayLike) -> FloatArray:
        """Stacked Hessians ``(N, K_total, D, D)`` (:meth:`compute_hessian`)."""
        return self.compute_hessian(p)

    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        """Stacked Hessians, shape ``(N, K_total, D, D)``."""
        pts = self._points(p)
        return self._stack([b.compute_hessian(pts) for b in self.barriers], len(pts), (self.dim, self.dim))

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        """Stacked exact segment minima, shape ``(N, K_total)``."""
        a, b = self._points(p0), self._points(p1)
        return self._stack([bar.segment_minimum(a, b) for bar in self.barriers], len(a))

    def _ok(self, h: FloatArray) -> NDArray[np.bool_]:
        # h > -5e-324 (the largest negative double) is exactly h >= 0, so one
        # comparison against per-barrier thresholds handles strict barriers
        # (h > STRICT_FLOOR) and non-strict ones (h >= 0) alike.
        return (h > self._threshold).all(axis=1)

    def segment_check(
        self,
        p0: FloatArray,
        p1: FloatArray,
        h0: FloatArray,
        deviation: FloatArray | None = None,
        grad0: GradientTerms | None = None,
    ) -> tuple[NDArray[np.bool_], FloatArray]:
        r"""The safety gate's question, reusing the values at the start.

        Parameters
        ----------
        p0, p1
            Segment ends, ``(N, D)``.
        h0
            :meth:`compute_barrier` at ``p0``, ``(N, K_total)``.
        deviation
            ``(N,)`` largest distance of the robot's actual motion from the
            chord (see :meth:`Barrier.tube_lower_bound`); None or zero checks
            the chord alone.
        grad0
            Accepted for the callers that have the gradients at ``p0``; the
            reference recomputes what it needs (the decision is the same).

        Returns
        -------
        ok, h1
            Whether every whole segment (and tube) is safe, and the barrier
            values at ``p1``. Without a deviation, ``ok`` is exactly
            :meth:`segment_is_safe`.
        """
        p0, p1 = self._points(p0), self._points(p1)
        h1 = self.compute_barrier(p1)
        ok = self._ok(h0) & self._ok(h1)
        tube = deviation is not None and bool(np.any(deviation > 0.0))
        for bar, sl in zip(self.barriers, self._slices):
            if not (bar.has_interior_minimum or tube):
                continue
            seg_min = np.minimum(h0[:, sl], h1[:, sl])
            if bar.has_interior_minimum:
                seg_min = np.minimum(seg_min, bar.segment_interior_minimum(p0, p1))
            if tube:
                assert deviation is not None
                seg_min = bar.tube_lower_bound(p0, p1, seg_min, deviation)
            ok &= np.all(seg_min > STRICT_FLOOR if bar.strict else seg_min >= 0.0, axis=1)
        return ok, h1

    def is_safe(self, p: ArrayLike) -> NDArray[np.bool_]:
        """Whether each point satisfies every barrier, shape ``(N,)``."""
        return self._ok(self.compute_barrier(p))

    def segment_is_safe(self, p0: ArrayLike, p1: ArrayLike) -> NDArray[np.bool_]:
        """Whether each whole straight segment satisfies every barrier, shape ``(N,)``."""
        return self._ok(self.segment_minimum(p0, p1))

    def min_value(self, p: ArrayLike) -> FloatArray:
        """Smallest barrier value at each point (``+inf`` with no barriers), shape ``(N,)``."""
        h = self.compute_barrier(p)
        if h.shape[1] == 0:
            return np.full(len(h), np.inf)
        return h.min(axis=1)
