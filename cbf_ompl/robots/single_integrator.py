r"""Planar single integrator :math:`\dot p = u`, :math:`|u_i| \le v_{max}`."""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import FloatArray, InputFrame, OpenLoopPlan, Robot, check_positive

__all__ = ["SingleIntegrator"]


class SingleIntegrator(Robot):
    r"""Point robot with velocity control.

    State :math:`q = (x, y)` [m] on ``ob.RealVectorStateSpace(2)``; input
    :math:`u = (v_x, v_y)` [m/s] with the box :math:`|v_i| \le v_{max}`.
    Position barriers have relative degree 1, and since the dynamics are
    linear and the barriers convex, the continuous CBF condition
    :math:`\nabla h^\top u \ge -\alpha h` with :math:`\alpha\,\Delta t \le 1`
    is also a sufficient *discrete-time* condition:
    :math:`h(p + u\Delta t) \ge h(p) + \Delta t\,\nabla h^\top u \ge (1 - \alpha\Delta t)\,h(p)`.

    Parameters
    ----------
    v_max
        Speed bound per axis [m/s], default 1.0.
    """

    name = "single-integrator"
    state_dim = 2
    control_dim = 2
    relative_degree = 1
    driftless = True

    def __init__(self, v_max: float = 1.0) -> None:
        self.v_max = check_positive("v_max", v_max)
        self._input_low = np.full(2, -self.v_max)
        self._input_high = np.full(2, self.v_max)

    def params(self) -> dict[str, float]:
        return {"v_max": self.v_max}

    def f(self, q: FloatArray) -> FloatArray:
        return np.zeros_like(q)

    def g(self, q: FloatArray) -> FloatArray:
        return np.broadcast_to(np.eye(2), (len(q), 2, 2)).copy()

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
        # The box itself, unrotated.
        v = self.v_max
        return 1.0, 0.0, -v, v, -v, v

    def integrate(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        return q + w * (dt if isinstance(dt, float) else np.reshape(dt, (-1, 1)))

    def open_loop(self, q0: FloatArray, target: FloatArray, dt: float) -> OpenLoopPlan:
        # Straight line at the largest speed the box admits.
        delta = target[:, :2] - q0[:, :2]
        steps = np.maximum(1, np.ceil(np.abs(delta).max(axis=1) / (self.v_max * dt) - 1e-9)).astype(np.int64)
        coef0 = delta / (steps[:, None] * dt)
        return OpenLoopPlan(coef0, np.zeros_like(coef0), steps)

    def tail_reference(self, q: FloatArray, target: FloatArray, dt: float) -> FloatArray | None:
        return self.open_loop(q, target, dt).coef0

    def clf(
        self, q: FloatArray, target: FloatArray, q_ref: FloatArray, u_ref: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        e = q - target
        return np.einsum("ni,ni->n", e, e), np.zeros(len(q)), 2.0 * e, np.zeros_like(e)

    def target_error(self, q: FloatArray, target: FloatArray) -> FloatArray:
        return np.linalg.norm(q - target, axis=1)

    def terminal_connection(
        self, q: FloatArray, target: FloatArray, dt: float = 0.05, slower: int = 0
    ) -> list[tuple[FloatArray, float]] | None:
        delta = target[:2] - q[:2]
        dist = float(np.abs(delta).max())
        if dist == 0.0:
            return []
        duration = dist / (self.v_max * 2.0**-slower)
        return [(np.clip(delta / duration, -self.v_max, self.v_max), duration)]

    def make_state_space(self, bounds: FloatArray) -> Any:
        from ompl import base as ob

        space = ob.RealVectorStateSpace(2)
        b = ob.RealVectorBounds(2)
        for i in range(2):
            b.setLow(i, float(bounds[i][0]))
            b.setHigh(i, float(bounds[i][1]))
        space.setBounds(b)
        return space

    def state_to_ompl(self, q: FloatArray, state: Any) -> None:
        state[0] = float(q[0])
        state[1] = float(q[1])

    def state_from_ompl(self, state: Any) -> FloatArray:
        return np.array([state[0], state[1]], dtype=float)

    def xy_from_ompl(self, state: Any) -> tuple[float, float]:
        return state[0], state[1]
