r"""An independent free-space check of a returned path.

:func:`verify_path` re-checks a path with its own, deliberately simple
geometry, sharing no code with :mod:`cbf_ompl.geometry.barriers` (which both the
steering and OMPL's validity checker use), so that a bug there cannot hide
itself in the benchmark's ``unsafe states`` column.

The check is the robot's true footprint, in 2-D and 3-D: a reference point
:math:`p` is unsafe for obstacle :math:`k` when the robot disc (ball) of
radius :math:`r_r` around it touches the bare shape, i.e. when the exact
Euclidean distance :math:`d_k(p)` (``shape.distance``, each shape module's
own closed form or certified computation, never its barrier) is at most
:math:`r_r`; it is out of bounds when outside the (inclusive) bounds box.
Barriers that keep ``inflation = "contain"`` (the default) or the exact
distance barrier cover that set, so a path the planner returns passes; a
scene with the paper's under-approximating ``inflation = "paper"`` may
not, and this check says so. Segments
between consecutive states are sampled every :data:`SEGMENT_RESOLUTION`
metres, ends included. Where the path carries controls (the inputs held
between consecutive states, as in an ``oc.PathControl``), each is checked
against the robot's input box ``robot.input_low <= w <= robot.input_high``
(within :data:`INPUT_TOLERANCE`).

With many obstacles, each chunk of consecutive points is checked only
against the obstacles that can reach it (the distance is 1-Lipschitz, so
its value at the chunk's centre bounds the whole chunk,
:func:`_chunk_candidates`). The culling is this module's own, so the check
stays independent of the planner's gate.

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

**Moving obstacles.** On a scene whose obstacles move (``scene.is_moving``)
the path's ``times`` are required (state ``k`` at ``times[k]``; the planner's
are the durations summed in order, ``np.concatenate([[0], np.cumsum(durations)])``).
Obstacle ``i`` at time :math:`\tau` is its shape at its :math:`t = 0` place
translated by its offset :math:`o_i(\tau)`
(:class:`~cbf_ompl.geometry.motion.Motion`, the scene's model), so its
distance is ``shape.distance(p - o_i(tau))``, again the shape's exact
distance and no barrier. A state is checked at its time; a segment is
sampled linearly in time as in space (the chord from ``(p_k, t_k)`` to
``(p_{k+1}, t_{k+1})``), every :data:`SEGMENT_RESOLUTION` metres of the
chord *relative to the fastest obstacle* (its length plus the largest
obstacle speed times the duration), with an extra sample at every knot of
every motion inside the segment (where a relative path bends). The check
stays independent of :mod:`cbf_ompl.geometry.timed`, the exact test the
planner's gate and OMPL's checkers use. A static scene ignores ``times``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ParameterError
from ..geometry.motion import Motion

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
        distance to the bounds, or to an obstacle the exact distance to the
        bare shape minus the robot radius; non-positive means not free.
        ``inf`` for an empty path in an obstacle-free scene.
    states, segments
        Number of states and segments checked.
    unsafe_inputs
        Number of controls outside the robot's input bounds (0 when the path
        carries no controls).
    inputs
        Number of controls checked.
    timed
        True when the scene's obstacles move and every state and segment
        was checked at its times.
    """

    unsafe_states: int
    unsafe_segments: int
    min_clearance: float
    states: int
    segments: int
    unsafe_inputs: int = 0
    inputs: int = 0
    #: Whether the path was checked at its times against moving obstacles.
    timed: bool = False

    @property
    def safe(self) -> bool:
        """True when no state, no segment and no input is unsafe."""
        return self.unsafe_states == 0 and self.unsafe_segments == 0 and self.unsafe_inputs == 0


def _clearance(points: NDArray[np.float64], scene: Any) -> NDArray[np.float64]:
    r"""Clearance of each ``(N, D)`` point: > 0 free, <= 0 not free.

    The distance to the bounds' faces and, over the obstacles, the exact
    distance to the bare shape minus the robot radius
    (:meth:`Shape.distance <cbf_ompl.geometry.shapes.base.Shape.distance>`).
    With many obstacles they are culled per chunk of :data:`_CHUNK`
    consecutive points (:func:`_chunk_candidates`): the sign of every point's
    value and the smallest value over all points are exact; a point's value
    may be larger than its true minimum over all obstacles only where both
    are positive and above its chunk's minimum.
    """
    bounds = np.asarray(scene.bounds, dtype=float).reshape(-1, 2)
    # Bounds are inclusive: a point on the boundary has clearance 0 but is
    # free, so bounds clearance is shifted by a tiny epsilon below.
    out = np.minimum((points - bounds[:, 0]).min(axis=1), (bounds[:, 1] - points).min(axis=1)) + 1e-12
    out = np.where(np.isnan(out), -np.inf, out)
    obstacles = tuple(scene.obstacles)
    finite = np.flatnonzero(np.isfinite(points).all(axis=1))  # NaN points are already -inf
    if not obstacles or not len(finite):
        return out
    radius = float(scene.robot_radius)
    pts = points[finite]
    best = np.full(len(pts), np.inf)
    if len(obstacles) <= _CULL_ABOVE:
        for ob in obstacles:
            np.minimum(best, _distance(ob, pts) - radius, out=best)
    else:
        cand = _chunk_candidates(pts, obstacles, radius)
        starts = np.arange(0, len(pts), _CHUNK)
        for k in np.flatnonzero(cand.any(axis=1)):
            chunks = np.flatnonzero(cand[k])
            idx = np.concatenate([np.arange(starts[c], min(starts[c] + _CHUNK, len(pts))) for c in chunks])
            best[idx] = np.minimum(best[idx], _distance(obstacles[int(k)], pts[idx]) - radius)
    out[finite] = np.minimum(out[finite], best)
    return out


def _distance(shape: Any, pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """The shape's exact distance at ``pts``, as a float array."""
    return np.asarray(shape.distance(pts), dtype=float).reshape(len(pts))


def _chunk_candidates(pts: NDArray[np.float64], obstacles: tuple[Any, ...], radius: float) -> NDArray[np.bool_]:
    r"""``(K, C)``: whether obstacle ``k`` can make a point of chunk ``c`` unsafe or hold the chunk's smallest value.

    Chunks are :data:`_CHUNK` consecutive (finite) points. The distance to a
    set is 1-Lipschitz, so every point within :math:`r_C` of the chunk's
    centre :math:`c_C` is at least :math:`d_k(c_C) - r_C` from obstacle
    :math:`k`; an obstacle whose bound (minus the robot radius) exceeds both
    0 and the chunk's first point's smallest value (an upper bound of the
    chunk's minimum) is skipped. Each obstacle's distance is evaluated once,
    at every chunk's centre and first point together.
    """
    starts = np.arange(0, len(pts), _CHUNK)
    lo, hi = np.minimum.reduceat(pts, starts, axis=0), np.maximum.reduceat(pts, starts, axis=0)
    cc, rc = 0.5 * (lo + hi), 0.5 * np.linalg.norm(hi - lo, axis=1)
    probe = np.vstack([cc, pts[starts]])
    dist = np.array([_distance(ob, probe) for ob in obstacles])  # (K, 2C)
    n = len(starts)
    bound = dist[:, :n] - rc[None, :] - radius
    threshold = np.maximum((dist[:, n:] - radius).min(axis=0), 0.0)
    return bound <= threshold[None, :]


def _segment_points(p0: NDArray[np.float64], p1: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Sample points of each segment and the segment index of every point."""
    lengths = np.linalg.norm(p1 - p0, axis=1)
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


def _grid_check(points: NDArray[np.float64], grid: Any, radius: float) -> tuple[int, list[int], float]:
    """Unsafe states, unsafe segment indices and smallest clearance against the raw (planar) grid."""
    reach = radius + GRID_REACH
    finite = np.isfinite(points).all(axis=1)
    dist = np.full(len(points), -np.inf)
    dist[finite] = grid.points_distance(points[finite], reach)
    state_clear = dist - radius
    bad_states = int(np.count_nonzero(~(state_clear > 0.0)))
    seg_clear = [
        grid.segment_clearance(points[i], points[i + 1], reach) + (reach - radius) for i in range(len(points) - 1)
    ]
    bad_segments = [i for i, c in enumerate(seg_clear) if not c > 0.0]
    return bad_states, bad_segments, float(min([*state_clear.tolist(), *seg_clear]))


def _reference_points(q: NDArray[np.float64], scene: Any, robot: Any) -> NDArray[np.float64]:
    """The path's reference points, ``(L, D)``: the robot's, or the leading ``scene.dim`` entries without one."""
    dim = int(scene.dim)
    if robot is None:
        return q[:, :dim]
    points = np.asarray(robot.position(q), dtype=float)
    if points.shape != (len(q), dim):
        raise ParameterError(
            "robot", getattr(robot, "name", type(robot).__name__),
            f"its reference points have shape {points.shape}, the {dim}-D scene needs ({len(q)}, {dim})",
        )
    return points


@dataclass(frozen=True)
class _StaticPart:
    """The static obstacles of a moving scene, as :func:`_clearance` reads a scene."""

    bounds: Any
    obstacles: tuple[Any, ...]
    robot_radius: float


def _check_times(times: ArrayLike | None, n: int) -> NDArray[np.float64]:
    """The path's times ``(n,)``: finite and not decreasing."""
    if times is None:
        raise ParameterError("times", None, "the scene's obstacles move: give the time of every state (L,)")
    t = np.asarray(times, dtype=float)
    if t.shape != (n,):
        raise ParameterError("times", t.shape, f"must have shape ({n},): one time per state")
    if not np.all(np.isfinite(t)):
        raise ParameterError("times", t.tolist() if n <= 8 else "non-finite", "must be finite")
    back = np.flatnonzero(np.diff(t) < 0.0)
    if len(back):
        k = int(back[0])
        raise ParameterError("times", f"times[{k + 1}] = {t[k + 1]} < times[{k}] = {t[k]}", "must not decrease")
    return t


def _moving_parts(scene: Any) -> tuple[_StaticPart, list[tuple[Any, Motion]]]:
    """The scene split into its static part and its moving obstacles ``(shape at t = 0, motion)``."""
    static, movers = [], []
    for i, ob in enumerate(scene.obstacles):
        m = scene.motion(i)
        if m is None:
            static.append(ob)
        else:
            movers.append((ob, m))
    return _StaticPart(scene.bounds, tuple(static), float(scene.robot_radius)), movers


def _clearance_at(
    points: NDArray[np.float64], taus: NDArray[np.float64], static: _StaticPart, movers: list[tuple[Any, Motion]]
) -> NDArray[np.float64]:
    """:func:`_clearance` at each point's time: the static part, then every moving obstacle where it is then."""
    out = _clearance(points, static)
    finite = np.flatnonzero(np.isfinite(points).all(axis=1))
    if not movers or not len(finite):
        return out
    pts, ts = points[finite], taus[finite]
    best = out[finite]
    for ob, m in movers:
        np.minimum(best, _distance(ob, pts - m.offset(ts)) - static.robot_radius, out=best)
    out[finite] = best
    return out


def _timed_segment_points(
    p0: NDArray[np.float64],
    p1: NDArray[np.float64],
    t0: NDArray[np.float64],
    t1: NDArray[np.float64],
    movers: list[tuple[Any, Motion]],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Samples of each segment (points, times, segment index), linear in time, fine relative to every obstacle."""
    speed = max((m.max_speed() for _, m in movers), default=0.0)
    rel = np.linalg.norm(p1 - p0, axis=1) + speed * (t1 - t0)
    counts = np.maximum(np.ceil(rel / SEGMENT_RESOLUTION).astype(np.int64), 1) + 1
    seg = np.repeat(np.arange(len(p0)), counts)
    starts = np.cumsum(counts) - counts
    k = np.arange(counts.sum()) - np.repeat(starts, counts)
    s = k / np.repeat(counts - 1, counts)
    # Every knot inside a segment, where a relative path bends, is a sample too.
    knots = np.unique(np.concatenate([np.asarray(m.times) for _, m in movers] or [np.zeros(0)]))
    extra_s, extra_seg = [], []
    for j in np.flatnonzero((t1 > t0) & (np.searchsorted(knots, t1) > np.searchsorted(knots, t0, side="right"))):
        inner = knots[(knots > t0[j]) & (knots < t1[j])]
        extra_s.append((inner - t0[j]) / (t1[j] - t0[j]))
        extra_seg.append(np.full(len(inner), j))
    if extra_s:
        s = np.concatenate([s, *extra_s])
        seg = np.concatenate([seg, *extra_seg])
    pts = p0[seg] + s[:, None] * (p1 - p0)[seg]
    taus = t0[seg] + s * (t1 - t0)[seg]
    return pts, taus, seg


def _timed_check(
    points: NDArray[np.float64], times: NDArray[np.float64], scene: Any
) -> tuple[int, set[int], float]:
    """Unsafe states, unsafe segment indices and the smallest clearance, each point at its time."""
    static, movers = _moving_parts(scene)
    state_clear = _clearance_at(points, times, static, movers)
    unsafe_states = int(np.count_nonzero(~(state_clear > 0.0)))
    min_clear = float(state_clear.min())
    unsafe_seg: set[int] = set()
    n_seg = len(points) - 1
    speed = max((m.max_speed() for _, m in movers), default=0.0)
    total = float((np.linalg.norm(points[1:] - points[:-1], axis=1) + speed * np.diff(times)).sum())
    step = max(1, n_seg // max(1, int(total / SEGMENT_RESOLUTION / _BATCH) + 1))
    for lo in range(0, n_seg, step):
        hi = min(n_seg, lo + step)
        pts, taus, seg = _timed_segment_points(
            points[lo:hi], points[lo + 1 : hi + 1], times[lo:hi], times[lo + 1 : hi + 1], movers
        )
        clear = _clearance_at(pts, taus, static, movers)
        bad = ~(clear > 0.0)
        if bad.any():
            unsafe_seg.update((seg[bad] + lo).tolist())
        if len(clear):
            min_clear = min(min_clear, float(clear.min()))
    return unsafe_states, unsafe_seg, min_clear


def _static_check(points: NDArray[np.float64], scene: Any) -> tuple[int, set[int], float]:
    """Unsafe states, unsafe segment indices and the smallest clearance of a static scene."""
    state_clear = _clearance(points, scene)
    unsafe_states = int(np.count_nonzero(~(state_clear > 0.0)))
    min_clear = float(state_clear.min())
    unsafe_seg: set[int] = set()
    n_seg = len(points) - 1
    # Segments are processed in chunks so that the sample array stays small.
    total = float(np.linalg.norm(points[1:] - points[:-1], axis=1).sum())
    step = max(1, n_seg // max(1, int(total / SEGMENT_RESOLUTION / _BATCH) + 1))
    for lo in range(0, n_seg, step):
        hi = min(n_seg, lo + step)
        pts, seg = _segment_points(points[lo:hi], points[lo + 1 : hi + 1])
        clear = _clearance(pts, scene)
        bad = ~(clear > 0.0)
        if bad.any():
            unsafe_seg.update((seg[bad] + lo).tolist())
        if len(clear):
            min_clear = min(min_clear, float(clear.min()))
    return unsafe_states, unsafe_seg, min_clear


def verify_path(
    states: ArrayLike,
    scene: Any,
    robot: Any = None,
    controls: ArrayLike | None = None,
    times: ArrayLike | None = None,
) -> VerifyReport:
    """Check every state and every segment of a path against the scene.

    Parameters
    ----------
    states
        ``(L, n)`` path states.
    scene
        The :class:`~cbf_ompl.geometry.scene.Scene` (only its bounds, obstacles,
        robot radius and map are read), 2-D or 3-D.
    robot
        The robot: its :meth:`~cbf_ompl.robots.Robot.position` gives the
        reference points, and with ``controls`` its ``input_low`` and
        ``input_high`` bound them. Without it the reference point is the
        first ``scene.dim`` state entries (true for every robot of
        :mod:`cbf_ompl.robots`).
    controls
        Optional ``(L - 1, m)`` physical inputs, ``controls[i]`` held from
        state ``i`` to state ``i + 1`` (e.g. ``oc.PathControl.getControl(i)``).
    times
        ``(L,)`` the time of each state [s], finite and not decreasing:
        required when the scene's obstacles move (``scene.is_moving``),
        ignored otherwise.

    Returns
    -------
    VerifyReport
        Counts of unsafe states, segments and inputs and the minimum clearance.

    Raises
    ------
    ParameterError
        If ``states`` or ``controls`` have the wrong shape, or ``controls``
        is given without ``robot``; on ``times`` when the scene moves and
        they are missing, of the wrong length, non-finite or decreasing.
    """
    q = np.asarray(states, dtype=float)
    dim = int(scene.dim)
    if q.ndim != 2 or (q.size and q.shape[1] < dim):
        raise ParameterError("states", q.shape, f"must have shape (L, n) with n >= {dim} (the scene's dimension)")
    moving = bool(getattr(scene, "is_moving", False))
    t = _check_times(times, len(q)) if moving else None
    unsafe_inputs, n_inputs = (0, 0)
    if controls is not None:
        unsafe_inputs, n_inputs = _unsafe_inputs(controls, robot, max(0, len(q) - 1))
    if len(q) == 0:
        return VerifyReport(0, 0, math.inf, 0, 0, timed=moving)
    points = np.ascontiguousarray(_reference_points(q, scene, robot))
    n_seg = len(points) - 1
    if t is None:
        unsafe_states, unsafe_seg, min_clear = _static_check(points, scene)
    else:
        unsafe_states, unsafe_seg, min_clear = _timed_check(points, t, scene)
    grid = getattr(scene, "map", None)
    if grid is not None:
        bad_states, bad_segments, grid_clear = _grid_check(points, grid, float(scene.robot_radius))
        unsafe_states += bad_states
        unsafe_seg.update(bad_segments)
        min_clear = min(min_clear, grid_clear)
    report = VerifyReport(
        unsafe_states, len(unsafe_seg), min_clear, len(points), n_seg, unsafe_inputs, n_inputs, timed=moving
    )
    if not report.safe:
        log.warning(
            "path not safe: %d unsafe states, %d unsafe segments, %d inputs out of bounds",
            unsafe_states,
            len(unsafe_seg),
            unsafe_inputs,
        )
    return report
