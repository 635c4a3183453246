"""The problem definition's goal and the space's metric, read as the planner needs them.

CBF-RRT* aims its goal bias and extToGoal at a disc in position, and
measures paths by the reference point's arc length. :func:`goal_disc`
reads the problem definition's goal as such a disc, or says why it cannot;
:func:`metric_problem` says whether OMPL's distance on a state space is the
reference point's Euclidean distance, and how to make it so.

Goals read as a disc:

* ``ob.GoalState`` (and ``ob.GoalStates`` of one state) on a space whose
  distance is the position distance (:func:`~cbf_ompl.ompl_edge.setups.has_position_metric`):
  centre = the state's reference point, radius = the threshold;
* any goal of the :class:`DeclaresPositionDisc` protocol (a
  ``position_disc()`` method returning ``(centre, radius)``, the centre with
  one coordinate per workspace dimension), among them
  :class:`~cbf_ompl.ompl_edge.goal.PositionDiscGoal`: a user's
  ``ob.GoalRegion`` whose ``distanceGoal`` is the reference point's distance
  to a centre can declare itself this way.

Anything else raises :class:`~cbf_ompl.exceptions.ParameterError` on field
``"goal"`` naming the goal's type (the planner logs it and returns
``UNRECOGNIZED_GOAL_TYPE``, as OMPL's planners do for goals they cannot use).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

from ompl import base as ob

from ..exceptions import ParameterError
from ..planning.goal_disc import GoalDisc
from ..robots import Robot
from .setups import has_position_metric
from .space_checks import describe_space

__all__ = [
    "DeclaresPositionDisc",
    "goal_disc",
    "metric_problem",
]

# Index of the SO(2) subspace inside ob.SE2StateSpace.
_SE2_YAW = 1

_HOW = (
    "use an ob.GoalState on a space whose distance is the position distance, "
    "cbf_ompl.ompl_edge.goal.PositionDiscGoal, or a goal with a position_disc() method "
    "returning ((x, y), radius)"
)


@runtime_checkable
class DeclaresPositionDisc(Protocol):
    """A goal that says it is a disc (ball in 3-D) in the reference point's position.

    Its ``position_disc()`` returns ``(centre, radius)``: ``workspace_dim``
    finite coordinates and a finite radius ``>= 0``; the goal's
    ``isSatisfied`` must agree (a state is in the goal when its reference
    point is within ``radius`` of ``centre``).
    """

    def position_disc(self) -> tuple[Sequence[float], float]:
        """``(centre, radius)`` of the goal disc or ball."""
        ...


def metric_problem(space: Any) -> str | None:
    """Why OMPL's distance on ``space`` is not the reference point's Euclidean distance, with the fix; None if it is.

    Only ``ob.SE2StateSpace`` weights are judged (a yaw weight other than 0,
    or a position weight other than 1, is refused with the call that fixes
    it); other spaces have no weights to set (the double integrator's
    ``RealVectorStateSpace(4)`` counts the velocity: there the planner
    reports the objective's cost of its path, see the planner's notes).
    """
    if not isinstance(space, ob.SE2StateSpace):
        return None
    weights = [float(w) for w in space.getSubspaceWeights()]
    if weights[0] == 1.0 and weights[_SE2_YAW] == 0.0:
        return None
    fix = []
    if weights[_SE2_YAW] != 0.0:
        fix.append(f"space.setSubspaceWeight({_SE2_YAW}, 0.0)")
    if weights[0] != 1.0:
        fix.append("space.setSubspaceWeight(0, 1.0)")
    return (
        f"its distance weighs position and yaw by {weights} (OMPL's default yaw weight is 0.5), so OMPL's "
        "path length, cost and goal test count the yaw while CBF-RRT* measures the reference point's arc length; "
        f"call {' and '.join(fix)} before building the planner (as make_geometric_setup does)"
    )


def _disc_of_state(goal: Any, state: Any, si: Any, robot: Robot, name: str) -> GoalDisc:
    space = si.getStateSpace()
    if not has_position_metric(space, robot.workspace_dim):
        why = metric_problem(space) or (
            f"the distance of {describe_space(space)} is not the position distance (it counts every "
            "component), so the threshold is not a disc in position"
        )
        raise ParameterError("goal", name, f"cannot be read as a position disc: {why}; or {_HOW}")
    centre = tuple(float(v) for v in robot.position_ompl(state))
    return _checked(name, centre, float(goal.getThreshold()), robot.workspace_dim)


def _checked(name: str, center: Any, radius: Any, dim: int) -> GoalDisc:
    try:
        c = tuple(float(v) for v in center)
        r = float(radius)
    except (TypeError, ValueError) as e:
        raise ParameterError("goal", name, f"position_disc() must return (centre, radius): {e}") from None
    if len(c) != dim or not all(math.isfinite(v) for v in c):
        raise ParameterError("goal", name, f"the disc centre {list(c)} is not {dim} finite coordinates")
    if not (math.isfinite(r) and r >= 0.0):
        raise ParameterError("goal", name, f"the disc radius (threshold) {r} is not finite and >= 0")
    return GoalDisc(c, r, name)


def goal_disc(goal: Any, si: Any, robot: Robot) -> GoalDisc:
    """The problem definition's goal as a disc in position (see the module docstring).

    Parameters
    ----------
    goal
        ``pdef.getGoal()``.
    si
        The space information (its state space decides whether a
        ``GoalState``'s threshold is a disc in position).
    robot
        Reads the reference point of a goal state.

    Raises
    ------
    ParameterError
        On field ``"goal"`` (value: the goal's type name) for a goal that is
        not a disc in position, or none at all.
    """
    if goal is None:
        raise ParameterError("goal", None, f"the problem definition has no goal; {_HOW}")
    name = type(goal).__name__
    if isinstance(goal, DeclaresPositionDisc):
        if not callable(goal.position_disc):
            why = "its position_disc is not a method; define position_disc() returning (centre, radius)"
            raise ParameterError("goal", name, why)
        try:
            center, radius = goal.position_disc()
        except (TypeError, ValueError) as e:
            raise ParameterError("goal", name, f"position_disc() must return (centre, radius): {e}") from None
        return _checked(name, center, radius, robot.workspace_dim)
    if isinstance(goal, ob.GoalState):
        return _disc_of_state(goal, goal.getState(), si, robot, name)
    if isinstance(goal, ob.GoalStates):
        count = int(goal.getStateCount())
        if count != 1:
            raise ParameterError("goal", name, f"holds {count} states; CBF-RRT* plans to one disc: {_HOW}")
        return _disc_of_state(goal, goal.getState(0), si, robot, name)
    raise ParameterError("goal", name, f"cannot be read as a disc in position; {_HOW}")
