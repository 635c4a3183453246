r"""The smallest barrier value at many points, with culling (:meth:`Scene.min_barrier`'s engine).

The plain minimum evaluates every ellipse barrier at every point, which is
``N x K`` work: with 10^4 obstacles, seconds per path. Here points are
taken in chunks of :data:`CHUNK` with a bounding ball :math:`(c_C, r_C)`;
with :math:`d = |c_C - c_k|` and :math:`\lambda_{\min}, \lambda_{\max}` the
eigenvalues of :math:`E_k`, every point of the chunk has

.. math:: \lambda_{\min}\max(d - r_C, 0)^2 - 1 \le h_k(p) \le \lambda_{\max}(d + r_C)^2 - 1,

so a barrier whose lower bound exceeds the smallest upper bound (or every
point's bounds value) cannot be any point's minimum and is skipped. The
values that are evaluated come from the barrier's own
:meth:`~cbf_ompl.geometry.shapes.ellipse.EllipseBarrier.compute_barrier`,
so the result equals the plain minimum bit for bit. Other shapes' barriers
are evaluated whole. Chunks are small numpy calls, so a signal stops a long
evaluation promptly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from collections.abc import Sequence

from .barriers.base import Barrier, as_points, norm_last
from .barriers.half_plane import HalfPlaneBarrier
from .shapes.ellipse import EllipseBarrier

__all__ = ["CHUNK", "culled_min_value"]

#: Points per culling chunk.
CHUNK = 256
# Below this many barriers the plain minimum is as fast.
_PLAIN_BELOW = 64


def culled_min_value(obstacles: Sequence[Barrier], bounds: HalfPlaneBarrier, points: ArrayLike) -> NDArray[np.float64]:
    """Smallest value of the obstacle and bounds barriers at each point, shape ``(N,)``."""
    pts = as_points(points, bounds.dim)
    out = bounds.compute_barrier(pts).min(axis=1) if bounds.num_barriers else np.full(len(pts), np.inf)
    for bar in obstacles:
        if bar.num_barriers == 0:
            continue
        if isinstance(bar, EllipseBarrier) and bar.num_barriers >= _PLAIN_BELOW:
            out = _culled(bar, pts, out)
        else:
            out = np.minimum(out, bar.compute_barrier(pts).min(axis=1))
    return out


def _culled(obstacles: EllipseBarrier, pts: NDArray[np.float64], out: NDArray[np.float64]) -> NDArray[np.float64]:
    lam_min = obstacles.lambda_min
    lam_max = obstacles.lambda_max
    for lo in range(0, len(pts), CHUNK):
        chunk = pts[lo : lo + CHUNK]
        if not np.isfinite(chunk).all():
            idx = None  # NaN points: the plain minimum (NaN), as BarrierSet gives
        else:
            c_lo, c_hi = chunk.min(axis=0), chunk.max(axis=0)
            cc, rc = 0.5 * (c_lo + c_hi), 0.5 * float(norm_last(c_hi - c_lo))
            d = norm_last(obstacles.centers - cc[None, :])
            lower = lam_min * np.maximum(d - rc, 0.0) ** 2 - 1.0
            upper = float((lam_max * (d + rc) ** 2 - 1.0).min())
            threshold = min(upper, float(out[lo : lo + CHUNK].max()))
            # A margin far above the bounds' rounding, so no minimum is lost to it.
            idx = np.nonzero(lower <= threshold + 1e-9 * (1.0 + abs(threshold)))[0]
        h = obstacles.compute_barrier(chunk, indices=idx)
        if h.shape[1]:
            out[lo : lo + CHUNK] = np.minimum(out[lo : lo + CHUNK], h.min(axis=1))
    return out
