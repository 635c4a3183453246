r"""Several barriers stacked: the safety gate's questions.

:class:`BarrierSet` answers what the steering gate and the validity checker
ask: is a point safe, is a straight segment (and the tube around it) safe,
and what is the smallest barrier value. The safe set is the intersection of
its barriers' (strict ones above :data:`~cbf_ompl.geometry.barriers.base.STRICT_FLOOR`,
the others at or above zero).

For the built-in shapes (ellipses and half-planes) it evaluates fused,
stacked expressions that are bit-identical to the shapes' own methods; any
other barrier takes the generic per-barrier path.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .base import STRICT_FLOOR, Barrier, FloatArray, GradientTerms, as_points
from .ellipse import EllipseBarrier
from .half_plane import HalfPlaneBarrier

__all__ = ["BarrierSet"]


class BarrierSet:
    """Several barriers stacked: the safe set is the intersection of theirs.

    Parameters
    ----------
    barriers
        The barriers; empty batches are allowed and ignored.
    """

    def __init__(self, barriers: Iterable[Barrier]) -> None:
        self.barriers: tuple[Barrier, ...] = tuple(b for b in barriers if b.num_barriers > 0)
        self.num_barriers = sum(b.num_barriers for b in self.barriers)
        self._strict = np.concatenate(
            [np.full(b.num_barriers, b.strict) for b in self.barriers] or [np.zeros(0, bool)]
        )
        self._threshold = np.where(self._strict, STRICT_FLOOR, -np.nextafter(0.0, 1.0))
        bounds = np.cumsum([0] + [b.num_barriers for b in self.barriers])
        self._slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        # The two built-in families have fused evaluations that write straight
        # into one stacked array (no per-family temporaries, no concatenation)
        # and evaluate the very same expressions as their own methods, so the
        # results are bit-identical. A subclass may override any method, so a
        # set holding anything else takes the generic per-barrier path.
        self._fused = all(type(b) in (EllipseBarrier, HalfPlaneBarrier) for b in self.barriers)
        parts = list(zip(self.barriers, self._slices))
        self._ellipses = [(b, sl) for b, sl in parts if isinstance(b, EllipseBarrier)]
        self._planes = [(b, sl) for b, sl in parts if isinstance(b, HalfPlaneBarrier)]
        self._const_hessian: tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None = None

    @property
    def strict_mask(self) -> NDArray[np.bool_]:
        """Per stacked barrier, whether its safe set is ``h > 0``."""
        return self._strict

    def _stack(self, parts: Sequence[FloatArray], n: int, tail: tuple[int, ...] = ()) -> FloatArray:
        if not parts:
            return np.zeros((n, 0, *tail))
        return np.concatenate(parts, axis=1)

    def compute_barrier(self, p: ArrayLike) -> FloatArray:
        """Stacked values, shape ``(N, K_total)``."""
        pts = as_points(p)
        if self._fused:
            return self._fused_values(pts)
        return self._stack([b.compute_barrier(pts) for b in self.barriers], len(pts))

    def _fused_values(self, pts: FloatArray) -> FloatArray:
        out = np.empty((len(pts), self.num_barriers))
        x, y = pts[:, 0:1], pts[:, 1:2]
        for bar, sl in zip(self.barriers, self._slices):
            bar._values(x, y, out[:, sl])  # type: ignore[attr-defined]
        return out

    def compute_gradient(self, p: ArrayLike) -> FloatArray:
        """Stacked gradients, shape ``(N, K_total, 2)``."""
        pts = as_points(p)
        return self._stack([b.compute_gradient(pts) for b in self.barriers], len(pts), (2,))

    def gradient_terms(self, p: ArrayLike) -> GradientTerms:
        """Stacked gradients as ``(N, K_total)`` component planes, with their norms.

        The same values as :meth:`compute_gradient` (bit for bit), laid out
        for elementwise arithmetic.
        """
        pts = as_points(p)
        if self._fused:
            N, K = len(pts), self.num_barriers
            gx, gy = np.empty((N, K)), np.empty((N, K))
            x, y = pts[:, 0:1], pts[:, 1:2]
            for bar, sl in self._ellipses:
                bar._gradient_xy(x, y, gx[:, sl], gy[:, sl])
            for plane, sl in self._planes:
                gx[:, sl] = plane._gx
                gy[:, sl] = plane._gy
        else:
            g = self.compute_gradient(pts)
            gx, gy = np.ascontiguousarray(g[:, :, 0]), np.ascontiguousarray(g[:, :, 1])
        return GradientTerms(gx, gy, np.sqrt(gx * gx + gy * gy))

    def hessian_terms(self, p: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Stacked Hessian entries ``(h_xx, h_xy, h_yx, h_yy)``, each broadcastable to ``(N, K_total)``.

        The built-in families have constant Hessians, returned as ``(K_total,)``
        rows (the values of :meth:`compute_hessian`, bit for bit).
        """
        if self._fused:
            if self._const_hessian is None:
                K = self.num_barriers
                hxx, hxy, hyy = np.zeros(K), np.zeros(K), np.zeros(K)
                for bar, sl in self._ellipses:
                    # compute_hessian is 2 E, and e12x2 = 2 E_01 = 2 E_10.
                    hxx[sl], hxy[sl], hyy[sl] = bar._two_e11, bar._e12x2, bar._two_e22
                for arr in (hxx, hxy, hyy):
                    arr.flags.writeable = False  # shared by every call
                self._const_hessian = (hxx, hxy, hxy, hyy)
            return self._const_hessian
        H = self.compute_hessian(p)
        return H[:, :, 0, 0], H[:, :, 0, 1], H[:, :, 1, 0], H[:, :, 1, 1]

    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        """Stacked Hessians, shape ``(N, K_total, 2, 2)``."""
        pts = as_points(p)
        return self._stack([b.compute_hessian(pts) for b in self.barriers], len(pts), (2, 2))

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        """Stacked exact segment minima, shape ``(N, K_total)``."""
        a, b = as_points(p0), as_points(p1)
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
            Segment ends, ``(N, 2)``.
        h0
            :meth:`compute_barrier` at ``p0``, ``(N, K_total)``.
        deviation
            ``(N,)`` largest distance of the robot's actual motion from the
            chord (see :meth:`Barrier.tube_lower_bound`); None or zero checks
            the chord alone.
        grad0
            :meth:`gradient_terms` at ``p0``, if the caller has them;
            accepted for the callers' sake and not used: the reference
            evaluates every barrier's exact segment minimum (the native
            core's convexity skip is the core's own, see DEVELOPERS.md).

        Returns
        -------
        ok, h1
            Whether every whole segment (and tube) is safe, and the barrier
            values at ``p1``. Without a deviation, ``ok`` is exactly
            :meth:`segment_is_safe`.
        """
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
