"""The planner's side of OMPL's contract: its arguments, the setup it plans in, solve's time and the objective.

:class:`~cbf_ompl.planning.planner.CBFRRTstar` calls these at construction
and at the start of every ``solve``:

* :func:`check_planner_arguments`: typed errors for arguments of the wrong
  type (a string for ``si``, ``None`` for the scene, ``"false"`` for a
  boolean), before OMPL's binding sees them;
* :func:`check_setup_scene`: a planner whose scene is not the one the setup's
  validity checker was built from is refused (its path would be checked
  against other obstacles, bounds and goal);
* :func:`check_metric`: a space whose distance is not the reference point's
  distance (an SE2 yaw weight) is refused with the call that fixes it;
* :func:`termination_condition`: what ``planner.solve(t)`` (the ``double``
  overload that og.RRTstar accepts) runs with, for every ``t``;
* :func:`ensure_objective`: path length when the problem has no objective,
  as og.RRTstar's ``setup()`` does;
* :func:`first_invalid_state`: where a path to report first fails the
  setup's ``si.isValid`` (skipped for the planner's own checker);
* :func:`refusal_status`: the status (and log line) of a problem the
  planner cannot plan, from its typed error.

See ``docs/ompl-contract.md`` for what this means for a user.
"""

from __future__ import annotations

import logging
import math
import numbers
import time
from typing import Any

import numpy as np
from ompl import base as ob

from ..exceptions import CbfOmplError, ParameterError
from ..geometry.scene import Scene
from ..ompl_edge.problem_goal import metric_problem
from ..ompl_edge.space_checks import describe_space
from .reference_point import check_leading_position
from ..ompl_edge.validity import same_free_space, same_robot, scene_checker_of
from ..robots import Robot
from ..robots.base import check_terminal_connection

__all__ = [
    "TIMED_LIMIT",
    "check_bool",
    "check_dimensions",
    "check_metric",
    "check_planner_arguments",
    "check_setup_scene",
    "ensure_objective",
    "first_invalid_state",
    "own_checker",
    "refusal_status",
    "termination_condition",
]

log = logging.getLogger(__name__)

#: Longest time [s] handed to OMPL's ``timedPlannerTerminationCondition``. It
#: adds the time to ``system_clock::now()`` in int64 nanoseconds, which
#: overflows for t above about 9.2e9 s minus the seconds since 1970 (7.4e9 s
#: in December 2026; checked on the 2.0.1 wheel): the condition is then true
#: at once. Longer times run with the planner's own deadline.
TIMED_LIMIT = 1e9


def check_bool(field: str, value: Any) -> bool:
    """``value`` as a bool: a bool (numpy's too) or the integers 0 and 1; anything else, strings included, is refused.

    Raises
    ------
    ParameterError
        On ``field`` for any other value (``"false"`` and ``"no"`` are not
        booleans: ``bool("false")`` is True).
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)) and value in (0, 1):
        return bool(value)
    raise ParameterError(field, value, "must be True or False (or 0/1); strings are not booleans here")


def check_planner_arguments(si: Any, scene: Any, robot: Any, name: Any) -> None:
    """Type checks of the planner's positional arguments and name.

    Raises
    ------
    ParameterError
        On ``"si"`` for anything but an ``ob.SpaceInformation`` (``oc``'s is
        one), on ``"scene"`` for anything but a
        :class:`~cbf_ompl.geometry.scene.Scene`, on ``"robot"`` for anything
        but a :class:`~cbf_ompl.robots.Robot` (a name such as ``"unicycle"``:
        use ``make_robot``) or one whose ``terminal_connection`` override
        lacks the ``dt`` and ``slower`` keywords
        (:func:`~cbf_ompl.robots.base.check_terminal_connection`) or whose
        workspace dimension is not the scene's (:func:`check_dimensions`), on
        ``"name"`` for a non-string.
    """
    if not isinstance(si, ob.SpaceInformation):
        raise ParameterError("si", si, "must be an ompl SpaceInformation (ss.getSpaceInformation())")
    if not isinstance(scene, Scene):
        raise ParameterError("scene", scene, "must be a cbf_ompl Scene (load_scene(...) or Scene.from_file(...))")
    if not isinstance(robot, Robot):
        hint = " (a robot name: use make_robot(name))" if isinstance(robot, str) else ""
        raise ParameterError("robot", robot, f"must be a cbf_ompl Robot{hint}")
    check_terminal_connection(robot)
    check_dimensions(scene, robot)
    if name is not None and not isinstance(name, str):
        raise ParameterError("name", name, "must be a string or None")


def check_dimensions(scene: Any, robot: Any) -> None:
    """Refuse a robot built for another workspace dimension than the scene's, or whose reference point is not leading.

    Raises
    ------
    ParameterError
        On field ``"robot"`` (value: the robot's name) when
        ``robot.workspace_dim != scene.dim``, naming how to build it for the
        scene, or when ``robot.position(q)`` is not the first
        ``workspace_dim`` state components
        (:func:`~cbf_ompl.planning.reference_point.check_leading_position`).
    """
    dim, want = int(robot.workspace_dim), int(scene.dim)
    if dim != want:
        name = getattr(robot, "name", type(robot).__name__)
        raise ParameterError(
            "robot",
            name,
            f"is built for a {dim}-D workspace but scene {scene.name!r} is {want}-D; "
            f"build it with make_robot({name!r}, dim={want})",
        )
    check_leading_position(robot)


def check_setup_scene(si: Any, scene: Scene) -> None:
    """Refuse a scene whose free space is not that of the setup's own validity checker.

    Only a :class:`~cbf_ompl.ompl_edge.validity.SceneValidityChecker` (the
    setups' checker) names its scene; with a user's own checker nothing is
    refused here, and the planner checks every reported state with
    ``si.isValid`` instead.

    Raises
    ------
    ParameterError
        On field ``"scene"`` when bounds, obstacles, robot radius, inflation
        or map differ from the checker's scene.
    """
    checker = scene_checker_of(si)
    if checker is None or same_free_space(checker.scene, scene):
        return
    theirs = checker.scene
    raise ParameterError(
        "scene",
        scene.name or "<unnamed>",
        f"is not the scene {theirs.name or '<unnamed>'!r} the setup's validity checker was built from "
        f"(bounds {list(scene.bounds)} vs {list(theirs.bounds)}, {len(scene.obstacles)} vs "
        f"{len(theirs.obstacles)} obstacles): build the planner with the setup's scene, "
        "cbf_ompl.ompl_edge.setups.setup_parts(ss).scene",
    )


def check_metric(si: Any) -> None:
    """Refuse a state space whose distance is not the reference point's (see :func:`~cbf_ompl.ompl_edge.problem_goal.metric_problem`).

    Raises
    ------
    ParameterError
        On field ``"state_space"``, with the call that fixes it.
    """
    space = si.getStateSpace()
    why = metric_problem(space)
    if why is not None:
        raise ParameterError("state_space", describe_space(space), why)


def own_checker(si: Any, scene: Scene, robot: Robot) -> bool:
    """Whether ``si``'s validity checker is this scene's and robot's (then reported states need no second check)."""
    checker = scene_checker_of(si)
    return checker is not None and same_robot(checker.robot, robot) and same_free_space(checker.scene, scene)


def first_invalid_state(si: Any, scene: Scene, robot: Robot, path: Any) -> int | None:
    """Index of the first state of ``path`` that ``si.isValid`` rejects; None when all pass.

    None without checking when the setup's checker is this scene's and
    robot's (:func:`own_checker`): the steering already guarantees it.
    """
    if own_checker(si, scene, robot):
        return None
    n = int(path.getStateCount())
    return next((k for k in range(n) if not si.isValid(path.getState(k))), None)


def refusal_status(name: str, error: CbfOmplError) -> Any:
    """The status of a problem the planner refused with ``error`` (logged, never raised into OMPL).

    ``UNRECOGNIZED_GOAL_TYPE`` for an error on field ``"goal"`` (as OMPL's
    planners return for goals they cannot use), ``ABORT`` for any other.
    """
    field = getattr(error, "field", None)
    log.error("%s: %s", name, error)
    status = ob.PlannerStatus.UNRECOGNIZED_GOAL_TYPE if field == "goal" else ob.PlannerStatus.ABORT
    return ob.PlannerStatus(status)


def termination_condition(seconds: Any, max_iterations: int) -> Any:
    """The condition ``planner.solve(seconds)`` runs with.

    * ``0 < t <= TIMED_LIMIT``: OMPL's ``timedPlannerTerminationCondition(t)``
      (og.RRTstar's ``solve(double)`` does the same for t < 1 s; for longer
      times OMPL adds a checking thread, which a Python planner must not
      have, see the OMPL notes);
    * larger finite ``t``: the planner's own deadline (OMPL's overflows);
    * ``inf``: no time limit, only with ``max_iterations`` set;
    * ``t <= 0`` and NaN: a condition that is already true, so nothing is
      planned and, on a fresh tree, the status is ``TIMEOUT``, as og.RRTstar
      returns (checked on the 2.0.1 wheel for -1, 0 and NaN).

    Raises
    ------
    ParameterError
        On field ``"solve_time"`` for a non-number, or for ``inf`` with
        ``max_iterations`` 0 (the run would never end).
    """
    if isinstance(seconds, (bool, np.bool_)) or not isinstance(seconds, numbers.Real):
        raise ParameterError(
            "solve_time", seconds, "must be a time in seconds or an ob.PlannerTerminationCondition"
        )
    t = float(seconds)
    if math.isnan(t) or t <= 0.0:
        log.warning("solve time %r s: nothing is planned (og.RRTstar returns Timeout as well)", t)
        return ob.plannerAlwaysTerminatingCondition()
    if t <= TIMED_LIMIT:
        return ob.timedPlannerTerminationCondition(t)
    if math.isinf(t):
        if max_iterations == 0:
            raise ParameterError(
                "solve_time", t, "no time limit and max_iterations = 0: the run would never end; "
                "give a finite time or set max_iterations"
            )
        return ob.plannerNonTerminatingCondition()
    deadline = time.monotonic() + t
    log.info("solve time %g s exceeds OMPL's timed condition (about 7e9 s): the planner keeps its own deadline", t)
    return ob.PlannerTerminationCondition(lambda: time.monotonic() >= deadline)


def ensure_objective(pdef: Any, si: Any, name: str) -> Any:
    """The problem's objective; path length, installed on ``pdef``, when it has none (as og.RRTstar does)."""
    if pdef.hasOptimizationObjective():
        return pdef.getOptimizationObjective()
    objective = ob.PathLengthOptimizationObjective(si)
    pdef.setOptimizationObjective(objective)
    log.info("%s: no optimization objective specified; defaulting to path length", name)
    return objective
