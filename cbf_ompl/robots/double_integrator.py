r"""Planar double integrator :math:`\ddot p = u` with acceleration and velocity boxes."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .base import FloatArray, InputFrame, OpenLoopPlan, Robot, check_positive

__all__ = ["DoubleIntegrator"]

# PD gains of the closed loop that defines the CLF's quadratic form; kd = 2
# sqrt(kp) is critically damped, so the CLF's level sets are not elongated.
_KP = 1.0
_KD = 2.0


def _pd_lyapunov(kp: float, kd: float) -> FloatArray:
    r"""Solve :math:`A^\top P + P A = -I` for the PD loop :math:`A = [[0, 1], [-k_p, -k_d]]`.

    Written out entrywise, the equation is
    :math:`-2 k_p p_{12} = -1`, :math:`p_{11} - k_d p_{12} - k_p p_{22} = 0` and
    :math:`2 (p_{12} - k_d p_{22}) = -1`, so
    :math:`p_{12} = 1/(2 k_p)`, :math:`p_{22} = (p_{12} + 1/2)/k_d`,
    :math:`p_{11} = k_p p_{22} + k_d p_{12}`. The closed form uses only IEEE
    operations, so the CLF is the same on every machine (a LAPACK solve of
    the Kronecker system is as good as its BLAS kernel's rounding).
    """
    p12 = 1.0 / (2.0 * kp)
    p22 = (p12 + 0.5) / kd
    p11 = kp * p22 + kd * p12
    return np.array([[p11, p12], [p12, p22]])


def _largest_eigenvalue_2x2(p: FloatArray) -> float:
    r"""Largest eigenvalue of a symmetric 2x2 matrix.

    :math:`\lambda_{max} = (p_{11} + p_{22} + \sqrt{(p_{11} - p_{22})^2 + 4 p_{12}^2}) / 2`,
    with IEEE operations and a correctly rounded square root only.
    """
    p11, p12, p22 = float(p[0, 0]), float(p[0, 1]), float(p[1, 1])
    return 0.5 * (p11 + p22 + math.sqrt((p11 - p22) * (p11 - p22) + 4.0 * p12 * p12))


class DoubleIntegrator(Robot):
    r"""Point robot with acceleration control.

    State :math:`q = (x, y, v_x, v_y)` [m, m, m/s, m/s] on an
    ``ob.CompoundStateSpace`` of position and velocity (velocity weight 0,
    :meth:`make_state_space`); input :math:`u = (a_x, a_y)` [m/s²] with
    :math:`|a_i| \le a_{max}`, and the velocity box :math:`|v_i| \le v_{max}`
    is part of the state space.

    Position barriers have relative degree 2 and use the HOCBF of §III-B with
    linear class-K functions:
    :math:`\psi_1 = \dot h + \alpha_1 h`,
    :math:`\psi_2 = \dot\psi_1 + \alpha_2 \psi_1 \ge 0`, where
    :math:`L_f^2 h = v^\top \nabla^2 h\, v` and :math:`L_g L_f h = \nabla h^\top`.

    The velocity box is kept by the *discrete-time* rows
    :math:`a_i \le (v_{max} - v_i)/\Delta t` and
    :math:`-a_i \le (v_{max} + v_i)/\Delta t`, exact under zero-order hold.

    Exact steering uses a tracking CLF :math:`V = z^\top P z` on the error
    :math:`z = q - q_{ref}` to the robot's exact discrete open-loop plan
    (which reaches the target in free space), with :math:`P` solving
    :math:`A_{cl}^\top P + P A_{cl} = -I` for the PD loop
    :math:`k_p = 1, k_d = 2`; the plan's acceleration is the QP's nominal
    control. The CLF decrease :math:`c_3 \le 1/\lambda_{max}(P)` is then
    achievable in free space without slack.

    Parameters
    ----------
    a_max
        Acceleration bound per axis [m/s²], default 1.0.
    v_max
        Velocity bound per axis [m/s], default 1.0.
    """

    name = "double-integrator"
    state_dim = 4
    control_dim = 2
    relative_degree = 2
    clf_tracks_reference = True

    def __init__(self, a_max: float = 1.0, v_max: float = 1.0) -> None:
        self.a_max = check_positive("a_max", a_max)
        self.v_max = check_positive("v_max", v_max)
        self._input_low = np.full(2, -self.a_max)
        self._input_high = np.full(2, self.a_max)
        self.clf_matrix: FloatArray = _pd_lyapunov(_KP, _KD)
        #: Largest CLF rate :math:`c_3` guaranteed feasible without input bounds.
        self.max_clf_rate = 1.0 / _largest_eigenvalue_2x2(self.clf_matrix)

    def params(self) -> dict[str, float]:
        return {"a_max": self.a_max, "v_max": self.v_max}

    # ------------------------------------------------------------ dynamics
    def f(self, q: FloatArray) -> FloatArray:
        out = np.zeros_like(q)
        out[:, :2] = q[:, 2:]
        return out

    def g(self, q: FloatArray) -> FloatArray:
        out = np.zeros((len(q), 4, 2))
        out[:, 2, 0] = 1.0
        out[:, 3, 1] = 1.0
        return out

    def f_jacobian(self, q: FloatArray) -> FloatArray:
        out = np.zeros((len(q), 4, 4))
        out[:, 0, 2] = 1.0
        out[:, 1, 3] = 1.0
        return out

    def input_constraints(
        self, q: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        n = len(q)
        return (
            np.zeros((n, 0, 2)),
            np.zeros((n, 0)),
            np.broadcast_to(self._input_low, (n, 2)),
            np.broadcast_to(self._input_high, (n, 2)),
        )

    def input_frame(self, q: FloatArray, dt: float) -> InputFrame | None:
        # The acceleration box intersected with state_constraints' velocity rows.
        a, vm = self.a_max, self.v_max
        vx, vy = q[:, 2], q[:, 3]
        return (
            1.0,
            0.0,
            np.maximum(-a, -np.maximum((vm + vx) / dt, 0.0)),
            np.minimum(a, np.maximum((vm - vx) / dt, 0.0)),
            np.maximum(-a, -np.maximum((vm + vy) / dt, 0.0)),
            np.minimum(a, np.maximum((vm - vy) / dt, 0.0)),
        )

    def state_constraints(self, q: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        n = len(q)
        A = np.zeros((n, 4, 2))
        A[:, 0, 0], A[:, 1, 0] = 1.0, -1.0
        A[:, 2, 1], A[:, 3, 1] = 1.0, -1.0
        v = q[:, 2:]
        b = np.stack(
            [self.v_max - v[:, 0], self.v_max + v[:, 0], self.v_max - v[:, 1], self.v_max + v[:, 1]], axis=1
        ) / dt
        # A state exactly on the box edge gives b = 0; rounding may make it a
        # hair negative, which would make the QP infeasible for no reason.
        return A, np.maximum(b, 0.0)

    def state_limits_ok(self, q: FloatArray) -> np.ndarray:
        return np.all(np.abs(q[:, 2:]) <= self.v_max, axis=1)

    def state_limits_violation(self, q: FloatArray) -> str | None:
        v = np.asarray(q, dtype=float).reshape(-1)[2:4]
        if bool(np.all(np.abs(v) <= self.v_max)):
            return None
        return (
            f"velocity {v.tolist()} is outside the double integrator's box |vx|, |vy| <= v_max = {self.v_max}"
            " (every state of a path must keep it: no plan can start there)"
        )

    def integrate(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        dt = np.reshape(np.asarray(dt, dtype=float), (-1, 1))
        out = np.empty_like(q)
        out[:, :2] = q[:, :2] + q[:, 2:] * dt + 0.5 * w * dt * dt
        out[:, 2:] = q[:, 2:] + w * dt
        return out

    def chord_deviation(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        # p(t) minus the chord point at the same fraction is a (t^2 - t dt) / 2,
        # at most |a| dt^2 / 8 in norm.
        dt = np.reshape(np.asarray(dt, dtype=float), (-1,))
        return np.sqrt(w[:, 0] ** 2 + w[:, 1] ** 2) * dt * dt / 8.0

    # ------------------------------------------------------------ planning
    def _plan_coefficients(
        self, p0: FloatArray, v0: FloatArray, pf: FloatArray, vf: FloatArray, steps: int, dt: float
    ) -> tuple[FloatArray, FloatArray]:
        # Accelerations a_k = c0 + c1 (k - (K-1)/2), k = 0..K-1, held for dt each,
        # reach (pf, vf) exactly: sum a_k = K c0 gives the velocity change, and
        # sum (K - k - 1/2) a_k = K^2 c0 / 2 - c1 K (K^2 - 1) / 12 the position.
        K = float(steps)
        c0 = (vf - v0) / (K * dt)
        if steps < 2:
            return c0, np.zeros_like(c0)
        rhs = (pf - p0 - K * dt * v0) / (dt * dt)
        c1 = (0.5 * K * K * c0 - rhs) * 12.0 / (K * (K * K - 1.0))
        return c0, c1

    def _plan_ok(self, v0: FloatArray, c0: FloatArray, c1: FloatArray, steps: int, dt: float) -> bool:
        s = np.arange(steps) - 0.5 * (steps - 1)
        a = c0[None, :] + c1[None, :] * s[:, None]
        if np.abs(a).max() > self.a_max * (1.0 + 1e-9):
            return False
        v = v0[None, :] + dt * np.cumsum(a, axis=0)
        return bool(np.abs(v).max() <= self.v_max * (1.0 + 1e-9))

    def open_loop(self, q0: FloatArray, target: FloatArray, dt: float) -> OpenLoopPlan:
        n = len(q0)
        coef0 = np.zeros((n, 2))
        coef1 = np.zeros((n, 2))
        steps = np.zeros(n, dtype=np.int64)
        dp = np.abs(target[:, :2] - q0[:, :2])
        dv = np.abs(target[:, 2:] - q0[:, 2:])
        t_min = np.maximum.reduce([2.0 * np.sqrt(dp / self.a_max), dv / self.a_max, dp / self.v_max]).max(axis=1)
        for i in range(n):
            K = max(2, int(np.ceil(t_min[i] / dt)))
            # Grow the horizon until the plan respects both boxes; the QP
            # enforces the boxes anyway, so a plan that never fits is still used.
            for _ in range(60):
                c0, c1 = self._plan_coefficients(q0[i, :2], q0[i, 2:], target[i, :2], target[i, 2:], K, dt)
                if self._plan_ok(q0[i, 2:], c0, c1, K, dt):
                    break
                K = int(np.ceil(K * 1.15)) + 1
            coef0[i], coef1[i], steps[i] = c0, c1, K
        return OpenLoopPlan(coef0, coef1, steps)

    def clf(
        self, q: FloatArray, target: FloatArray, q_ref: FloatArray, u_ref: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        P = self.clf_matrix
        z_pos = q[:, :2] - q_ref[:, :2]  # per axis the error is (z_pos[:, a], z_vel[:, a])
        z_vel = q[:, 2:] - q_ref[:, 2:]
        V = P[0, 0] * z_pos**2 + 2.0 * P[0, 1] * z_pos * z_vel + P[1, 1] * z_vel**2
        # dz/dt = A z + B (u - a_ref) with A = [[0, 1], [0, 0]], B = [0, 1]^T.
        pz_vel = P[1, 0] * z_pos + P[1, 1] * z_vel  # (P z)_vel
        pz_pos = P[0, 0] * z_pos + P[0, 1] * z_vel  # (P z)_pos
        LfV = 2.0 * (pz_pos * z_vel) - 2.0 * pz_vel * u_ref
        LgV = 2.0 * pz_vel
        return V.sum(axis=1), LfV.sum(axis=1), LgV, u_ref

    def target_error(self, q: FloatArray, target: FloatArray) -> FloatArray:
        return np.linalg.norm(q - target, axis=1)

    def terminal_connection(
        self, q: FloatArray, target: FloatArray, dt: float = 0.05, slower: int = 0
    ) -> list[tuple[FloatArray, float]] | None:
        # Two-step dead-beat: holding a0 then a1 for tau each gives
        # v2 = v + tau (a0 + a1) and p2 = p + 2 tau v + tau^2 (3 a0 + a1) / 2,
        # solved exactly for (a0, a1). tau = m dt is a whole number of steps
        # (m = 2**slower, then grown by half, until both fit the boxes): the robot has
        # drift, so a fractional step is not a full step at another input, and
        # an OMPL control path holds each input for whole propagation steps.
        p, v = q[:2], q[2:]
        pt, vt = target[:2], target[2:]
        if np.array_equal(p, pt) and np.array_equal(v, vt):
            return []
        m = 2**slower
        for _ in range(12):
            tau = float(m) * dt
            s = (vt - v) / tau
            r = (pt - p - 2.0 * tau * v) / (tau * tau)
            a0 = r - 0.5 * s
            a1 = s - a0
            v1 = v + tau * a0
            if max(np.abs(a0).max(), np.abs(a1).max()) <= self.a_max and np.abs(v1).max() <= self.v_max:
                return [(a0, tau), (a1, tau)]
            m += max(1, m // 2)
        return None

    # ------------------------------------------------------------ OMPL edge
    def make_state_space(self, bounds: FloatArray) -> Any:
        """``ob.CompoundStateSpace``: position ``RealVectorStateSpace(2)`` (weight 1), velocity (weight 0).

        With the velocity weight 0, OMPL's distance (C++) is the position
        distance, as the unicycle's SE2 yaw weight 0 makes it: the
        path-length objective is the reference point's arc length and an
        ``ob.GoalState`` with threshold ``goal_radius`` is the goal disc.
        The velocity subspace's bounds are the velocity box.
        """
        from ompl import base as ob

        position = ob.RealVectorStateSpace(2)
        b = ob.RealVectorBounds(2)
        for i in range(2):
            b.setLow(i, float(bounds[i][0]))
            b.setHigh(i, float(bounds[i][1]))
        position.setBounds(b)
        velocity = ob.RealVectorStateSpace(2)
        bv = ob.RealVectorBounds(2)
        bv.setLow(-self.v_max)
        bv.setHigh(self.v_max)
        velocity.setBounds(bv)
        space = ob.CompoundStateSpace()
        space.addSubspace(position, 1.0)
        space.addSubspace(velocity, 0.0)
        space.lock()
        return space

    # A compound state's components: state[0] is the position's
    # RealVectorStateType, state[1] the velocity's (DEVELOPERS.md, "Control
    # paths and dense joins"); each component read is a bound call, so it is
    # taken once.
    def state_to_ompl(self, q: FloatArray, state: Any) -> None:
        p, v = state[0], state[1]
        p[0] = float(q[0])
        p[1] = float(q[1])
        v[0] = float(q[2])
        v[1] = float(q[3])

    def state_from_ompl(self, state: Any) -> FloatArray:
        p, v = state[0], state[1]
        return np.array([p[0], p[1], v[0], v[1]], dtype=float)

    def xy_from_ompl(self, state: Any) -> tuple[float, float]:
        p = state[0]
        return p[0], p[1]

    def state_limits_ok_ompl(self, state: Any) -> bool:
        vm = self.v_max
        v = state[1]
        return -vm <= v[0] <= vm and -vm <= v[1] <= vm
