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

from .barriers import BarrierSet
from .exceptions import ParameterError
from .qp import QPProblem, get_backend
from .robots import Robot
from .robots.base import FloatArray, check_finite, check_positive

__all__ = [
    "CbfQpFilter",
    "ClassKGains",
    "FilterResult",
    "barrier_constraints",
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

    Returns
    -------
    A, b
        ``(N, K, m)`` and ``(N, K)``.
    """
    p = robot.position(q)
    if h is None:
        h = barriers.compute_barrier(p)
    if margin:
        h = h - margin
    grad = barriers.compute_gradient(p)  # (N, K, 2)
    g = robot.g(q)
    if robot.relative_degree == 1:
        lg_h = np.einsum("nki,nim->nkm", grad, g[:, :2, :])
        if robot.driftless:
            return -lg_h, gains.alpha1 * h
        lf_h = np.einsum("nki,ni->nk", grad, robot.f(q)[:, :2])
        return -lg_h, lf_h + gains.alpha1 * h
    f = robot.f(q)
    pos_dot_drift = f[:, :2]
    lf_h = np.einsum("nki,ni->nk", grad, pos_dot_drift)
    if robot.relative_degree != 2:
        raise ParameterError("robot.relative_degree", robot.relative_degree, "only 1 and 2 are supported")
    hess = barriers.compute_hessian(p)  # (N, K, 2, 2)
    n_state = robot.state_dim
    # Gradient of L_f h = grad(h)^T J_p f with respect to q (J_p selects x, y):
    # J_p^T H J_p f + (df/dq)^T J_p^T grad(h).
    grad_lf = np.zeros((len(q), h.shape[1], n_state))
    grad_lf[:, :, :2] = np.einsum("nkij,nj->nki", hess, pos_dot_drift)
    grad_lf += np.einsum("nij,nki->nkj", robot.f_jacobian(q)[:, :2, :], grad)
    lf2_h = np.einsum("nki,ni->nk", grad_lf, f)
    lglf_h = np.einsum("nki,nim->nkm", grad_lf, g)
    psi1 = lf_h + gains.alpha1 * h
    return -lglf_h, lf2_h + gains.alpha1 * lf_h + gains.alpha2 * psi1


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

    # ------------------------------------------------------------ CBF-QP
    def filter(self, q: FloatArray, u_ref: FloatArray, h: FloatArray | None = None) -> FilterResult:
        """Exploratory CBF-QP: the safe control closest to ``u_ref`` at each state.

        ``h`` optionally passes the barrier values at ``q`` (see :meth:`constraints`).
        """
        A, b, lb, ub = self.constraints(q, h)
        u = np.array(u_ref, dtype=float)
        found = np.ones(len(q), dtype=bool)
        used = ~self._satisfies(u, A, b, lb, ub)
        need = np.flatnonzero(used)
        if len(need):
            m = self.robot.control_dim
            P = np.tile(2.0 * np.eye(m), (len(need), 1, 1))
            prob = QPProblem(
                P=P,
                q=-2.0 * u[need],
                G=A[need],
                h=b[need],
                lb=None if lb is None else lb[need],
                ub=None if ub is None else ub[need],
            )
            sol = self.backend.solve(prob, validate=False)
            u[need] = sol.x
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
    ) -> FilterResult:
        r"""Exact-steering CLF-CBF-QP at states ``q``.

        The CLF-only closed form: with :math:`a = L_g V`,
        :math:`\beta = -L_f V - c_3 V`, if :math:`a^\top u_{nom} \le \beta` the
        minimiser is :math:`(u_{nom}, 0)`; otherwise
        :math:`\lambda = 2 (a^\top u_{nom} - \beta) / (\|a\|^2 + 1/w_\delta)`,
        :math:`u = u_{nom} - \lambda a / 2`, :math:`\delta = \lambda / (2 w_\delta)`.
        """
        A, b, lb, ub = self.constraints(q, h)
        beta = -lf_v - self.clf_rate * V
        au = np.einsum("nm,nm->n", lg_v, u_nom)
        lam = np.maximum(0.0, 2.0 * (au - beta) / (np.einsum("nm,nm->n", lg_v, lg_v) + 1.0 / self.slack_weight))
        u = u_nom - 0.5 * lam[:, None] * lg_v
        found = np.ones(len(q), dtype=bool)
        used = ~self._satisfies(u, A, b, lb, ub)
        need = np.flatnonzero(used)
        if len(need):
            n, m = len(need), self.robot.control_dim
            P = np.zeros((n, m + 1, m + 1))
            P[:, np.arange(m), np.arange(m)] = 2.0
            P[:, m, m] = 2.0 * self.slack_weight
            qv = np.zeros((n, m + 1))
            qv[:, :m] = -2.0 * u_nom[need]
            k = A.shape[1]
            G = np.zeros((n, k + 1, m + 1))
            G[:, :k, :m] = A[need]
            G[:, k, :m] = lg_v[need]
            G[:, k, m] = -1.0
            h = np.concatenate([b[need], beta[need, None]], axis=1)
            lbx = np.full((n, m + 1), -_BIG)
            ubx = np.full((n, m + 1), _BIG)
            if lb is not None:
                lbx[:, :m] = lb[need]
            if ub is not None:
                ubx[:, :m] = ub[need]
            sol = self.backend.solve(QPProblem(P=P, q=qv, G=G, h=h, lb=lbx, ub=ubx), validate=False)
            u[need] = sol.x[:, :m]
            found[need] = sol.found
            u[~found] = np.nan
        return FilterResult(u, found, used)
