r"""Half-plane barriers :math:`h(p) = b - n^\top p`, used for the workspace bounds.

Inclusive (``h >= 0`` is safe), so not strict; affine, so the minimum along
a segment is at one of its ends. Generic in the dimension :math:`D`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .base import Barrier, FloatArray, as_points, norm_last

__all__ = ["HalfPlaneBarrier"]


class HalfPlaneBarrier(Barrier):
    r"""Half-plane barriers :math:`h_k(p) = b_k - n_k^\top p` (safe where :math:`n_k^\top p \le b_k`).

    Parameters
    ----------
    normals
        Outward normals :math:`n_k`, shape ``(K, D)``.
    offsets
        Offsets :math:`b_k`, shape ``(K,)``.
    """

    strict = False
    has_interior_minimum = False
    native_name = "half_plane"

    def __init__(self, normals: ArrayLike, offsets: ArrayLike) -> None:
        n = np.asarray(normals, dtype=float)
        if n.ndim != 2 or n.shape[1] not in (2, 3):
            raise ValueError(f"normals must have shape (K, 2) or (K, 3), got {n.shape}")
        self.normals = n
        self.offsets = np.asarray(offsets, dtype=float).reshape(-1)
        if len(self.normals) != len(self.offsets):
            raise ValueError("normals and offsets must have the same length")
        #: :math:`\|n_k\|`, the (constant) gradient norm, as ``tube_lower_bound`` computes it.
        self.norms: FloatArray = norm_last(self.normals)

    @classmethod
    def from_box(cls, bounds: ArrayLike) -> HalfPlaneBarrier:
        """``2 D`` half-planes of the box ``[[x_lo, x_hi], [y_lo, y_hi], ...]``: per axis, low then high."""
        b = np.asarray(bounds, dtype=float)
        dim = len(b)
        normals, offsets = [], []
        for i, (lo, hi) in enumerate(b):
            e = np.zeros(dim)
            e[i] = 1.0
            normals += [-e, e]
            offsets += [-lo, hi]
        return cls(np.array(normals).reshape(-1, dim), offsets)

    @property
    def dim(self) -> int:
        """Workspace dimension :math:`D`."""
        return int(self.normals.shape[1])

    @property
    def num_barriers(self) -> int:
        return len(self.offsets)

    def compute_barrier(self, p: ArrayLike) -> FloatArray:
        pts = as_points(p, self.dim)
        # Written out rather than as a matmul (which may fuse the products) so
        # the value is the same expression as the native core's dot<D>.
        s = pts[:, 0:1] * self.normals[None, :, 0]
        for i in range(1, self.dim):
            s = s + pts[:, i : i + 1] * self.normals[None, :, i]
        return self.offsets - s

    def compute_gradient(self, p: ArrayLike) -> FloatArray:
        n = len(as_points(p, self.dim))
        return np.broadcast_to(-self.normals, (n, *self.normals.shape)).copy()

    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        n = len(as_points(p, self.dim))
        return np.zeros((n, self.num_barriers, self.dim, self.dim))

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        # Affine along the segment: the minimum is at an end point.
        return np.minimum(self.compute_barrier(p0), self.compute_barrier(p1))

    def segment_interior_minimum(self, p0: FloatArray, p1: FloatArray) -> FloatArray:
        return np.full((len(as_points(p0, self.dim)), self.num_barriers), np.inf)

    def tube_lower_bound(
        self, p0: FloatArray, p1: FloatArray, seg_min: FloatArray, deviation: FloatArray
    ) -> FloatArray:
        # Affine: h(p + e) = h(p) - n.e >= seg_min - |n| delta.
        return seg_min - self.norms[None, :] * deviation[:, None]

    def native_rows(self) -> FloatArray:
        """Rows ``(n_1, ..., n_D, b)``: ``HalfPlane<D>::from_row``'s layout."""
        return np.ascontiguousarray(np.hstack([self.normals, self.offsets[:, None]]))
