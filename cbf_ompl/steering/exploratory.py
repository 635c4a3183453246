"""Exploratory steering (the paper's ``ExpLPlanning``): the open-loop plan through the CBF-QP."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..geometry.barriers import BarrierSet, GradientTerms
from ..exceptions import ParameterError
from ..robots import Robot
from ..robots.base import FloatArray
from .lockstep import LockstepSteering
from .result import SteeringResult, SteerStatus
from .settings import SteeringSettings

__all__ = [
    "ExploratorySteering",
]


class ExploratorySteering(LockstepSteering):
    r"""Exploratory local planner (``ExpLPlanning``): track :math:`u_{OL}` through the CBF-QP.

    For each pair, the robot's open-loop plan (:meth:`~cbf_ompl.robots.Robot.open_loop`)
    gives :math:`u_{OL}(k)` for its horizon; each step solves the CBF-QP
    :math:`\min \|u - u_{OL}(k)\|^2` subject to the HOCBF and input rows and
    applies the result (through the safety gate). The trajectory ends after
    the horizon, or earlier at its last safe state when the QP is infeasible
    or no step passes the gate.

    Parameters
    ----------
    robot, barriers
        Dynamics and stacked barriers.
    settings
        :class:`~cbf_ompl.steering.SteeringSettings`: time step, gains,
        backend, margin, backtracks (default: the defaults).
    max_steps
        Cap on the horizon in steps (default 1000).
    native
        Run on the native core when it implements the robot, the barriers
        and the backend (:mod:`cbf_ompl.native.steering`; default True);
        False keeps the numpy reference path, which is the specification.
    **overrides
        Fields of ``settings`` to replace, e.g. ``dt=0.1`` or
        ``gains=ClassKGains(2.0, 1.0)``.

    Raises
    ------
    ParameterError
        For a value out of range (settings: see
        :class:`~cbf_ompl.steering.SteeringSettings`), naming the field.
    """

    def __init__(
        self,
        robot: Robot,
        barriers: BarrierSet,
        settings: SteeringSettings | None = None,
        *,
        max_steps: int = 1000,
        native: bool = True,
        **overrides: Any,
    ) -> None:
        super().__init__(robot, barriers, settings, native=native, **overrides)
        if not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ParameterError("max_steps", max_steps, "must be a positive integer")
        self.max_steps = int(max_steps)

    def steer(
        self, starts: FloatArray, targets: FloatArray, stop: Callable[[], bool] | None = None
    ) -> SteeringResult:
        """Steer every ``starts[i]`` towards ``targets[i]``, all in lockstep.

        ``stop`` (e.g. an OMPL ``PlannerTerminationCondition``) is polled before
        every integration step; when it returns True the trajectories still
        running end where they are with :attr:`SteerStatus.INTERRUPTED`.
        """
        starts, targets = self._check_pairs(starts, targets)
        if self.core is not None:
            return self._packed(self.core.explore(starts, targets, self.max_steps, stop), targets)
        plan = self.robot.open_loop(starts, targets, self.dt)
        horizon = np.minimum(plan.steps, self.max_steps)

        def controller(
            k: int, rows: NDArray[np.int64], qa: FloatArray, ha: FloatArray, grad: GradientTerms
        ) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.bool_]]:
            res = self.filter.filter(qa, plan.control(k, rows), ha, grad)
            return res.u, res.found, res.used_qp

        # Status codes as int8 arrays once (numpy converts an IntEnum per call).
        codes = np.array([SteerStatus.RUNNING, SteerStatus.COMPLETED], dtype=np.int8)

        def finished(k: int, rows: NDArray[np.int64], qn: FloatArray) -> NDArray[np.int8]:
            return codes[(k + 1 >= horizon[rows]).view(np.int8)]

        return self._run(starts, targets, int(horizon.max()), controller, finished, stop=stop)
