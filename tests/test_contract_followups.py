"""Follow-ups of OMPL's contract (issue 21): simplification, the exact baseline, spaces, start in goal, signatures.

Each test reproduces a case left open after the contract work: runs are
short (iteration bounded) on the ``empty`` and ``paper`` scenes.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og
from ompl import util as ou

from cbf_ompl import CBFRRTstar, ParameterError, load_scene, make_robot
from cbf_ompl.ompl_edge.setups import make_control_setup, make_geometric_setup, make_state_space, seed_ompl
from cbf_ompl.ompl_edge.simplify import planner_path
from cbf_ompl.planning.exact_planner import ExactCLFCBFQP
from cbf_ompl.robots import SingleIntegrator
from cbf_ompl.steering import ExactSteering

from test_ompl_contract import LyingDisc, OpaqueRegion, box_checker, hand_built, path_states_valid, set_goal_state

ou.setLogLevel(ou.LOG_ERROR)


def last_state(path: Any) -> Any:
    return path.getState(path.getStateCount() - 1)


# ---------------------------------------------------------------- 1: simplification starts where the report does


def test_planner_path_never_starts_from_a_goal_vertex_the_setup_rejected() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    ss.setGoal(LyingDisc(ss.getSpaceInformation(), robot, (8.0, 8.0), 0.5))
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=150)
    ss.setPlanner(planner)
    seed_ompl(1)
    ss.solve(30.0)
    assert planner.tree_goal_mask().any()  # there are goal leaves, all rejected
    v = planner.solution_vertex()
    path = planner_path(planner)
    assert path is not None and not planner.tree_goal_mask()[v]
    np.testing.assert_array_equal(path.vertices[-1], planner.tree_states()[v])


def test_solution_vertex_checks_goal_vertices_no_report_has_checked() -> None:
    """A report checks at most 16 goal vertices: the rest must be checked before one is chosen."""
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    ss.setGoal(LyingDisc(ss.getSpaceInformation(), robot, (8.0, 8.0), 0.5))
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=150)
    ss.setPlanner(planner)
    seed_ompl(1)
    ss.solve(30.0)
    planner._rejected.clear()  # as if no report had checked any goal vertex yet
    v = planner.solution_vertex()
    assert v >= 0 and not planner.tree_goal_mask()[v]
    states = planner.solution_states()
    assert states is not None
    np.testing.assert_array_equal(states[-1], planner.tree_states()[v])


def test_planner_path_aims_at_the_problem_definitions_goal_not_the_scenes() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    # A small tree in which the two goals pick different nearest vertices: the
    # first such seed, so that a change of the random stream keeps the test.
    for seed in range(1, 33):
        ss = make_geometric_setup(scene, robot)
        set_goal_state(ss, robot, (1.0, 9.0), 0.2)  # the scene's goal is (9, 9)
        planner = CBFRRTstar(
            ss.getSpaceInformation(), scene, robot, max_iterations=8, goal_bias=0.0, ext_to_goal="adaptive", range=0.5
        )
        ss.setPlanner(planner)
        seed_ompl(seed)
        ss.solve(30.0)
        assert not planner.tree_goal_mask().any()
        states = planner.tree_states()
        to_goal = np.hypot(*(states[:, :2] - (1.0, 9.0)).T)
        to_scene_goal = np.hypot(*(states[:, :2] - np.asarray(scene.goal)).T)
        if int(np.argmin(to_goal)) != int(np.argmin(to_scene_goal)):
            break
    else:
        pytest.fail("no seed in 1..32 makes the two goals pick different vertices")
    path = planner_path(planner)
    assert path is not None
    np.testing.assert_array_equal(path.vertices[-1], states[int(np.argmin(to_goal))])


# ---------------------------------------------------------------- 2: the exact CLF-CBF-QP baseline


def exact_solve(ss: Any, scene: Any, robot: Any) -> tuple[Any, ExactCLFCBFQP]:
    planner = ExactCLFCBFQP(ss.getSpaceInformation(), scene, robot)
    ss.setPlanner(planner)
    return ss.solve(10.0), planner


@pytest.mark.parametrize("robot_name", ["single-integrator", "unicycle"])
def test_the_exact_baseline_plans_to_the_problem_definitions_goal(robot_name: str) -> None:
    scene, robot = load_scene("empty"), make_robot(robot_name)
    ss = make_geometric_setup(scene, robot)
    set_goal_state(ss, robot, (8.0, 2.0), 0.5)
    status, planner = exact_solve(ss, scene, robot)
    assert status == ob.PlannerStatus.EXACT_SOLUTION
    end = last_state(ss.getSolutionPath())
    assert ss.getGoal().isSatisfied(end) and math.dist(robot.position_ompl(end), (8.0, 2.0)) <= 0.5
    assert planner.goal is not None and planner.goal.center == (8.0, 2.0)


def test_the_exact_baseline_honours_the_setups_checker() -> None:
    """Its straight run to the goal crosses a box only the user's checker forbids: never Exact, never invalid."""
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = hand_built(scene, robot, box_checker(scene, robot))
    status, _ = exact_solve(ss, scene, robot)
    assert status == ob.PlannerStatus.APPROXIMATE_SOLUTION
    path = ss.getSolutionPath()
    assert path.getStateCount() >= 1 and all(path_states_valid(ss.getSpaceInformation(), path))


def test_the_exact_baseline_is_exact_only_when_the_goal_is_satisfied() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    ss.setGoal(LyingDisc(ss.getSpaceInformation(), robot, (8.0, 8.0), 0.5))
    status, planner = exact_solve(ss, scene, robot)
    assert status == ob.PlannerStatus.APPROXIMATE_SOLUTION
    assert planner.best_cost == math.inf


def test_the_exact_baseline_reports_a_goal_it_cannot_read() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    ss.setGoal(OpaqueRegion(ss.getSpaceInformation()))
    status, planner = exact_solve(ss, scene, robot)
    assert status == ob.PlannerStatus.UNRECOGNIZED_GOAL_TYPE
    assert isinstance(planner.last_error, ParameterError) and planner.last_error.field == "goal"


# ---------------------------------------------------------------- 3: the unicycle's own space


def test_the_unicycles_own_space_measures_position_only() -> None:
    scene, robot = load_scene("empty"), make_robot("unicycle")
    space = robot.make_state_space(np.asarray(scene.bounds, dtype=float))
    assert list(space.getSubspaceWeights()) == [1.0, 0.0]
    assert list(make_state_space(scene, robot).getSubspaceWeights()) == [1.0, 0.0]
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(scene.validity_checker(robot))
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot)  # no setSubspaceWeight needed
    assert planner.getName() == "CBFRRTstar"


# ---------------------------------------------------------------- 4: a start inside the goal


def in_goal_scene() -> Any:
    """``paper`` with a goal disc of radius 17 m: the start is inside it (the issue's TOML)."""
    scene = dataclasses.replace(load_scene("paper"), goal_radius=17.0)
    start = np.asarray(scene.start, dtype=float)[:2]
    assert math.dist(start, scene.goal) < 17.0
    return scene


VARIANTS = {
    "cbf-rrt": {"rewire": False},
    "cbf-rrtstar": {},
    "adaptive": {"adaptive": True},
}


@pytest.mark.parametrize("native", [True, False])
@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_a_start_inside_the_goal_is_the_one_state_solution(variant: str, native: bool) -> None:
    """With goal_any_vertex False a start in the goal gave a 19.41 m path (og.RRTstar: 0.48 m)."""
    scene, robot = in_goal_scene(), make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=30, **VARIANTS[variant])
    planner.use_native_loop = native
    ss.setPlanner(planner)
    seed_ompl(2)
    assert ss.solve(30.0) == ob.PlannerStatus.EXACT_SOLUTION
    path = ss.getSolutionPath()
    assert path.getStateCount() == 1 and path.check() and path.length() == 0.0
    assert ss.getGoal().isSatisfied(path.getState(0))
    assert planner.best_cost == 0.0 and planner.reported_cost == 0.0
    assert planner.first_solution_time is not None


def test_a_start_inside_the_goal_is_the_one_state_control_solution() -> None:
    scene, robot = in_goal_scene(), make_robot("unicycle")
    ss = make_control_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=30)
    ss.setPlanner(planner)
    seed_ompl(2)
    assert ss.solve(30.0) == ob.PlannerStatus.EXACT_SOLUTION
    path = ss.getSolutionPath()
    assert isinstance(path, oc.PathControl)
    assert path.getStateCount() == 1 and path.getControlCount() == 0 and path.check()
    assert planner.best_cost == 0.0


def test_a_start_inside_the_goal_is_exact_at_once() -> None:
    """Reported on the first slice: an exact-solution termination condition stops the run right away."""
    scene, robot = in_goal_scene(), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot)
    ss.setPlanner(planner)
    seed_ompl(2)
    pdef = ss.getProblemDefinition()
    ptc = ob.plannerOrTerminationCondition(
        ob.timedPlannerTerminationCondition(30.0), ob.exactSolnPlannerTerminationCondition(pdef)
    )
    assert ss.solve(ptc) == ob.PlannerStatus.EXACT_SOLUTION
    assert ss.getSolutionPath().getStateCount() == 1


# ---------------------------------------------------------------- 5: a user robot's terminal_connection


class OldConnection(SingleIntegrator):
    """A user robot written against the two-argument terminal_connection."""

    def terminal_connection(self, q: Any, target: Any) -> Any:  # type: ignore[override]
        return super().terminal_connection(q, target)


class KwargsConnection(SingleIntegrator):
    def terminal_connection(self, q: Any, target: Any, **kwargs: Any) -> Any:  # type: ignore[override]
        return super().terminal_connection(q, target, **kwargs)


def test_an_old_terminal_connection_signature_is_a_typed_error_at_construction() -> None:
    scene, robot = load_scene("empty"), OldConnection()
    ss = make_geometric_setup(scene, robot)
    with pytest.raises(ParameterError) as e:
        CBFRRTstar(ss.getSpaceInformation(), scene, robot)
    assert e.value.field == "robot" and e.value.value == "OldConnection"
    assert "dt, slower" in e.value.reason and "terminal_connection(self, q, target, dt=0.05, slower=0)" in e.value.reason
    with pytest.raises(ParameterError):
        ExactSteering(robot, scene.barriers())


def test_a_terminal_connection_taking_kwargs_is_accepted() -> None:
    scene, robot = load_scene("empty"), KwargsConnection()
    ss = make_geometric_setup(scene, robot)
    CBFRRTstar(ss.getSpaceInformation(), scene, robot)
    ExactSteering(robot, scene.barriers())


# ---------------------------------------------------------------- 6: the control duration, before planning


def test_a_minimum_control_duration_above_one_step_aborts_before_planning() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_control_setup(scene, robot)
    ss.getSpaceInformation().setMinMaxControlDuration(2, 10)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=200)
    ss.setPlanner(planner)
    seed_ompl(1)
    assert ss.solve(10.0) == ob.PlannerStatus.ABORT
    assert isinstance(planner.last_error, ParameterError) and planner.last_error.field == "control duration"
    assert "setMinMaxControlDuration(1" in planner.last_error.reason
    assert planner.iterations == 0 and not ss.getProblemDefinition().hasSolution()


def test_the_exact_baseline_refuses_a_start_the_setups_checker_rejects() -> None:
    """OMPL's nextStart() skips a start si.isValid rejects (so the baseline's cut never leaves zero states)."""
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = hand_built(scene, robot, box_checker(scene, robot, box=(0.5, 1.5, 0.5, 1.5)))  # the start is (1, 1)
    status, _ = exact_solve(ss, scene, robot)
    assert status == ob.PlannerStatus.INVALID_START
    assert not ss.getProblemDefinition().hasSolution()
