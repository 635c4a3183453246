r"""Unicycle controlled through a look-ahead point (the paper's Example 1)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import ParameterError
from .base import FloatArray, InputFrame, OpenLoopPlan, Robot, check_finite, check_positive

__all__ = ["Unicycle"]


class Unicycle(Robot):
    r"""Unicycle :math:`\dot x = v\cos\theta,\ \dot y = v\sin\theta,\ \dot\theta = \omega`.

    State :math:`q = (x, y, \theta)` [m, m, rad] on ``ob.SE2StateSpace``;
    physical input :math:`w = (v, \omega)` [m/s, rad/s] with
    :math:`v \in [v_{min}, v_{max}]`, :math:`\omega \in [\omega_{min}, \omega_{max}]`.

    As in Example 1 the QP variable is the velocity of the look-ahead point
    :math:`p_l = p + d\,e(\theta)`, :math:`e = (\cos\theta, \sin\theta)`,
    :math:`n = (-\sin\theta, \cos\theta)`:

    .. math:: u = M(\theta) \begin{bmatrix} v \\ \omega \end{bmatrix},\quad
              M = \begin{bmatrix} \cos\theta & -d\sin\theta \\ \sin\theta & d\cos\theta \end{bmatrix},
              \quad v = e^\top u,\ \ \omega = n^\top u / d,

    so the input box becomes the four linear rows
    :math:`v_{min} \le e^\top u \le v_{max}`, :math:`\omega_{min} \le n^\top u/d \le \omega_{max}`.

    **Look-ahead offset.** The safety contract is on the reference point
    :math:`p = (x, y)`, not on :math:`p_l`. Rather than inflating obstacles
    by :math:`d` (which is not conservative for ellipses: the Minkowski sum of
    an ellipse and a disc is not the ellipse with semi-axes grown by
    :math:`d`), the barriers are evaluated *at the reference point* and
    differentiated through the exact map :math:`\dot p = e e^\top u`, i.e.
    :math:`g(q) = [e e^\top;\ n^\top / d]`. The CBF row is then
    :math:`\nabla h^\top e\, e^\top u \ge -\alpha h`, which :math:`u = 0`
    always satisfies: requiring :math:`v_{min} \le 0 \le v_{max}` and
    :math:`\omega_{min} < 0 < \omega_{max}` makes every CBF-QP feasible.

    Integration holds :math:`(v, \omega)` constant over a step and is exact
    (a circular arc).

    Parameters
    ----------
    v_min, v_max
        Linear speed bounds [m/s]; defaults 0.0 and 1.0; ``v_min <= 0 < v_max``.
    omega_min, omega_max
        Turn-rate bounds [rad/s]; defaults -3.0 and 3.0; ``omega_min < 0 < omega_max``.
    lookahead
        Look-ahead distance :math:`d` [m], default 0.2, must be positive.
    clf
        Exact steering's CLF. ``"lookahead"`` (default):
        :math:`V = \|p_l(q) - p_l(q_{target})\|^2`, a true CLF of the
        look-ahead point's integrator dynamics (:math:`\dot V = 2 e^\top u`),
        which converges exponentially; the remaining heading and position gap
        is then closed exactly by :meth:`terminal_connection`.
        ``"paper"``: the paper's :math:`V = \|p_l - (p_d + d\,e(\theta))\|^2`
        with the gradient taken through the look-ahead point, i.e. an error of
        :math:`p - p_d`; its true derivative :math:`2 (e^\top(p-p_d))(e^\top u)`
        vanishes when the heading is perpendicular to the error, and in our
        free-space tests the closed loop often circles the target at about
        :math:`d` (roughly half of the attempts reach 2 cm), so it is kept only
        for comparison.
    """

    name = "unicycle"
    state_dim = 3
    control_dim = 2
    relative_degree = 1
    driftless = True
    angle_indices = (2,)

    def __init__(
        self,
        v_min: float = 0.0,
        v_max: float = 1.0,
        omega_min: float = -3.0,
        omega_max: float = 3.0,
        lookahead: float = 0.2,
        clf: str = "lookahead",
    ) -> None:
        self.v_min = check_finite("v_min", v_min)
        self.v_max = check_positive("v_max", v_max)
        self.omega_min = check_finite("omega_min", omega_min)
        self.omega_max = check_positive("omega_max", omega_max)
        self.lookahead = check_positive("lookahead", lookahead)
        if self.v_min > 0.0:
            raise ParameterError("v_min", v_min, "must be <= 0 so that stopping is admissible (keeps the CBF-QP feasible)")
        if self.omega_min >= 0.0:
            raise ParameterError("omega_min", omega_min, "must be negative (the robot must turn both ways)")
        if clf not in ("lookahead", "paper"):
            raise ParameterError("clf", clf, "must be 'lookahead' or 'paper'")
        self.clf_mode = clf
        self._input_low = np.array([self.v_min, self.omega_min])
        self._input_high = np.array([self.v_max, self.omega_max])
        self._input_rhs = np.array([self.v_max, -self.v_min, self.omega_max, -self.omega_min])
        self._input_rhs.flags.writeable = False

    def params(self) -> dict[str, float | str]:
        return {
            "v_min": self.v_min,
            "v_max": self.v_max,
            "omega_min": self.omega_min,
            "omega_max": self.omega_max,
            "lookahead": self.lookahead,
            "clf": self.clf_mode,
        }

    # ------------------------------------------------------------ dynamics
    def f(self, q: FloatArray) -> FloatArray:
        return np.zeros_like(q)

    def g(self, q: FloatArray) -> FloatArray:
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        d = self.lookahead
        out = np.empty((len(q), 3, 2))
        out[:, 0, 0] = c * c
        cs = out[:, 0, 1]
        np.multiply(c, s, out=cs)
        out[:, 1, 0] = cs
        out[:, 1, 1] = s * s
        out[:, 2, 0] = -s / d
        out[:, 2, 1] = c / d
        return out

    def control_to_input(self, q: FloatArray, u: FloatArray) -> FloatArray:
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        u0, u1 = u[:, 0], u[:, 1]
        out = np.empty((len(q), 2))
        out[:, 0] = c * u0 + s * u1
        out[:, 1] = (-s * u0 + c * u1) / self.lookahead
        return out

    def input_to_control(self, q: FloatArray, w: FloatArray) -> FloatArray:
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        d = self.lookahead
        return np.stack([c * w[:, 0] - d * s * w[:, 1], s * w[:, 0] + d * c * w[:, 1]], axis=1)

    def input_constraints(
        self, q: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        d = self.lookahead
        n = len(q)
        A = np.empty((n, 4, 2))
        A[:, 0, 0], A[:, 0, 1] = c, s
        A[:, 2, 0], A[:, 2, 1] = -s / d, c / d
        # Rows 1 and 3 are rows 0 and 2 negated (negation is exact).
        np.negative(A[:, 0::2], out=A[:, 1::2])
        b = np.broadcast_to(self._input_rhs, (n, 4))
        return A, b, None, None

    def input_frame(self, q: FloatArray, dt: float) -> InputFrame | None:
        # v = e.u and d omega = n.u with e = (c, s), n = (-s, c): input_constraints' four rows.
        d = self.lookahead
        return np.cos(q[:, 2]), np.sin(q[:, 2]), self.v_min, self.v_max, d * self.omega_min, d * self.omega_max

    def integrate(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        # A float step broadcasts as is; an array of steps is one per row.
        dt = dt if isinstance(dt, float) else np.reshape(np.asarray(dt, dtype=float), (-1,))
        v, omega = w[:, 0], w[:, 1]
        half = 0.5 * omega * dt
        # sin(x)/x, exactly 1 at x = 0 (as the native core computes it).
        sinc = np.divide(np.sin(half), half, out=np.ones_like(half), where=half != 0.0)
        chord = v * dt * sinc
        mid = q[:, 2] + half
        out = np.empty_like(q)
        out[:, 0] = q[:, 0] + chord * np.cos(mid)
        out[:, 1] = q[:, 1] + chord * np.sin(mid)
        out[:, 2] = q[:, 2] + omega * dt
        return self.wrap(out)

    def chord_deviation(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        # The arc's sagitta R (1 - cos(x)), R = |v / omega|, x = omega dt / 2,
        # written as |v| dt sin(x/2)^2 / |x| so that it tends to 0 with omega.
        dt = dt if isinstance(dt, float) else np.reshape(dt, (-1,))
        x = np.abs(0.5 * w[:, 1] * dt)
        num = np.abs(w[:, 0]) * dt * np.sin(0.5 * x) ** 2
        return np.divide(num, x, out=np.zeros_like(num), where=x > 0.0)

    # ------------------------------------------------------------ planning
    def lookahead_point(self, q: FloatArray) -> FloatArray:
        """Look-ahead point :math:`p + d\\,e(\\theta)`, shape ``(N, 2)``."""
        d = self.lookahead
        return np.stack([q[:, 0] + d * np.cos(q[:, 2]), q[:, 1] + d * np.sin(q[:, 2])], axis=1)

    def open_loop(self, q0: FloatArray, target: FloatArray, dt: float) -> OpenLoopPlan:
        # Example 1: the look-ahead point moves on the straight line between
        # the start's and the target's look-ahead points, at speed v_max.
        delta = self.lookahead_point(target) - self.lookahead_point(q0)
        dist = np.linalg.norm(delta, axis=1)
        steps = np.maximum(1, np.ceil(dist / (self.v_max * dt) - 1e-9)).astype(np.int64)
        coef0 = delta / (steps[:, None] * dt)
        return OpenLoopPlan(coef0, np.zeros_like(coef0), steps)

    def tail_reference(self, q: FloatArray, target: FloatArray, dt: float) -> FloatArray | None:
        plan = self.open_loop(q, target, dt)
        return plan.coef0

    def clf(
        self, q: FloatArray, target: FloatArray, q_ref: FloatArray, u_ref: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        if self.clf_mode == "lookahead":
            e = self.lookahead_point(q) - self.lookahead_point(target)
        else:
            # The paper's form: the target shifted with the *current* heading,
            # so the look-ahead error equals the reference-point error.
            e = q[:, :2] - target[:, :2]
        return np.einsum("ni,ni->n", e, e), np.zeros(len(q)), 2.0 * e, np.zeros_like(e)

    def target_error(self, q: FloatArray, target: FloatArray) -> FloatArray:
        if self.clf_mode == "lookahead":
            return np.linalg.norm(self.lookahead_point(q) - self.lookahead_point(target), axis=1)
        return np.linalg.norm(q[:, :2] - target[:, :2], axis=1)

    def terminal_connection(
        self, q: FloatArray, target: FloatArray, dt: float = 0.05, slower: int = 0
    ) -> list[tuple[FloatArray, float]] | None:
        # The drive at v_max / 2**slower (slower connections meet more CBF rows).
        # Turn on the spot towards the target, drive straight, turn to the
        # target heading: every piece is admissible because v = 0 and
        # omega = 0 are inside the input box, and the reference point moves
        # only on the straight segment that the safety gate checks.
        pieces: list[tuple[FloatArray, float]] = []
        heading = float(q[2])
        delta = target[:2] - q[:2]
        dist = float(np.hypot(delta[0], delta[1]))

        def turn(to: float) -> None:
            nonlocal heading
            ang = float(np.mod(to - heading + np.pi, 2.0 * np.pi) - np.pi)
            if ang != 0.0:
                rate = self.omega_max if ang > 0.0 else self.omega_min
                pieces.append((np.array([0.0, rate]), ang / rate))
            heading = to

        if dist > 0.0:
            turn(float(np.arctan2(delta[1], delta[0])))
            v = self.v_max * 2.0**-slower
            pieces.append((np.array([v, 0.0]), dist / v))
        turn(float(target[2]))
        return pieces

    # ------------------------------------------------------------ OMPL edge
    def make_state_space(self, bounds: FloatArray) -> Any:
        """An ``ob.SE2StateSpace`` over ``bounds`` whose distance is the reference point's.

        The yaw subspace weight is 0 (OMPL's default is 0.5), so OMPL's
        distance, path length and goal test measure position only, as the
        planner's arc-length cost does; a hand-built setup on this space
        needs no ``setSubspaceWeight`` call.
        """
        from ompl import base as ob

        space = ob.SE2StateSpace()
        b = ob.RealVectorBounds(2)
        for i in range(2):
            b.setLow(i, float(bounds[i][0]))
            b.setHigh(i, float(bounds[i][1]))
        space.setBounds(b)
        space.setSubspaceWeight(1, 0.0)  # the SO(2) yaw subspace
        return space

    def state_to_ompl(self, q: FloatArray, state: Any) -> None:
        state.setX(float(q[0]))
        state.setY(float(q[1]))
        state.setYaw(float(q[2]))

    def state_from_ompl(self, state: Any) -> FloatArray:
        return np.array([state.getX(), state.getY(), state.getYaw()], dtype=float)

    def xy_from_ompl(self, state: Any) -> tuple[float, float]:
        return state.getX(), state.getY()
