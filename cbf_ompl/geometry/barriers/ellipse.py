r"""Ellipse barriers, the paper's eq. (11); circles are ellipses with equal semi-axes.

:math:`h(p) = (p - c)^\top E (p - c) - 1` with
:math:`E = R(\phi)\,\mathrm{diag}(\tilde a^{-2}, \tilde b^{-2})\,R(\phi)^\top`.
The obstacle region is the closed set :math:`h \le 0`, so the barrier is
strict. Its restriction to a line is a convex quadratic in the line
parameter, which makes the segment test exact rather than sampled.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .base import Barrier, FloatArray, as_points

__all__ = ["EllipseBarrier"]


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
        pts = as_points(p)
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
        pts = as_points(p)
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
        n = len(as_points(p))
        return np.broadcast_to(2.0 * self.E, (n, *self.E.shape)).copy()

    def segment_interior_minimum(self, p0: FloatArray, p1: FloatArray) -> FloatArray:
        a, b = as_points(p0), as_points(p1)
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
        d = as_points(p1) - as_points(p0)
        length = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
        slope = gnorm + 2.0 * self.lambda_max[None, :] * length[:, None]
        return seg_min - slope * deviation[:, None]

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        a, b = as_points(p0), as_points(p1)
        h_inner = self.segment_interior_minimum(a, b)
        return np.minimum(np.minimum(self.compute_barrier(a), self.compute_barrier(b)), h_inner)
