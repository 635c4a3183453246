r"""The CBF-QP and CLF-CBF-QP of §III, built as arrays and solved in batches.

For a batch of states :math:`q_i` the safety filter solves

.. math::
    u^\star = \arg\min_u \|u - u_{ref}\|^2
    \quad\text{s.t.}\quad A_{cbf}(q)\,u \le b_{cbf}(q),\ \ A_{in}(q)\,u \le b_{in}(q),
    \ \ l \le u \le u_{max}

(the exploratory CBF-QP), or, for exact steering, the paper's eq. (6) with
a slack :math:`\delta` on the CLF row,

.. math::
    \min_{u, \delta} \|u - u_{nom}\|^2 + w_\delta\,\delta^2
    \quad\text{s.t.}\quad L_f V + L_g V\,u + c_3 V \le \delta,\ \text{the rows above.}

HOCBF rows (linear class-K functions :math:`\alpha_j(s) = \alpha_j s`):

- relative degree 1: :math:`L_f h + L_g h\,u + \alpha_1 h \ge 0`;
- relative degree 2: with :math:`\psi_1 = L_f h + \alpha_1 h`,
  :math:`L_f^2 h + L_g L_f h\,u + \alpha_1 L_f h + \alpha_2 \psi_1 \ge 0`.

**Moving obstacles** (a :class:`~cbf_ompl.geometry.barriers.timed_set.TimedBarrierSet`
and the rows' times ``t``): :math:`h(p, t) = h_0(p - o(t))` adds
:math:`\partial h / \partial t = -\nabla h \cdot \dot o(t)`, :math:`\dot o`
taken at the step's start time (right-continuous). Relative degree 1: the
row's right-hand side gains :math:`\partial h / \partial t`
(:math:`\nabla h \cdot \dot p(u) - \nabla h \cdot \dot o \ge -\alpha_1 h`).
Relative degree 2: the position's drift :math:`\dot p` is replaced by the
relative velocity :math:`\dot p - \dot o` in :math:`L_f h` and in the
Hessian term of :math:`L_f^2 h` (:math:`\ddot o = 0` within a piece). The
rows only steer; safety comes from the gate. Columns that do not move, and
every column of a plain ``BarrierSet``, give the static rows bit for bit.

**Exact shortcut.** If the minimiser of the cost subject to a *subset* of
the constraints satisfies all of them, it is the minimiser of the full QP
(it is optimal for a relaxation and feasible for the original). The filter
uses this with the empty subset (:math:`u = u_{ref}`) for the CBF-QP and
with the CLF row alone (closed form below) for the CLF-CBF-QP, and calls
the QP backend (:mod:`cbf_ompl.qp`) for the rest of the batch. The result
is the QP's exact solution, not an approximation. This module is the
readable reference and the native core's test oracle: it has no closed
forms of its own beyond those two (the core's clip over the input box is
the core's; it is compared with this path within the QP tolerance).

**Any dimension.** The reference point :math:`p = J_p q` has
:math:`D` = ``robot.workspace_dim`` components (2 or 3); every sum over
position components below runs over :math:`D` of them, in index order.

**Layout.** The rows are built as ``(N, K)`` coefficient planes
(:func:`barrier_planes`) from the barrier gradients the steering loop
computes once per step (:meth:`~cbf_ompl.geometry.barriers.BarrierSet.gradient_terms`),
so each product is one elementwise operation; batched ``einsum`` over the
tiny inner dimensions costs tens of microseconds a call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..geometry.barriers import BarrierSet, GradientTerms
from ..geometry.barriers.timed_set import TimedBarrierSet
from ..exceptions import ParameterError
from ..native import _core
from ..qp import QPProblem, get_backend
from ..robots import Robot
from ..robots.base import FloatArray
from .second_order_rows import second_order_planes
from .settings import DEFAULT_STEERING, ClassKGains, SettingsView, SteeringSettings

__all__ = [
    "CbfQpFilter",
    "FilterResult",
    "barrier_constraints",
    "barrier_planes",
    "gradient_planes",
    "hessian_planes",
]

# Bound used for the unbounded slack variable; daqp wants finite bounds.
_BIG = 1e20


@dataclass(frozen=True)
class FilterResult:
    """Outcome of one batched filter call.

    Attributes
    ----------
    u
        ``(N, m)`` filtered controls; rows where ``found`` is False are NaN.
    found
        ``(N,)`` whether a solution exists (False means infeasible, a typed
        outcome the caller handles, never an exception).
    used_qp
        ``(N,)`` which problems needed the QP: their unconstrained (CBF-QP)
        or CLF-only (CLF-CBF-QP) candidate broke a row; the rest took that
        candidate (the count the native core reports too, whose closed
        forms settle some of these without its solver).
    """

    u: FloatArray
    found: NDArray[np.bool_]
    used_qp: NDArray[np.bool_]

    @property
    def qp_solves(self) -> int:
        """Number of problems that needed the QP (see ``used_qp``)."""
        return int(self.used_qp.sum())


#: What the rows keep of h at and below the margin (see barrier_planes): h
#: can then drift down by at most alpha1 * dt * _HOLD per step, so pressed
#: vertices take millions of steps to reach the gate's floor (why not larger:
#: DEVELOPERS.md, "Margin: h decays towards 1e-8, not onto the strict floor").
#: The core's value (steer/status.hpp, BARRIER_HOLD), read, not repeated.
_HOLD: float = _core.BARRIER_HOLD


def gradient_planes(grad: GradientTerms) -> list[FloatArray]:
    """The ``D`` gradient component planes ``grad.grad[:, :, i]``, each ``(N, K)``."""
    g = grad.grad
    return [g[:, :, i] for i in range(g.shape[2])]


def hessian_planes(barriers: BarrierSet, p: FloatArray) -> list[list[FloatArray]]:
    r"""The Hessian entries :math:`\partial^2 h / \partial p_i \partial p_j` as ``D x D`` planes, each ``(N, K)``.

    From :meth:`~cbf_ompl.geometry.barriers.BarrierSet.hessian_terms` (``(N, K, D, D)``).
    """
    H = barriers.hessian_terms(p)
    D = p.shape[1]
    return [[H[:, :, i, j] for j in range(D)] for i in range(D)]


def barrier_constraints(
    robot: Robot,
    barriers: BarrierSet | TimedBarrierSet,
    q: FloatArray,
    gains: ClassKGains,
    margin: float = DEFAULT_STEERING.margin,
    h: FloatArray | None = None,
    grad: GradientTerms | None = None,
    t: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    r"""HOCBF rows :math:`A u \le b` for every barrier at every state.

    Parameters
    ----------
    robot, barriers
        Dynamics and the stacked barriers of the reference point.
    q
        States, ``(N, n)``.
    gains
        Class-K gains.
    margin
        The rows enforce the HOCBF of :math:`\max(h - \text{margin}, \min(h, 10^{-13}))`
        (``>= 0``): :math:`h` decays towards the margin, not to the gate's
        floor; at and below the margin a state may drift down by at most
        :math:`\alpha_1 \Delta t \, 10^{-13}` per step.
    h
        ``barriers.compute_barrier`` at the positions of ``q``, if the caller
        already has it.
    grad
        ``barriers.gradient_terms`` at the positions of ``q``, if the caller
        already has it.
    t
        The states' times ``(N,)``: needed (and only read) when ``barriers``
        is a :class:`TimedBarrierSet` with moving columns; ``h`` and ``grad``
        are then the values at those times.

    Returns
    -------
    A, b
        ``(N, K, m)`` and ``(N, K)``.
    """
    planes, b = barrier_planes(robot, barriers, q, gains, margin, h, grad, t)
    A = np.empty((len(q), b.shape[1], robot.control_dim))
    for j, a in enumerate(planes):
        A[:, :, j] = a
    return A, b


def _timed(barriers: BarrierSet | TimedBarrierSet) -> tuple[BarrierSet, TimedBarrierSet | None]:
    """The static stack and, if any column moves, the timed one."""
    if isinstance(barriers, TimedBarrierSet):
        return barriers.static, (barriers if barriers.is_moving else None)
    return barriers, None


def barrier_planes(
    robot: Robot,
    barriers: BarrierSet | TimedBarrierSet,
    q: FloatArray,
    gains: ClassKGains,
    margin: float = DEFAULT_STEERING.margin,
    h: FloatArray | None = None,
    grad: GradientTerms | None = None,
    t: FloatArray | None = None,
) -> tuple[list[FloatArray], FloatArray]:
    r""":func:`barrier_constraints` with :math:`A` as ``m`` coefficient planes ``A[:, :, j]``, each ``(N, K)``.

    The layout the filter works in: every product and sum is one elementwise
    operation on ``(N, K)`` arrays (batched ``einsum`` over tiny inner
    dimensions costs tens of microseconds a call), and each element is the
    same short sum for every row, so a row's values do not depend on the
    batch it is in.
    """
    p = robot.position(q)
    D = p.shape[1]
    barriers, timed = _timed(barriers)
    if timed is not None and t is None:
        raise ParameterError("t", None, "rows against moving obstacles need the states' times")
    if h is None:
        h = barriers.compute_barrier(p) if timed is None else timed.compute_barrier_at(p, t)
    if margin:
        # h decays towards the margin, not towards the gate's floor. At and
        # below it the rows keep a tiny positive value, so that u = 0 stays
        # strictly feasible (no exactly zero right-hand side, on which
        # quadprog fails for the unicycle's opposite v >= 0 row), and h can
        # drift down by at most alpha1 * dt * _HOLD per step. Never more
        # than h itself: the rows are never looser than with margin 0.
        h = np.maximum(h - margin, np.minimum(h, _HOLD))
    if grad is None:
        grad = barriers.gradient_terms(p) if timed is None else timed.gradient_terms_at(p, t)
    gp = gradient_planes(grad)
    m = robot.control_dim
    g = robot.g(q)

    if robot.relative_degree == 1:
        # -L_g h = -grad(h)^T g_p, g_p the position rows of g; the sign goes on
        # the (N, 1) columns, -(a b) = (-a) b exactly.
        a = [_dot_position(gp, -g[:, :D, j]) for j in range(m)]
        b = gains.alpha1 * h if robot.driftless else _dot_position(gp, robot.f(q)) + gains.alpha1 * h
        if timed is not None:
            b = b + timed.time_derivative_at(p, t, grad.grad)
        return a, b
    if robot.relative_degree != 2:
        raise ParameterError("robot.relative_degree", robot.relative_degree, "only 1 and 2 are supported")
    if timed is None:
        return second_order_planes(robot, q, g, gp, hessian_planes(barriers, p), h, gains)
    H = timed.compute_hessian_at(p, t)
    hess = [[H[:, :, i, j] for j in range(D)] for i in range(D)]
    ov = timed.obstacle_velocity_at(t)
    return second_order_planes(robot, q, g, gp, hess, h, gains, [ov[:, :, i] for i in range(D)])


def _dot_position(gp: list[FloatArray], cols: FloatArray) -> FloatArray:
    """``sum_a gp[a] * cols[:, a]`` over the D position components, in index order, ``(N, K)``."""
    out = gp[0] * cols[:, 0:1]
    for a in range(1, len(gp)):
        out = out + gp[a] * cols[:, a : a + 1]
    return out


class CbfQpFilter(SettingsView):
    """Builds and solves the CBF-QP and the CLF-CBF-QP for batches of states.

    Parameters
    ----------
    robot
        The robot.
    barriers
        Stacked barriers (obstacles and workspace bounds).
    settings
        The steering settings (:class:`~cbf_ompl.steering.SteeringSettings`;
        default :data:`~cbf_ompl.steering.settings.DEFAULT_STEERING` with the robot's gains). The
        filter reads ``dt`` (discrete-time state rows), ``gains``,
        ``backend``, ``margin``, ``clf_rate`` and ``slack_weight``.
    **overrides
        Fields of ``settings`` to replace, e.g. ``dt=0.1``
        (:meth:`~cbf_ompl.steering.SteeringSettings.build`).

    Raises
    ------
    ParameterError
        For a settings value out of range.
    BackendError
        If the QP backend is unknown or not installed.
    """

    def __init__(
        self,
        robot: Robot,
        barriers: BarrierSet | TimedBarrierSet,
        settings: SteeringSettings | None = None,
        **overrides: Any,
    ) -> None:
        self.robot = robot
        self.barriers = barriers
        #: The :class:`~cbf_ompl.steering.SteeringSettings` the filter was built with.
        self.settings = SteeringSettings.build(settings, robot=robot, **overrides)
        self.backend = get_backend(self.settings.backend)
        self._eye_cache: dict[int, FloatArray] = {}

    # ------------------------------------------------------------ rows
    def constraints(
        self, q: FloatArray, h: FloatArray | None = None, t: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        """All rows and bounds on :math:`u` at states ``q``: barriers, state limits, inputs.

        ``h`` is ``barriers.compute_barrier`` at the states, if already known;
        ``t`` the states' times (moving obstacles, :func:`barrier_constraints`).
        """
        A_cbf, b_cbf = barrier_constraints(self.robot, self.barriers, q, self.gains, self.margin, h, None, t)
        A_st, b_st = self.robot.state_constraints(q, self.dt)
        A_in, b_in, lb, ub = self.robot.input_constraints(q)
        A = np.concatenate([A_cbf, A_st, A_in], axis=1)
        b = np.concatenate([b_cbf, b_st, b_in], axis=1)
        return A, b, lb, ub

    def _rows(
        self, q: FloatArray, h: FloatArray | None, grad: GradientTerms | None, t: FloatArray | None = None
    ) -> tuple[list[FloatArray], FloatArray, FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        """:meth:`constraints` in the filter's layout: barrier planes and ``b``, the robot's rows, bounds."""
        robot = self.robot
        planes, b_cbf = barrier_planes(robot, self.barriers, q, self.gains, self.margin, h, grad, t)
        A_st, b_st = robot.state_constraints(q, self.dt)
        A_in, b_in, lb, ub = robot.input_constraints(q)
        if not A_st.shape[1]:
            A_ex, b_ex = A_in, b_in
        elif not A_in.shape[1]:
            A_ex, b_ex = A_st, b_st
        else:
            A_ex, b_ex = np.concatenate([A_st, A_in], axis=1), np.concatenate([b_st, b_in], axis=1)
        return planes, b_cbf, A_ex, b_ex, lb, ub

    @staticmethod
    def _meets(
        u: FloatArray,
        planes: list[FloatArray],
        b_cbf: FloatArray,
        A_ex: FloatArray,
        b_ex: FloatArray,
        lb: FloatArray | None,
        ub: FloatArray | None,
    ) -> NDArray[np.bool_]:
        """Whether each ``u`` meets every row and bound exactly (the unconstrained candidate's test)."""
        lhs = planes[0] * u[:, 0:1]
        for j in range(1, len(planes)):
            lhs += planes[j] * u[:, j : j + 1]
        ok = (lhs <= b_cbf).all(axis=1)
        if A_ex.shape[1]:
            lhs = A_ex[:, :, 0] * u[:, 0:1]
            for j in range(1, u.shape[1]):
                lhs += A_ex[:, :, j] * u[:, j : j + 1]
            ok &= (lhs <= b_ex).all(axis=1)
        if lb is not None:
            ok &= (u >= lb).all(axis=1)
        if ub is not None:
            ok &= (u <= ub).all(axis=1)
        return ok

    def _hessians(self, n: int, m: int) -> FloatArray:
        """``n`` copies of :math:`2 I_m`, from a cache.

        Left writable because DAQP's wrapper insists on writable buffers
        (it does not write to them; backends never modify a problem's arrays).
        """
        P = self._eye_cache.get(m)
        if P is None or len(P) < n:
            P = np.tile(2.0 * np.eye(m), (max(n, 64), 1, 1))
            self._eye_cache[m] = P
        return P[:n]

    @staticmethod
    def _stack_rows(
        planes: list[FloatArray], b_cbf: FloatArray, A_ex: FloatArray, b_ex: FloatArray, extra: int = 0
    ) -> tuple[FloatArray, FloatArray]:
        """``[A_cbf, A_ex]`` as ``(n, K + r, m + extra)`` (``extra`` zero columns) and ``[b_cbf, b_ex]``."""
        n, K = b_cbf.shape
        r = A_ex.shape[1]
        m = len(planes)
        G = np.zeros((n, K + r, m + extra)) if extra else np.empty((n, K + r, m))
        for j, a in enumerate(planes):
            G[:, :K, j] = a
        h = np.empty((n, K + r))
        h[:, :K] = b_cbf
        if r:
            G[:, K:, :m] = A_ex
            h[:, K:] = b_ex
        return G, h

    # ------------------------------------------------------------ CBF-QP
    def filter(
        self,
        q: FloatArray,
        u_ref: FloatArray,
        h: FloatArray | None = None,
        grad: GradientTerms | None = None,
        t: FloatArray | None = None,
    ) -> FilterResult:
        """Exploratory CBF-QP: the safe control closest to ``u_ref`` at each state.

        ``h`` and ``grad`` optionally pass ``barriers.compute_barrier`` and
        ``barriers.gradient_terms`` at the positions of ``q``; ``t`` gives
        the states' times (moving obstacles: :func:`barrier_planes`).

        ``used_qp`` marks the problems whose ``u_ref`` broke a row: they
        needed the QP (the count the native core reports too), and the
        backend solves them.
        """
        planes, b_cbf, A_ex, b_ex, lb, ub = self._rows(q, h, grad, t)
        u = np.array(u_ref, dtype=float)
        found = np.ones(len(q), dtype=bool)
        used = ~self._meets(u, planes, b_cbf, A_ex, b_ex, lb, ub)
        need = np.flatnonzero(used)
        if not len(need):
            return FilterResult(u, found, used)
        u_need = u[need]
        if len(need) < len(q):
            planes = [a[need] for a in planes]
            b_cbf, A_ex, b_ex = b_cbf[need], A_ex[need], b_ex[need]
            lb = None if lb is None else lb[need]
            ub = None if ub is None else ub[need]
        G, hq = self._stack_rows(planes, b_cbf, A_ex, b_ex)
        prob = QPProblem(P=self._hessians(len(need), self.robot.control_dim), q=-2.0 * u_need, G=G, h=hq, lb=lb, ub=ub)
        sol = self.backend.solve(prob, validate=False)
        u[need] = sol.x
        if not sol.found.all():
            found[need] = sol.found
            u[~found] = np.nan
        return FilterResult(u, found, used)

    # ------------------------------------------------------------ CLF-CBF-QP
    def filter_clf(
        self,
        q: FloatArray,
        u_nom: FloatArray,
        V: FloatArray,
        lf_v: FloatArray,
        lg_v: FloatArray,
        h: FloatArray | None = None,
        grad: GradientTerms | None = None,
        t: FloatArray | None = None,
    ) -> FilterResult:
        r"""Exact-steering CLF-CBF-QP at states ``q``.

        The CLF-only closed form: with :math:`a = L_g V`,
        :math:`\beta = -L_f V - c_3 V`, if :math:`a^\top u_{nom} \le \beta` the
        minimiser is :math:`(u_{nom}, 0)`; otherwise
        :math:`\lambda = 2 (a^\top u_{nom} - \beta) / (\|a\|^2 + 1/w_\delta)`,
        :math:`u = u_{nom} - \lambda a / 2`, :math:`\delta = \lambda / (2 w_\delta)`.
        ``h``, ``grad`` and ``t`` as for :meth:`filter`.
        """
        planes, b_cbf, A_ex, b_ex, lb, ub = self._rows(q, h, grad, t)
        beta = -lf_v - self.clf_rate * V
        au = np.einsum("nm,nm->n", lg_v, u_nom)
        lam = np.maximum(0.0, 2.0 * (au - beta) / (np.einsum("nm,nm->n", lg_v, lg_v) + 1.0 / self.slack_weight))
        u = u_nom - 0.5 * lam[:, None] * lg_v
        found = np.ones(len(q), dtype=bool)
        used = ~self._meets(u, planes, b_cbf, A_ex, b_ex, lb, ub)
        need = np.flatnonzero(used)
        if len(need):
            n, m = len(need), self.robot.control_dim
            if n < len(q):
                planes = [a[need] for a in planes]
                b_cbf, A_ex, b_ex = b_cbf[need], A_ex[need], b_ex[need]
            P = np.zeros((n, m + 1, m + 1))
            P[:, np.arange(m), np.arange(m)] = 2.0
            P[:, m, m] = 2.0 * self.slack_weight
            qv = np.zeros((n, m + 1))
            qv[:, :m] = -2.0 * u_nom[need]
            # The CBF and robot rows do not involve the slack (a zero column);
            # the CLF row L_g V u - delta <= beta goes last.
            G0, h0 = self._stack_rows(planes, b_cbf, A_ex, b_ex, extra=1)
            k = G0.shape[1]
            G = np.zeros((n, k + 1, m + 1))
            G[:, :k] = G0
            G[:, k, :m] = lg_v[need]
            G[:, k, m] = -1.0
            hq = np.concatenate([h0, beta[need, None]], axis=1)
            lbx = np.full((n, m + 1), -_BIG)
            ubx = np.full((n, m + 1), _BIG)
            if lb is not None:
                lbx[:, :m] = lb[need]
            if ub is not None:
                ubx[:, :m] = ub[need]
            sol = self.backend.solve(QPProblem(P=P, q=qv, G=G, h=hq, lb=lbx, ub=ubx), validate=False)
            u[need] = sol.x[:, :m]
            found[need] = sol.found
            u[~found] = np.nan
        return FilterResult(u, found, used)
