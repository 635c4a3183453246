"""Exploratory steering (the paper's ``ExpLPlanning``): the open-loop plan through the CBF-QP."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..geometry.barriers import BarrierSet, GradientTerms
from ..geometry.barriers.timed_set import TimedBarrierSet
from ..exceptions import ParameterError
from ..robots import Robot
from ..robots.base import FloatArray
from .lockstep import LockstepSteering
from .result import SteeringResult, SteerStatus
from .settings import SteeringSettings

__all__ = [
    "HOLD_PROGRESS",
    "ExploratorySteering",
]

#: Default ``hold_progress`` [m]: held steerings move ~1e-14 m per step, free ones dt * speed.
HOLD_PROGRESS = 1e-3
_STALLED = int(SteerStatus.STALLED)


class ExploratorySteering(LockstepSteering):
    r"""Exploratory local planner (``ExpLPlanning``): track :math:`u_{OL}` through the CBF-QP.

    For each pair, the robot's open-loop plan (:meth:`~cbf_ompl.robots.Robot.open_loop`)
    gives :math:`u_{OL}(k)` for its horizon; each step solves the CBF-QP
    :math:`\min \|u - u_{OL}(k)\|^2` subject to the HOCBF and input rows and
    applies the result (through the safety gate). The trajectory ends after
    the horizon, or earlier at its last safe state when the QP is infeasible
    or no step passes the gate.

    **Held at a wall** (``hold_steps > 0``; not in the paper). A step is
    *held* when the CBF-QP changed :math:`u_{OL}(k)` and the robot's target
    error (:meth:`~cbf_ompl.robots.Robot.target_error`: the reference point's
    distance to the target's; the unicycle's lookahead point's, which its
    open-loop plan moves in a straight line) fell by less than
    ``hold_progress`` metres over the step (growing counts as held too). After
    ``hold_steps`` held steps in a row the trajectory ends there, at a state
    the gate accepted, with :attr:`SteerStatus.STALLED` (unless that step was
    the horizon's last: COMPLETED). Steps the QP left alone never count, so a
    steering in free space runs its whole horizon as the paper's does. Why:
    on maps most steerings start at a wall that holds the robot for the whole
    horizon, moving it about 1e-14 m at ~85 QP solves (docs/planners.md,
    "Doors and corridors"). The native core runs the same rule
    (``ExploreHold``, native/src/steer/steering.hpp).

    Parameters
    ----------
    robot, barriers
        Dynamics and stacked barriers.
    settings
        :class:`~cbf_ompl.steering.SteeringSettings`: time step, gains,
        backend, margin, backtracks (default: the defaults).
    max_steps
        Cap on the horizon in steps (default 1000).
    hold_steps
        Held steps in a row that end a trajectory (0-100,000; default 0:
        never, the paper's full horizon).
    hold_progress
        Fall of the target error [m] per step below which a QP-filtered
        step counts as held (>= 0, finite; default 1e-3 m, i.e. 2 cm/s at
        ``dt`` 0.05 s).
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
        barriers: BarrierSet | TimedBarrierSet,
        settings: SteeringSettings | None = None,
        *,
        max_steps: int = 1000,
        hold_steps: int = 0,
        hold_progress: float = HOLD_PROGRESS,
        native: bool = True,
        **overrides: Any,
    ) -> None:
        super().__init__(robot, barriers, settings, native=native, **overrides)
        if not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ParameterError("max_steps", max_steps, "must be a positive integer")
        if isinstance(hold_steps, bool) or not isinstance(hold_steps, (int, np.integer)) or not 0 <= hold_steps <= 100_000:
            raise ParameterError("hold_steps", hold_steps, "must be an integer in [0, 100000]")
        if isinstance(hold_progress, bool) or not isinstance(hold_progress, (int, float, np.floating, np.integer)) \
                or not 0.0 <= float(hold_progress) < math.inf:
            raise ParameterError("hold_progress", hold_progress, "must be a finite number >= 0 [m]")
        self.max_steps = int(max_steps)
        #: Held steps in a row that end a trajectory (0: never; see the class docstring).
        self.hold_steps = int(hold_steps)
        #: Approach [m] below which a QP-filtered step counts as held.
        self.hold_progress = float(hold_progress)

    def steer(
        self,
        starts: FloatArray,
        targets: FloatArray,
        stop: Callable[[], bool] | None = None,
        t0: Any = 0.0,
    ) -> SteeringResult:
        """Steer every ``starts[i]`` towards ``targets[i]``, all in lockstep.

        ``stop`` (e.g. an OMPL ``PlannerTerminationCondition``) is polled before
        every integration step; when it returns True the trajectories still
        running end where they are with :attr:`SteerStatus.INTERRUPTED`.
        ``t0`` is the time of the starts [s], a scalar or one per lane
        (read against moving obstacles; state ``k`` of lane ``i`` is at
        ``t0[i]`` plus its first ``k`` durations, summed in order).
        """
        starts, targets = self._check_pairs(starts, targets)
        times = self.start_times(t0, len(starts))
        if self.core is not None:
            return self._packed(
                self.core.explore(starts, targets, self.max_steps, stop, self.hold_steps, self.hold_progress, times),
                targets,
            )
        plan = self.robot.open_loop(starts, targets, self.dt)
        horizon = np.minimum(plan.steps, self.max_steps)
        held = _HeldRows(self, starts, targets)

        def controller(
            k: int, rows: NDArray[np.int64], qa: FloatArray, ha: FloatArray, grad: GradientTerms, ta: FloatArray
        ) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.bool_]]:
            res = self.filter.filter(qa, plan.control(k, rows), ha, grad, ta)
            held.filtered[rows] = res.used_qp
            return res.u, res.found, res.used_qp

        # Status codes as int8 arrays once (numpy converts an IntEnum per call).
        codes = np.array([SteerStatus.RUNNING, SteerStatus.COMPLETED], dtype=np.int8)

        def finished(k: int, rows: NDArray[np.int64], qn: FloatArray) -> NDArray[np.int8]:
            last = k + 1 >= horizon[rows]
            st = codes[last.view(np.int8)]
            if self.hold_steps > 0:
                st[held.ended(rows, qn) & ~last] = _STALLED
            return st

        return self._run(starts, targets, int(horizon.max()), controller, finished, stop=stop, t0=times)


class _HeldRows:
    """Per-row state of the held-at-a-wall rule (:class:`ExploratorySteering`'s docstring)."""

    def __init__(self, steering: ExploratorySteering, starts: FloatArray, targets: FloatArray) -> None:
        self.robot, self.steps, self.progress = steering.robot, steering.hold_steps, steering.hold_progress
        self.targets = targets
        self.gap = self.robot.target_error(starts, targets)
        self.count = np.zeros(len(starts), dtype=np.int64)
        #: Whether the CBF-QP changed the row's input at the current step.
        self.filtered = np.zeros(len(starts), dtype=np.bool_)

    def ended(self, rows: NDArray[np.int64], qn: FloatArray) -> NDArray[np.bool_]:
        """Count the step that took ``rows`` to ``qn``; True where it made ``steps`` held steps in a row."""
        g = self.robot.target_error(qn, self.targets[rows])
        is_held = self.filtered[rows] & (self.gap[rows] - g < self.progress)
        self.count[rows] = np.where(is_held, self.count[rows] + 1, 0)
        self.gap[rows] = g
        return self.count[rows] >= self.steps
