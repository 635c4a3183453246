r"""A barrier stack in time: :class:`TimedBarrierSet`, the barriers of moving obstacles.

An obstacle that translates by the offset :math:`o(t)` (a
:class:`~cbf_ompl.geometry.motion.Motion`) has the barrier

.. math:: h(p, t) = h_0(p - o(t)), \qquad
          \nabla_p h = \nabla h_0(p - o(t)), \qquad
          \frac{\partial h}{\partial t} = -\nabla h_0(p - o(t)) \cdot \dot o(t),

with :math:`h_0` the shape's barrier at its :math:`t = 0` place and
:math:`\dot o` right-continuous (the velocity of the piece that starts at
:math:`t`). The set keeps one ``Motion | None`` per stacked column; a
column without one is static and is evaluated exactly as
:class:`~cbf_ompl.geometry.barriers.barrier_set.BarrierSet` evaluates it, so
a set with no motion gives the static answers bit for bit.

**Segments in time (the exact gate).** A step goes from :math:`(p_0, t_0)`
to :math:`(p_1, t_1)`, the robot's chord linear in time:
:math:`c(\tau) = p_0 + \frac{\tau - t_0}{t_1 - t_0}(p_1 - p_0)`. Within one
piece of the motion (no knot in :math:`(t_0, t_1)`), :math:`o` is linear in
time too, so the chord *relative to the obstacle*,
:math:`c(\tau) - o(\tau)`, is the straight segment
:math:`(p_0 - o(t_0)) \to (p_1 - o(t_1))` and the shape's exact
:meth:`~cbf_ompl.geometry.barriers.base.Barrier.segment_minimum` and
:meth:`~cbf_ompl.geometry.barriers.base.Barrier.tube_lower_bound` apply to it
unchanged. A step that straddles knots is split at them
(:meth:`~cbf_ompl.geometry.motion.Motion.knots_between`): the chord point at
each knot time minus the offset there, each piece checked alike (the tube
bound of a piece uses the gradient at the piece's own start). The tube
needs a *time-matched* deviation: :math:`|x(\tau) - c(\tau)| \le \delta` at
the same :math:`\tau`, which is what ``moving_deviation`` must bound.

The moving columns are evaluated by calling the column's block (its shape's
batched barrier) at the translated points and keeping the one column: plain
and shape-agnostic (every shape's own value, gradient, segment minimum and
tube bound), at the cost of evaluating the block once per moving column.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..motion import Motion
from .barrier_set import BarrierSet
from .base import STRICT_FLOOR, FloatArray, GradientTerms, norm_last

__all__ = ["TimedBarrierSet", "chord_points"]

BoolArray = NDArray[np.bool_]


def chord_points(p0: FloatArray, t0: FloatArray, p1: FloatArray, t1: FloatArray, tau: FloatArray) -> FloatArray:
    r"""The chord point :math:`c(\tau) = p_0 + \frac{\tau - t_0}{t_1 - t_0}(p_1 - p_0)`, ``(N, D)``.

    Rows with :math:`t_1 = t_0` (an instant) give :math:`p_0`.
    """
    span = t1 - t0
    s = np.divide(tau - t0, span, out=np.zeros_like(span), where=span > 0.0)
    return p0 + s[:, None] * (p1 - p0)


def _times(t: ArrayLike, n: int, field: str) -> FloatArray:
    """``t`` as ``(n,)`` float times (a scalar is broadcast)."""
    arr = np.asarray(t, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    arr = arr.reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{field} must be a scalar or have shape ({n},), got {arr.shape}")
    return arr


class TimedBarrierSet:
    """Stacked barriers whose columns may move in time.

    Parameters
    ----------
    barriers
        The static stack (:class:`BarrierSet`): the blocks and the column order.
    motions
        One ``Motion | None`` per stacked column (``barriers.num_barriers``),
        or empty: nothing moves.
    """

    def __init__(self, barriers: BarrierSet, motions: Sequence[Motion | None] = ()) -> None:
        if not isinstance(barriers, BarrierSet):
            raise TypeError(f"barriers must be a BarrierSet, got {type(barriers).__name__}")
        motions = tuple(motions)
        if motions and len(motions) != barriers.num_barriers:
            raise ValueError(f"motions: {len(motions)} entries for {barriers.num_barriers} barrier columns")
        #: The static stack.
        self.static = barriers
        self.dim = barriers.dim
        self.num_barriers = barriers.num_barriers
        # (column, block index, column within the block, motion) of every moving column.
        self._moving: list[tuple[int, int, int, Motion]] = []
        for b, sl in enumerate(barriers._slices):
            for k in range(sl.start, sl.stop):
                m = motions[k] if motions else None
                if m is not None and not m.is_static:
                    if m.dim != self.dim:
                        raise ValueError(f"motions[{k}] is {m.dim}-D in a {self.dim}-D barrier set")
                    self._moving.append((k, b, k - sl.start, m))
        self._strict = barriers.strict_mask

    # ------------------------------------------------------------ queries

    @property
    def is_moving(self) -> bool:
        """Whether any column moves."""
        return bool(self._moving)

    @property
    def moving_columns(self) -> NDArray[np.int64]:
        """The stacked indices of the moving columns."""
        return np.array([k for k, _, _, _ in self._moving], dtype=np.int64)

    @property
    def strict_mask(self) -> BoolArray:
        """Per stacked barrier, whether its safe set is ``h > 0``."""
        return self._strict

    def max_speed(self) -> float:
        """The largest speed of any moving column [m/s] (0 when nothing moves)."""
        return max((m.max_speed() for _, _, _, m in self._moving), default=0.0)

    def _prepare(self, p: ArrayLike, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        pts = self.static._points(p)
        return pts, _times(t, len(pts), "times")

    # ------------------------------------------------------------- values

    def compute_barrier_at(self, p: ArrayLike, t: ArrayLike) -> FloatArray:
        """:math:`h_k(p_i, t_i)`, shape ``(N, K_total)``."""
        pts, ts = self._prepare(p, t)
        h = self.static.compute_barrier(pts)
        for k, b, j, m in self._moving:
            h[:, k] = self.static.barriers[b].compute_barrier(pts - m.offset(ts))[:, j]
        return h

    def compute_gradient_at(self, p: ArrayLike, t: ArrayLike) -> FloatArray:
        """:math:`\\nabla_p h_k(p_i, t_i)`, shape ``(N, K_total, D)``."""
        pts, ts = self._prepare(p, t)
        g = self.static.compute_gradient(pts)
        for k, b, j, m in self._moving:
            g[:, k] = self.static.barriers[b].compute_gradient(pts - m.offset(ts))[:, j]
        return g

    def gradient_terms_at(self, p: ArrayLike, t: ArrayLike) -> GradientTerms:
        """Gradients ``(N, K_total, D)`` at ``(p, t)`` with their norms ``(N, K_total)``."""
        if not self._moving:
            return self.static.gradient_terms(p)
        g = self.compute_gradient_at(p, t)
        return GradientTerms(g, norm_last(g))

    def compute_hessian_at(self, p: ArrayLike, t: ArrayLike) -> FloatArray:
        """:math:`\\nabla_p^2 h_k(p_i, t_i)`, shape ``(N, K_total, D, D)``."""
        pts, ts = self._prepare(p, t)
        hess = self.static.compute_hessian(pts)
        for k, b, j, m in self._moving:
            hess[:, k] = self.static.barriers[b].compute_hessian(pts - m.offset(ts))[:, j]
        return hess

    def obstacle_velocity_at(self, t: ArrayLike) -> FloatArray:
        """:math:`\\dot o_k(t_i)` per column (zero for static ones), shape ``(N, K_total, D)`` (``N = 1`` for a scalar)."""
        ts = np.atleast_1d(np.asarray(t, dtype=float)).reshape(-1)
        v = np.zeros((len(ts), self.num_barriers, self.dim))
        for k, _, _, m in self._moving:
            v[:, k] = m.velocity(ts)
        return v

    def time_derivative_at(self, p: ArrayLike, t: ArrayLike, grad: FloatArray | None = None) -> FloatArray:
        r""":math:`\partial h_k / \partial t = -\nabla h_k \cdot \dot o_k` at ``(p_i, t_i)``, shape ``(N, K_total)``.

        ``grad``: :meth:`compute_gradient_at` at the same points, if known.
        Zero for static columns.
        """
        pts, ts = self._prepare(p, t)
        out = np.zeros((len(pts), self.num_barriers))
        if not self._moving:
            return out
        g = self.compute_gradient_at(pts, ts) if grad is None else grad
        for k, _, _, m in self._moving:
            v = m.velocity(ts)
            s = g[:, k, 0] * v[:, 0]
            for i in range(1, self.dim):
                s = s + g[:, k, i] * v[:, i]
            out[:, k] = -s
        return out

    # ----------------------------------------------------------- segments

    def _pieces(
        self, m: Motion, p0: FloatArray, t0: FloatArray, p1: FloatArray, t1: FloatArray, rows: NDArray[np.int64]
    ) -> list[tuple[NDArray[np.int64], FloatArray, FloatArray]]:
        """The relative pieces of ``rows`` that straddle knots: a list of ``(rows, a, b)`` arrays.

        Each straddling row is split at its knots; piece ``j`` of the rows
        goes from the relative chord point at its start time to the one at
        its end time.
        """
        out: list[tuple[NDArray[np.int64], FloatArray, FloatArray]] = []
        for r in rows.tolist():
            cuts = np.concatenate([[t0[r]], m.knots_between(float(t0[r]), float(t1[r])), [t1[r]]])
            rr = np.full(len(cuts), r)
            c = chord_points(p0[rr], t0[rr], p1[rr], t1[rr], cuts)
            # The ends are the given points themselves, not a rounded chord point.
            c[0], c[-1] = p0[r], p1[r]
            rel = c - m.offset(cuts)
            out.append((np.full(len(cuts) - 1, r), rel[:-1], rel[1:]))
        return out

    def _split_rows(self, m: Motion, t0: FloatArray, t1: FloatArray) -> NDArray[np.bool_]:
        """Which rows have a knot strictly inside ``(t0, t1)``."""
        knots = np.asarray(m.times)
        # knots strictly inside: count of knots < t1 minus count of knots <= t0.
        return np.searchsorted(knots, t1, side="left") > np.searchsorted(knots, t0, side="right")

    def _check_times(self, t0: FloatArray, t1: FloatArray) -> None:
        if np.any(~(t1 >= t0)):
            bad = int(np.flatnonzero(~(t1 >= t0))[0])
            raise ValueError(
                f"a segment must not go back in time (nor have a NaN time): t0 = {t0[bad]}, t1 = {t1[bad]} (row {bad})"
            )

    def _moving_column_min(
        self,
        entry: tuple[int, int, int, Motion],
        p0: FloatArray,
        t0: FloatArray,
        p1: FloatArray,
        t1: FloatArray,
        deviation: FloatArray | None,
    ) -> FloatArray:
        """The exact segment minimum (lowered by the tube bound with ``deviation``) of one moving column, ``(N,)``."""
        _, b, j, m = entry
        bar = self.static.barriers[b]

        def piece_min(a: FloatArray, z: FloatArray, rows: NDArray[np.int64] | slice) -> FloatArray:
            v = bar.segment_minimum(a, z)
            if deviation is not None:
                v = bar.tube_lower_bound(a, z, v, deviation[rows])
            return v[:, j]

        split = self._split_rows(m, t0, t1)
        a = p0 - m.offset(t0)
        z = p1 - m.offset(t1)
        out = piece_min(a, z, slice(None))
        if split.any():
            for rows, pa, pz in self._pieces(m, p0, t0, p1, t1, np.flatnonzero(split)):
                out[rows[0]] = piece_min(pa, pz, rows).min()
        return out

    def segment_minimum_at(self, p0: ArrayLike, t0: ArrayLike, p1: ArrayLike, t1: ArrayLike) -> FloatArray:
        r"""Exact :math:`\min_\tau h_k(c(\tau), \tau)` over each step, shape ``(N, K_total)``.

        Static columns: :meth:`BarrierSet.segment_minimum` of ``p0 -> p1``;
        moving ones: the relative segments, split at knots.

        Raises
        ------
        ValueError
            If a row has ``t1 < t0`` (or a NaN time), or the shapes disagree.
        """
        a, b = self.static._points(p0), self.static._points(p1)
        if len(a) != len(b):
            raise ValueError(f"p0 and p1 must have the same number of points, got {len(a)} and {len(b)}")
        s0, s1 = _times(t0, len(a), "t0"), _times(t1, len(a), "t1")
        self._check_times(s0, s1)
        out = self.static.segment_minimum(a, b)
        for entry in self._moving:
            out[:, entry[0]] = self._moving_column_min(entry, a, s0, b, s1, None)
        return out

    def segment_check_at(
        self,
        p0: FloatArray,
        t0: ArrayLike,
        p1: FloatArray,
        t1: ArrayLike,
        h0: FloatArray,
        deviation: FloatArray | None = None,
        moving_deviation: FloatArray | None = None,
        grad0: GradientTerms | None = None,
    ) -> tuple[BoolArray, FloatArray]:
        r"""The safety gate in time: :meth:`BarrierSet.segment_check` for steps :math:`(p_0, t_0) \to (p_1, t_1)`.

        Parameters
        ----------
        p0, p1
            Step ends ``(N, D)``.
        t0, t1
            Their times, ``(N,)`` or scalars.
        h0
            :meth:`compute_barrier_at` at ``(p0, t0)``.
        deviation
            ``(N,)`` bound of the robot's motion's distance from the chord,
            for the static columns (None: the chord alone).
        moving_deviation
            ``(N,)`` *time-matched* bound :math:`|x(\tau) - c(\tau)|` for the
            moving columns (default: ``deviation``, correct when that is
            time-matched already).
        grad0
            Passed on to the static check (which does not need it).

        Returns
        -------
        ok, h1
            Whether every step (chord and tube, at its times) is safe, and
            the values at ``(p1, t1)``. Without motions exactly
            :meth:`BarrierSet.segment_check`.
        """
        if not self._moving:
            return self.static.segment_check(p0, p1, h0, deviation, grad0)
        a, b = self.static._points(p0), self.static._points(p1)
        s0, s1 = _times(t0, len(a), "t0"), _times(t1, len(a), "t1")
        self._check_times(s0, s1)
        h1 = self.compute_barrier_at(b, s1)
        ok = self._ok(h0) & self._ok(h1)
        tube = deviation is not None and bool(np.any(deviation > 0.0))
        dev = deviation if moving_deviation is None else moving_deviation
        moving_tube = dev if dev is not None and bool(np.any(dev > 0.0)) else None
        by_block: dict[int, list[tuple[int, int, int, Motion]]] = {}
        for entry in self._moving:
            by_block.setdefault(entry[1], []).append(entry)
        for blk, (bar, sl) in enumerate(zip(self.static.barriers, self.static._slices)):
            movers = by_block.get(blk, [])
            if not (bar.has_interior_minimum or tube or movers):
                continue
            # The static columns as BarrierSet.segment_check judges them ...
            seg_min = np.minimum(h0[:, sl], h1[:, sl])
            if bar.has_interior_minimum:
                seg_min = np.minimum(seg_min, bar.segment_interior_minimum(a, b))
            if tube:
                assert deviation is not None
                seg_min = bar.tube_lower_bound(a, b, seg_min, deviation)
            # ... the moving ones on their relative pieces, with the time-matched tube.
            for entry in movers:
                k, _, j, _ = entry
                piece = self._moving_column_min(entry, a, s0, b, s1, moving_tube)
                seg_min[:, j] = np.minimum(piece, np.minimum(h0[:, k], h1[:, k]))
            ok &= np.all(seg_min > STRICT_FLOOR if bar.strict else seg_min >= 0.0, axis=1)
        return ok, h1

    def _ok(self, h: FloatArray) -> BoolArray:
        return self.static._ok(h)

    def is_safe_at(self, p: ArrayLike, t: ArrayLike) -> BoolArray:
        """Whether each point satisfies every barrier at its time, shape ``(N,)``."""
        return self._ok(self.compute_barrier_at(p, t))

    def segment_is_safe_at(self, p0: ArrayLike, t0: ArrayLike, p1: ArrayLike, t1: ArrayLike) -> BoolArray:
        """Whether each whole step (chord, at its times) satisfies every barrier, shape ``(N,)``."""
        return self._ok(self.segment_minimum_at(p0, t0, p1, t1))

    def min_value_at(self, p: ArrayLike, t: ArrayLike) -> FloatArray:
        """Smallest barrier value at each ``(p_i, t_i)`` (``+inf`` with no barriers), shape ``(N,)``."""
        h = self.compute_barrier_at(p, t)
        if h.shape[1] == 0:
            return np.full(len(h), np.inf)
        return h.min(axis=1)
