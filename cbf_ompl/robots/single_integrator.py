r"""Single integrator :math:`\dot p = u`, :math:`|u_i| \le v_{max}`, in 2-D or 3-D."""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import FloatArray, InputFrame, OpenLoopPlan, Robot, check_dim, check_positive

__all__ = ["SingleIntegrator"]


def real_vector_space(bounds: FloatArray, dim: int) -> Any:
    """An ``ob.RealVectorStateSpace(dim)`` over the ``(dim, 2)`` rows ``(lo, hi)`` of ``bounds``."""
    from ompl import base as ob

    space = ob.RealVectorStateSpace(dim)
    b = ob.RealVectorBounds(dim)
    for i in range(dim):
        b.setLow(i, float(bounds[i][0]))
        b.setHigh(i, float(bounds[i][1]))
    space.setBounds(b)
    return space


class SingleIntegrator(Robot):
    r"""Point robot with velocity control, in a workspace of dimension :math:`D` (2 or 3).

    State :math:`q = p = (x, y)` or :math:`(x, y, z)` [m] on
    ``ob.RealVectorStateSpace(D)``; input :math:`u = (v_x, v_y[, v_z])`
    [m/s] with the box :math:`|v_i| \le v_{max}`.
    Position barriers have relative degree 1, and since the dynamics are
    linear and the barriers convex, the continuous CBF condition
    :math:`\nabla h^\top u \ge -\alpha h` with :math:`\alpha\,\Delta t \le 1`
    is also a sufficient *discrete-time* condition:
    :math:`h(p + u\Delta t) \ge h(p) + \Delta t\,\nabla h^\top u \ge (1 - \alpha\Delta t)\,h(p)`.
    The motion over a step is the straight chord itself (deviation 0).

    Parameters
    ----------
    v_max
        Speed bound per axis [m/s], default 1.0.
    dim
        Workspace dimension :math:`D`, 2 (default) or 3.
    """

    name = "single-integrator"
    relative_degree = 1
    driftless = True

    def __init__(self, v_max: float = 1.0, *, dim: int = 2) -> None:
        D = check_dim(dim)
        self.workspace_dim = self.state_dim = self.control_dim = D
        self.v_max = check_positive("v_max", v_max)
        self._input_low = np.full(D, -self.v_max)
        self._input_high = np.full(D, self.v_max)

    def params(self) -> dict[str, float]:
        return {"v_max": self.v_max}

    def start_yaw_index(self) -> int | None:
        return None

    def start_velocity_slice(self) -> slice | None:
        return None

    def f(self, q: FloatArray) -> FloatArray:
        return np.zeros_like(q)

    def g(self, q: FloatArray) -> FloatArray:
        D = self.workspace_dim
        return np.broadcast_to(np.eye(D), (len(q), D, D)).copy()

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
        # The box itself, unrotated.
        v = self.v_max
        return (1.0, 0.0) + (-v, v) * self.control_dim

    def integrate(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        return q + w * (dt if isinstance(dt, float) else np.reshape(dt, (-1, 1)))

    def open_loop(self, q0: FloatArray, target: FloatArray, dt: float) -> OpenLoopPlan:
        # Straight line at the largest speed the box admits.
        D = self.workspace_dim
        delta = target[:, :D] - q0[:, :D]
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
        # One straight piece at v_max / 2**slower on the axis with the largest gap.
        D = self.workspace_dim
        delta = target[:D] - q[:D]
        dist = float(np.abs(delta).max())
        if dist == 0.0:
            return []
        duration = dist / (self.v_max * 2.0**-slower)
        return [(np.clip(delta / duration, -self.v_max, self.v_max), duration)]

    def make_state_space(self, bounds: FloatArray) -> Any:
        """``ob.RealVectorStateSpace(D)`` over ``bounds`` (``(D, 2)`` rows ``(lo, hi)``)."""
        return real_vector_space(bounds, self.workspace_dim)

    def state_to_ompl(self, q: FloatArray, state: Any) -> None:
        for i in range(self.workspace_dim):
            state[i] = float(q[i])

    def state_from_ompl(self, state: Any) -> FloatArray:
        return np.array([state[i] for i in range(self.workspace_dim)], dtype=float)

    def position_ompl(self, state: Any) -> tuple[float, ...]:
        if self.workspace_dim == 2:
            return state[0], state[1]
        return state[0], state[1], state[2]
