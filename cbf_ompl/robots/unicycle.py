r"""Unicycle controlled through a look-ahead point (the paper's Example 1), in 2-D or, with a climb rate, 3-D."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import ParameterError
from .base import FloatArray, InputFrame, OpenLoopPlan, Robot, check_dim, check_finite, check_positive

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

    **3-D** (``dim=3``): a unicycle with a climb rate. State
    :math:`q = (x, y, z, \theta)`, input :math:`w = (v, \omega, v_z)` with
    :math:`|v_z| \le v_{z,max}`; :math:`\dot z = v_z`, the rest as in 2-D.
    The look-ahead point stays in the horizontal plane at height :math:`z`,
    :math:`p_l = (x + d\cos\theta, y + d\sin\theta, z)`, and the QP
    variable is its velocity :math:`u = (M (v, \omega), v_z)`; so
    :math:`g(q)` has the rows :math:`[e e^\top, 0]` for :math:`(x, y)`,
    :math:`[0, 0, 1]` for :math:`z` and :math:`[n^\top / d, 0]` for
    :math:`\theta`, and the input rows gain :math:`-v_{z,max} \le u_2 \le v_{z,max}`.
    The OMPL space is ``ob.CompoundStateSpace`` of ``RealVectorStateSpace(3)``
    (weight 1) and ``SO2StateSpace`` (weight 0): OMPL's distance is the
    reference point's, as the 2-D SE2 space with yaw weight 0
    (:meth:`make_state_space`).

    Parameters
    ----------
    v_min, v_max
        Linear speed bounds [m/s]; defaults 0.0 and 1.0; ``v_min <= 0 < v_max``.
    omega_min, omega_max
        Turn-rate bounds [rad/s]; defaults -3.0 and 3.0; ``omega_min < 0 < omega_max``.
    lookahead
        Look-ahead distance :math:`d` [m], default 0.2, must be positive.
    vz_max
        Climb-rate bound [m/s] of the 3-D unicycle, default ``v_max``; only
        with ``dim=3``.
    dim
        Workspace dimension :math:`D`, 2 (default) or 3.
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
    relative_degree = 1
    driftless = True

    def __init__(
        self,
        v_min: float = 0.0,
        v_max: float = 1.0,
        omega_min: float = -3.0,
        omega_max: float = 3.0,
        lookahead: float = 0.2,
        clf: str = "lookahead",
        vz_max: float | None = None,
        *,
        dim: int = 2,
    ) -> None:
        D = check_dim(dim)
        self.workspace_dim = D
        self.state_dim = D + 1
        self.control_dim = D
        #: Index of the heading in the state (after the position).
        self.yaw_index = D
        self.angle_indices = (D,)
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
        if D == 2:
            if vz_max is not None:
                raise ParameterError("vz_max", vz_max, "only the 3-D unicycle (dim=3) has a climb rate")
            #: Climb-rate bound [m/s] (3-D only; None in 2-D).
            self.vz_max: float | None = None
            low, high = [self.v_min, self.omega_min], [self.v_max, self.omega_max]
            rhs = [self.v_max, -self.v_min, self.omega_max, -self.omega_min]
        else:
            self.vz_max = self.v_max if vz_max is None else check_positive("vz_max", vz_max)
            low = [self.v_min, self.omega_min, -self.vz_max]
            high = [self.v_max, self.omega_max, self.vz_max]
            rhs = [self.v_max, -self.v_min, self.omega_max, -self.omega_min, self.vz_max, self.vz_max]
        self._input_low = np.array(low)
        self._input_high = np.array(high)
        self._input_rhs = np.array(rhs)
        self._input_rhs.flags.writeable = False

    def params(self) -> dict[str, float | str]:
        out: dict[str, float | str] = {
            "v_min": self.v_min,
            "v_max": self.v_max,
            "omega_min": self.omega_min,
            "omega_max": self.omega_max,
            "lookahead": self.lookahead,
            "clf": self.clf_mode,
        }
        if self.vz_max is not None:
            out["vz_max"] = self.vz_max
        return out

    def start_yaw_index(self) -> int | None:
        return self.yaw_index

    def start_velocity_slice(self) -> slice | None:
        return None

    # ------------------------------------------------------------ dynamics
    def f(self, q: FloatArray) -> FloatArray:
        return np.zeros_like(q)

    def g(self, q: FloatArray) -> FloatArray:
        D, k = self.workspace_dim, self.yaw_index
        c, s = np.cos(q[:, k]), np.sin(q[:, k])
        d = self.lookahead
        out = np.zeros((len(q), D + 1, D)) if D == 3 else np.empty((len(q), 3, 2))
        out[:, 0, 0] = c * c
        cs = out[:, 0, 1]
        np.multiply(c, s, out=cs)
        out[:, 1, 0] = cs
        out[:, 1, 1] = s * s
        out[:, k, 0] = -s / d
        out[:, k, 1] = c / d
        if D == 3:
            out[:, 2, 2] = 1.0  # z' = v_z = u_2
        return out

    def control_to_input(self, q: FloatArray, u: FloatArray) -> FloatArray:
        k = self.yaw_index
        c, s = np.cos(q[:, k]), np.sin(q[:, k])
        u0, u1 = u[:, 0], u[:, 1]
        out = np.empty((len(q), self.control_dim))
        out[:, 0] = c * u0 + s * u1
        out[:, 1] = (-s * u0 + c * u1) / self.lookahead
        if self.workspace_dim == 3:
            out[:, 2] = u[:, 2]
        return out

    def input_to_control(self, q: FloatArray, w: FloatArray) -> FloatArray:
        k = self.yaw_index
        c, s = np.cos(q[:, k]), np.sin(q[:, k])
        d = self.lookahead
        cols = [c * w[:, 0] - d * s * w[:, 1], s * w[:, 0] + d * c * w[:, 1]]
        if self.workspace_dim == 3:
            cols.append(w[:, 2])
        return np.stack(cols, axis=1)

    def input_constraints(
        self, q: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        D, k = self.workspace_dim, self.yaw_index
        c, s = np.cos(q[:, k]), np.sin(q[:, k])
        d = self.lookahead
        n = len(q)
        rows = 2 * D
        A = np.zeros((n, rows, D)) if D == 3 else np.empty((n, 4, 2))
        A[:, 0, 0], A[:, 0, 1] = c, s
        A[:, 2, 0], A[:, 2, 1] = -s / d, c / d
        if D == 3:
            A[:, 4, 2] = 1.0  # u_2 = v_z <= vz_max
        # Rows 1, 3 (and 5) are rows 0, 2 (and 4) negated (negation is exact).
        np.negative(A[:, 0::2], out=A[:, 1::2])
        b = np.broadcast_to(self._input_rhs, (n, rows))
        return A, b, None, None

    def input_frame(self, q: FloatArray, dt: float) -> InputFrame | None:
        # v = e.u and d omega = n.u with e = (c, s), n = (-s, c): input_constraints' rows
        # (and v_z = u_2 unrotated in 3-D).
        d, k = self.lookahead, self.yaw_index
        frame: tuple[FloatArray | float, ...] = (
            np.cos(q[:, k]), np.sin(q[:, k]), self.v_min, self.v_max, d * self.omega_min, d * self.omega_max
        )
        if self.vz_max is not None:
            frame += (-self.vz_max, self.vz_max)
        return frame

    def integrate(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        # A float step broadcasts as is; an array of steps is one per row.
        dt = dt if isinstance(dt, float) else np.reshape(np.asarray(dt, dtype=float), (-1,))
        k = self.yaw_index
        v, omega = w[:, 0], w[:, 1]
        half = 0.5 * omega * dt
        # sin(x)/x, exactly 1 at x = 0 (as the native core computes it).
        sinc = np.divide(np.sin(half), half, out=np.ones_like(half), where=half != 0.0)
        chord = v * dt * sinc
        mid = q[:, k] + half
        out = np.empty_like(q)
        out[:, 0] = q[:, 0] + chord * np.cos(mid)
        out[:, 1] = q[:, 1] + chord * np.sin(mid)
        if self.workspace_dim == 3:
            out[:, 2] = q[:, 2] + w[:, 2] * dt  # a constant climb rate: exact
        out[:, k] = q[:, k] + omega * dt
        return self.wrap(out)

    def chord_deviation(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        r"""Largest distance of the reference point's motion over a step from its chord.

        **2-D**: the arc's sagitta :math:`R (1 - \cos x)`, :math:`R = |v / \omega|`,
        :math:`x = \omega \Delta t / 2`, written as :math:`|v| \Delta t \sin(x/2)^2 / |x|`
        so that it tends to 0 with :math:`\omega` (0 at :math:`\omega = 0`), for
        a turn of at most a full circle (:math:`|x| \le \pi`; there the
        same-fraction distance, checked on a fine grid of :math:`x` and the
        fraction, is largest at mid-step, where it is the sagitta). Beyond a
        full circle the sagitta no longer bounds the arc (at :math:`\omega \Delta t = 11`
        it is a sixth of the true distance) and the bound is the circle's
        diameter :math:`2R`: every point of the circle is within :math:`2R`
        of the start, which is on the chord.

        **3-D**: :math:`|v|\,|\omega|\,\Delta t^2 / 8`. Proof: the motion is
        :math:`p(t) = (a(t), z_0 + v_z t)` with :math:`a` the horizontal
        arc. The chord point at the same fraction,
        :math:`c(t) = p_0 + (t/\Delta t)(p(\Delta t) - p_0)`, has the same
        height (:math:`z` is linear in :math:`t`), so
        :math:`e(t) = p(t) - c(t) = (a(t) - a_0 - (t/\Delta t)(a(\Delta t) - a_0), 0)`,
        with :math:`e(0) = e(\Delta t) = 0` and
        :math:`\|e''(t)\| = \|a''(t)\| = |v|\,|\omega|` (a circle at speed
        :math:`|v|` and turn rate :math:`|\omega|`). For the unit vector
        :math:`n = e(t)/\|e(t)\|` at a fixed :math:`t`, :math:`\phi(s) = n^\top e(s)`
        vanishes at both ends with :math:`|\phi''| \le M = |v\omega|`, so
        :math:`\phi(s) - M s (\Delta t - s)/2` is convex, zero at both ends,
        hence :math:`\le 0`: :math:`\|e(t)\| = \phi(t) \le M t(\Delta t - t)/2 \le M \Delta t^2/8`.
        The distance to the chord is at most that to :math:`c(t)`. It bounds the
        2-D sagitta too (:math:`1 - \cos x \le x^2/2`), larger only at fourth order in :math:`x`.
        Where it is smaller, the diameter :math:`2R = 2|v|/|\omega|` is used:
        :math:`a(t)` lies on the circle and the horizontal part of :math:`c(t)` on
        a chord of it, both in the disc of diameter :math:`2R`. So the 3-D bound is
        :math:`\min(|v|\,|\omega|\,\Delta t^2/8,\ 2|v|/|\omega|)` (the first at :math:`\omega = 0`).
        """
        dt = dt if isinstance(dt, float) else np.reshape(dt, (-1,))
        speed, rate = np.abs(w[:, 0]), np.abs(w[:, 1])
        diameter = np.divide(2.0 * speed, rate, out=np.full_like(speed, np.inf), where=rate > 0.0)
        if self.workspace_dim == 3:
            return np.minimum(speed * rate * dt * dt / 8.0, diameter)
        x = np.abs(0.5 * w[:, 1] * dt)
        num = speed * dt * np.sin(0.5 * x) ** 2
        sagitta = np.divide(num, x, out=np.zeros_like(num), where=x > 0.0)
        return np.where(x > np.pi, diameter, sagitta)

    def timed_chord_deviation(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        r"""The time-matched bound :math:`\min(|v|\,|\omega|\,\Delta t^2/8,\ 2|v|/|\omega|)`, ``(N,)``, in 2-D and 3-D.

        The 2-D sagitta of :meth:`chord_deviation` is the arc's distance from
        the chord as a set; against a moving obstacle the gate needs
        :math:`|x(\tau) - c(\tau)|` at the same :math:`\tau`. The 3-D proof of
        :meth:`chord_deviation` (the second derivative of the error has norm
        :math:`|v\omega|`; both points lie in the circle's disc) holds in the
        plane unchanged, and this bound is at least the sagitta
        (:math:`1 - \cos x \le x^2/2`). What the gate uses for steps checked
        against moving obstacles (the core's ``Unicycle::timed_chord_deviation``).
        """
        dt = dt if isinstance(dt, float) else np.reshape(dt, (-1,))
        speed, rate = np.abs(w[:, 0]), np.abs(w[:, 1])
        diameter = np.divide(2.0 * speed, rate, out=np.full_like(speed, np.inf), where=rate > 0.0)
        return np.minimum(speed * rate * dt * dt / 8.0, diameter)

    # ------------------------------------------------------------ planning
    def lookahead_point(self, q: FloatArray) -> FloatArray:
        """Look-ahead point :math:`p + d\\,e(\\theta)` (at height :math:`z` in 3-D), shape ``(N, D)``."""
        d, k = self.lookahead, self.yaw_index
        cols = [q[:, 0] + d * np.cos(q[:, k]), q[:, 1] + d * np.sin(q[:, k])]
        if self.workspace_dim == 3:
            cols.append(q[:, 2])
        return np.stack(cols, axis=1)

    def open_loop(self, q0: FloatArray, target: FloatArray, dt: float) -> OpenLoopPlan:
        # Example 1: the look-ahead point moves on the straight line between
        # the start's and the target's look-ahead points, at speed v_max
        # (horizontally; in 3-D the climb at most vz_max: whichever takes longer).
        delta = self.lookahead_point(target) - self.lookahead_point(q0)
        if self.vz_max is None:
            dist = np.linalg.norm(delta, axis=1)
            steps = np.maximum(1, np.ceil(dist / (self.v_max * dt) - 1e-9))
        else:
            flat = np.sqrt(delta[:, 0] * delta[:, 0] + delta[:, 1] * delta[:, 1])
            horizontal = np.ceil(flat / (self.v_max * dt) - 1e-9)
            vertical = np.ceil(np.abs(delta[:, 2]) / (self.vz_max * dt) - 1e-9)
            steps = np.maximum(1, np.maximum(horizontal, vertical))
        steps = steps.astype(np.int64)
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
            D = self.workspace_dim
            e = q[:, :D] - target[:, :D]
        return np.einsum("ni,ni->n", e, e), np.zeros(len(q)), 2.0 * e, np.zeros_like(e)

    def target_error(self, q: FloatArray, target: FloatArray) -> FloatArray:
        if self.clf_mode == "lookahead":
            return np.linalg.norm(self.lookahead_point(q) - self.lookahead_point(target), axis=1)
        D = self.workspace_dim
        return np.linalg.norm(q[:, :D] - target[:, :D], axis=1)

    def terminal_connection(
        self, q: FloatArray, target: FloatArray, dt: float = 0.05, slower: int = 0
    ) -> list[tuple[FloatArray, float]] | None:
        # The drive at v_max / 2**slower (slower connections meet more CBF rows).
        # Turn on the spot towards the target, drive straight, turn to the
        # target heading: every piece is admissible because v = 0 and
        # omega = 0 (and v_z = 0) are inside the input box, and the reference
        # point moves only on the straight segment that the safety gate
        # checks. In 3-D the drive climbs at the same time, v and v_z in the
        # ratio of the horizontal and the vertical gap (the horizontal
        # speed v_max / 2**slower or the climb vz_max / 2**slower, whichever
        # is the slower part), so the segment is still straight.
        D, k = self.workspace_dim, self.yaw_index
        pieces: list[tuple[FloatArray, float]] = []
        heading = float(q[k])
        delta = target[:D] - q[:D]
        dist = float(np.hypot(delta[0], delta[1]))
        rest = [0.0] * (D - 2)

        def turn(to: float) -> None:
            nonlocal heading
            ang = float(np.mod(to - heading + np.pi, 2.0 * np.pi) - np.pi)
            if ang != 0.0:
                rate = self.omega_max if ang > 0.0 else self.omega_min
                pieces.append((np.array([0.0, rate] + rest), ang / rate))
            heading = to

        scale = 2.0**-slower
        climb = float(delta[2]) if D == 3 else 0.0
        if dist > 0.0:
            turn(float(np.arctan2(delta[1], delta[0])))
        if D == 2 or climb == 0.0:
            if dist > 0.0:
                v = self.v_max * scale
                pieces.append((np.array([v, 0.0] + rest), dist / v))
        else:
            assert self.vz_max is not None
            v_cap, vz_cap = self.v_max * scale, self.vz_max * scale
            t_flat, t_climb = dist / v_cap, abs(climb) / vz_cap
            if t_flat >= t_climb:
                v, vz, tau = v_cap, min(abs(climb) / t_flat, vz_cap), t_flat
            else:
                v, vz, tau = min(dist / t_climb, v_cap), vz_cap, t_climb
            pieces.append((np.array([v, 0.0, float(np.copysign(vz, climb))]), tau))
        turn(float(target[k]))
        return pieces

    # ------------------------------------------------------------ OMPL edge
    def make_state_space(self, bounds: FloatArray) -> Any:
        """The unicycle's OMPL space over ``bounds``, whose distance is the reference point's.

        2-D: an ``ob.SE2StateSpace`` with the yaw subspace weight 0 (OMPL's
        default is 0.5), so OMPL's distance, path length and goal test
        measure position only, as the planner's arc-length cost does; a
        hand-built setup on this space needs no ``setSubspaceWeight`` call.

        3-D: an ``ob.CompoundStateSpace`` of ``RealVectorStateSpace(3)``
        (the position, weight 1) and ``SO2StateSpace`` (the yaw, weight 0),
        for the same reason. OMPL has no SE(2) x R space, and SE3 would
        carry a whole rotation; this compound is the 2-D layout with a
        height. ``state[0]`` is the position, ``state[1].value`` the yaw in
        ``[-pi, pi)``; interpolation is linear in the position and along
        the shorter arc in the yaw, ``satisfiesBounds`` checks the position
        bounds (and the yaw's range).
        """
        from ompl import base as ob

        if self.workspace_dim == 2:
            space = ob.SE2StateSpace()
            b = ob.RealVectorBounds(2)
            for i in range(2):
                b.setLow(i, float(bounds[i][0]))
                b.setHigh(i, float(bounds[i][1]))
            space.setBounds(b)
            space.setSubspaceWeight(1, 0.0)  # the SO(2) yaw subspace
            return space
        from .single_integrator import real_vector_space

        space = ob.CompoundStateSpace()
        space.addSubspace(real_vector_space(bounds, 3), 1.0)
        space.addSubspace(ob.SO2StateSpace(), 0.0)
        space.lock()
        return space

    def state_to_ompl(self, q: FloatArray, state: Any) -> None:
        if self.workspace_dim == 2:
            state.setX(float(q[0]))
            state.setY(float(q[1]))
            state.setYaw(float(q[2]))
            return
        p = state[0]
        p[0], p[1], p[2] = float(q[0]), float(q[1]), float(q[2])
        state[1].value = float(q[3])

    def state_from_ompl(self, state: Any) -> FloatArray:
        if self.workspace_dim == 2:
            return np.array([state.getX(), state.getY(), state.getYaw()], dtype=float)
        p = state[0]
        return np.array([p[0], p[1], p[2], state[1].value], dtype=float)

    def position_ompl(self, state: Any) -> tuple[float, ...]:
        if self.workspace_dim == 2:
            return state.getX(), state.getY()
        p = state[0]
        return p[0], p[1], p[2]
