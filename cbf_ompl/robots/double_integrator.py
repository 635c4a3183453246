r"""Double integrator :math:`\ddot p = u` with acceleration and velocity boxes, in 2-D or 3-D."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .base import FloatArray, InputFrame, OpenLoopPlan, Robot, check_dim, check_positive
from .single_integrator import real_vector_space

__all__ = ["DoubleIntegrator"]

# PD gains of the closed loop that defines the CLF's quadratic form; kd = 2
# sqrt(kp) is critically damped, so the CLF's level sets are not elongated.
_KP = 1.0
_KD = 2.0
# arc_lower_bound's slack for the end state's snap onto the target (1e-6 per component).
_ARC_BOUND_SLACK = 1e-5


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
    r"""Point robot with acceleration control, in a workspace of dimension :math:`D` (2 or 3).

    State :math:`q = (p, v)`: :math:`(x, y, v_x, v_y)` [m, m, m/s, m/s] in
    2-D, :math:`(x, y, z, v_x, v_y, v_z)` in 3-D (the translational
    quadrotor model), on an ``ob.CompoundStateSpace`` of position and
    velocity (velocity weight 0, :meth:`make_state_space`); input
    :math:`u = (a_x, a_y[, a_z])` [m/s²] with :math:`|a_i| \le a_{max}`, and
    the velocity box :math:`|v_i| \le v_{max}` is part of the state space.
    Every axis is the same one-dimensional model: the 3-D robot is the 2-D
    one with a third axis, nothing else changes.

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
    dim
        Workspace dimension :math:`D`, 2 (default) or 3.
    """

    name = "double-integrator"
    relative_degree = 2
    clf_tracks_reference = True
    #: Class-K gains 3, 3, not the paper's 1, 1 (the ``paper`` preset):
    #: with 1 the HOCBF makes the robot brake far from every obstacle; 3
    #: gave shorter paths for the same iterations on ``paper``, ``clutter``
    #: and ``ellipses`` with no unsafe state (docs/robots.md, "Class-K gains").
    DEFAULT_GAINS = (3.0, 3.0)

    def __init__(self, a_max: float = 1.0, v_max: float = 1.0, *, dim: int = 2) -> None:
        D = check_dim(dim)
        self.workspace_dim = self.control_dim = D
        self.state_dim = 2 * D
        self.a_max = check_positive("a_max", a_max)
        self.v_max = check_positive("v_max", v_max)
        self._input_low = np.full(D, -self.a_max)
        self._input_high = np.full(D, self.a_max)
        self.clf_matrix: FloatArray = _pd_lyapunov(_KP, _KD)
        #: Largest CLF rate :math:`c_3` guaranteed feasible without input bounds.
        self.max_clf_rate = 1.0 / _largest_eigenvalue_2x2(self.clf_matrix)

    def params(self) -> dict[str, float]:
        return {"a_max": self.a_max, "v_max": self.v_max}

    def start_yaw_index(self) -> int | None:
        return None

    def start_velocity_slice(self) -> slice | None:
        D = self.workspace_dim
        return slice(D, 2 * D)

    # ------------------------------------------------------------ dynamics
    def f(self, q: FloatArray) -> FloatArray:
        D = self.workspace_dim
        out = np.zeros_like(q)
        out[:, :D] = q[:, D:]
        return out

    def g(self, q: FloatArray) -> FloatArray:
        D = self.workspace_dim
        out = np.zeros((len(q), 2 * D, D))
        for i in range(D):
            out[:, D + i, i] = 1.0
        return out

    def f_jacobian(self, q: FloatArray) -> FloatArray:
        D = self.workspace_dim
        out = np.zeros((len(q), 2 * D, 2 * D))
        for i in range(D):
            out[:, i, D + i] = 1.0
        return out

    def input_constraints(
        self, q: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        n, D = len(q), self.control_dim
        return (
            np.zeros((n, 0, D)),
            np.zeros((n, 0)),
            np.broadcast_to(self._input_low, (n, D)),
            np.broadcast_to(self._input_high, (n, D)),
        )

    def input_frame(self, q: FloatArray, dt: float) -> InputFrame | None:
        # The acceleration box intersected with state_constraints' velocity rows, per axis.
        a, vm, D = self.a_max, self.v_max, self.workspace_dim
        out: list[FloatArray | float] = [1.0, 0.0]
        for i in range(D):
            v = q[:, D + i]
            out += [np.maximum(-a, -np.maximum((vm + v) / dt, 0.0)), np.minimum(a, np.maximum((vm - v) / dt, 0.0))]
        return tuple(out)

    def state_constraints(self, q: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        # Per axis i the rows a_i <= (v_max - v_i) / dt and -a_i <= (v_max + v_i) / dt.
        n, D = len(q), self.workspace_dim
        A = np.zeros((n, 2 * D, D))
        for i in range(D):
            A[:, 2 * i, i], A[:, 2 * i + 1, i] = 1.0, -1.0
        v = q[:, D:]
        cols = []
        for i in range(D):
            cols += [self.v_max - v[:, i], self.v_max + v[:, i]]
        b = np.stack(cols, axis=1) / dt
        # A state exactly on the box edge gives b = 0; rounding may make it a
        # hair negative, which would make the QP infeasible for no reason.
        return A, np.maximum(b, 0.0)

    def state_limits_ok(self, q: FloatArray) -> np.ndarray:
        return np.all(np.abs(q[:, self.workspace_dim :]) <= self.v_max, axis=1)

    def internal_state_bounds(self, velocity_fraction: float = 1.0) -> tuple[FloatArray, FloatArray]:
        """The velocity box scaled by ``velocity_fraction``: every velocity component in ``[-f v_max, f v_max]``."""
        D, v = self.workspace_dim, self.v_max * velocity_fraction
        return np.full(D, -v), np.full(D, v)

    def state_limits_violation(self, q: FloatArray) -> str | None:
        D = self.workspace_dim
        v = np.asarray(q, dtype=float).reshape(-1)[D : 2 * D]
        if bool(np.all(np.abs(v) <= self.v_max)):
            return None
        names = ", ".join(f"|v{c}|" for c in "xyz"[:D])
        return (
            f"velocity {v.tolist()} is outside the double integrator's box {names} <= v_max = {self.v_max}"
            " (every state of a path must keep it: no plan can start there)"
        )

    def integrate(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        D = self.workspace_dim
        dt = np.reshape(np.asarray(dt, dtype=float), (-1, 1))
        out = np.empty_like(q)
        out[:, :D] = q[:, :D] + q[:, D:] * dt + 0.5 * w * dt * dt
        out[:, D:] = q[:, D:] + w * dt
        return out

    def chord_deviation(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        r"""Largest distance of the parabola from its chord over a step: :math:`\|a\|\,\Delta t^2/8`.

        Proof (any :math:`D`). With :math:`a` held, :math:`p(t) = p_0 + v_0 t + a t^2/2`
        and the chord point at the same fraction is
        :math:`c(t) = p_0 + (t/\Delta t)(p(\Delta t) - p_0)`; their difference
        is :math:`e(t) = a\,(t^2 - t\Delta t)/2`, of norm
        :math:`\|a\|\,t(\Delta t - t)/2 \le \|a\|\Delta t^2/8`, and the
        distance to the chord is at most the distance to :math:`c(t)`.
        The norm is :math:`\sqrt{((a_0^2 + a_1^2) + a_2^2)}` summed in that
        order (the native core's order).
        """
        dt = np.reshape(np.asarray(dt, dtype=float), (-1,))
        sq = w[:, 0] ** 2 + w[:, 1] ** 2
        for i in range(2, self.workspace_dim):
            sq = sq + w[:, i] ** 2
        return np.sqrt(sq) * dt * dt / 8.0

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
        n, D = len(q0), self.workspace_dim
        coef0 = np.zeros((n, D))
        coef1 = np.zeros((n, D))
        steps = np.zeros(n, dtype=np.int64)
        dp = np.abs(target[:, :D] - q0[:, :D])
        dv = np.abs(target[:, D:] - q0[:, D:])
        t_min = np.maximum.reduce([2.0 * np.sqrt(dp / self.a_max), dv / self.a_max, dp / self.v_max]).max(axis=1)
        for i in range(n):
            K = max(2, int(np.ceil(t_min[i] / dt)))
            # Grow the horizon until the plan respects both boxes; the QP
            # enforces the boxes anyway, so a plan that never fits is still used.
            for _ in range(60):
                c0, c1 = self._plan_coefficients(q0[i, :D], q0[i, D:], target[i, :D], target[i, D:], K, dt)
                if self._plan_ok(q0[i, D:], c0, c1, K, dt):
                    break
                K = int(np.ceil(K * 1.15)) + 1
            coef0[i], coef1[i], steps[i] = c0, c1, K
        return OpenLoopPlan(coef0, coef1, steps)

    def clf(
        self, q: FloatArray, target: FloatArray, q_ref: FloatArray, u_ref: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        P, D = self.clf_matrix, self.workspace_dim
        z_pos = q[:, :D] - q_ref[:, :D]  # per axis the error is (z_pos[:, a], z_vel[:, a])
        z_vel = q[:, D:] - q_ref[:, D:]
        V = P[0, 0] * z_pos**2 + 2.0 * P[0, 1] * z_pos * z_vel + P[1, 1] * z_vel**2
        # dz/dt = A z + B (u - a_ref) with A = [[0, 1], [0, 0]], B = [0, 1]^T.
        pz_vel = P[1, 0] * z_pos + P[1, 1] * z_vel  # (P z)_vel
        pz_pos = P[0, 0] * z_pos + P[0, 1] * z_vel  # (P z)_pos
        LfV = 2.0 * (pz_pos * z_vel) - 2.0 * pz_vel * u_ref
        LgV = 2.0 * pz_vel
        return V.sum(axis=1), LfV.sum(axis=1), LgV, u_ref

    def arc_lower_bound(self, q: FloatArray, target: FloatArray, dt: float) -> float:
        r"""A lower bound on the arc of every trajectory from ``q`` that ends exactly at ``target``.

        The arc is the recorded one: the sum of the chords between states at
        most :math:`\Delta t` apart, every input within the box
        :math:`|a_i| \le a_{max}` (exact steering with its terminal
        connection). The native core prunes an exact-steering row once its arc
        plus this bound reaches the row's cost bound (``arc_lower_bound`` in
        ``robots/double_integrator.hpp``); the bound is never below the
        straight distance :math:`d`.

        Proof. Let :math:`e` be the unit vector to the target and :math:`n` the
        unit part of :math:`v_q` normal to :math:`e`. By the triangle and
        Minkowski inequalities the chord sum is at least
        :math:`\sqrt{TV_e^2 + TV_n^2}`, the total variations of the recorded
        positions projected on :math:`e` and :math:`n`. A projection
        :math:`y(t) = p(t)\cdot u` has :math:`|\ddot y| \le A = a_{max}\|u\|_1`.
        If :math:`y` runs from 0 to :math:`d \ge 0` starting with speed
        :math:`s_0 < 0`, it first stops at :math:`y \le -s_0^2/(2A)`; if it
        ends with :math:`s_1 < 0`, it last stopped at :math:`y \ge d + s_1^2/(2A)`
        (the first stop comes before the last, else :math:`y` would only
        decrease), so :math:`TV \ge d + (s_0^2 + s_1^2)/A` with
        :math:`s^- = \min(s, 0)` in place of each :math:`s`. The recorded
        states sample :math:`y` at most :math:`\Delta t` apart: the nearest one
        to a stop is at most :math:`\Delta t/2` away, where :math:`y` differs by at
        most :math:`A \Delta t^2/8` (:math:`\dot y = 0` there), and each stop
        counts twice, so the recorded variation is at least the bound less
        :math:`A \Delta t^2/2`. Along :math:`n` (:math:`d = 0`, :math:`s_0 = |v_q^\perp|`)
        the same holds for :math:`n` and :math:`-n`; the larger counts. The
        last state is snapped to the target within :math:`10^{-6}` per
        component, covered by a slack of :math:`10^{-5}`.
        """
        D = self.workspace_dim
        q = np.asarray(q, dtype=float).reshape(-1)
        t = np.asarray(target, dtype=float).reshape(-1)
        e = t[:D] - q[:D]
        dist = math.sqrt(float(np.dot(e, e)))
        if not dist > 0.0:
            return 0.0
        e = e / dist
        v0, v1 = q[D:], t[D:]
        s0, s1 = float(np.dot(v0, e)), float(np.dot(v1, e))
        tv_e = dist + self._turn_excess(min(s0, 0.0), min(s1, 0.0), e, dt)
        n = v0 - s0 * e
        w = math.sqrt(float(np.dot(n, n)))
        tv_n = 0.0
        if w > 1e-9:
            n = n / w
            r1 = float(np.dot(v1, n))
            tv_n = max(self._turn_excess(0.0, min(r1, 0.0), n, dt), self._turn_excess(-w, -max(r1, 0.0), n, dt))
        return max(math.sqrt(tv_e * tv_e + tv_n * tv_n) - _ARC_BOUND_SLACK, dist)

    def _turn_excess(self, s0: float, s1: float, direction: FloatArray, dt: float) -> float:
        A = self.a_max * float(np.abs(direction).sum())
        return max((s0 * s0 + s1 * s1) / A - 0.5 * A * dt * dt, 0.0)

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
        D = self.workspace_dim
        p, v = q[:D], q[D:]
        pt, vt = target[:D], target[D:]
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
        """``ob.CompoundStateSpace``: position ``RealVectorStateSpace(D)`` (weight 1), velocity ``(D)`` (weight 0).

        With the velocity weight 0, OMPL's distance (C++) is the position
        distance, as the unicycle's SE2 yaw weight 0 makes it: the
        path-length objective is the reference point's arc length and an
        ``ob.GoalState`` with threshold ``goal_radius`` is the goal disc
        (ball in 3-D). The velocity subspace's bounds are the velocity box.
        The same layout in 2-D and 3-D (3 + 3 components).
        """
        from ompl import base as ob

        D = self.workspace_dim
        position = real_vector_space(bounds, D)
        velocity = real_vector_space([(-self.v_max, self.v_max)] * D, D)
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
        D = self.workspace_dim
        p, v = state[0], state[1]
        for i in range(D):
            p[i] = float(q[i])
            v[i] = float(q[D + i])

    def state_from_ompl(self, state: Any) -> FloatArray:
        p, v = state[0], state[1]
        D = self.workspace_dim
        return np.array([p[i] for i in range(D)] + [v[i] for i in range(D)], dtype=float)

    def position_ompl(self, state: Any) -> tuple[float, ...]:
        p = state[0]
        if self.workspace_dim == 2:
            return p[0], p[1]
        return p[0], p[1], p[2]

    def state_limits_ok_ompl(self, state: Any) -> bool:
        vm = self.v_max
        v = state[1]
        if self.workspace_dim == 2:
            return -vm <= v[0] <= vm and -vm <= v[1] <= vm
        return -vm <= v[0] <= vm and -vm <= v[1] <= vm and -vm <= v[2] <= vm
