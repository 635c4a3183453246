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
from ..exceptions import ParameterError
from ..qp import QPProblem, get_backend
from ..robots import Robot
from ..robots.base import FloatArray
from .settings import DEFAULT_STEERING, ClassKGains, SettingsView, SteeringSettings

__all__ = [
    "CbfQpFilter",
    "FilterResult",
    "barrier_constraints",
    "barrier_planes",
    "gradient_planes",
    "hessian_planes",
    "take_rows",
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
#: can then drift down by at most alpha1 * dt * 1e-13 per step, about 2e6
#: steps from the margin to the gate's floor at alpha1 = 1, dt = 0.05 (1e-10
#: let pressed vertices reach the floor within a 1,500-iteration run on the
#: 5,000-circle field). The core's steer/steering.hpp uses the same value.
_HOLD = 1e-13


def gradient_planes(grad: GradientTerms) -> list[FloatArray]:
    """The ``D`` gradient component planes ``(N, K)`` of ``grad`` (``grad.grad[:, :, i]``)."""
    g = getattr(grad, "grad", None)
    if g is None:  # the planar layout (gx, gy) before GradientTerms held (N, K, D)
        return [grad.gx, grad.gy]
    return [g[:, :, i] for i in range(g.shape[2])]


def take_rows(grad: GradientTerms, rows: NDArray[np.int64]) -> GradientTerms:
    """``grad`` restricted to the batch ``rows``."""
    return type(grad)(*(field[rows] for field in grad))


def hessian_planes(barriers: BarrierSet, p: FloatArray) -> list[list[FloatArray]]:
    r"""The Hessian entries :math:`\partial^2 h / \partial p_i \partial p_j` as ``D x D`` planes, each broadcastable to ``(N, K)``.

    Built-in shapes with constant Hessians give ``(K,)`` rows (in 2-D
    through :meth:`~cbf_ompl.geometry.barriers.BarrierSet.hessian_terms`);
    otherwise the planes of :meth:`~cbf_ompl.geometry.barriers.BarrierSet.compute_hessian`.
    """
    D = p.shape[1]
    terms = getattr(barriers, "hessian_terms", None)
    if D == 2 and terms is not None:
        t = terms(p)
        if isinstance(t, tuple):  # the planar rows (hxx, hxy, hyx, hyy) of a set that still gives them
            hxx, hxy, hyx, hyy = t
            return [[hxx, hxy], [hyx, hyy]]
        return [[t[:, :, i, j] for j in range(D)] for i in range(D)]  # shape-units: the stacked (N, K, D, D)
    H = barriers.compute_hessian(p)
    return [[H[:, :, i, j] for j in range(D)] for i in range(D)]


def barrier_constraints(
    robot: Robot,
    barriers: BarrierSet,
    q: FloatArray,
    gains: ClassKGains,
    margin: float = DEFAULT_STEERING.margin,
    h: FloatArray | None = None,
    grad: GradientTerms | None = None,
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

    Returns
    -------
    A, b
        ``(N, K, m)`` and ``(N, K)``.
    """
    planes, b = barrier_planes(robot, barriers, q, gains, margin, h, grad)
    A = np.empty((len(q), b.shape[1], robot.control_dim))
    for j, a in enumerate(planes):
        A[:, :, j] = a
    return A, b


def barrier_planes(
    robot: Robot,
    barriers: BarrierSet,
    q: FloatArray,
    gains: ClassKGains,
    margin: float = DEFAULT_STEERING.margin,
    h: FloatArray | None = None,
    grad: GradientTerms | None = None,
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
    if h is None:
        h = barriers.compute_barrier(p)
    if margin:
        # h decays towards the margin, not towards the gate's floor. At and
        # below it the rows keep a tiny positive value, so that u = 0 stays
        # strictly feasible (no exactly zero right-hand side, on which
        # quadprog fails for the unicycle's opposite v >= 0 row), and h can
        # drift down by at most alpha1 * dt * _HOLD per step. Never more
        # than h itself: the rows are never looser than with margin 0.
        h = np.maximum(h - margin, np.minimum(h, _HOLD))
    if grad is None:
        grad = barriers.gradient_terms(p)
    gp = gradient_planes(grad)
    m = robot.control_dim
    g = robot.g(q)

    def dot_position(cols: FloatArray) -> FloatArray:
        # sum_a grad_a * cols[:, a], a over the D position components in order.
        out = gp[0] * cols[:, 0:1]
        for a in range(1, D):
            out = out + gp[a] * cols[:, a : a + 1]
        return out

    if robot.relative_degree == 1:
        # -L_g h = -grad(h)^T g_p, g_p the position rows of g; the sign goes on
        # the (N, 1) columns, -(a b) = (-a) b exactly.
        a = [dot_position(-g[:, :D, j]) for j in range(m)]
        if robot.driftless:
            return a, gains.alpha1 * h
        return a, dot_position(robot.f(q)) + gains.alpha1 * h
    if robot.relative_degree != 2:
        raise ParameterError("robot.relative_degree", robot.relative_degree, "only 1 and 2 are supported")
    f = robot.f(q)
    lf_h = dot_position(f)
    hess = hessian_planes(barriers, p)
    jac = robot.f_jacobian(q)
    n_state = robot.state_dim
    # Gradient of L_f h = grad(h)^T J_p f with respect to q (J_p selects the position):
    # J_p^T H J_p f + (df/dq)^T J_p^T grad(h), one (N, K) plane per state.
    grad_lf = []
    for i in range(n_state):
        plane = dot_position(jac[:, :D, i])
        if i < D:
            row = hess[i][0] * f[:, 0:1]
            for b in range(1, D):
                row = row + hess[i][b] * f[:, b : b + 1]
            plane = row + plane
        grad_lf.append(plane)
    lf2_h = grad_lf[0] * f[:, 0:1]
    for i in range(1, n_state):
        lf2_h = lf2_h + grad_lf[i] * f[:, i : i + 1]
    a = []
    for j in range(m):
        lglf = grad_lf[0] * g[:, 0, j : j + 1]
        for i in range(1, n_state):
            lglf = lglf + grad_lf[i] * g[:, i, j : j + 1]
        a.append(-lglf)
    psi1 = lf_h + gains.alpha1 * h
    return a, lf2_h + gains.alpha1 * lf_h + gains.alpha2 * psi1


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
        default :data:`~cbf_ompl.steering.settings.DEFAULT_STEERING`). The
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
        self, robot: Robot, barriers: BarrierSet, settings: SteeringSettings | None = None, **overrides: Any
    ) -> None:
        self.robot = robot
        self.barriers = barriers
        #: The :class:`~cbf_ompl.steering.SteeringSettings` the filter was built with.
        self.settings = SteeringSettings.build(settings, **overrides)
        self.backend = get_backend(self.settings.backend)
        self._eye_cache: dict[int, FloatArray] = {}

    # ------------------------------------------------------------ rows
    def constraints(
        self, q: FloatArray, h: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        """All rows and bounds on :math:`u` at states ``q``: barriers, state limits, inputs.

        ``h`` is ``barriers.compute_barrier`` at the states, if already known.
        """
        A_cbf, b_cbf = barrier_constraints(self.robot, self.barriers, q, self.gains, self.margin, h)
        A_st, b_st = self.robot.state_constraints(q, self.dt)
        A_in, b_in, lb, ub = self.robot.input_constraints(q)
        A = np.concatenate([A_cbf, A_st, A_in], axis=1)
        b = np.concatenate([b_cbf, b_st, b_in], axis=1)
        return A, b, lb, ub

    def _rows(
        self, q: FloatArray, h: FloatArray | None, grad: GradientTerms | None
    ) -> tuple[list[FloatArray], FloatArray, FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        """:meth:`constraints` in the filter's layout: barrier planes and ``b``, the robot's rows, bounds."""
        robot = self.robot
        planes, b_cbf = barrier_planes(robot, self.barriers, q, self.gains, self.margin, h, grad)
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
        self, q: FloatArray, u_ref: FloatArray, h: FloatArray | None = None, grad: GradientTerms | None = None
    ) -> FilterResult:
        """Exploratory CBF-QP: the safe control closest to ``u_ref`` at each state.

        ``h`` and ``grad`` optionally pass ``barriers.compute_barrier`` and
        ``barriers.gradient_terms`` at the positions of ``q``.

        ``used_qp`` marks the problems whose ``u_ref`` broke a row: they
        needed the QP (the count the native core reports too), and the
        backend solves them.
        """
        planes, b_cbf, A_ex, b_ex, lb, ub = self._rows(q, h, grad)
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
    ) -> FilterResult:
        r"""Exact-steering CLF-CBF-QP at states ``q``.

        The CLF-only closed form: with :math:`a = L_g V`,
        :math:`\beta = -L_f V - c_3 V`, if :math:`a^\top u_{nom} \le \beta` the
        minimiser is :math:`(u_{nom}, 0)`; otherwise
        :math:`\lambda = 2 (a^\top u_{nom} - \beta) / (\|a\|^2 + 1/w_\delta)`,
        :math:`u = u_{nom} - \lambda a / 2`, :math:`\delta = \lambda / (2 w_\delta)`.
        ``h`` and ``grad`` as for :meth:`filter`.
        """
        planes, b_cbf, A_ex, b_ex, lb, ub = self._rows(q, h, grad)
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
