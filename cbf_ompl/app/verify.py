r"""An independent free-space check of a returned path.

:func:`verify_path` re-checks a path with its own, deliberately simple
geometry, sharing no code with :mod:`cbf_ompl.geometry.barriers` (which both the
steering and OMPL's validity checker use), so that a bug there cannot hide
itself in the benchmark's ``unsafe states`` column.

A point :math:`p` is inside obstacle :math:`k` when, rotated into the
ellipse's frame, :math:`(x/\tilde a)^2 + (y/\tilde b)^2 \le 1` with the
inflated semi-axes :math:`\tilde a = a + r_r`, :math:`\tilde b = b + r_r`;
it is out of bounds when outside the (inclusive) bounds box. Segments
between consecutive states are sampled every :data:`SEGMENT_RESOLUTION`
metres, ends included. Where the path carries controls (the inputs held
between consecutive states, as in an ``oc.PathControl``), each is checked
against the robot's input box ``robot.input_low <= w <= robot.input_high``
(within :data:`INPUT_TOLERANCE`).

With many obstacles, each chunk of consecutive points is checked only
against the obstacles that can reach it (a bound from the circumscribed
circle, :func:`_chunk_candidates`). The culling and the obstacle table are
this module's own, so the check stays independent of the planner's gate.

On a map scene (``scene.map`` set) the path is also checked against the raw
grid, not against the barriers that cover it: a state is unsafe when the
robot disc of radius :math:`r_r` around its reference point meets a blocked
(occupied, or unknown unless ``unknown = "free"``) closed cell, a segment
when the disc swept along it does. Both tests are exact distances from a
point or a segment to the cells' squares
(:meth:`~cbf_ompl.geometry.gridmap.GridMap.points_distance`,
:meth:`~cbf_ompl.geometry.gridmap.GridMap.segment_clearance`), not samples. Grid
clearances farther than :data:`GRID_REACH` beyond the robot radius are not
measured (they count as infinite in ``min_clearance``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ParameterError
from ..geometry.shapes._ellipse_geometry import inflated_semi_axes

__all__ = [
    "GRID_REACH",
    "INPUT_TOLERANCE",
    "SEGMENT_RESOLUTION",
    "VerifyReport",
    "verify_path",
]

log = logging.getLogger(__name__)

#: Sampling step along each segment [m] (1 mm).
SEGMENT_RESOLUTION = 1e-3
#: Allowed excess of an input over its bound, relative to ``max(1, |bound|)``
#: (QP solvers meet bounds to about 1e-12).
INPUT_TOLERANCE = 1e-9
#: How far beyond the robot radius grid clearances are measured [m].
GRID_REACH = 0.5
# Points checked per batch, to bound memory on long paths with many obstacles.
_BATCH = 200_000
# Consecutive points that share one obstacle culling (see _chunk_candidates).
_CHUNK = 256
# Up to this many obstacles every point is checked against all of them (faster than culling).
_CULL_ABOVE = 32


@dataclass(frozen=True)
class VerifyReport:
    """Result of :func:`verify_path`.

    Attributes
    ----------
    unsafe_states
        Number of path states whose reference point is not free.
    unsafe_segments
        Number of segments between consecutive states with a sampled point
        that is not free.
    min_clearance
        Smallest clearance over all states and sampled points [m]: the
        distance to the bounds, or for an ellipse the lower bound
        :math:`(s - 1)\\min(\\tilde a, \\tilde b)` of the distance, where
        :math:`s^2` is the ellipse's level; non-positive means not free.
        ``inf`` for an empty path in an obstacle-free scene.
    states, segments
        Number of states and segments checked.
    unsafe_inputs
        Number of controls outside the robot's input bounds (0 when the path
        carries no controls).
    inputs
        Number of controls checked.
    """

    unsafe_states: int
    unsafe_segments: int
    min_clearance: float
    states: int
    segments: int
    unsafe_inputs: int = 0
    inputs: int = 0

    @property
    def safe(self) -> bool:
        """True when no state, no segment and no input is unsafe."""
        return self.unsafe_states == 0 and self.unsafe_segments == 0 and self.unsafe_inputs == 0


def _clearance(points: NDArray[np.float64], scene: Any) -> NDArray[np.float64]:
    r"""Clearance lower bound of each ``(N, 2)`` point: > 0 free, <= 0 not free.

    The bounds' clearance and, over the obstacles, the smallest
    :math:`(s - 1)\min(\tilde a, \tilde b)`. Obstacles are culled per chunk
    of :data:`_CHUNK` consecutive points (:func:`_chunk_candidates`): the
    sign of every point's value and the smallest value over all points are
    exact; a point's value may be larger than its true minimum over all
    obstacles only where both are positive and above its chunk's minimum.
    """
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    x, y = points[:, 0], points[:, 1]
    # Bounds are inclusive: a point on the boundary has clearance 0 but is
    # free, so bounds clearance is shifted by a tiny epsilon below.
    out = np.minimum.reduce([x - x_lo, x_hi - x, y - y_lo, y_hi - y]) + 1e-12
    out = np.where(np.isnan(out), -np.inf, out)
    if not scene.obstacles or not len(points):
        return out
    table = _obstacle_table(scene)
    if len(table.cx) <= _CULL_ABOVE:
        return np.minimum(out, _obstacle_values(points, table, np.arange(len(table.cx))).min(axis=1))
    for lo in range(0, len(points), _CHUNK):
        pts = points[lo : lo + _CHUNK]
        cand = _chunk_candidates(pts, table)
        if len(cand):
            out[lo : lo + _CHUNK] = np.minimum(out[lo : lo + _CHUNK], _obstacle_values(pts, table, cand).min(axis=1))
    return np.where(np.isnan(out), -np.inf, out)


class _ObstacleTable:
    """The inflated obstacles as arrays; computed here, not taken from the barriers (independence)."""

    def __init__(self, scene: Any) -> None:
        obs = self.obstacles = scene.obstacles
        inflated = np.asarray(
            inflated_semi_axes([ob.semi_axes for ob in obs], scene.robot_radius, scene.inflation), dtype=float
        ).reshape(-1, 2)
        th = np.radians(np.array([float(ob.angle_deg) for ob in obs], dtype=float))
        self.cx = np.array([float(ob.center[0]) for ob in obs])
        self.cy = np.array([float(ob.center[1]) for ob in obs])
        self.cos, self.sin = np.cos(th), np.sin(th)
        self.a, self.b = inflated[:, 0].copy(), inflated[:, 1].copy()
        self.degenerate = (self.a <= 0.0) | (self.b <= 0.0)
        self.major = np.maximum(self.a, self.b)
        self.minor = np.minimum(self.a, self.b)


_TABLES: list[Any] = [None, None]


def _obstacle_table(scene: Any) -> _ObstacleTable:
    key = (id(scene.obstacles), float(scene.robot_radius), scene.inflation)
    # The table holds the obstacles tuple, so its id cannot be reused while cached.
    if _TABLES[0] != key or _TABLES[1].obstacles is not scene.obstacles:
        _TABLES[0], _TABLES[1] = key, _ObstacleTable(scene)
    return _TABLES[1]


def _obstacle_values(pts: NDArray[np.float64], t: _ObstacleTable, idx: NDArray[np.int64]) -> NDArray[np.float64]:
    """``(len(pts), len(idx))`` clearance lower bounds of the points to the obstacles ``idx``."""
    dx = pts[:, 0:1] - t.cx[idx]
    dy = pts[:, 1:2] - t.cy[idx]
    # Rotate by -theta into the ellipse frame.
    u = t.cos[idx] * dx + t.sin[idx] * dy
    v = -t.sin[idx] * dx + t.cos[idx] * dy
    a, b = t.a[idx], t.b[idx]
    with np.errstate(divide="ignore", invalid="ignore"):
        level = np.sqrt((u / a) ** 2 + (v / b) ** 2)
        value = (level - 1.0) * t.minor[idx]
    # A degenerate (zero-size) obstacle only covers its centre line.
    covered = (np.abs(u) <= a) & (np.abs(v) <= b)
    return np.where(t.degenerate[idx], np.where(covered, 0.0, np.inf), value)


def _chunk_candidates(pts: NDArray[np.float64], t: _ObstacleTable) -> NDArray[np.int64]:
    r"""Obstacles that can make a point of ``pts`` unsafe or hold the chunk's smallest value.

    With :math:`M \ge m` the semi-axes, :math:`s \ge |p - c| / M`, so every
    point within :math:`r_C` of the chunk's centre :math:`c_C` has a value of
    at least :math:`((|c_C - c| - r_C)/M - 1)\,m`; an obstacle whose bound
    exceeds both 0 and the chunk's first point's smallest value (an upper
    bound of the chunk's minimum) is skipped. A degenerate obstacle counts
    where its centre line may be within reach.
    """
    finite = pts[np.isfinite(pts).all(axis=1)]
    if not len(finite):
        return np.zeros(0, dtype=np.int64)  # NaN points are already -inf
    lo, hi = finite.min(axis=0), finite.max(axis=0)
    cc, rc = 0.5 * (lo + hi), 0.5 * float(np.hypot(*(hi - lo)))
    gap = np.hypot(t.cx - cc[0], t.cy - cc[1]) - rc
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(t.degenerate, np.where(gap <= t.major, -np.inf, np.inf), (gap / t.major - 1.0) * t.minor)
    first = _obstacle_values(finite[:1], t, np.arange(len(t.cx)))[0]
    threshold = max(float(first.min()), 0.0)
    return np.nonzero(bound <= threshold)[0].astype(np.int64)


def _segment_points(p0: NDArray[np.float64], p1: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Sample points of each segment and the segment index of every point."""
    lengths = np.hypot(*(p1 - p0).T)
    counts = np.maximum(np.ceil(lengths / SEGMENT_RESOLUTION).astype(np.int64), 1) + 1
    seg = np.repeat(np.arange(len(p0)), counts)
    starts = np.cumsum(counts) - counts
    k = np.arange(counts.sum()) - np.repeat(starts, counts)
    t = k / np.repeat(counts - 1, counts)
    pts = p0[seg] + t[:, None] * (p1 - p0)[seg]
    return pts, seg


def _unsafe_inputs(controls: ArrayLike, robot: Any, n_segments: int) -> tuple[int, int]:
    """Count the controls outside the robot's input box; returns ``(unsafe, checked)``."""
    if robot is None:
        raise ParameterError("robot", None, "controls are checked against the robot's input bounds: give the robot")
    w = np.asarray(controls, dtype=float)
    low = np.asarray(robot.input_low, dtype=float).ravel()
    high = np.asarray(robot.input_high, dtype=float).ravel()
    if w.ndim == 1 and len(low) == 1:
        w = w[:, None]
    if w.ndim != 2 or w.shape[1] != len(low) or len(w) != n_segments:
        raise ParameterError(
            "controls", w.shape, f"must have shape ({n_segments}, {len(low)}): one input per segment"
        )
    tol_lo = INPUT_TOLERANCE * np.maximum(1.0, np.abs(low))
    tol_hi = INPUT_TOLERANCE * np.maximum(1.0, np.abs(high))
    # NaN compares False, so a NaN input is unsafe.
    ok = (w >= low - tol_lo) & (w <= high + tol_hi)
    return int(np.count_nonzero(~ok.all(axis=1))), len(w)


def _grid_check(xy: NDArray[np.float64], grid: Any, radius: float) -> tuple[int, list[int], float]:
    """Unsafe states, unsafe segment indices and smallest clearance against the raw grid."""
    reach = radius + GRID_REACH
    finite = np.isfinite(xy).all(axis=1)
    dist = np.full(len(xy), -np.inf)
    dist[finite] = grid.points_distance(xy[finite], reach)
    state_clear = dist - radius
    bad_states = int(np.count_nonzero(~(state_clear > 0.0)))
    seg_clear = [grid.segment_clearance(xy[i], xy[i + 1], reach) + (reach - radius) for i in range(len(xy) - 1)]
    bad_segments = [i for i, c in enumerate(seg_clear) if not c > 0.0]
    return bad_states, bad_segments, float(min([*state_clear.tolist(), *seg_clear]))


def verify_path(states: ArrayLike, scene: Any, robot: Any = None, controls: ArrayLike | None = None) -> VerifyReport:
    """Check every state and every segment of a path against the scene.

    Parameters
    ----------
    states
        ``(L, n)`` path states; the first two columns are the reference
        point ``(x, y)`` (true for every robot of :mod:`cbf_ompl.robots`).
    scene
        The :class:`~cbf_ompl.geometry.scene.Scene` (only its bounds, obstacles and
        robot radius are read).
    robot
        The robot. Needed only with ``controls`` (for ``input_low`` and
        ``input_high``); the reference point is the state's first two entries.
    controls
        Optional ``(L - 1, m)`` physical inputs, ``controls[i]`` held from
        state ``i`` to state ``i + 1`` (e.g. ``oc.PathControl.getControl(i)``).

    Returns
    -------
    VerifyReport
        Counts of unsafe states, segments and inputs and the minimum clearance.

    Raises
    ------
    ParameterError
        If ``states`` or ``controls`` have the wrong shape, or ``controls``
        is given without ``robot``.
    """
    q = np.asarray(states, dtype=float)
    if q.ndim != 2 or (q.size and q.shape[1] < 2):
        raise ParameterError("states", q.shape, "must have shape (L, n) with n >= 2")
    unsafe_inputs, n_inputs = (0, 0)
    if controls is not None:
        unsafe_inputs, n_inputs = _unsafe_inputs(controls, robot, max(0, len(q) - 1))
    if len(q) == 0:
        return VerifyReport(0, 0, math.inf, 0, 0)
    xy = np.ascontiguousarray(q[:, :2])
    state_clear = _clearance(xy, scene)
    unsafe_states = int(np.count_nonzero(~(state_clear > 0.0)))
    min_clear = float(state_clear.min())
    unsafe_seg: set[int] = set()
    n_seg = len(xy) - 1
    # Segments are processed in chunks so that the sample array stays small.
    step = max(1, n_seg // max(1, int(np.hypot(*(xy[1:] - xy[:-1]).T).sum() / SEGMENT_RESOLUTION / _BATCH) + 1))
    for lo in range(0, n_seg, step):
        hi = min(n_seg, lo + step)
        pts, seg = _segment_points(xy[lo:hi], xy[lo + 1 : hi + 1])
        clear = _clearance(pts, scene)
        bad = ~(clear > 0.0)
        if bad.any():
            unsafe_seg.update((seg[bad] + lo).tolist())
        if len(clear):
            min_clear = min(min_clear, float(clear.min()))
    grid = getattr(scene, "map", None)
    if grid is not None:
        bad_states, bad_segments, grid_clear = _grid_check(xy, grid, float(scene.robot_radius))
        unsafe_states += bad_states
        unsafe_seg.update(bad_segments)
        min_clear = min(min_clear, grid_clear)
    report = VerifyReport(unsafe_states, len(unsafe_seg), min_clear, len(xy), n_seg, unsafe_inputs, n_inputs)
    if not report.safe:
        log.warning(
            "path not safe: %d unsafe states, %d unsafe segments, %d inputs out of bounds",
            unsafe_states,
            len(unsafe_seg),
            unsafe_inputs,
        )
    return report
