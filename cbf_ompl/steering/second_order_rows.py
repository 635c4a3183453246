r"""The HOCBF rows of relative degree 2 (the double integrator's), for static and moving obstacles.

For a barrier :math:`h(p)` of the position :math:`p = J_p q` and the robot
:math:`\dot q = f(q) + g(q) u` with :math:`L_g h = 0`, the exponential
HOCBF (Xiao and Belta) with gains :math:`\alpha_1, \alpha_2` asks
:math:`\ddot h + \alpha_1 \dot h + \alpha_2 (\dot h + \alpha_1 h) \ge 0`, i.e.
the row :math:`-L_g L_f h\, u \le L_f^2 h + \alpha_1 L_f h + \alpha_2 \psi_1`
with :math:`\psi_1 = L_f h + \alpha_1 h`.

An obstacle translating by :math:`o(t)` has :math:`h(p, t) = h_0(p - o(t))`;
within a piece of its motion :math:`\ddot o = 0`, so the same rows hold with
the position's drift :math:`J_p f` replaced by the relative velocity
:math:`r = J_p f - \dot o` wherever it meets :math:`\nabla h` (in
:math:`L_f h`) or the Hessian (in :math:`L_f^2 h`). A static obstacle is the
case :math:`\dot o = 0`; ``ov=None`` skips the zero terms, so static rows are
exactly what they were before moving obstacles existed (bit for bit: no
``x - 0`` or ``x + 0 * y`` is evaluated).
"""

from __future__ import annotations

from ..robots import Robot
from ..robots.base import FloatArray
from .settings import ClassKGains

__all__ = ["second_order_planes"]


def _weighted_sum(planes: list[FloatArray], cols: list[FloatArray]) -> FloatArray:
    """``sum_a planes[a] * cols[a]`` in index order, ``(N, K)``."""
    out = planes[0] * cols[0]
    for a in range(1, len(planes)):
        out = out + planes[a] * cols[a]
    return out


def second_order_planes(
    robot: Robot,
    q: FloatArray,
    g: FloatArray,
    gp: list[FloatArray],
    hess: list[list[FloatArray]],
    h: FloatArray,
    gains: ClassKGains,
    ov: list[FloatArray] | None = None,
) -> tuple[list[FloatArray], FloatArray]:
    r"""The rows ``(a, b)`` of :math:`a^\top u \le b`, one ``(N, K)`` plane per control and for ``b``.

    Parameters
    ----------
    robot
        A robot of relative degree 2.
    q, g
        States ``(N, n)`` and the control matrix ``g(q)`` ``(N, n, m)``.
    gp, hess
        The barriers' gradient planes :math:`\partial h / \partial p_a` and
        Hessian planes :math:`\partial^2 h / \partial p_a \partial p_b`, each ``(N, K)``.
    h
        Barrier values ``(N, K)`` (after the margin).
    gains
        :math:`\alpha_1, \alpha_2`.
    ov
        The obstacles' velocity planes :math:`\dot o_a`, each ``(N, K)``
        (None: every obstacle static).

    Notes
    -----
    With :math:`r` the relative drift velocity, :math:`\dot h = \nabla h^\top r`
    and :math:`\ddot h = r^\top \nabla^2 h\, r + \nabla h^\top J_p \tfrac{\partial f}{\partial q}(f + g u)`:
    the gradient of :math:`L_f h` in :math:`q` has the Hessian rows
    :math:`\nabla^2 h\, r` in its position entries plus
    :math:`(\partial f / \partial q)^\top J_p^\top \nabla h`, and the explicit time
    derivative of :math:`L_f h` is the Hessian rows against :math:`-\dot o`.
    """
    D, m, n_state = len(gp), robot.control_dim, robot.state_dim
    f = robot.f(q)
    rel = [f[:, a : a + 1] if ov is None else f[:, a : a + 1] - ov[a] for a in range(D)]
    lf_h = _weighted_sum(gp, rel)
    jac = robot.f_jacobian(q)
    grad_lf = []
    hess_rows = []
    for i in range(n_state):
        plane = _weighted_sum(gp, [jac[:, a : a + 1, i] for a in range(D)])
        if i < D:
            row = _weighted_sum(hess[i], rel)
            hess_rows.append(row)
            plane = row + plane
        grad_lf.append(plane)
    lf2_h = _weighted_sum(grad_lf, [f[:, i : i + 1] for i in range(n_state)])
    if ov is not None:
        for i in range(D):
            lf2_h = lf2_h - hess_rows[i] * ov[i]
    a = [-_weighted_sum(grad_lf, [g[:, i, j : j + 1] for i in range(n_state)]) for j in range(m)]
    psi1 = lf_h + gains.alpha1 * h
    return a, lf2_h + gains.alpha1 * lf_h + gains.alpha2 * psi1
