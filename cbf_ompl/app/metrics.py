r"""Path quality metrics that mean the same for every planner.

OMPL's own ``PathGeometric.smoothness()`` is evaluated over a path's states,
so it depends on how densely a planner happens to store them: over our
planners' integration states (a few millimetres apart) it reads 10^4 to
10^5, over og.RRTstar's straight segments below 1. Its ``clearance()`` is
the validity checker's, which our scenes do not implement (0 for every
path). The metrics here are computed from the path's reference-point
polyline alone, after resampling it at a fixed arc-length spacing, so two
planners that drive the same curve get the same values however they store
it.

**Resampling.** Points at arc length :math:`0, h, 2h, \dots` along the
polyline of the reference points, and its end point (the last piece is
shorter than :math:`h`); :data:`RESAMPLE_SPACING` :math:`h = 0.1` m.

**Smoothness** (OMPL's formula, ``PathGeometric::smoothness``, on the
resampled points): for each triple of consecutive points with side lengths
:math:`a = |p_{i-1} - p_{i-2}|`, :math:`b = |p_i - p_{i-1}|`,
:math:`c = |p_i - p_{i-2}|`, the outside angle
:math:`\theta = \pi - \arccos\frac{a^2 + b^2 - c^2}{2ab}` gives the discrete
curvature :math:`k = 2\theta / (a + b)`, and the smoothness is
:math:`\sum k^2` [1/m^2 summed]; 0 for a straight path.

**Total turning** :math:`\sum |\theta|` [rad] over the same triples, and
**maximum curvature** :math:`\max k` [1/m].

**Clearance**: the smallest distance [m] from the robot's disc (radius
``robot_radius`` around the reference point; a point for radius 0) to the
nearest *obstacle* (the scene's ellipses before inflation; the bounds are
not obstacles), over the whole polyline, vertices and the straight
segments between them: exact up to rounding, computed with culling so that
it scales to 10^5 obstacles (:mod:`cbf_ompl.app.clearance`). Negative means
the disc overlaps an obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CLEARANCE_SPACING",
    "PathMetrics",
    "RESAMPLE_SPACING",
    "clearance",
    "ellipse_distance",
    "path_metrics",
    "resample_polyline",
    "turning_profile",
]

FloatArray = NDArray[np.float64]
# Obstacle kinds the planar ellipse clearance engine reads (centre, semi-axes, angle).
_PLANAR_ELLIPSES = ("circle", "ellipse")

#: Arc-length spacing [m] of the resampled path for smoothness and curvature.
RESAMPLE_SPACING = 0.1
#: Kept for compatibility: the clearance is no longer sampled (see :func:`clearance`).
CLEARANCE_SPACING = 0.01
# Bisection steps of the point-to-ellipse distance (halves a bracket of at
# most ~1e3 to below 1e-15 relative).
_BISECTIONS = 90


@dataclass(frozen=True)
class PathMetrics:
    """Metrics of one path (see the module docstring for the definitions).

    Attributes
    ----------
    length
        Arc length of the reference point [m].
    smoothness
        OMPL's smoothness on the path resampled every :data:`RESAMPLE_SPACING`.
    total_turning
        Sum of the absolute turning angles of the resampled path [rad].
    max_curvature
        Largest discrete curvature of the resampled path [1/m].
    clearance
        Smallest distance of the robot disc to an obstacle [m] (``inf``
        without obstacles).
    """

    length: float
    smoothness: float
    total_turning: float
    max_curvature: float
    clearance: float


def resample_polyline(points: ArrayLike, spacing: float = RESAMPLE_SPACING) -> FloatArray:
    """Points at arc lengths ``0, spacing, 2 spacing, ...`` along a polyline, and its end.

    Parameters
    ----------
    points
        ``(L, D)`` polyline vertices (``D`` = 2 or 3).
    spacing
        Arc-length spacing [m], positive.

    Returns
    -------
    ndarray
        ``(M, D)`` points; zero-length pieces of the polyline are skipped,
        so a path that turns on the spot has a corner there.
    """
    p = _as_polyline(points)
    if len(p) < 2:
        return p.copy()
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(s[-1])
    if total <= 0.0:
        return p[:1].copy()
    targets = np.arange(0.0, total, spacing)
    if total - targets[-1] > 1e-12 * max(1.0, total):
        targets = np.append(targets, total)
    # Index of the segment holding each target (skipping zero-length ones).
    k = np.clip(np.searchsorted(s, targets, side="right") - 1, 0, len(seg) - 1)
    frac = np.where(seg[k] > 0.0, (targets - s[k]) / np.where(seg[k] > 0.0, seg[k], 1.0), 0.0)
    out = p[k] + frac[:, None] * (p[k + 1] - p[k])
    out[-1] = p[-1]
    return out


def turning_profile(points: ArrayLike) -> tuple[FloatArray, FloatArray]:
    r"""Outside angles :math:`\theta_i` [rad] and curvatures :math:`k_i` [1/m] at interior points.

    The triple formula of OMPL's ``PathGeometric::smoothness``; a triple
    with a zero-length side or a degenerate cosine (outside ``(-1, 1)``,
    i.e. collinear) contributes 0, as in OMPL.
    """
    p = _as_polyline(points)
    if len(p) < 3:
        return np.zeros(0), np.zeros(0)
    d = np.linalg.norm(np.diff(p, axis=0), axis=1)
    a, b = d[:-1], d[1:]
    c = np.linalg.norm(p[2:] - p[:-2], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cosv = (a * a + b * b - c * c) / (2.0 * a * b)
    ok = (a > 0.0) & (b > 0.0) & (cosv > -1.0) & (cosv < 1.0)
    theta = np.where(ok, math.pi - np.arccos(np.where(ok, cosv, 0.0)), 0.0)
    k = np.where(ok, 2.0 * theta / np.where(ok, a + b, 1.0), 0.0)
    return theta, k


def _as_polyline(points: ArrayLike) -> FloatArray:
    """``points`` as an ``(L, D)`` float array (a flat pair is one planar point)."""
    p = np.asarray(points, dtype=float)
    return p.reshape(-1, 2) if p.ndim < 2 else p


def ellipse_distance(points: ArrayLike, center: ArrayLike, semi_axes: ArrayLike, angle_deg: float) -> FloatArray:
    """Euclidean distance of each point to a filled ellipse (0 inside).

    Eberly's bisection for the closest point of an ellipse ("Distance from
    a point to an ellipse", 2013), vectorised; exact up to rounding, also
    for circles and for degenerate ellipses (a zero semi-axis is a segment).
    """
    q = np.asarray(points, dtype=float).reshape(-1, 2)
    th = math.radians(float(angle_deg))
    c, s = math.cos(th), math.sin(th)
    dx, dy = q[:, 0] - float(center[0]), q[:, 1] - float(center[1])
    u, v = np.abs(c * dx + s * dy), np.abs(-s * dx + c * dy)
    e0, e1 = float(semi_axes[0]), float(semi_axes[1])
    if e0 < e1:  # the method wants the major axis first
        e0, e1, u, v = e1, e0, v, u
    if e0 <= 0.0:
        return np.hypot(u, v)
    if e1 <= 0.0:  # a segment [-e0, e0] on the first axis
        return np.hypot(np.maximum(u - e0, 0.0), v)
    # A circle: the closed form; the bisection made the clearance metric slow
    # (docs/performance.md, "Measurements behind constants in the code").
    if e0 == e1:
        return np.maximum(np.hypot(u, v) - e0, 0.0)
    z0, z1 = u / e0, v / e1
    g = z0 * z0 + z1 * z1 - 1.0
    inside = g <= 0.0
    r0 = (e0 / e1) ** 2
    # Bracket of the root of G(t) = (r0 z0 / (t + r0))^2 + (z1 / (t + 1))^2 - 1 for outside points.
    lo = np.maximum(z1 - 1.0, 0.0)
    hi = np.maximum(np.hypot(r0 * z0, z1) - 1.0, lo)
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        gm = (r0 * z0 / (mid + r0)) ** 2 + (z1 / (mid + 1.0)) ** 2 - 1.0
        lo = np.where(gm > 0.0, mid, lo)
        hi = np.where(gm > 0.0, hi, mid)
    t = 0.5 * (lo + hi)
    x0 = r0 * u / (t + r0)
    x1 = v / (t + 1.0)
    dist = np.hypot(x0 - u, x1 - v)
    return np.where(inside, 0.0, dist)


def clearance(points: ArrayLike, scene: Any) -> float:
    """Smallest distance [m] of the robot disc (ball) to an obstacle along the polyline ``points``.

    Parameters
    ----------
    points
        ``(L, D)`` reference points of the path, ``D = scene.dim``.
    scene
        The :class:`~cbf_ompl.geometry.scene.Scene` (obstacles before inflation and
        ``robot_radius``).

    Returns
    -------
    float
        ``min over the path and the obstacles of dist(p, obstacle) - robot_radius``;
        ``inf`` for a scene without obstacles, ``nan`` for an empty path.
    """
    from .clearance import obstacle_arrays, polyline_clearance, shapes_polyline_clearance

    p = np.asarray(points, dtype=float).reshape(-1, int(scene.dim))
    if len(p) == 0:
        return math.nan
    if not scene.obstacles:
        return math.inf
    if scene.dim == 2 and all(o.kind in _PLANAR_ELLIPSES for o in scene.obstacles):
        # Planar ellipses: the culled engine that scales to 10^5 obstacles.
        return polyline_clearance(p, obstacle_arrays(scene.obstacles)) - float(scene.robot_radius)
    return shapes_polyline_clearance(p, scene.obstacles) - float(scene.robot_radius)


def path_metrics(states: ArrayLike, scene: Any, spacing: float = RESAMPLE_SPACING, robot: Any = None) -> PathMetrics:
    """All metrics of a path given as ``(L, n)`` states.

    Parameters
    ----------
    states
        Path states.
    scene
        The scene, for the clearance (2-D or 3-D).
    spacing
        Resampling spacing [m] (default :data:`RESAMPLE_SPACING`).
    robot
        Gives the reference points (:meth:`~cbf_ompl.robots.Robot.position`);
        without it they are the first ``scene.dim`` state entries (true for
        every robot of :mod:`cbf_ompl.robots`).
    """
    q = np.asarray(states, dtype=float)
    dim = int(scene.dim)
    if q.ndim != 2 or not len(q):
        pts = np.zeros((0, dim))
    else:
        pts = np.asarray(robot.position(q) if robot is not None else q[:, :dim], dtype=float)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if len(pts) >= 2 else 0.0
    theta, k = turning_profile(resample_polyline(pts, spacing))
    return PathMetrics(
        length=length,
        smoothness=float(np.sum(k * k)),
        total_turning=float(np.sum(np.abs(theta))),
        max_curvature=float(k.max()) if len(k) else 0.0,
        clearance=clearance(pts, scene),
    )
