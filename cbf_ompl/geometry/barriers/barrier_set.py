r"""Barrier functions of the robot's reference point.

A barrier is a batch of :math:`K` scalar functions :math:`h_k(p)` of the
reference point :math:`p \in \mathbb{R}^2` whose safe set is
:math:`\{p : h_k(p) \ge 0\}` (or :math:`h_k(p) > \epsilon` for a *strict*
barrier, :data:`STRICT_FLOOR`). Every
method is batched over :math:`N` points, so a planner evaluates all
obstacles at all states of a lockstep batch in one call.

Two families are provided, both with a closed-form restriction to a line
(at most quadratic in the line parameter), which makes the segment test
:meth:`Barrier.segment_minimum` exact rather than sampled:

- :class:`EllipseBarrier`, the paper's eq. (11):
  :math:`h(p) = (p - c)^\top E (p - c) - 1` with
  :math:`E = R(\phi)\,\mathrm{diag}(\tilde a^{-2}, \tilde b^{-2})\,R(\phi)^\top`;
  circles are ellipses with equal semi-axes. The obstacle region is the
  closed set :math:`h \le 0`, so the barrier is strict.
- :class:`HalfPlaneBarrier`: :math:`h(p) = b - n^\top p`, used for the
  workspace bounds (inclusive, so not strict).

:class:`BarrierSet` stacks several barriers and answers the questions the
safety gate asks: is a point safe, is a straight segment safe, and what is
the smallest barrier value.

**The strict floor.** A strict barrier counts as satisfied only above
:data:`STRICT_FLOOR` (1e-9), not merely above zero. A planner can press a
robot against an obstacle for hundreds of steps; the CBF lets ``h`` decay
geometrically, and a soak run ended a path at ``h = 2.2e-16`` (seed
1408925986, ``clutter``, unicycle). That is outside the obstacle in this
module's arithmetic but on its boundary (clearance 0) in any other
evaluation, such as :func:`cbf_ompl.verify.verify_path`'s. With the floor
every accepted state is at least ~1e-9 / |grad h| metres clear, far beyond
the rounding of any evaluation, so an independent check agrees.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "STRICT_FLOOR",
    "Barrier",
    "BarrierSet",
    "EllipseBarrier",
    "GradientTerms",
    "HalfPlaneBarrier",
]

FloatArray = NDArray[np.float64]

#: A strict barrier's value must exceed this (not just zero) for a point or segment to be safe.
STRICT_FLOOR = 1e-9


class GradientTerms(NamedTuple):
    r"""Stacked barrier gradients at a batch of points, as ``(N, K)`` planes.

    Computed once per lockstep step (:meth:`BarrierSet.gradient_terms`) and
    shared by the HOCBF rows and the safety gate's tube bound, which both
    need :math:`\nabla h` at the same states.
    """

    gx: FloatArray
    gy: FloatArray
    #: :math:`\|\nabla h\|`, evaluated exactly as :meth:`Barrier.tube_lower_bound` does.
    norm: FloatArray


def _points(p: ArrayLike) -> FloatArray:
    arr = np.asarray(p, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {arr.shape}")
    return arr


class Barrier(ABC):
    """A batch of barrier functions :math:`h_k(p)`, :math:`k = 1..K`.

    Subclasses implement the value, gradient and Hessian (the Hessian is
    what relative degree 2 needs: :math:`L_f^2 h = v^\\top \\nabla^2 h\\, v`
    for a double integrator) and the exact minimum along a segment.
    """

    #: Whether the safe set is ``h > 0`` (True) or ``h >= 0`` (False).
    strict: bool = False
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
        """Gradients :math:`\\nabla h_k(p_i)`, shape ``(N, K, 2)``."""

    @abstractmethod
    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        """Hessians :math:`\\nabla^2 h_k(p_i)`, shape ``(N, K, 2, 2)``."""

    @abstractmethod
    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        """Exact :math:`\\min_{s \\in [0, 1]} h_k(p_0 + s (p_1 - p_0))`, shape ``(N, K)``."""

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


class EllipseBarrier(Barrier):
    r"""Ellipse barriers :math:`h_k(p) = (p - c_k)^\top E_k (p - c_k) - 1`.

    Parameters
    ----------
    centers
        Ellipse centres, shape ``(K, 2)``.
    semi_axes
        Semi-axes :math:`(\tilde a_k, \tilde b_k)` *already inflated* by the
        robot radius, shape ``(K, 2)``, all positive.
    angles
        Orientation :math:`\phi_k` of the first semi-axis in radians, shape ``(K,)``.

    Notes
    -----
    :math:`h` is convex, so along a segment it is a convex quadratic in the
    segment parameter and its minimum is found in closed form.
    """

    strict = True

    def __init__(self, centers: ArrayLike, semi_axes: ArrayLike, angles: ArrayLike) -> None:
        c = np.asarray(centers, dtype=float).reshape(-1, 2)
        ab = np.asarray(semi_axes, dtype=float).reshape(-1, 2)
        phi = np.asarray(angles, dtype=float).reshape(-1)
        if not (len(c) == len(ab) == len(phi)):
            raise ValueError("centers, semi_axes and angles must have the same length")
        if np.any(~np.isfinite(ab)) or np.any(ab <= 0.0):
            raise ValueError("semi-axes must be finite and positive")
        self.centers = c
        self.semi_axes = ab
        self.angles = phi
        # math.cos/math.sin (the C library) rather than numpy's, whose SIMD
        # loops differ from it in the last bit on some CPUs (AVX-512): the
        # obstacles, and so the free space, are then the same wherever the C
        # library is (DEVELOPERS.md, "Reproducibility across machines").
        cos = np.array([math.cos(a) for a in phi.tolist()])
        sin = np.array([math.sin(a) for a in phi.tolist()])
        rot = np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)  # (K, 2, 2)
        inv_sq = 1.0 / ab**2
        E = np.einsum("kij,kj,klj->kil", rot, inv_sq, rot)
        # Symmetrise exactly so that gradients and segment minima use one matrix.
        self.E: FloatArray = 0.5 * (E + np.swapaxes(E, 1, 2))
        # Coefficients of the explicit form used by compute_barrier; a scalar
        # checker that evaluates the same expression in the same order (see
        # :meth:`value_at`) gets bit-identical values, so OMPL's validity
        # checker and the steering gate agree on every point.
        self._e11 = self.E[:, 0, 0].copy()
        self._e12x2 = 2.0 * self.E[:, 0, 1]
        self._e22 = self.E[:, 1, 1].copy()
        self._coeffs = list(
            zip(c[:, 0].tolist(), c[:, 1].tolist(), self._e11.tolist(), self._e12x2.tolist(), self._e22.tolist())
        )
        #: Largest eigenvalue of each :math:`E` (:math:`1/\min(\tilde a, \tilde b)^2`).
        self.lambda_max: FloatArray = 1.0 / ab.min(axis=1) ** 2
        # Contiguous copies and pre-multiplied constants for the hot paths.
        # Each is the left operand the original expressions evaluate first
        # (``2.0 * e11 * dx`` is ``(2.0 * e11) * dx``), so the results are
        # bit-identical to evaluating those expressions in full.
        self._cx = np.ascontiguousarray(c[:, 0])
        self._cy = np.ascontiguousarray(c[:, 1])
        self._two_e11 = 2.0 * self._e11
        self._two_e22 = 2.0 * self._e22
        self._half_e12x2 = 0.5 * self._e12x2
        self._two_lambda_max = 2.0 * self.lambda_max

    @property
    def num_barriers(self) -> int:
        return len(self.centers)

    def compute_barrier(self, p: ArrayLike, indices: ArrayLike | None = None) -> FloatArray:
        """Values ``(N, K)``; with ``indices``, only those barriers' columns (same values)."""
        pts = _points(p)
        return self._values(pts[:, 0:1], pts[:, 1:2], indices=indices)

    def _values(
        self, x: FloatArray, y: FloatArray, out: FloatArray | None = None, indices: ArrayLike | None = None
    ) -> FloatArray:
        """Values at points given as ``(N, 1)`` coordinate columns, optionally into ``out``.

        The one expression every batched path evaluates (and :meth:`value_at`
        mirrors), so all of them agree bit for bit; ``indices`` selects some
        barriers (elementwise arithmetic: the same values as their columns).
        """
        cx, cy, e11, e12x2, e22 = self._cx, self._cy, self._e11, self._e12x2, self._e22
        if indices is not None:
            cx, cy, e11, e12x2, e22 = (a[indices] for a in (cx, cy, e11, e12x2, e22))
        dx = x - cx
        dy = y - cy
        return np.subtract(e11 * dx * dx + e12x2 * dx * dy + e22 * dy * dy, 1.0, out=out)

    def coefficients(self, indices: Iterable[int]) -> list[tuple[float, float, float, float, float]]:
        """The scalar coefficients of some barriers, for :meth:`value_at`."""
        return [self._coeffs[k] for k in indices]

    def value_at(
        self, x: float, y: float, coeffs: Sequence[tuple[float, float, float, float, float]] | None = None
    ) -> float:
        """Smallest barrier value at one point, in plain Python floats.

        Evaluates exactly the expression of :meth:`compute_barrier`, in the
        same order, so the result is bit-identical to the batched minimum.
        ``coeffs`` (from :meth:`coefficients`) restricts it to some barriers.
        """
        best = float("inf")
        for cx, cy, e11, e12x2, e22 in self._coeffs if coeffs is None else coeffs:
            dx = x - cx
            dy = y - cy
            h = e11 * dx * dx + e12x2 * dx * dy + e22 * dy * dy - 1.0
            if h < best:
                best = h
        return best

    def compute_gradient(self, p: ArrayLike) -> FloatArray:
        pts = _points(p)
        out = np.empty((len(pts), len(self.centers), 2))
        self._gradient_xy(pts[:, 0:1], pts[:, 1:2], out[:, :, 0], out[:, :, 1])
        return out

    def _gradient_xy(self, x: FloatArray, y: FloatArray, gx: FloatArray, gy: FloatArray) -> None:
        """Both gradient components at ``(N, 1)`` coordinate columns, written into ``gx`` and ``gy``."""
        dx = x - self._cx
        dy = y - self._cy
        np.add(self._two_e11 * dx, self._e12x2 * dy, out=gx)
        np.add(self._e12x2 * dx, self._two_e22 * dy, out=gy)

    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        n = len(_points(p))
        return np.broadcast_to(2.0 * self.E, (n, *self.E.shape)).copy()

    def segment_interior_minimum(self, p0: FloatArray, p1: FloatArray) -> FloatArray:
        a, b = _points(p0), _points(p1)
        d = b - a  # (N, 2)
        return self._interior(a[:, 0:1], a[:, 1:2], d[:, 0:1], d[:, 1:2])

    def _interior(
        self, x0: FloatArray, y0: FloatArray, ddx: FloatArray, ddy: FloatArray, out: FloatArray | None = None
    ) -> FloatArray:
        """:meth:`segment_interior_minimum` from ``(N, 1)`` start coordinates and segment components."""
        dx0 = x0 - self._cx  # (N, K)
        dy0 = y0 - self._cy
        e11, e12x2, e22 = self._e11, self._e12x2, self._e22
        # h(s) = quad s^2 + 2 lin s + h(p0), quad = d^T E d >= 0.
        quad = e11 * ddx * ddx + e12x2 * ddx * ddy + e22 * ddy * ddy
        lin = e11 * dx0 * ddx + self._half_e12x2 * (dx0 * ddy + dy0 * ddx) + e22 * dy0 * ddy
        # quad == 0 only for a zero-length segment, whose minimiser is s = 0.
        s = np.divide(-lin, quad, out=np.zeros_like(quad), where=quad > 0.0)
        # Clamp to [0, 1] (np.clip's dispatch costs more than the two ufuncs).
        np.maximum(s, 0.0, out=s)
        np.minimum(s, 1.0, out=s)
        # Evaluate h at the minimiser directly (not via the quadratic formula)
        # so the value is computed exactly like compute_barrier.
        return self._values(x0 + s * ddx, y0 + s * ddy, out)

    def tube_lower_bound(
        self, p0: FloatArray, p1: FloatArray, seg_min: FloatArray, deviation: FloatArray
    ) -> FloatArray:
        r"""Convexity: for :math:`p' = p + e`, :math:`p` on the segment, :math:`|e| \le \delta`,
        :math:`h(p') \ge h(p) + \nabla h(p)^\top e \ge m - (|\nabla h(p_0)| + 2\lambda_{max}|p_1 - p_0|)\,\delta`,
        with :math:`m` the segment minimum (:math:`\nabla h` is :math:`2\lambda_{max}`-Lipschitz).
        """
        g0 = self.compute_gradient(p0)
        gnorm = np.sqrt(g0[:, :, 0] ** 2 + g0[:, :, 1] ** 2)
        d = _points(p1) - _points(p0)
        length = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
        slope = gnorm + 2.0 * self.lambda_max[None, :] * length[:, None]
        return seg_min - slope * deviation[:, None]

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        a, b = _points(p0), _points(p1)
        h_inner = self.segment_interior_minimum(a, b)
        return np.minimum(np.minimum(self.compute_barrier(a), self.compute_barrier(b)), h_inner)


class HalfPlaneBarrier(Barrier):
    r"""Half-plane barriers :math:`h_k(p) = b_k - n_k^\top p` (safe where :math:`n_k^\top p \le b_k`).

    Parameters
    ----------
    normals
        Outward normals :math:`n_k`, shape ``(K, 2)``.
    offsets
        Offsets :math:`b_k`, shape ``(K,)``.
    """

    strict = False
    has_interior_minimum = False

    def __init__(self, normals: ArrayLike, offsets: ArrayLike) -> None:
        self.normals = np.asarray(normals, dtype=float).reshape(-1, 2)
        self.offsets = np.asarray(offsets, dtype=float).reshape(-1)
        if len(self.normals) != len(self.offsets):
            raise ValueError("normals and offsets must have the same length")
        self._n0 = np.ascontiguousarray(self.normals[:, 0])
        self._n1 = np.ascontiguousarray(self.normals[:, 1])
        #: :math:`\|n_k\|`, the (constant) gradient norm, as ``tube_lower_bound`` computes it.
        self.norms: FloatArray = np.sqrt(self.normals[:, 0] ** 2 + self.normals[:, 1] ** 2)
        # The (constant) gradient components, as compute_gradient gives them.
        self._gx = -self._n0
        self._gy = -self._n1

    @classmethod
    def from_box(cls, bounds: ArrayLike) -> HalfPlaneBarrier:
        """Four half-planes of the box ``[[x_lo, x_hi], [y_lo, y_hi]]``."""
        (x_lo, x_hi), (y_lo, y_hi) = np.asarray(bounds, dtype=float)
        normals = [[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]]
        return cls(normals, [-x_lo, x_hi, -y_lo, y_hi])

    @property
    def num_barriers(self) -> int:
        return len(self.offsets)

    def compute_barrier(self, p: ArrayLike) -> FloatArray:
        pts = _points(p)
        return self._values(pts[:, 0:1], pts[:, 1:2])

    def _values(self, x: FloatArray, y: FloatArray, out: FloatArray | None = None) -> FloatArray:
        # Written out rather than as a matmul (which may fuse the products) so
        # the value is the same expression as the native core's.
        return np.subtract(self.offsets, x * self._n0 + y * self._n1, out=out)

    def compute_gradient(self, p: ArrayLike) -> FloatArray:
        n = len(_points(p))
        return np.broadcast_to(-self.normals, (n, *self.normals.shape)).copy()

    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        n = len(_points(p))
        return np.zeros((n, self.num_barriers, 2, 2))

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        # Affine along the segment: the minimum is at an end point.
        return np.minimum(self.compute_barrier(p0), self.compute_barrier(p1))

    def segment_interior_minimum(self, p0: FloatArray, p1: FloatArray) -> FloatArray:
        return np.full((len(_points(p0)), self.num_barriers), np.inf)

    def tube_lower_bound(
        self, p0: FloatArray, p1: FloatArray, seg_min: FloatArray, deviation: FloatArray
    ) -> FloatArray:
        # Affine: h(p + e) = h(p) - n.e >= seg_min - |n| delta.
        return seg_min - self.norms[None, :] * deviation[:, None]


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
        # Per stacked barrier, the Lipschitz term of the tube bound (2 lambda_max
        # for an ellipse, 0 for a half-plane, whose gradient is constant).
        self._two_lambda = np.zeros(self.num_barriers)
        for b, sl in self._ellipses:
            self._two_lambda[sl] = b._two_lambda_max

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
        pts = _points(p)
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
        pts = _points(p)
        return self._stack([b.compute_gradient(pts) for b in self.barriers], len(pts), (2,))

    def gradient_terms(self, p: ArrayLike) -> GradientTerms:
        """Stacked gradients as ``(N, K_total)`` component planes, with their norms.

        The same values as :meth:`compute_gradient` (bit for bit), laid out
        for elementwise arithmetic.
        """
        pts = _points(p)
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
        pts = _points(p)
        return self._stack([b.compute_hessian(pts) for b in self.barriers], len(pts), (2, 2))

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        """Stacked exact segment minima, shape ``(N, K_total)``."""
        a, b = _points(p0), _points(p1)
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
            :meth:`gradient_terms` at ``p0``, if the caller has them. They
            feed the tube bound, and the convexity bound
            :math:`h(p_0 + s d) \ge h(p_0) + \min(0, \nabla h(p_0)^\top d)`
            that, where it clears zero by far more than rounding, makes the
            exact interior minimum unnecessary (the native core's
            test); it only decides which test runs, never the answer.

        Returns
        -------
        ok, h1
            Whether every whole segment (and tube) is safe, and the barrier
            values at ``p1``. Without a deviation, ``ok`` is exactly
            :meth:`segment_is_safe`.
        """
        if self._fused:
            return self._fused_segment_check(_points(p0), _points(p1), h0, deviation, grad0)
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

    def _fused_segment_check(
        self,
        a: FloatArray,
        b: FloatArray,
        h0: FloatArray,
        deviation: FloatArray | None,
        grad0: GradientTerms | None,
    ) -> tuple[NDArray[np.bool_], FloatArray]:
        """:meth:`segment_check` for the built-in families, in one stacked pass.

        Per barrier the generic path requires both end values to pass and the
        (tube-lowered) segment minimum ``m - slope * deviation`` to pass. That
        lowered minimum is at most both end values (``m`` is their minimum
        with the interior one, and ``slope * deviation >= 0``; rounding is
        monotone), so its test alone implies theirs: one threshold test on one
        stacked array is the same decision (above STRICT_FLOOR for ellipses, at least 0 for half-planes).
        """
        h1 = self._fused_values(b)
        seg = np.minimum(h0, h1)
        d = b - a
        lowered: FloatArray | None = None
        if deviation is not None and (deviation > 0.0).any():
            gn = self.gradient_terms(a).norm if grad0 is None else grad0.norm
            length = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
            # Ellipse: |grad h(p0)| + 2 lambda_max |p1 - p0|; half-plane: |n|
            # (+ 0 * length, which adds exactly nothing): Barrier.tube_lower_bound.
            lowered = (gn + self._two_lambda * length[:, None]) * deviation[:, None]
        if self._ellipses:
            x0, y0, ddx, ddy = a[:, 0:1], a[:, 1:2], d[:, 0:1], d[:, 1:2]
            for bar, sl in self._ellipses:
                rows: NDArray[np.int64] | None = None
                if grad0 is not None:
                    # h is convex: h(p0 + s d) >= h0 + s grad(h)(p0).d >= h0 + min(0, grad.d),
                    # so the exact minimum can only matter where that bound (minus
                    # the tube term) does not clear zero by far more than rounding.
                    h0_part = h0[:, sl]
                    slope = grad0.gx[:, sl] * ddx + grad0.gy[:, sl] * ddy
                    bound = h0_part + np.minimum(slope, 0.0)
                    if lowered is not None:
                        bound -= lowered[:, sl]
                    clear = bound - STRICT_FLOOR > 1e-9 * (1.0 + np.abs(h0_part) + np.abs(slope))
                    if clear.all():
                        continue
                    rows = np.flatnonzero(~clear.all(axis=1))
                if rows is None:
                    part = seg[:, sl]
                    np.minimum(part, bar._interior(x0, y0, ddx, ddy), out=part)
                else:
                    inner = bar._interior(x0[rows], y0[rows], ddx[rows], ddy[rows])
                    seg[rows, sl] = np.minimum(seg[rows, sl], inner)
        if lowered is not None:
            seg -= lowered
        return (seg > self._threshold).all(axis=1), h1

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
