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
the QP backend only for the rest of the batch. The result is the QP's
exact solution, not an approximation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .barriers import BarrierSet, GradientTerms
from .exceptions import ParameterError
from .qp import QPProblem, get_backend
from .robots import Robot
from .robots.base import FloatArray, check_finite, check_positive

__all__ = [
    "CbfQpFilter",
    "ClassKGains",
    "FilterResult",
    "barrier_constraints",
    "barrier_planes",
]

# Bound used for the unbounded slack variable; daqp wants finite bounds.
_BIG = 1e20


@dataclass(frozen=True)
class ClassKGains:
    r"""Linear class-K gains :math:`\alpha_1, \alpha_2` of the HOCBF (1/s).

    The paper's Example 1 uses :math:`\alpha_1(h) = h`, i.e. ``alpha1 = 1``.
    Suggested range: ``(0, 1/dt]`` each; larger values let the robot get
    closer to obstacles faster.
    """

    alpha1: float = 1.0
    alpha2: float = 1.0

    def __post_init__(self) -> None:
        check_positive("alpha1", self.alpha1)
        check_positive("alpha2", self.alpha2)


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
        ``(N,)`` which problems went to the QP backend (the rest were exact
        closed-form shortcuts).
    """

    u: FloatArray
    found: NDArray[np.bool_]
    used_qp: NDArray[np.bool_]

    @property
    def qp_solves(self) -> int:
        """Number of problems sent to the QP backend."""
        return int(self.used_qp.sum())


def barrier_constraints(
    robot: Robot,
    barriers: BarrierSet,
    q: FloatArray,
    gains: ClassKGains,
    margin: float = 0.0,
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
        The rows enforce the HOCBF of :math:`h - \text{margin}` (``>= 0``).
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
    margin: float = 0.0,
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
    if h is None:
        h = barriers.compute_barrier(p)
    if margin:
        h = h - margin
    if grad is None:
        grad = barriers.gradient_terms(p)
    gx, gy = grad.gx, grad.gy
    m = robot.control_dim
    g = robot.g(q)
    if robot.relative_degree == 1:
        # -L_g h = -grad(h)^T g_p, g_p the position rows of g; the sign goes on
        # the (N, 1) columns, -(a b) = (-a) b exactly.
        a = [gx * -g[:, 0, j : j + 1] + gy * -g[:, 1, j : j + 1] for j in range(m)]
        if robot.driftless:
            return a, gains.alpha1 * h
        f = robot.f(q)
        return a, (gx * f[:, 0:1] + gy * f[:, 1:2]) + gains.alpha1 * h
    if robot.relative_degree != 2:
        raise ParameterError("robot.relative_degree", robot.relative_degree, "only 1 and 2 are supported")
    f = robot.f(q)
    fx, fy = f[:, 0:1], f[:, 1:2]
    lf_h = gx * fx + gy * fy
    hxx, hxy, hyx, hyy = barriers.hessian_terms(p)
    jac = robot.f_jacobian(q)
    n_state = robot.state_dim
    # Gradient of L_f h = grad(h)^T J_p f with respect to q (J_p selects x, y):
    # J_p^T H J_p f + (df/dq)^T J_p^T grad(h), one (N, K) plane per state.
    grad_lf = []
    for i in range(n_state):
        plane = gx * jac[:, 0, i : i + 1] + gy * jac[:, 1, i : i + 1]
        if i == 0:
            plane = (hxx * fx + hxy * fy) + plane
        elif i == 1:
            plane = (hyx * fx + hyy * fy) + plane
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


class CbfQpFilter:
    """Builds and solves the CBF-QP and the CLF-CBF-QP for batches of states.

    Parameters
    ----------
    robot
        The robot.
    barriers
        Stacked barriers (obstacles and workspace bounds).
    dt
        Integration step [s], used by discrete-time state rows.
    gains
        Class-K gains of the HOCBF.
    backend
        QP backend name (``"daqp"`` default, ``"proxqp"``, or a qpsolvers name).
    margin
        Barrier margin: the rows keep :math:`h \\ge` ``margin`` (default 0).
    clf_rate
        :math:`c_3` of the CLF row (paper: 1). Suggested range ``(0, 10]``.
    slack_weight
        :math:`w_\\delta`, weight of :math:`\\delta^2`. The paper uses 1; the
        default 1e3 keeps the closed loop converging exponentially down to
        errors of about :math:`1/\\sqrt{4 w_\\delta}` (with weight 1 the CLF
        solution decays like :math:`\\|e\\|^3` near the target and exact
        steering stalls). Suggested range ``[1, 1e6]``.
    """

    def __init__(
        self,
        robot: Robot,
        barriers: BarrierSet,
        *,
        dt: float,
        gains: ClassKGains | None = None,
        backend: str = "daqp",
        margin: float = 0.0,
        clf_rate: float = 1.0,
        slack_weight: float = 1e3,
    ) -> None:
        self.robot = robot
        self.barriers = barriers
        self.dt = check_positive("dt", dt)
        self.gains = gains if gains is not None else ClassKGains()
        self.margin = check_finite("margin", margin)
        if self.margin < 0.0:
            raise ParameterError("margin", margin, "must be >= 0")
        self.clf_rate = check_positive("clf_rate", clf_rate)
        self.slack_weight = check_positive("slack_weight", slack_weight)
        self.backend_name = backend
        self.backend = get_backend(backend)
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
    def _satisfies(
        u: FloatArray, A: FloatArray, b: FloatArray, lb: FloatArray | None, ub: FloatArray | None
    ) -> NDArray[np.bool_]:
        ok = np.all(np.einsum("nkm,nm->nk", A, u) <= b, axis=1)
        if lb is not None:
            ok &= np.all(u >= lb, axis=1)
        if ub is not None:
            ok &= np.all(u <= ub, axis=1)
        return ok

    @staticmethod
    def _meets(
        u: FloatArray,
        planes: list[FloatArray],
        b_cbf: FloatArray,
        A_ex: FloatArray,
        b_ex: FloatArray,
        lb: FloatArray | None,
        ub: FloatArray | None,
        tol: float = 0.0,
    ) -> NDArray[np.bool_]:
        """Whether each ``u`` meets every row and bound; with ``tol``, to the backends' relative tolerance."""
        lhs = planes[0] * u[:, 0:1]
        for j in range(1, len(planes)):
            lhs += planes[j] * u[:, j : j + 1]
        ok = (lhs <= (b_cbf + tol * (1.0 + np.abs(b_cbf)) if tol else b_cbf)).all(axis=1)
        if A_ex.shape[1]:
            lhs = A_ex[:, :, 0] * u[:, 0:1]
            for j in range(1, u.shape[1]):
                lhs += A_ex[:, :, j] * u[:, j : j + 1]
            ok &= (lhs <= (b_ex + tol * (1.0 + np.abs(b_ex)) if tol else b_ex)).all(axis=1)
        if lb is not None:
            ok &= (u >= (lb - tol * (1.0 + np.abs(lb)) if tol else lb)).all(axis=1)
        if ub is not None:
            ok &= (u <= (ub + tol * (1.0 + np.abs(ub)) if tol else ub)).all(axis=1)
        return ok

    def _box_projection(self, q: FloatArray, u: FloatArray) -> FloatArray | None:
        """The nearest point to each ``u`` over the robot's own rows alone (its rotated box), or None.

        The same expressions as :func:`cbf_ompl.box_qp.box_projection`.
        """
        if self.robot.control_dim != 2:
            return None
        frame = self.robot.input_frame(q, self.dt)
        if frame is None:
            return None
        c, s, lo0, hi0, lo1, hi1 = frame
        u0, u1 = u[:, 0], u[:, 1]
        z0 = np.minimum(np.maximum(c * u0 + s * u1, lo0), hi0)
        z1 = np.minimum(np.maximum(-s * u0 + c * u1, lo1), hi1)
        out = np.empty_like(u)
        out[:, 0] = c * z0 - s * z1
        out[:, 1] = s * z0 + c * z1
        return out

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

        ``used_qp`` marks the problems whose ``u_ref`` broke a row (they
        needed the QP). Of those, the ones whose box optimum
        (:meth:`~cbf_ompl.robots.Robot.input_frame`: the QP over the robot's
        own rows, a clip in a rotated frame) meets every row take it, as the
        plain-float kernel does; it is then the QP's minimiser. The rest go
        to the backend.
        """
        planes, b_cbf, A_ex, b_ex, lb, ub = self._rows(q, h, grad)
        u = np.array(u_ref, dtype=float)
        found = np.ones(len(q), dtype=bool)
        used = ~self._meets(u, planes, b_cbf, A_ex, b_ex, lb, ub)
        need = np.flatnonzero(used)
        if not len(need):
            return FilterResult(u, found, used)
        if len(need) < len(q):
            planes = [a[need] for a in planes]
            b_cbf, A_ex, b_ex = b_cbf[need], A_ex[need], b_ex[need]
            lb = None if lb is None else lb[need]
            ub = None if ub is None else ub[need]
        u_need = u[need]
        box = self._box_projection(q[need], u_need)
        if box is not None:
            # It solves a relaxation; where it is feasible for every row (to
            # the tolerance a backend's answer is held to) it is the optimum.
            ok = self._meets(box, planes, b_cbf, A_ex, b_ex, lb, ub, self.backend.feasibility_tol)
            u[need[ok]] = box[ok]
            if ok.all():
                return FilterResult(u, found, used)
            if ok.any():
                keep = ~ok
                need, u_need = need[keep], u_need[keep]
                planes = [a[keep] for a in planes]
                b_cbf, A_ex, b_ex = b_cbf[keep], A_ex[keep], b_ex[keep]
                lb = None if lb is None else lb[keep]
                ub = None if ub is None else ub[keep]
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
