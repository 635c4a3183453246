r"""Plain-float steering for one trajectory at a time.

The lockstep steering in :mod:`cbf_ompl.steering` is numpy throughout; for a
batch of one (a planner's exploratory extension, the last rows of an
exact-steering batch) each numpy call on a ``(1, K)`` array costs a
microsecond or two, and a step makes about a hundred of them. This module
runs the *same* algorithm for a single trajectory with Python floats and
the robots' scalar models (``*_s`` methods), and calls DAQP directly when a
QP is needed, which is several times faster per step.

Same algorithm means: the same HOCBF rows, the same exact closed-form
shortcuts (unconstrained and CLF-only minimisers, accepted only when they
satisfy every row), the same QP, the same safety gate (end-point values
evaluated by exactly the expression of
:meth:`~cbf_ompl.barriers.EllipseBarrier.value_at`, and the exact segment
minimum), the same input halving on a refused step, and the same
termination rules. The results agree with the batched path up to floating
point rounding (the formulas are the same, the order of a few operations is
not); the tests compare the two.

**Fused loops.** For the unicycle and the single integrator,
:meth:`ScalarKernel.explore` and :meth:`ScalarKernel.exact` run their step
loop in :func:`cbf_ompl.fused_step.run_first_order`, which writes the
robot's scalar model, the rows and the gate out inline; its results are
bit-identical to the generic loop below (``fused=False``), only with fewer
calls per step. When the optional extension is built, the same fused loop
runs in C (:mod:`cbf_ompl.compiled_step`, ``compiled=False`` to keep it in
Python), again bit-identical.

**Barrier culling.** Before a run the kernel drops every barrier that
provably plays no part in it. With :math:`S` the robot's bound on the
reference point's speed (:meth:`~cbf_ompl.robots.base.Robot.ref_speed_bound`),
a run of at most :math:`R` metres of arc stays in the disc
:math:`B(p_0, R)`, and a barrier is dropped when

.. math:: \alpha_1 (h(p) - \text{margin}) > \|\nabla h(p)\|\, S
          \quad \forall p \in B(p_0, R),

checked with :math:`h(p) \ge \lambda_{min}\|p - c\|^2 - 1` and
:math:`\|\nabla h(p)\| \le 2\lambda_{max}\|p - c\|` for an ellipse (a
half-plane is exact). Then its HOCBF row
:math:`-\nabla h^\top \dot p(u) \le \alpha_1(h - \text{margin})` holds
strictly for every input the robot's own rows admit, so the feasible set,
the QP optimum and the closed-form tests are unchanged, and
:math:`h > 0` on the whole disc, so every state, chord and driven arc of the
run is safe for it without evaluating it. Only first-order robots that
bound :math:`S` are culled; ``cull=False`` turns it off. The trajectories'
``min_barrier`` is computed by the caller over *all* barriers.

A steering object uses this kernel only when every barrier is an
:class:`~cbf_ompl.barriers.EllipseBarrier` or a
:class:`~cbf_ompl.barriers.HalfPlaneBarrier`, the robot provides a scalar
model, and the backend is ``"daqp"``; otherwise it stays on the batched path.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from ctypes import c_int
from typing import Any

import daqp
import numpy as np
from numpy.typing import NDArray

from .barriers import STRICT_FLOOR, BarrierSet, EllipseBarrier, HalfPlaneBarrier
from .box_qp import box_clf_minimum, box_projection, line_clf_minimum, line_projection
from .compiled_step import run_first_order_compiled
from .compiled_step import usable as compiled_usable
from .fused_step import fused_model, run_first_order
from .robots.base import FloatArray, Robot
from .status import SteerStatus

__all__ = [
    "ScalarKernel",
    "ScalarTrajectory",
]

State = tuple[float, ...]
Row = tuple[float, float, float]

# daqp wants finite bounds for the unbounded slack and for absent row sides.
_BIG = 1e20
_NEG = -1e30
# Relative feasibility tolerance a QP solution must meet, as in cbf_ompl.qp
# (QPBackend's feasibility_tol): a solver's x is never used unverified.
_FEAS_TOL = 1e-7
# Culled barrier subsets kept per kernel (ScalarKernel._local).
_LOCAL_CACHE_SIZE = 512
# Plain ints in the hot loop (an IntEnum attribute lookup per step is not free).
_RUNNING = int(SteerStatus.RUNNING)
_COMPLETED = int(SteerStatus.COMPLETED)
_REACHED = int(SteerStatus.REACHED)
_INFEASIBLE = int(SteerStatus.INFEASIBLE)
_UNSAFE_STEP = int(SteerStatus.UNSAFE_STEP)
_BUDGET_EXHAUSTED = int(SteerStatus.BUDGET_EXHAUSTED)
_STALLED = int(SteerStatus.STALLED)
_INTERRUPTED = int(SteerStatus.INTERRUPTED)
_PRUNED = int(SteerStatus.PRUNED)
# Below this the convexity lower bound is not trusted and the exact segment
# minimum is computed instead; it only decides which test runs, never safety.
_LOWER_BOUND_SLACK = 1e-9
# The convexity pretest must clear the strict floor by that slack.
_PRETEST_BOUND = STRICT_FLOOR + _LOWER_BOUND_SLACK


class ScalarTrajectory:
    """What one scalar steering run produced (lists, converted by the caller)."""

    __slots__ = ("states", "inputs", "durations", "status", "arc", "qp_solves")

    def __init__(self, start: State) -> None:
        self.states: list[State] = [start]
        self.inputs: list[tuple[float, float]] = []
        self.durations: list[float] = []
        self.status = 0
        self.arc = 0.0
        self.qp_solves = 0


class ScalarKernel:
    """Single-trajectory exploratory and exact steering in plain floats.

    Parameters
    ----------
    robot, barriers
        As for the steering classes; :meth:`supports` says whether this
        pair can use the kernel.
    dt, alpha1, alpha2, margin, clf_rate, slack_weight, max_backtracks
        The steering's settings.
    cull
        Drop the barriers that provably play no part in a run (see the
        module notes); the results are the same either way.
    box_frames
        Try the closed-form box optimum (:mod:`cbf_ompl.box_qp`) before
        DAQP when the robot describes its rows as a rotated box; the results
        are the same up to rounding either way.
    fused
        Run exploratory and exact steering of the unicycle and the single
        integrator with the fused loop of :mod:`cbf_ompl.fused_step`
        (bit-identical results, fewer calls per step); False keeps the
        generic loop, which every robot with a scalar model can use.
    compiled
        Run the fused loop in C (:mod:`cbf_ompl.compiled_step`; bit-identical
        results) when the extension is built, ``box_frames`` is on and exact
        steering does not track the plan; False keeps the Python fused loop.
    """

    def __init__(
        self,
        robot: Robot,
        barriers: BarrierSet,
        *,
        dt: float,
        alpha1: float,
        alpha2: float,
        margin: float,
        clf_rate: float,
        slack_weight: float,
        max_backtracks: int,
        cull: bool = True,
        box_frames: bool = True,
        fused: bool = True,
        compiled: bool = True,
    ) -> None:
        self.robot = robot
        self.dt = dt
        self.alpha1 = alpha1
        self.alpha2 = alpha2
        self.margin = margin
        self.clf_rate = clf_rate
        self.slack_weight = slack_weight
        self.max_backtracks = max_backtracks
        self.ellipses: list[tuple[float, float, float, float, float]] = []
        self.planes: list[tuple[float, float, float]] = []
        self.lambda_max: list[float] = []
        for bar in barriers.barriers:
            if isinstance(bar, EllipseBarrier):
                self.ellipses.extend(bar._coeffs)
                self.lambda_max.extend(bar.lambda_max.tolist())
            elif isinstance(bar, HalfPlaneBarrier):
                self.planes.extend(
                    zip(bar.normals[:, 0].tolist(), bar.normals[:, 1].tolist(), bar.offsets.tolist())
                )
        self.second_order = robot.relative_degree == 2
        self.box = robot.input_box_s()
        lo, hi = robot.input_low.tolist(), robot.input_high.tolist()
        self.w_lo = (lo[0], lo[1])
        self.w_hi = (hi[0], hi[1])
        self._sense2 = np.zeros(64, dtype=c_int)
        self._H3 = np.diag([2.0, 2.0, 2.0 * slack_weight])
        self.box_frames = box_frames
        self.fused = fused
        self.compiled = compiled
        # The barriers as the compiled loop reads them (cbf_ompl.compiled_step), made on first use.
        self._compiled_geometry: Any = None
        # _local's culled subsets; a culled copy's _geometry_slot is its entry (where its arrays go).
        self._local_cache: dict[tuple[tuple[int, ...], tuple[int, ...]], list[Any]] = {}
        self._geometry_slot: list[Any] | None = None
        # Which fused loop fits the robot (None: only the generic loop).
        self._fused_model = fused_model(robot)
        speed = robot.ref_speed_bound() if robot.relative_degree == 1 else None
        self.ref_speed: float | None = speed if cull and speed is not None and margin >= 0.0 else None
        self._cull_radius = [self._ellipse_cull_radius(c) for c in self.ellipses]

    # ------------------------------------------------------------ culling
    def _ellipse_cull_radius(self, coeffs: tuple[float, float, float, float, float]) -> float:
        r"""Distance from the centre beyond which an ellipse's row is never active.

        The larger root :math:`d^*` of
        :math:`\alpha_1(\lambda_{min} d^2 - 1 - \text{margin}) - 2\lambda_{max} S d`,
        widened by a relative 1e-9 so that rounding can only keep a barrier.
        """
        S = self.ref_speed
        if S is None:
            return math.inf
        _, _, e11, e12x2, e22 = coeffs
        mean = 0.5 * (e11 + e22)
        rad = math.hypot(0.5 * (e11 - e22), 0.5 * e12x2)
        lmin, lmax = mean - rad, mean + rad
        if not lmin > 0.0:
            return math.inf
        a1 = self.alpha1
        root = (lmax * S + math.sqrt((lmax * S) ** 2 + a1 * a1 * lmin * (1.0 + self.margin))) / (a1 * lmin)
        return root * (1.0 + 1e-9) + 1e-9

    def _local(self, x: float, y: float, reach: float) -> ScalarKernel:
        """This kernel restricted to the barriers that matter within ``reach`` metres of arc of ``(x, y)``."""
        S = self.ref_speed
        if S is None or not math.isfinite(reach) or reach < 0.0:
            return self
        R = reach * (1.0 + 1e-9) + 1e-9
        keep_e = [
            k
            for k, (cx, cy, _, _, _) in enumerate(self.ellipses)
            if not math.hypot(x - cx, y - cy) - R > self._cull_radius[k]
        ]
        a1, margin = self.alpha1, self.margin
        keep_p = []
        for j, (n0, n1, b) in enumerate(self.planes):
            norm = math.hypot(n0, n1)
            low = b - (x * n0 + y * n1) - norm * R
            if not a1 * (low - margin) > norm * S * (1.0 + 1e-9) + 1e-12:
                keep_p.append(j)
        if len(keep_e) == len(self.ellipses) and len(keep_p) == len(self.planes):
            return self
        # The same few subsets come back run after run: their lists (and the
        # compiled loop's arrays) are kept, keyed by the kept indices. The
        # local kernel itself is a fresh shallow copy every time, so that it
        # always carries this kernel's current settings.
        key = (tuple(keep_e), tuple(keep_p))
        cached = self._local_cache.get(key)
        if cached is None:
            if len(self._local_cache) >= _LOCAL_CACHE_SIZE:
                self._local_cache.clear()
            cached = self._local_cache[key] = [
                [self.ellipses[k] for k in keep_e],
                [self.lambda_max[k] for k in keep_e],
                [self._cull_radius[k] for k in keep_e],
                [self.planes[j] for j in keep_p],
                None,
            ]
        local = object.__new__(ScalarKernel)
        local.__dict__.update(self.__dict__)
        local.ellipses, local.lambda_max, local._cull_radius, local.planes, geometry = cached
        local._compiled_geometry = geometry
        local._local_cache = {}
        local._geometry_slot = cached
        return local

    @staticmethod
    def supports(robot: Robot, barriers: BarrierSet, backend: str) -> bool:
        """Whether the kernel can run this robot, these barriers and this backend."""
        return (
            backend == "daqp"
            and robot.control_dim == 2
            and robot.has_scalar_model
            and all(isinstance(b, (EllipseBarrier, HalfPlaneBarrier)) for b in barriers.barriers)
        )

    # ------------------------------------------------------------ barriers
    def barrier_values(self, x: float, y: float) -> list[float]:
        """All barrier values at a point, ellipses first (the BarrierSet order)."""
        out = []
        for cx, cy, e11, e12x2, e22 in self.ellipses:
            dx = x - cx
            dy = y - cy
            out.append(e11 * dx * dx + e12x2 * dx * dy + e22 * dy * dy - 1.0)
        for n0, n1, b in self.planes:
            out.append(b - (x * n0 + y * n1))
        return out

    def start_ok(self, h: Sequence[float]) -> bool:
        """Whether a start's barrier values are admissible (above STRICT_FLOOR for ellipses)."""
        ne = len(self.ellipses)
        return all(v > STRICT_FLOOR for v in h[:ne]) and all(v >= 0.0 for v in h[ne:])

    def _rows(self, q: State, h: Sequence[float]) -> tuple[list[Row], list[float], list[float]]:
        """HOCBF rows ``a . u <= b`` for every barrier, then the robot's own rows.

        Also returns the barrier gradients at ``q`` (ellipses first), which
        the gate of the step out of ``q`` reuses.
        """
        robot = self.robot
        x, y = q[0], q[1]
        al1, al2, margin = self.alpha1, self.alpha2, self.margin
        hs = [v - margin for v in h] if margin else h
        gxs: list[float] = []
        gys: list[float] = []
        if self.second_order:
            vx, vy = robot.ref_velocity_s(q)
            hvvs: list[float] = []
            for cx, cy, e11, e12x2, e22 in self.ellipses:
                dx = x - cx
                dy = y - cy
                gxs.append(2.0 * e11 * dx + e12x2 * dy)
                gys.append(e12x2 * dx + 2.0 * e22 * dy)
                hvvs.append(2.0 * (e11 * vx * vx + e12x2 * vx * vy + e22 * vy * vy))
            hvvs.extend(0.0 for _ in self.planes)
        else:
            B = robot.ref_input_matrix_s(q)
            if B is not None:
                # -grad(h)^T B u <= alpha1 h, built with the gradients; the
                # gate needs only the ellipses' gradients.
                b00, b01, b10, b11 = B
                out: list[Row] = []
                for (cx, cy, e11, e12x2, e22), hv in zip(self.ellipses, hs):
                    dx = x - cx
                    dy = y - cy
                    gx = 2.0 * e11 * dx + e12x2 * dy
                    gy = e12x2 * dx + 2.0 * e22 * dy
                    gxs.append(gx)
                    gys.append(gy)
                    out.append((-(gx * b00 + gy * b10), -(gx * b01 + gy * b11), al1 * hv))
                for (n0, n1, _), hv in zip(self.planes, hs[len(self.ellipses) :]):
                    out.append((n0 * b00 + n1 * b10, n0 * b01 + n1 * b11, al1 * hv))
                out.extend(robot.extra_rows_s(q, self.dt))
                return out, gxs, gys
            for cx, cy, e11, e12x2, e22 in self.ellipses:
                dx = x - cx
                dy = y - cy
                gxs.append(2.0 * e11 * dx + e12x2 * dy)
                gys.append(e12x2 * dx + 2.0 * e22 * dy)
            hvvs = [0.0] * len(hs)
        for n0, n1, _ in self.planes:
            gxs.append(-n0)
            gys.append(-n1)
        rows = robot.cbf_rows_s(q, hs, gxs, gys, hvvs, al1, al2)
        rows.extend(robot.extra_rows_s(q, self.dt))
        return rows, gxs, gys

    def _verified(self, rows: list[Row], u0: float, u1: float, extra: Row | None = None, delta: float = 0.0) -> bool:
        """Whether a solver's ``u`` meets every row and bound to the relative tolerance."""
        tol = _FEAS_TOL
        for a0, a1, b in rows:
            if a0 * u0 + a1 * u1 > b + tol * (1.0 + abs(b)):
                return False
        if extra is not None:
            a0, a1, b = extra
            if a0 * u0 + a1 * u1 - delta > b + tol * (1.0 + abs(b)):
                return False
        box = self.box
        if box is not None:
            lo0, lo1, hi0, hi1 = box
            if not (
                lo0 - tol * (1.0 + abs(lo0)) <= u0 <= hi0 + tol * (1.0 + abs(hi0))
                and lo1 - tol * (1.0 + abs(lo1)) <= u1 <= hi1 + tol * (1.0 + abs(hi1))
            ):
                return False
        return True

    def _broken_row(self, rows: list[Row], u0: float, u1: float) -> Row | tuple[()] | None:
        """A box optimum's verdict: None if it meets every row (to the relative
        tolerance), the row if it breaks exactly one, ``()`` if it breaks more.

        The robot's own rows hold by construction; the CLF row is the
        objective's penalty, so ``u`` with its slack meets it always.
        """
        tol = _FEAS_TOL
        found: Row | None = None
        for row in rows:
            a0, a1, b = row
            if a0 * u0 + a1 * u1 > b + tol * (1.0 + abs(b)):
                if found is not None:
                    return ()
                found = row
        return found

    def _feasible(self, rows: list[Row], u0: float, u1: float) -> bool:
        for a0, a1, b in rows:
            if a0 * u0 + a1 * u1 > b:
                return False
        box = self.box
        if box is not None:
            lo0, lo1, hi0, hi1 = box
            if not (lo0 <= u0 <= hi0 and lo1 <= u1 <= hi1):
                return False
        return True

    # ------------------------------------------------------------ QPs
    def _qp(self, q: State, rows: list[Row], ur0: float, ur1: float) -> tuple[float, float] | None:
        """min |u - u_ref|^2 subject to the rows and the box; None if infeasible.

        The box-only optimum (:func:`~cbf_ompl.box_qp.box_projection`) is
        taken when it meets every row; otherwise DAQP solves the QP.
        """
        frame = self.robot.input_frame_s(q, self.dt) if self.box_frames else None
        if frame is not None:
            u0, u1 = box_projection(frame, ur0, ur1)
            broken = self._broken_row(rows, u0, u1)
            if broken is None:
                return u0, u1
            if broken:
                line = line_projection(frame, ur0, ur1, *broken)
                if line is not None and self._verified(rows, *line):
                    return line
        m = len(rows)
        A = np.array([(a0, a1) for a0, a1, _ in rows], dtype=float).reshape(m, 2)
        box = self.box
        lo = (box[0], box[1]) if box is not None else (_NEG, _NEG)
        hi = (box[2], box[3]) if box is not None else (-_NEG, -_NEG)
        bu = np.array([hi[0], hi[1], *[b for _, _, b in rows]])
        bl = np.array([lo[0], lo[1], *([_NEG] * m)])
        x, _, flag, _ = daqp.solve(_H2, np.array([-2.0 * ur0, -2.0 * ur1]), A, bu, bl, self._sense(m + 2))
        if flag not in (1, 2):
            return None
        u0, u1 = float(x[0]), float(x[1])
        if not (math.isfinite(u0) and math.isfinite(u1) and self._verified(rows, u0, u1)):
            return None
        return u0, u1

    def _qp_clf(
        self, q: State, rows: list[Row], un0: float, un1: float, L0: float, L1: float, beta: float
    ) -> tuple[float, float] | None:
        """The CLF-CBF-QP with slack; the box-only optimum (:func:`~cbf_ompl.box_qp.box_clf_minimum`) first."""
        frame = self.robot.input_frame_s(q, self.dt) if self.box_frames else None
        if frame is not None:
            u0, u1 = box_clf_minimum(frame, un0, un1, L0, L1, beta, self.slack_weight)
            broken = self._broken_row(rows, u0, u1)
            if broken is None:
                return u0, u1
            if broken:
                line = line_clf_minimum(frame, un0, un1, L0, L1, beta, self.slack_weight, *broken)
                if line is not None and self._verified(rows, *line):
                    return line
        m = len(rows)
        A = np.array([(a0, a1, 0.0) for a0, a1, _ in rows] + [(L0, L1, -1.0)], dtype=float)
        box = self.box
        lo = (box[0], box[1]) if box is not None else (-_BIG, -_BIG)
        hi = (box[2], box[3]) if box is not None else (_BIG, _BIG)
        bu = np.array([hi[0], hi[1], _BIG, *[b for _, _, b in rows], beta])
        bl = np.array([lo[0], lo[1], -_BIG, *([_NEG] * (m + 1))])
        x, _, flag, _ = daqp.solve(self._H3, np.array([-2.0 * un0, -2.0 * un1, 0.0]), A, bu, bl, self._sense(m + 4))
        if flag not in (1, 2):
            return None
        u0, u1, delta = float(x[0]), float(x[1]), float(x[2])
        if not (
            math.isfinite(u0)
            and math.isfinite(u1)
            and math.isfinite(delta)
            and self._verified(rows, u0, u1, (L0, L1, beta), delta)
        ):
            return None
        return u0, u1

    def _sense(self, n: int) -> NDArray[np.intc]:
        if n > len(self._sense2):
            self._sense2 = np.zeros(2 * n, dtype=c_int)
        # daqp reads the first n entries and may write to them (active set).
        s = self._sense2[:n]
        s[:] = 0
        return s

    # ------------------------------------------------------------ the gate
    def _gate(
        self,
        q: State,
        q1: State,
        h0: Sequence[float],
        deviation: float,
        gx0: Sequence[float],
        gy0: Sequence[float],
    ) -> list[float] | None:
        """Barrier values at ``q1`` if the step is admissible, else None.

        Same test as the batched gate: the exact segment minimum, lowered by
        the tube bound when the motion deviates from the chord (see
        :meth:`cbf_ompl.barriers.Barrier.tube_lower_bound`). ``gx0, gy0`` are
        the barrier gradients at ``q`` (from :meth:`_rows`).
        """
        if not self.robot.state_limits_ok_s(q1):
            return None
        x0, y0, x1, y1 = q[0], q[1], q1[0], q1[1]
        h1 = self.barrier_values(x1, y1)
        ne = len(self.ellipses)
        for k in range(ne):
            if not h1[k] > STRICT_FLOOR:
                return None
        for k in range(ne, len(h1)):
            if not h1[k] >= 0.0:
                return None
        ddx = x1 - x0
        ddy = y1 - y0
        curved = deviation > 0.0
        length = math.hypot(ddx, ddy) if curved else 0.0
        lambda_max = self.lambda_max
        for k, (cx, cy, e11, e12x2, e22) in enumerate(self.ellipses):
            gx = gx0[k]
            gy = gy0[k]
            slope = (math.hypot(gx, gy) + 2.0 * lambda_max[k] * length) * deviation if curved else 0.0
            # Convexity: h(p0 + s d) >= h(p0) + s grad(h)(p0).d >= h0 + min(0, grad.d).
            lin_g = gx * ddx + gy * ddy
            if h0[k] + (lin_g if lin_g < 0.0 else 0.0) - slope > _PRETEST_BOUND:
                continue
            dx0 = x0 - cx
            dy0 = y0 - cy
            quad = e11 * ddx * ddx + e12x2 * ddx * ddy + e22 * ddy * ddy
            lin = e11 * dx0 * ddx + 0.5 * e12x2 * (dx0 * ddy + dy0 * ddx) + e22 * dy0 * ddy
            s = -lin / quad if quad > 0.0 else 0.0
            s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
            dx = (x0 + s * ddx) - cx
            dy = (y0 + s * ddy) - cy
            inner = e11 * dx * dx + e12x2 * dx * dy + e22 * dy * dy - 1.0
            seg_min = min(h0[k], h1[k], inner)
            if not seg_min - slope > STRICT_FLOOR:
                return None
        if curved:
            for j, (n0, n1, _) in enumerate(self.planes):
                if not min(h0[ne + j], h1[ne + j]) - math.hypot(n0, n1) * deviation >= 0.0:
                    return None
        return h1

    def _advance(
        self,
        traj: ScalarTrajectory,
        q: State,
        h: list[float],
        grads: tuple[list[float], list[float]],
        u0: float,
        u1: float,
        dt: float | None = None,
    ) -> tuple[State, list[float]] | None:
        """Apply ``u`` through the gate with input halving; record and return the new state."""
        robot = self.robot
        dt = self.dt if dt is None else dt
        w0, w1 = robot.control_to_input_s(q, u0, u1)
        lo, hi = self.w_lo, self.w_hi
        w0 = lo[0] if w0 < lo[0] else (hi[0] if w0 > hi[0] else w0)
        w1 = lo[1] if w1 < lo[1] else (hi[1] if w1 > hi[1] else w1)
        gx0, gy0 = grads
        for attempt in range(self.max_backtracks + 1):
            if attempt:
                w0 *= 0.5
                w1 *= 0.5
            q1 = robot.integrate_s(q, w0, w1, dt)
            h1 = self._gate(q, q1, h, robot.chord_deviation_s(q, w0, w1, dt), gx0, gy0)
            if h1 is not None:
                traj.states.append(q1)
                traj.inputs.append((w0, w1))
                traj.durations.append(dt)
                traj.arc += math.hypot(q1[0] - q[0], q1[1] - q[1])
                return q1, h1
        return None

    def _step(
        self,
        traj: ScalarTrajectory,
        q: State,
        h: list[float],
        rows: list[Row],
        grads: tuple[list[float], list[float]],
        c0: float,
        c1: float,
        solve: Callable[[], tuple[float, float] | None],
    ) -> tuple[State, list[float]] | None:
        """One filtered step: the closed-form candidate ``(c0, c1)`` if it is feasible, else ``solve()``.

        Returns the new state and barrier values, or None with ``traj.status``
        set (INFEASIBLE or UNSAFE_STEP).
        """
        if self._feasible(rows, c0, c1):
            u: tuple[float, float] | None = (c0, c1)
        else:
            traj.qp_solves += 1
            u = solve()
        if u is None:
            traj.status = _INFEASIBLE
            return None
        nxt = self._advance(traj, q, h, grads, u[0], u[1])
        if nxt is None:
            traj.status = _UNSAFE_STEP
        return nxt

    def _reach(self, steps: int, dt: float) -> float:
        """Most metres of arc the reference point can cover in ``steps`` steps (inf without a speed bound)."""
        S = self.ref_speed
        return math.inf if S is None else steps * dt * S

    def safe_step(self, q0: FloatArray, u_ref: FloatArray, dt: float) -> tuple[FloatArray, FloatArray, int, int]:
        """One CBF-QP step of one state (see :meth:`cbf_ompl.steering.ExploratorySteering.safe_step`).

        Returns the next state (``q0`` if refused), the applied input (zero if
        refused), the status code and the number of QPs solved.
        """
        q: State = tuple(q0.tolist())
        return self._local(q[0], q[1], self._reach(1, dt))._safe_step(q, q0, u_ref, dt)

    def _safe_step(
        self, q: State, q0: FloatArray, u_ref: FloatArray, dt: float
    ) -> tuple[FloatArray, FloatArray, int, int]:
        h = self.barrier_values(q[0], q[1])
        traj = ScalarTrajectory(q)
        if not self.start_ok(h):
            return q0.copy(), np.zeros(2), int(_UNSAFE_STEP), 0
        ur0, ur1 = float(u_ref[0]), float(u_ref[1])
        rows, gx, gy = self._rows(q, h)
        if self._feasible(rows, ur0, ur1):
            u: tuple[float, float] | None = (ur0, ur1)
        else:
            traj.qp_solves += 1
            u = self._qp(q, rows, ur0, ur1)
        if u is None:
            return q0.copy(), np.zeros(2), int(_INFEASIBLE), traj.qp_solves
        if self._advance(traj, q, h, (gx, gy), u[0], u[1], dt) is None:
            return q0.copy(), np.zeros(2), int(_UNSAFE_STEP), traj.qp_solves
        return np.array(traj.states[-1]), np.array(traj.inputs[-1]), int(_RUNNING), traj.qp_solves

    def connection(
        self, q: State, target: State, pieces: Sequence[tuple[FloatArray, float]]
    ) -> tuple[list[State], list[tuple[float, float]], list[float]] | None:
        """States, inputs and durations of the robot's exact terminal connection ``q -> target``, or None.

        The plain-float :meth:`cbf_ompl.steering.ExactSteering._connection_states`:
        every piece's input must be admissible and its step must pass the
        gate; the last state is snapped to ``target`` (so it is bit-identical
        to it) when it is within 1e-6, and None is returned otherwise.
        """
        robot = self.robot
        lo, hi = self.w_lo, self.w_hi
        angles = robot.angle_indices
        local = self._local(q[0], q[1], self._reach(1, sum(float(tau) for _, tau in pieces)))
        states: list[State] = []
        inputs: list[tuple[float, float]] = []
        durations: list[float] = []
        h = local.barrier_values(q[0], q[1])
        last = len(pieces) - 1
        for j, (w, tau) in enumerate(pieces):
            w0, w1, tau = float(w[0]), float(w[1]), float(tau)
            if not (lo[0] <= w0 <= hi[0] and lo[1] <= w1 <= hi[1] and tau > 0.0):
                return None
            q1 = robot.integrate_s(q, w0, w1, tau)
            if j == last:
                for i, (a, b) in enumerate(zip(q1, target)):
                    d = a - b
                    if i in angles:
                        d = (d + math.pi) % (2.0 * math.pi) - math.pi
                    if abs(d) > 1e-6:
                        return None
                q1 = target
            gx, gy = local._gradients(q[0], q[1])
            h1 = local._gate(q, q1, h, robot.chord_deviation_s(q, w0, w1, tau), gx, gy)
            if h1 is None:
                return None
            states.append(q1)
            inputs.append((w0, w1))
            durations.append(tau)
            q, h = q1, h1
        return states, inputs, durations

    def _gradients(self, x: float, y: float) -> tuple[list[float], list[float]]:
        """Ellipse barrier gradients at a point (what the gate needs of :meth:`_rows`)."""
        gxs: list[float] = []
        gys: list[float] = []
        for cx, cy, e11, e12x2, e22 in self.ellipses:
            dx = x - cx
            dy = y - cy
            gxs.append(2.0 * e11 * dx + e12x2 * dy)
            gys.append(e12x2 * dx + 2.0 * e22 * dy)
        return gxs, gys

    # ------------------------------------------------------------ runs
    def explore(
        self, q0: FloatArray, c0: FloatArray, c1: FloatArray, steps: int, stop: Callable[[], bool] | None = None
    ) -> ScalarTrajectory:
        """Exploratory steering of one trajectory along the open-loop plan ``c0 + c1 (k - (K-1)/2)``."""
        q: State = tuple(q0.tolist())
        return self._local(q[0], q[1], self._reach(steps, self.dt))._explore(q, c0, c1, steps, stop)

    def _explore(
        self, q: State, c0: FloatArray, c1: FloatArray, steps: int, stop: Callable[[], bool] | None
    ) -> ScalarTrajectory:
        h = self.barrier_values(q[0], q[1])
        traj = ScalarTrajectory(q)
        if not self.start_ok(h):
            # As on the batched path, no step out of an unsafe state passes the gate.
            traj.status = _UNSAFE_STEP
            return traj
        a0, a1 = float(c0[0]), float(c0[1])
        b0, b1 = float(c1[0]), float(c1[1])
        if self.fused and self._fused_model is not None:
            if self.compiled and self.box_frames and compiled_usable():
                return run_first_order_compiled(self, traj, q, h, (a0, a1, b0, b1), steps, stop, exact=False)
            return run_first_order(self, traj, q, h, (a0, a1, b0, b1), steps, stop, exact=False)
        mid = 0.5 * (steps - 1)
        for k in range(steps):
            if stop is not None and stop():
                traj.status = _INTERRUPTED
                return traj
            s = k - mid
            ur0, ur1 = a0 + b0 * s, a1 + b1 * s
            rows, gx, gy = self._rows(q, h)
            nxt = self._step(traj, q, h, rows, (gx, gy), ur0, ur1, lambda: self._qp(q, rows, ur0, ur1))
            if nxt is None:
                return traj
            q, h = nxt
        traj.status = _COMPLETED
        return traj

    def exact(
        self,
        q0: FloatArray,
        target: FloatArray,
        c0: FloatArray,
        c1: FloatArray,
        steps: int,
        ref: FloatArray | None,
        max_steps: int,
        tolerance: float,
        stall_steps: int,
        stop: Callable[[], bool] | None = None,
        arc_limit: float = math.inf,
        track_plan: bool = False,
        progress_window: int = 0,
    ) -> ScalarTrajectory:
        """Exact steering of one trajectory (see :class:`~cbf_ompl.steering.ExactSteering`).

        ``arc_limit``: the run is abandoned (:attr:`~cbf_ompl.steering.SteerStatus.PRUNED`)
        as soon as its arc length plus the straight-line distance left to the
        target position reaches it, since no continuation can then end shorter.
        ``track_plan``: the QP stays close to the plan's control, then to the
        robot's :meth:`~cbf_ompl.robots.Robot.tail_reference_s`, instead of
        the CLF's own nominal control (ExactSteering's ``reference="plan"``).
        ``progress_window``: ExactSteering's projected-progress stop (0: off).
        """
        q: State = tuple(q0.tolist())
        # Every accepted state but a pruned last one has arc < arc_limit, and
        # a step adds at most dt * S of driven arc.
        # (A bound below zero prunes before the first step; never a negative disc.)
        reach = max(0.0, min(self._reach(max_steps, self.dt), arc_limit + self._reach(1, self.dt)))
        local = self._local(q[0], q[1], reach)
        return local._exact(
            q, target, c0, c1, steps, ref, max_steps, tolerance, stall_steps, stop, arc_limit, track_plan,
            progress_window,
        )

    def _exact(
        self,
        q: State,
        target: FloatArray,
        c0: FloatArray,
        c1: FloatArray,
        steps: int,
        ref: FloatArray | None,
        max_steps: int,
        tolerance: float,
        stall_steps: int,
        stop: Callable[[], bool] | None,
        arc_limit: float,
        track_plan: bool,
        progress_window: int,
    ) -> ScalarTrajectory:
        robot = self.robot
        dt = self.dt
        tgt: State = tuple(target.tolist())
        h = self.barrier_values(q[0], q[1])
        traj = ScalarTrajectory(q)
        best = robot.target_error_s(q, tgt)
        if best <= tolerance:
            traj.status = _REACHED
            return traj
        if not self.start_ok(h):
            traj.status = _UNSAFE_STEP
            return traj
        if math.hypot(q[0] - tgt[0], q[1] - tgt[1]) >= arc_limit:
            # Already lost: the straight line is the shortest any edge can be.
            traj.status = _PRUNED
            return traj
        a0, a1 = float(c0[0]), float(c0[1])
        b0, b1 = float(c1[0]), float(c1[1])
        if self.fused and self._fused_model is not None:
            # Neither fused robot's CLF uses the reference rollout (clf_tracks_reference is False).
            if self.compiled and self.box_frames and not track_plan and compiled_usable():
                return run_first_order_compiled(
                    self, traj, q, h, (a0, a1, b0, b1), steps, stop, exact=True, target=tgt, max_steps=max_steps,
                    tolerance=tolerance, stall_steps=stall_steps, arc_limit=arc_limit,
                    progress_window=progress_window, best=best,
                )
            return run_first_order(
                self, traj, q, h, (a0, a1, b0, b1), steps, stop, exact=True, target=tgt, max_steps=max_steps,
                tolerance=tolerance, stall_steps=stall_steps, arc_limit=arc_limit, track_plan=track_plan,
                progress_window=progress_window, best=best,
            )
        mid = 0.5 * (steps - 1)
        K = 0 if ref is None else len(ref) - 1
        ref_rows: list[State] = [] if ref is None else [tuple(r) for r in ref.tolist()]
        c3, inv_w = self.clf_rate, 1.0 / self.slack_weight
        tx, ty = tgt[0], tgt[1]
        last_gain = 0
        W = progress_window
        errs: list[float] = []
        for k in range(max_steps):
            if stop is not None and stop():
                traj.status = _INTERRUPTED
                return traj
            if k < steps:
                s = k - mid
                ur0, ur1 = a0 + b0 * s, a1 + b1 * s
            else:
                ur0 = ur1 = 0.0
            q_ref = ref_rows[min(k, K)] if (ref_rows and k < steps) else tgt
            V, LfV, L0, L1, un0, un1 = robot.clf_s(q, tgt, q_ref, ur0, ur1)
            if track_plan:
                if k < steps:
                    un0, un1 = ur0, ur1
                else:
                    tail = robot.tail_reference_s(q, tgt, dt)
                    un0, un1 = (0.0, 0.0) if tail is None else tail
            beta = -LfV - c3 * V
            excess = L0 * un0 + L1 * un1 - beta
            lam = 2.0 * excess / (L0 * L0 + L1 * L1 + inv_w) if excess > 0.0 else 0.0
            u0, u1 = un0 - 0.5 * lam * L0, un1 - 0.5 * lam * L1
            rows, gx, gy = self._rows(q, h)
            nxt = self._step(
                traj, q, h, rows, (gx, gy), u0, u1, lambda: self._qp_clf(q, rows, un0, un1, L0, L1, beta)
            )
            if nxt is None:
                return traj
            q, h = nxt
            if traj.arc + math.hypot(q[0] - tx, q[1] - ty) >= arc_limit:
                traj.status = _PRUNED
                return traj
            err = robot.target_error_s(q, tgt)
            if err < best * (1.0 - 1e-3):
                last_gain = k
            if err < best:
                best = err
            if err <= tolerance:
                traj.status = _REACHED
                return traj
            if k + 1 >= max_steps:
                traj.status = _BUDGET_EXHAUSTED
                return traj
            if k >= steps and k - last_gain >= stall_steps:
                traj.status = _STALLED
                return traj
            if W:
                errs.append(err)
                if k >= steps and k >= W and (errs[k - W] - err) * (max_steps - 1 - k) < W * (err - tolerance):
                    traj.status = _STALLED
                    return traj
        traj.status = _BUDGET_EXHAUSTED
        return traj


_H2 = np.diag([2.0, 2.0])


def pack(trajectories: Sequence[ScalarTrajectory], dt: float, n: int, m: int) -> dict[str, Any]:
    """Padded arrays (the :class:`~cbf_ompl.steering.SteeringResult` layout) from scalar runs."""
    N = len(trajectories)
    L = max(len(t.states) for t in trajectories)
    states = np.empty((N, L, n))
    inputs = np.zeros((N, L - 1, m))
    durations = np.zeros((N, L - 1))
    for i, t in enumerate(trajectories):
        k = len(t.states)
        states[i, :k] = t.states
        states[i, k:] = t.states[-1]
        if k > 1:
            inputs[i, : k - 1] = t.inputs
            durations[i, : k - 1] = t.durations
    return {
        "states": states,
        "inputs": inputs,
        "durations": durations,
        "num_states": np.array([len(t.states) for t in trajectories], dtype=np.int64),
        "status": np.array([t.status for t in trajectories], dtype=np.int8),
        "arc_length": np.array([t.arc for t in trajectories]),
        "qp_solves": np.array([t.qp_solves for t in trajectories], dtype=np.int64),
    }
