r"""The HOCBF rows of relative degree 2 against moving obstacles (the double integrator's, in time).

An obstacle translating by :math:`o(t)` has :math:`h(p, t) = h_0(p - o(t))`;
within a piece of its motion :math:`\ddot o = 0`, so the rows of
:mod:`cbf_ompl.steering.cbf_qp` hold with the position's drift
:math:`J_p f` replaced by the relative velocity :math:`J_p f - \dot o`
wherever it meets :math:`\nabla h` (in :math:`L_f h`) or the Hessian (in
:math:`L_f^2 h`). :mod:`cbf_ompl.steering.cbf_qp` calls this only for a
:class:`~cbf_ompl.geometry.barriers.timed_set.TimedBarrierSet` with moving
columns; static columns (:math:`\dot o = 0`) then get the same values as
the static rows, up to rounding of the added zeros.
"""

from __future__ import annotations

import numpy as np

from ..robots import Robot
from ..robots.base import FloatArray
from .settings import ClassKGains

__all__ = ["relative_second_order_planes"]


def relative_second_order_planes(
    robot: Robot,
    q: FloatArray,
    g: FloatArray,
    gp: list[FloatArray],
    hess: list[list[FloatArray]],
    h: FloatArray,
    gains: ClassKGains,
    ov: list[FloatArray],
) -> tuple[list[FloatArray], FloatArray]:
    r""":func:`_second_order_planes` against obstacles moving at :math:`\dot o` (constant within a piece).

    With :math:`r = J_p f - \dot o` the relative drift velocity,
    :math:`\dot h = \nabla h^\top r` (+ :math:`L_g h\,u = 0`, relative degree 2) and
    :math:`\ddot h = r^\top \nabla^2 h\, r + \nabla h^\top J_p \tfrac{\partial f}{\partial q}(f + g u)`:
    the gradient of :math:`\dot h` in :math:`q` has the Hessian rows
    :math:`\nabla^2 h\, r` in its position entries, and the explicit time
    derivative :math:`-\dot o^\top \nabla^2 h\, r` is the Hessian rows
    against :math:`-\dot o`.
    """
    D, m, n_state = len(gp), robot.control_dim, robot.state_dim
    f = robot.f(q)
    rel = [f[:, a : a + 1] - ov[a] for a in range(D)]  # (N, K) planes of J_p f - o_dot
    lf_h = gp[0] * rel[0]
    for a in range(1, D):
        lf_h = lf_h + gp[a] * rel[a]
    jac = robot.f_jacobian(q)
    grad_lf = []
    hess_rows = []
    for i in range(n_state):
        plane = gp[0] * jac[:, 0:1, i]
        for a in range(1, D):
            plane = plane + gp[a] * jac[:, a : a + 1, i]
        if i < D:
            row = hess[i][0] * rel[0]
            for b in range(1, D):
                row = row + hess[i][b] * rel[b]
            hess_rows.append(row)
            plane = row + plane
        grad_lf.append(plane)
    lf2_h = grad_lf[0] * f[:, 0:1]
    for i in range(1, n_state):
        lf2_h = lf2_h + grad_lf[i] * f[:, i : i + 1]
    for i in range(D):
        lf2_h = lf2_h - hess_rows[i] * ov[i]
    a = []
    for j in range(m):
        lglf = grad_lf[0] * g[:, 0, j : j + 1]
        for i in range(1, n_state):
            lglf = lglf + grad_lf[i] * g[:, i, j : j + 1]
        a.append(-lglf)
    psi1 = lf_h + gains.alpha1 * h
    return a, lf2_h + gains.alpha1 * lf_h + gains.alpha2 * psi1

