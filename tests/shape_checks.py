"""Shape-independent checks of a distance-barrier shape (box, cylinder), shared by their test files.

Every check uses only independent references: a rotation built by hand
(Rodrigues about the fixed axes, no scipy), dense samples of the bare shape's
surface, and the convexity of ``h`` along a segment (a ternary search). The
shape module's own code is what is checked, never the reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cbf_ompl.native import _core

#: numpy vs C++ (`_core._testing.shape_eval`): values, gradients and segment
#: minima are the same expressions (differences seen: <= 2.3e-16); Hessian
#: terms are summed in another order (seen: <= 1.3e-14 for |v| ~ 3).
NATIVE_TOL = 1e-12
NATIVE_HVV_TOL = 1e-10


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation by ``angle`` (rad) about the unit ``axis``: I + sin K + (1 - cos) K^2."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def reference_rotation(angles_deg: tuple[float, ...]) -> np.ndarray:
    """2-D: the counter-clockwise turn; 3-D: roll about x, then pitch about the fixed y, then yaw about the fixed z."""
    if len(angles_deg) == 1:
        t = math.radians(angles_deg[0])
        return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    roll, pitch, yaw = (math.radians(a) for a in angles_deg)
    # Rotations about fixed axes compose by left multiplication, in the order applied.
    out = np.eye(3)
    for axis, angle in ((np.array([1.0, 0, 0]), roll), (np.array([0, 1.0, 0]), pitch), (np.array([0, 0, 1.0]), yaw)):
        out = rodrigues(axis, angle) @ out
    return out


def sampled_distance(points: np.ndarray, surface: np.ndarray) -> np.ndarray:
    """Smallest distance from each point to the sampled surface points, ``(N,)``."""
    out = np.empty(len(points))
    for i, p in enumerate(points):
        out[i] = np.sqrt(np.min(np.sum((surface - p) ** 2, axis=1)))
    return out


def segment_reference(h: Callable[[np.ndarray], np.ndarray], p0: np.ndarray, p1: np.ndarray, m: int = 2001) -> tuple[
    float, float, float
]:
    """(dense-sampled minimum, its spacing, the minimum refined by ternary search) of a convex ``h`` on p0 -> p1."""
    s = np.linspace(0.0, 1.0, m)
    vals = h(p0 + s[:, None] * (p1 - p0))
    k = int(np.argmin(vals))
    lo, hi = s[max(k - 1, 0)], s[min(k + 1, m - 1)]
    f = lambda t: float(h((p0 + t * (p1 - p0))[None])[0])  # noqa: E731
    for _ in range(200):
        a, b = lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0
        if f(a) <= f(b):
            hi = b
        else:
            lo = a
    refined = min(f(0.5 * (lo + hi)), float(vals.min()))
    return float(vals.min()), float(np.linalg.norm(p1 - p0)) / (m - 1), refined


def finite_difference_gradient(h: Callable[[np.ndarray], np.ndarray], p: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Central differences of a scalar ``h`` of one point, ``(D,)``."""
    g = np.empty(len(p))
    for i in range(len(p)):
        e = np.zeros(len(p))
        e[i] = step
        g[i] = (h((p + e)[None])[0] - h((p - e)[None])[0]) / (2.0 * step)
    return g


def ball_points(p0: np.ndarray, radius: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` random points of the ball/disc B(p0, radius), its boundary included, and p0."""
    d = len(p0)
    u = rng.normal(size=(n, d))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    rad = radius * rng.random(n) ** (1.0 / d)
    rad[: n // 4] = radius
    return np.vstack([p0 + u * rad[:, None], p0[None]])


def native_eval(name: str, dim: int, rows: np.ndarray, p0: np.ndarray, p1: np.ndarray, dev: np.ndarray,
                reach: np.ndarray, c_h: float = 1.0, c_g: float = 1.0, margin: float = 0.0) -> dict:
    """The C++ header's answers on its native rows (``_core._testing.shape_eval``)."""
    return _core._testing.shape_eval(
        name, dim, np.ascontiguousarray(rows), np.ascontiguousarray(p0), np.ascontiguousarray(p1),
        np.ascontiguousarray(dev), np.ascontiguousarray(reach), c_h, c_g, margin,
    )


def check_native_agreement(barrier, name: str, p0: np.ndarray, p1: np.ndarray, dev: np.ndarray) -> None:
    """C++ vs numpy: values, gradients, Hessian terms, segment minima within the stated tolerances; gate decisions equal."""
    from cbf_ompl.geometry.barriers.base import STRICT_FLOOR

    dim = p0.shape[1]
    out = native_eval(name, dim, barrier.native_rows(), p0, p1, dev, np.zeros(len(p0)))
    h0 = barrier.compute_barrier(p0)
    np.testing.assert_allclose(out["value"], h0, rtol=0, atol=NATIVE_TOL)
    np.testing.assert_allclose(out["value1"], barrier.compute_barrier(p1), rtol=0, atol=NATIVE_TOL)
    np.testing.assert_allclose(out["gradient"], barrier.compute_gradient(p0), rtol=0, atol=NATIVE_TOL)
    v = p1 - p0
    hvv = np.einsum("ni,nkij,nj->nk", v, barrier.compute_hessian(p0), v)
    np.testing.assert_allclose(out["hvv"], hvv, rtol=NATIVE_HVV_TOL, atol=NATIVE_HVV_TOL)
    seg = barrier.segment_minimum(p0, p1)
    np.testing.assert_allclose(out["segment_min"], seg, rtol=0, atol=NATIVE_TOL)
    tube = barrier.tube_lower_bound(p0, p1, seg, dev)
    # The core may answer with the convexity pretest (lower, but then clear of
    # the floor by PRETEST_BOUND): the admit/refuse decision is the same.
    assert np.all(out["tube"] <= tube + NATIVE_TOL)
    assert np.array_equal(out["tube"] > STRICT_FLOOR, tube > STRICT_FLOOR)


def check_culling(barrier, name: str, p0s: np.ndarray, reaches: np.ndarray, c_h: float, c_g: float, margin: float,
                  rng: np.random.Generator) -> None:
    """Per start point: a row dropped by may_matter is inactive on the whole ball; a kept one's ball meets its cull box."""
    dim = p0s.shape[1]
    out = native_eval(name, dim, barrier.native_rows(), p0s, p0s, np.zeros(len(p0s)), reaches, c_h, c_g, margin)
    boxes = out["cull_box"]
    for p0, reach, keep in zip(p0s, reaches, out["may_matter"] > 0.5):
        h = barrier.compute_barrier(ball_points(p0, reach, 400, rng))  # |grad h| = 1 everywhere
        for k in np.flatnonzero(~keep):
            assert np.all(c_h * (h[:, k] - margin) > c_g), (k, p0, reach, h[:, k].min())
        for k in np.flatnonzero(keep):
            lo, hi = boxes[k, 0], boxes[k, 1]
            nearest = np.minimum(np.maximum(p0, lo), hi)
            assert np.linalg.norm(nearest - p0) <= reach * (1 + 1e-9) + 1e-9, (k, lo, hi)
