"""OMPL's contract (issue 21, planner side; issue 22 bad #1, #4, #10): goal, checkers, solve(double), objective, cost.

Each test reproduces a case from the issues; runs are short (iteration
bounded or stopped at the first exact solution) on the ``empty`` scene.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og
from ompl import util as ou

from cbf_ompl import CBFRRTstar, ParameterError, load_scene, make_robot
from cbf_ompl.ompl_edge.goal import PositionDiscGoal
from cbf_ompl.ompl_edge.setups import make_control_setup, make_geometric_setup, seed_ompl, setup_parts
from cbf_ompl.ompl_edge.validity import SceneValidityChecker, scene_checker_of

ou.setLogLevel(ou.LOG_ERROR)

# A box the user's checker forbids in addition to the scene (the ``empty``
# scene's straight start-goal line crosses it).
BOX = (4.0, 6.0, 4.0, 6.0)


def box_checker(scene: Any, robot: Any, box: tuple[float, float, float, float] = BOX) -> Any:
    """The scene's checker plus one forbidden box, as a plain function (what a user writes)."""
    base = scene.validity_checker(robot)
    x_lo, x_hi, y_lo, y_hi = box

    def valid(state: Any) -> bool:
        x, y = robot.xy_from_ompl(state)
        return base(state) and not (x_lo <= x <= x_hi and y_lo <= y <= y_hi)

    return valid


def path_states_valid(si: Any, path: Any) -> list[bool]:
    return [bool(si.isValid(path.getState(i))) for i in range(path.getStateCount())]


def solve_exact(ss: Any, planner: Any, seconds: float = 20.0) -> Any:
    """Solve until the first exact solution (or ``seconds``)."""
    pdef = ss.getProblemDefinition()
    ptc = ob.plannerOrTerminationCondition(
        ob.timedPlannerTerminationCondition(seconds), ob.exactSolnPlannerTerminationCondition(pdef)
    )
    return ss.solve(ptc)


# ---------------------------------------------------------------- item 2: the checkers


def test_the_setups_install_a_checker_that_names_its_scene() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    checker = scene_checker_of(ss.getSpaceInformation())
    assert isinstance(checker, SceneValidityChecker)
    assert checker is setup_parts(ss).validity_checker and checker.scene is scene
    ss.setStateValidityChecker(box_checker(scene, robot))
    assert scene_checker_of(ss.getSpaceInformation()) is None


@pytest.mark.parametrize("robot_name", ["single-integrator", "unicycle"])
def test_stock_rrtstar_honours_a_checker_installed_after_the_setup(robot_name: str) -> None:
    """Issue 21 item 2: og.RRTstar on our setup with one more forbidden box got 4 of 8 states invalid."""
    scene, robot = load_scene("empty"), make_robot(robot_name)
    ss = make_geometric_setup(scene, robot)
    valid = box_checker(scene, robot)
    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    seed_ompl(3)
    planner = og.RRTstar(si)
    ss.setPlanner(planner)
    assert solve_exact(ss, planner, 5.0) == ob.PlannerStatus.EXACT_SOLUTION
    path = ss.getSolutionPath()
    assert all(path_states_valid(si, path))
    # The user's checker is a black box: segments are checked at the
    # space's resolution, as OMPL's own discrete validator does.
    assert path.check()


def test_the_motion_validator_rejects_a_motion_through_the_users_box_only_with_the_users_checker() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    ss.setup()
    si = ss.getSpaceInformation()
    a, b = si.allocState(), si.allocState()
    a[0], a[1], b[0], b[1] = 3.0, 3.0, 7.0, 7.0  # both ends outside the box, the segment through it
    assert si.checkMotion(a, b)
    ss.setStateValidityChecker(box_checker(scene, robot))
    assert si.isValid(a) and si.isValid(b)
    assert not si.checkMotion(a, b)
    # A checker of the same scene installed again is the fast path once more.
    ss.setStateValidityChecker(SceneValidityChecker(si, scene, robot))
    assert si.checkMotion(a, b)
