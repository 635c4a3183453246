r"""The exact clearance of a polyline to many ellipses, with culling.

:func:`polyline_clearance` is :func:`cbf_ompl.app.metrics.clearance`'s
engine: the smallest Euclidean distance from any point of a polyline (its
vertices *and* the straight segments between them) to any of ``K`` filled
ellipses. It is exact up to rounding, and its cost grows with the number of
segment-obstacle pairs that can hold the minimum, not with their product:

1. **Chunk culling.** Consecutive vertices are grouped into chunks of
   :data:`CHUNK` segments with a bounding circle :math:`(c_C, r_C)`. For a
   chunk and an obstacle with centre :math:`c_o`, semi-axes
   :math:`M_o \ge m_o`, every point of the chunk is at least
   :math:`|c_C - c_o| - r_C - M_o` and the chunk's first vertex at most
   :math:`\max(|v - c_o| - m_o, 0)` from the obstacle (the ellipse lies in
   its circumscribed disc and contains its inscribed one). Pairs whose lower
   bound exceeds the smallest upper bound :math:`U` cannot hold the minimum.
2. **Vertices.** The exact distances of the surviving pairs' vertices
   (Eberly's method for the closest point, in closed form for circles and
   degenerate ellipses) lower :math:`U`.
3. **Segments.** The distance to a convex set is convex and 1-Lipschitz
   along a segment of length :math:`\ell` with end distances
   :math:`d_0, d_1`, so the segment's minimum is at least
   :math:`(d_0 + d_1 - \ell)/2`; only segments whose bound is below
   :math:`U` are refined, by bisection on the sign of the derivative
   :math:`\langle p_1 - p_0, q - x^*(q)\rangle` (:math:`x^*` the closest
   point), which converges to the minimum of a convex function.

Work is done in bounded batches (:data:`_PAIRS_PER_BATCH` pairs), so memory
stays small and a signal (SIGTERM, Ctrl-C: Python raises in the main thread
between two numpy calls) stops it promptly even with 10^5 obstacles.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CHUNK",
    "ObstacleArrays",
    "closest_points",
    "obstacle_arrays",
    "polyline_clearance",
    "shapes_polyline_clearance",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Segments per chunk of the culling pass.
CHUNK = 32
# Chunk-obstacle pairs (and later segment-obstacle pairs) evaluated per numpy batch.
_PAIRS_PER_BATCH = 1 << 18
# Newton steps of Eberly's root (monotone from the left; stops once no value moves).
_NEWTON_STEPS = 200
# Bisection steps on the segment parameter (2^-60 of the segment).
_SEGMENT_STEPS = 60


class ObstacleArrays:
    """The obstacles' centres, rotations and semi-axes as arrays (built once per scene)."""

    def __init__(self, obstacles: Sequence[Any]) -> None:
        self.centers = np.array([o.center for o in obstacles], dtype=float).reshape(-1, 2)
        ab = np.array([o.semi_axes for o in obstacles], dtype=float).reshape(-1, 2)
        th = np.radians(np.array([float(o.angle_deg) for o in obstacles], dtype=float))
        self.cos, self.sin = np.cos(th), np.sin(th)
        self.a, self.b = ab[:, 0].copy(), ab[:, 1].copy()
        self.major = ab.max(axis=1) if len(ab) else np.zeros(0)
        self.minor = ab.min(axis=1) if len(ab) else np.zeros(0)

    def __len__(self) -> int:
        return len(self.centers)


def closest_points(q: FloatArray, obs: ObstacleArrays, idx: IntArray) -> tuple[FloatArray, FloatArray]:
    """Distance of each point ``q[i]`` to ellipse ``idx[i]`` (0 inside) and the closest point.

    Returns ``(dist (N,), closest (N, 2))`` in world coordinates; a point
    inside its ellipse is its own closest point.
    """
    c, s = obs.cos[idx], obs.sin[idx]
    dx, dy = q[:, 0] - obs.centers[idx, 0], q[:, 1] - obs.centers[idx, 1]
    u, v = c * dx + s * dy, -s * dx + c * dy
    a, b = obs.a[idx], obs.b[idx]
    # Eberly wants the major axis first: swap coordinates where b > a.
    swap = b > a
    e0, e1 = np.where(swap, b, a), np.where(swap, a, b)
    x, y = np.where(swap, v, u), np.where(swap, u, v)
    ax_, ay_ = np.abs(x), np.abs(y)
    cx, cy = _closest_first_quadrant(ax_, ay_, e0, e1)
    cx, cy = np.copysign(cx, x), np.copysign(cy, y)
    lu, lv = np.where(swap, cy, cx), np.where(swap, cx, cy)
    dist = np.hypot(lu - u, lv - v)
    wx = obs.centers[idx, 0] + c * lu - s * lv
    wy = obs.centers[idx, 1] + s * lu + c * lv
    return dist, np.stack([wx, wy], axis=1)


def _closest_first_quadrant(u: FloatArray, v: FloatArray, e0: FloatArray, e1: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Closest point of the filled ellipse ``e0 >= e1 >= 0`` to ``(u, v)``, ``u, v >= 0``."""
    out_x, out_y = u.copy(), v.copy()  # inside: the point itself
    point = e0 <= 0.0
    seg = ~point & (e1 <= 0.0)
    circle = ~point & ~seg & (e0 == e1)
    gen = ~point & ~seg & ~circle
    out_x[point], out_y[point] = 0.0, 0.0
    out_x[seg], out_y[seg] = np.minimum(u[seg], e0[seg]), 0.0
    r = np.hypot(u[circle], v[circle])
    far = r > e0[circle]
    scale = np.where(far, e0[circle] / np.where(far, r, 1.0), 1.0)
    out_x[circle], out_y[circle] = u[circle] * scale, v[circle] * scale
    if gen.any():
        gx, gy = _eberly(u[gen], v[gen], e0[gen], e1[gen])
        out_x[gen], out_y[gen] = gx, gy
    return out_x, out_y


def _eberly(u: FloatArray, v: FloatArray, e0: FloatArray, e1: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eberly's closest point for proper ellipses (``e0 > e1 > 0``), points outside or inside.

    The root of :math:`G(t) = (r_0 z_0/(t + r_0))^2 + (z_1/(t + 1))^2 - 1`,
    :math:`r_0 = (e_0/e_1)^2`, is found by Newton's method from
    :math:`t_0 = \\max(z_1 - 1, 0)`, where :math:`G \\ge 0`: :math:`G` is
    convex and decreasing for :math:`t > -1`, so the iterates rise
    monotonically to the root without overshooting.
    """
    z0, z1 = u / e0, v / e1
    inside = z0 * z0 + z1 * z1 <= 1.0
    r0 = (e0 / e1) ** 2
    n0 = r0 * z0
    t = np.maximum(z1 - 1.0, 0.0)
    for _ in range(_NEWTON_STEPS):
        a0, a1 = n0 / (t + r0), z1 / (t + 1.0)
        g = a0 * a0 + a1 * a1 - 1.0
        dg = -2.0 * (a0 * a0 / (t + r0) + a1 * a1 / (t + 1.0))
        step = np.where(inside | (g <= 0.0) | (dg >= 0.0), 0.0, -g / np.where(dg < 0.0, dg, -1.0))
        t_new = t + step
        if np.array_equal(t_new, t):
            break
        t = t_new
    x0, x1 = r0 * u / (t + r0), v / (t + 1.0)
    return np.where(inside, u, x0), np.where(inside, v, x1)


def _batches(n: int, per: int) -> Iterator[slice]:
    step = max(1, _PAIRS_PER_BATCH // max(per, 1))
    for lo in range(0, n, step):
        yield slice(lo, min(n, lo + step))


def _chunk_pairs(p: FloatArray, obs: ObstacleArrays) -> tuple[IntArray, IntArray]:
    """Chunk and obstacle indices of the pairs that can hold the minimum (step 1)."""
    n_seg = max(len(p) - 1, 1)
    starts = np.arange(0, n_seg, CHUNK)
    lo_xy = np.stack([np.minimum.reduceat(p[:-1] if len(p) > 1 else p, starts, axis=0)]).reshape(-1, 2)
    hi_xy = np.stack([np.maximum.reduceat(p[:-1] if len(p) > 1 else p, starts, axis=0)]).reshape(-1, 2)
    ends = np.minimum(starts + CHUNK, len(p) - 1)
    lo_xy, hi_xy = np.minimum(lo_xy, p[ends]), np.maximum(hi_xy, p[ends])
    cc, rc = 0.5 * (lo_xy + hi_xy), 0.5 * np.hypot(*(hi_xy - lo_xy).T)
    first = p[starts]
    upper = math.inf
    lower_parts: list[FloatArray] = []
    for sl in _batches(len(obs), len(cc)):
        oc = obs.centers[sl]
        d_c = np.hypot(cc[:, None, 0] - oc[None, :, 0], cc[:, None, 1] - oc[None, :, 1])
        lower_parts.append(d_c - rc[:, None] - obs.major[None, sl])
        d_v = np.hypot(first[:, None, 0] - oc[None, :, 0], first[:, None, 1] - oc[None, :, 1])
        upper = min(upper, float(np.maximum(d_v - obs.minor[None, sl], 0.0).min()))
    lower = np.concatenate(lower_parts, axis=1)
    ci, oi = np.nonzero(lower <= upper)
    return ci.astype(np.int64), oi.astype(np.int64)


_CACHE: list[Any] = [None, None]


def obstacle_arrays(obstacles: Sequence[Any]) -> ObstacleArrays:
    """:class:`ObstacleArrays` of a scene's obstacle tuple, cached for the last tuple seen."""
    if _CACHE[0] is not obstacles:
        _CACHE[0], _CACHE[1] = obstacles, ObstacleArrays(obstacles)
    return _CACHE[1]


def polyline_clearance(xy: FloatArray, obs: ObstacleArrays) -> float:
    """Exact smallest distance from the polyline ``xy`` (``(L, 2)``, ``L >= 1``) to the obstacles.

    ``inf`` without obstacles; 0 when the polyline touches or enters one.
    """
    p = np.ascontiguousarray(xy, dtype=float).reshape(-1, 2)
    if len(obs) == 0 or len(p) == 0:
        return math.inf
    ci, oi = _chunk_pairs(p, obs)
    n_seg = len(p) - 1
    # Expand each pair to the vertices of its chunk (first..last vertex).
    best = math.inf
    vert_i, vert_o = [], []
    for k in range(CHUNK + 1):
        vi = ci * CHUNK + k
        keep = vi <= max(n_seg, 0)
        vert_i.append(vi[keep])
        vert_o.append(oi[keep])
    vi_all, vo_all = np.concatenate(vert_i), np.concatenate(vert_o)
    d_vert = np.empty(len(vi_all))
    for sl in _batches(len(vi_all), 1):
        d_vert[sl] = closest_points(p[vi_all[sl]], obs, vo_all[sl])[0]
    if len(d_vert):
        best = float(d_vert.min())
    if n_seg == 0 or best == 0.0:
        return best
    # Segments: the pairs (segment j, obstacle o) whose both end vertices were evaluated.
    key = vi_all * len(obs) + vo_all
    order = np.argsort(key, kind="stable")
    key_sorted, d_sorted = key[order], d_vert[order]
    si, so = ci.repeat(CHUNK), oi.repeat(CHUNK)
    si = si * CHUNK + np.tile(np.arange(CHUNK), len(ci))
    keep = si < n_seg
    si, so = si[keep], so[keep]
    d0 = d_sorted[np.searchsorted(key_sorted, si * len(obs) + so)]
    d1 = d_sorted[np.searchsorted(key_sorted, (si + 1) * len(obs) + so)]
    length = np.hypot(*(p[si + 1] - p[si]).T)
    # The bound's own rounding (a few ulps) must not drop the minimising segment.
    cand = (d0 + d1 - length) * 0.5 - 1e-12 * (1.0 + best) < best
    if cand.any():
        best = min(best, _refine(p[si[cand]], p[si[cand] + 1], obs, so[cand]))
    return best


def _refine(p0: FloatArray, p1: FloatArray, obs: ObstacleArrays, idx: IntArray) -> float:
    """Exact minimum over the segments ``p0[i] -> p1[i]`` of the distance to ellipse ``idx[i]``.

    Circles (and points) in closed form: the distance from the centre to the
    segment, less the radius; other ellipses by bisection on the slope.
    """
    round_ = obs.a[idx] == obs.b[idx]
    best = _round_segments(p0[round_], p1[round_], obs, idx[round_])
    p0, p1, idx = p0[~round_], p1[~round_], idx[~round_]
    for sl in _batches(len(idx), 1):
        a, b, o = p0[sl], p1[sl], idx[sl]
        d = b - a
        lo, hi = np.zeros(len(o)), np.ones(len(o))
        for _ in range(_SEGMENT_STEPS):
            mid = 0.5 * (lo + hi)
            q = a + mid[:, None] * d
            dist, x = closest_points(q, obs, o)
            slope = np.einsum("ij,ij->i", d, q - x)
            # Convex: a non-negative slope puts the minimum at or before mid.
            hi = np.where(slope >= 0.0, mid, hi)
            lo = np.where(slope >= 0.0, lo, mid)
        ends = [closest_points(a + t[:, None] * d, obs, o)[0] for t in (lo, hi)]
        best = min(best, float(np.minimum(*ends).min()))
    return best


def _round_segments(p0: FloatArray, p1: FloatArray, obs: ObstacleArrays, idx: IntArray) -> float:
    """Smallest distance of the segments to circles ``idx`` (radius ``a``), 0 where they meet."""
    if not len(idx):
        return math.inf
    c = obs.centers[idx]
    d = p1 - p0
    dd = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", c - p0, d) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
    gap = np.hypot(*(p0 + t[:, None] * d - c).T) - obs.a[idx]
    return float(np.maximum(gap, 0.0).min())


def shapes_polyline_clearance(points: FloatArray, obstacles: Sequence[Any]) -> float:
    r"""Smallest distance from the polyline ``points`` (``(L, D)``, any ``D``) to convex shapes.

    The engine for every scene that is not planar ellipses: it calls only
    each shape's exact ``distance(points)``. Vertices are evaluated per
    obstacle; a segment of length :math:`\ell` with end distances
    :math:`d_0, d_1` is at least :math:`(d_0 + d_1 - \ell)/2` from the
    (convex) shape, so only segments whose bound is below the best value so
    far are refined, by a ternary search on the convex distance along the
    segment (:data:`_SEGMENT_STEPS` steps). Exact up to the search's
    :math:`(2/3)^{60} \approx 3 \cdot 10^{-11}` of a segment.
    ``inf`` without obstacles; 0 when the polyline touches or enters one.
    """
    p = np.ascontiguousarray(points, dtype=float)
    if not len(obstacles) or not len(p):
        return math.inf
    d_vert = [np.asarray(ob.distance(p), dtype=float) for ob in obstacles]
    best = float(min(d.min() for d in d_vert))
    if len(p) < 2 or best == 0.0:
        return best
    length = np.linalg.norm(np.diff(p, axis=0), axis=1)
    for ob, d in zip(obstacles, d_vert):
        cand = np.flatnonzero((d[:-1] + d[1:] - length) * 0.5 - 1e-12 * (1.0 + best) < best)
        if len(cand):
            best = min(best, _ternary_segments(p[cand], p[cand + 1], ob))
    return best


def _ternary_segments(p0: FloatArray, p1: FloatArray, shape: Any) -> float:
    """Minimum over the segments ``p0[i] -> p1[i]`` of the (convex) distance to ``shape``."""
    lo, hi = np.zeros(len(p0)), np.ones(len(p0))
    d = p1 - p0
    for _ in range(_SEGMENT_STEPS):
        m1, m2 = lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0
        f = np.asarray(shape.distance(np.vstack([p0 + m1[:, None] * d, p0 + m2[:, None] * d])), dtype=float)
        left = f[: len(p0)] <= f[len(p0) :]
        hi, lo = np.where(left, m2, hi), np.where(left, lo, m1)
    ends = np.vstack([p0 + lo[:, None] * d, p0 + hi[:, None] * d])
    return float(np.asarray(shape.distance(ends), dtype=float).min())
