"""How the planner reads and writes OMPL states: :class:`PlannerStateIO`.

A static scene's setup plans in the robot's own state space; a moving
scene's in ``ob.SpaceTimeStateSpace(robot space, v_max)``
(:mod:`cbf_ompl.ompl_edge.spacetime`), whose component 0 is the robot's
state and component 1 the time. The planner's core and its numpy side only
ever see the robot's state vector; this is the one place that knows which
of the two layouts the setup has. Times written into space-time states are
the tree's times (the sequential sums of the step durations from the start
at t = 0), so the setup's validity checker and motion validator ask about
each state at the time the core planned it for.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..native import _core
from ..ompl_edge.spacetime import StateReader, is_space_time, write_state
from ..robots import Robot

__all__ = ["PlannerStateIO", "planner_handles_time"]


def planner_handles_time() -> bool:
    """Whether :class:`~cbf_ompl.planning.planner.CBFRRTstar` plans moving scenes.

    True when the native core steers and gates in time
    (``NativeScene2D/3D.point_free_at``) and its tree carries arrival times
    (``_core.Tree.times``); a core built without them (an old build left in
    place) makes the planner refuse moving scenes rather than plan them as
    if they stood still.
    """
    scenes_in_time = all(hasattr(getattr(_core, n, None), "point_free_at") for n in ("NativeScene2D", "NativeScene3D"))
    return scenes_in_time and hasattr(getattr(_core, "Tree", None), "times")


class PlannerStateIO:
    """Reads and writes the robot's state in the setup's states (plain or space-time).

    Parameters
    ----------
    si
        The planner's space information.
    robot
        The robot whose state vector is read and written.
    """

    def __init__(self, si: Any, robot: Robot) -> None:
        self.robot = robot
        space = si.getStateSpace()
        self.space_time = bool(is_space_time(space))
        self._reader = StateReader(space) if self.space_time else None

    def read(self, state: Any) -> NDArray[np.float64]:
        """The robot's state vector of an OMPL state (its time, if any, is dropped)."""
        if self._reader is None:
            return self.robot.state_from_ompl(state)
        q, _ = self._reader.read(self.robot, state)
        return q

    def write(self, q: Any, state: Any, t: float = 0.0) -> None:
        """Write ``q`` (and in a space-time state the time ``t`` [s]) into ``state``."""
        if self.space_time:
            write_state(self.robot, q, t, state)
        else:
            self.robot.state_to_ompl(np.asarray(q, dtype=float), state)
