r"""Half-plane barriers :math:`h(p) = b - n^\top p`, used for the workspace bounds.

Inclusive (``h >= 0`` is safe), so not strict; affine, so the minimum along
a segment is at one of its ends.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .base import Barrier, FloatArray, as_points

__all__ = ["HalfPlaneBarrier"]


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
        pts = as_points(p)
        return self._values(pts[:, 0:1], pts[:, 1:2])

    def _values(self, x: FloatArray, y: FloatArray, out: FloatArray | None = None) -> FloatArray:
        # Written out rather than as a matmul (which may fuse the products) so
        # the value is the same expression as the native core's.
        return np.subtract(self.offsets, x * self._n0 + y * self._n1, out=out)

    def compute_gradient(self, p: ArrayLike) -> FloatArray:
        n = len(as_points(p))
        return np.broadcast_to(-self.normals, (n, *self.normals.shape)).copy()

    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        n = len(as_points(p))
        return np.zeros((n, self.num_barriers, 2, 2))

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        # Affine along the segment: the minimum is at an end point.
        return np.minimum(self.compute_barrier(p0), self.compute_barrier(p1))

    def segment_interior_minimum(self, p0: FloatArray, p1: FloatArray) -> FloatArray:
        return np.full((len(as_points(p0)), self.num_barriers), np.inf)

    def tube_lower_bound(
        self, p0: FloatArray, p1: FloatArray, seg_min: FloatArray, deviation: FloatArray
    ) -> FloatArray:
        # Affine: h(p + e) = h(p) - n.e >= seg_min - |n| delta.
        return seg_min - self.norms[None, :] * deviation[:, None]
