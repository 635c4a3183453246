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
        x, y = robot.position_ompl(state)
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


def hand_built(scene: Any, robot: Any, checker: Any, goal_xy: tuple[float, float] | None = None) -> Any:
    """A user's own og.SimpleSetup: the robot's space (yaw weight 0), the given checker, start and goal state."""
    space = robot.make_state_space(np.asarray(scene.bounds, dtype=float))
    if isinstance(space, ob.SE2StateSpace):
        space.setSubspaceWeight(1, 0.0)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(checker)
    si = ss.getSpaceInformation()
    start, goal = si.allocState(), si.allocState()
    robot.state_to_ompl(scene.start_state(robot.state_dim), start)
    q = np.zeros(robot.state_dim)
    q[:2] = scene.goal if goal_xy is None else goal_xy
    robot.state_to_ompl(q, goal)
    ss.setStartAndGoalStates(start, goal, scene.goal_radius)
    ss._keep = (space, checker)  # keep the Python objects alive with the setup
    return ss


@pytest.mark.parametrize("robot_name", ["single-integrator", "unicycle"])
def test_a_hand_built_setup_with_more_obstacles_never_gets_an_invalid_state(robot_name: str) -> None:
    """Issue 21 item 2: 135 of 683 states invalid by the setup's checker, status Exact."""
    scene, robot = load_scene("empty"), make_robot(robot_name)
    ss = hand_built(scene, robot, box_checker(scene, robot))
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=400)
    ss.setPlanner(planner)
    seed_ompl(5)
    status = ss.solve(60.0)
    assert status in (ob.PlannerStatus.EXACT_SOLUTION, ob.PlannerStatus.APPROXIMATE_SOLUTION)
    si, path = ss.getSpaceInformation(), ss.getSolutionPath()
    assert all(path_states_valid(si, path))
    if status == ob.PlannerStatus.EXACT_SOLUTION:
        assert ss.getGoal().isSatisfied(path.getState(path.getStateCount() - 1))


def test_a_checker_installed_after_make_geometric_setup_is_honoured_by_cbf_rrtstar() -> None:
    """Issue 21 item 2: 454 of 970 states invalid by si.isValid, path.check() True."""
    scene, robot = load_scene("empty"), make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    ss.setStateValidityChecker(box_checker(scene, robot))
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=400)
    ss.setPlanner(planner)
    seed_ompl(2)
    status = ss.solve(60.0)
    assert status in (ob.PlannerStatus.EXACT_SOLUTION, ob.PlannerStatus.APPROXIMATE_SOLUTION)
    assert all(path_states_valid(ss.getSpaceInformation(), ss.getSolutionPath()))


def test_a_planner_on_another_scene_than_its_setup_is_a_typed_error() -> None:
    """Issue 22 bad #1: CBFRRTstar(ss_paper si, bugtrap, robot) returned an Exact path with 50 unsafe states."""
    robot = make_robot("unicycle")
    ss = make_geometric_setup(load_scene("paper"), robot)
    with pytest.raises(ParameterError) as e:
        CBFRRTstar(ss.getSpaceInformation(), load_scene("bugtrap"), robot)
    assert e.value.field == "scene" and "bugtrap" in str(e.value) and "setup_parts" in str(e.value)
    # The same scene loaded again (another object, the same free space) is fine.
    CBFRRTstar(ss.getSpaceInformation(), load_scene("paper"), robot)


def test_a_checker_of_another_scene_installed_after_construction_aborts_the_solve() -> None:
    robot = make_robot("single-integrator")
    paper, bugtrap = load_scene("paper"), load_scene("bugtrap")
    ss = make_geometric_setup(paper, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), paper, robot, max_iterations=20)
    ss.setPlanner(planner)
    other = SceneValidityChecker(ss.getSpaceInformation(), bugtrap, robot)
    ss.setStateValidityChecker(other)
    assert ss.solve(5.0) == ob.PlannerStatus.ABORT
    assert isinstance(planner.last_error, ParameterError) and planner.last_error.field == "scene"
    assert not ss.getProblemDefinition().hasSolution()


# ---------------------------------------------------------------- item 1: the goal


def set_goal_state(ss: Any, robot: Any, xy: tuple[float, float], radius: float) -> None:
    g = ss.getSpaceInformation().allocState()
    q = np.zeros(robot.state_dim)
    q[:2] = xy
    robot.state_to_ompl(q, g)
    ss.setGoalState(g, radius)


def last_state(path: Any) -> Any:
    return path.getState(path.getStateCount() - 1)


@pytest.mark.parametrize("native", [True, False])
@pytest.mark.parametrize("robot_name", ["single-integrator", "unicycle"])
def test_plans_to_the_problem_definitions_goal_state(robot_name: str, native: bool) -> None:
    """Issue 21 item 1: setGoalState away from the scene's goal gave Exact with isSatisfied(last) False."""
    scene, robot = load_scene("empty"), make_robot(robot_name)
    ss = make_geometric_setup(scene, robot)
    set_goal_state(ss, robot, (8.0, 2.0), 0.5)  # the scene's goal is (9, 9)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=300 if native else 80)
    planner.use_native_loop = native
    ss.setPlanner(planner)
    seed_ompl(4)
    assert solve_exact(ss, planner) == ob.PlannerStatus.EXACT_SOLUTION
    assert planner.native_loop is native
    end = last_state(ss.getSolutionPath())
    assert ss.getGoal().isSatisfied(end)
    assert math.dist(robot.position_ompl(end), (8.0, 2.0)) < 0.5
    assert planner.goal is not None and planner.goal.center == (8.0, 2.0) and planner.goal.source == "GoalState"


def test_plans_to_the_goal_of_a_control_setup() -> None:
    scene, robot = load_scene("empty"), make_robot("unicycle")
    ss = make_control_setup(scene, robot)
    set_goal_state(ss, robot, (2.0, 8.0), 0.6)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=400)
    ss.setPlanner(planner)
    seed_ompl(4)
    assert solve_exact(ss, planner) == ob.PlannerStatus.EXACT_SOLUTION
    assert ss.getGoal().isSatisfied(last_state(ss.getSolutionPath()))


def test_a_position_disc_goal_of_another_centre_is_planned_to() -> None:
    scene, robot = load_scene("empty"), make_robot("double-integrator")
    ss = make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    import dataclasses

    goal = PositionDiscGoal(si, dataclasses.replace(scene, goal=(2.0, 8.0), goal_radius=0.7), robot)
    ss.setGoal(goal)
    planner = CBFRRTstar(si, scene, robot, max_iterations=400)
    ss.setPlanner(planner)
    seed_ompl(6)
    assert solve_exact(ss, planner) == ob.PlannerStatus.EXACT_SOLUTION
    assert planner.goal.center == (2.0, 8.0) and planner.goal.radius == 0.7
    assert goal.isSatisfied(last_state(ss.getSolutionPath()))


class UserDisc(ob.GoalRegion):
    """A user's goal region that declares itself a position disc."""

    def __init__(self, si: Any, robot: Any, center: tuple[float, float], radius: float) -> None:
        super().__init__(si)
        self.robot, self.center = robot, center
        self.setThreshold(radius)

    def distanceGoal(self, state: Any) -> float:  # noqa: N802
        return math.dist(self.robot.position_ompl(state), self.center)

    def position_disc(self) -> tuple[tuple[float, float], float]:
        return self.center, self.getThreshold()


class OpaqueRegion(ob.GoalRegion):
    """A goal region with no position_disc: the planner cannot know its shape."""

    def distanceGoal(self, state: Any) -> float:  # noqa: N802
        return abs(state[0] - 5.0)


def test_a_user_goal_region_with_position_disc_is_read() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    goal = UserDisc(ss.getSpaceInformation(), robot, (8.0, 8.0), 0.5)
    ss.setGoal(goal)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=300)
    ss.setPlanner(planner)
    seed_ompl(1)
    assert solve_exact(ss, planner) == ob.PlannerStatus.EXACT_SOLUTION
    assert goal.isSatisfied(last_state(ss.getSolutionPath()))


def test_a_goal_it_cannot_read_is_a_typed_error_without_an_exception() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    goal = OpaqueRegion(ss.getSpaceInformation())
    goal.setThreshold(0.5)
    ss.setGoal(goal)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=20)
    ss.setPlanner(planner)
    assert ss.solve(5.0) == ob.PlannerStatus.UNRECOGNIZED_GOAL_TYPE
    err = planner.last_error
    assert isinstance(err, ParameterError) and err.field == "goal" and err.value == "OpaqueRegion"
    assert "position_disc" in err.reason and not ss.getProblemDefinition().hasSolution()


def test_a_goal_state_whose_threshold_counts_the_velocity_is_refused() -> None:
    # The double integrator's RealVectorStateSpace(4): a GoalState thresholds position *and* velocity.
    scene, robot = load_scene("empty"), make_robot("double-integrator")
    ss = make_geometric_setup(scene, robot)
    from cbf_ompl.ompl_edge.setups import has_position_metric

    if has_position_metric(ss.getSpaceInformation().getStateSpace()):
        pytest.skip("the double integrator's space has a position metric here")
    set_goal_state(ss, robot, (8.0, 8.0), 0.5)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=20)
    ss.setPlanner(planner)
    assert ss.solve(5.0) == ob.PlannerStatus.UNRECOGNIZED_GOAL_TYPE
    assert planner.last_error.field == "goal" and "position distance" in planner.last_error.reason


class LyingDisc(UserDisc):
    """Claims a disc but satisfies nothing: no exact solution may be reported."""

    def isSatisfied(self, state: Any, *rest: Any) -> bool:  # noqa: N802
        return False


def test_exact_only_when_the_goal_is_satisfied(caplog: pytest.LogCaptureFixture) -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    goal = LyingDisc(ss.getSpaceInformation(), robot, (8.0, 8.0), 0.5)
    ss.setGoal(goal)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=200)
    ss.setPlanner(planner)
    seed_ompl(1)
    with caplog.at_level("WARNING", logger="cbf_ompl.planning.tree_planner"):
        status = ss.solve(30.0)
    assert len(planner.tree_goal_mask().nonzero()[0]) > 0  # the tree did reach the disc
    assert status == ob.PlannerStatus.APPROXIMATE_SOLUTION
    assert not ss.getProblemDefinition().hasExactSolution()
    assert caplog.text.count("does not satisfy the problem definition's goal") == 1  # logged once
    assert planner.statistics()["best_cost"] == math.inf


def test_a_changed_goal_restarts_the_tree_from_its_root() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=300)
    ss.setPlanner(planner)
    seed_ompl(1)
    assert solve_exact(ss, planner) == ob.PlannerStatus.EXACT_SOLUTION
    set_goal_state(ss, robot, (8.0, 2.0), 0.5)
    planner.set_param("max_iterations", 0)
    assert solve_exact(ss, planner) == ob.PlannerStatus.EXACT_SOLUTION
    assert ss.getGoal().isSatisfied(last_state(ss.getSolutionPath()))
    np.testing.assert_array_equal(planner.tree_states()[0], scene.start_state(2))


# ---------------------------------------------------------------- item 4: solve(double)


def fresh(robot_name: str = "single-integrator", **params: Any) -> tuple[Any, CBFRRTstar]:
    scene, robot = load_scene("empty"), make_robot(robot_name)
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, **params)
    ss.setPlanner(planner)
    ss.setup()
    return ss, planner


def test_solve_with_a_time_works_like_og_rrtstars() -> None:
    """Issue 21 item 4: planner.solve(1.0) returned Crash (TypeError: 'float' object is not callable)."""
    ss, planner = fresh()
    status = planner.solve(0.5)
    assert status == ob.PlannerStatus.EXACT_SOLUTION and planner.iterations > 0


@pytest.mark.parametrize("seconds", [-1.0, 0.0, math.nan])
def test_a_time_that_allows_nothing_is_timeout_as_for_og_rrtstar(seconds: float) -> None:
    """Issue 22 bad #4: -1 and nan gave an approximate solution after 0 iterations; og.RRTstar: Timeout."""
    ss, planner = fresh()
    assert planner.solve(seconds) == ob.PlannerStatus.TIMEOUT
    rrt_ss = make_geometric_setup(load_scene("empty"), make_robot("single-integrator"))
    rrt = og.RRTstar(rrt_ss.getSpaceInformation())
    rrt_ss.setPlanner(rrt)
    rrt_ss.setup()
    assert rrt.solve(seconds) == ob.PlannerStatus.TIMEOUT  # what we match, on this wheel
    ss2, planner2 = fresh()
    assert ss2.solve(seconds) == ob.PlannerStatus.TIMEOUT
    assert not ss.getProblemDefinition().hasSolution() and planner.iterations == 0


@pytest.mark.parametrize("seconds", [1e10, 1e300])
def test_a_time_beyond_ompls_timed_condition_runs(seconds: float) -> None:
    """Issue 22 bad #4: OMPL's timed condition is true at once for t >= ~7e9 s (int64 ns since 1970)."""
    assert ob.timedPlannerTerminationCondition(seconds)()  # the OMPL fact the overload works around
    ss, planner = fresh(max_iterations=60)
    assert planner.solve(seconds) == ob.PlannerStatus.EXACT_SOLUTION or planner.iterations == 60
    assert planner.iterations == 60


def test_no_time_limit_needs_an_iteration_limit() -> None:
    ss, planner = fresh()
    with pytest.raises(ParameterError) as e:
        planner.solve(math.inf)
    assert e.value.field == "solve_time" and "max_iterations" in e.value.reason
    planner.set_param("max_iterations", 40)
    planner.solve(math.inf)
    assert planner.iterations == 40
    with pytest.raises(ParameterError):
        planner.solve("1.0")


# ---------------------------------------------------------------- item 5 and 6: objective and cost


def test_path_length_is_installed_when_the_problem_has_no_objective() -> None:
    """Issue 21 item 5: og.RRTstar installs path length in setup(); we installed nothing."""
    scene, robot = load_scene("empty"), make_robot("unicycle")
    ss = hand_built(scene, robot, scene.validity_checker(robot))
    assert not ss.getProblemDefinition().hasOptimizationObjective()
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=200)
    ss.setPlanner(planner)
    seed_ompl(1)
    assert ss.solve(30.0) == ob.PlannerStatus.EXACT_SOLUTION
    pdef = ss.getProblemDefinition()
    assert pdef.hasOptimizationObjective()
    assert isinstance(pdef.getOptimizationObjective(), ob.PathLengthOptimizationObjective)


@pytest.mark.parametrize("robot_name", ["single-integrator", "unicycle", "double-integrator"])
def test_the_reported_cost_is_the_objectives_cost_of_the_returned_path(robot_name: str) -> None:
    """Issue 21 items 6/7: best_cost must be what OMPL's objective says of the path we return."""
    ss, planner = fresh(robot_name, max_iterations=300)
    seed_ompl(2)
    assert solve_exact(ss, planner) == ob.PlannerStatus.EXACT_SOLUTION
    obj = ss.getProblemDefinition().getOptimizationObjective()
    cost = ss.getSolutionPath().cost(obj).value()
    stats = planner.statistics()
    assert stats["best_cost"] == cost
    from cbf_ompl.ompl_edge.setups import has_position_metric

    if has_position_metric(ss.getSpaceInformation().getStateSpace()):
        assert stats["tree_cost"] == pytest.approx(cost, rel=1e-9)
    else:  # a RealVectorStateSpace(4) distance counts the velocity too
        assert stats["tree_cost"] < cost


def test_an_se2_space_with_a_yaw_weight_is_refused_with_the_fix() -> None:
    """Issue 21 item 6: SE2 yaw weight 0.5 gave best_cost 11.39 with path.length() 45.2, and Exact."""
    scene, robot = load_scene("empty"), make_robot("unicycle")
    space = ob.SE2StateSpace()  # OMPL's default weights [1, 0.5] (the unicycle's own space has [1, 0])
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0.0)
    bounds.setHigh(10.0)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    with pytest.raises(ParameterError) as e:
        CBFRRTstar(si, scene, robot)
    assert e.value.field == "state_space" and "space.setSubspaceWeight(1, 0.0)" in e.value.reason
    space.setSubspaceWeight(1, 0.0)
    CBFRRTstar(si, scene, robot)


def test_a_yaw_weight_set_after_construction_aborts_the_solve() -> None:
    scene, robot = load_scene("empty"), make_robot("unicycle")
    ss = hand_built(scene, robot, scene.validity_checker(robot))
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=50)
    ss.setPlanner(planner)
    ss.getSpaceInformation().getStateSpace().setSubspaceWeight(1, 0.5)
    assert ss.solve(5.0) == ob.PlannerStatus.ABORT
    assert planner.last_error.field == "state_space"


# ---------------------------------------------------------------- item 14 / issue 22: parameters and arguments


def test_string_values_are_parsed_by_the_parameters_type() -> None:
    """Issue 21 item 14: set_param("range", "0.8"), OMPL's own form, was refused."""
    _, planner = fresh()
    planner.set_param("range", "0.8")
    planner.set_param("exact_max_steps", "150")
    planner.set_param("path_shortcut", "1")
    planner.set_param("goal_any_vertex", "true")
    planner.set_param("qp_backend", " daqp ")
    assert planner.range == 0.8 and planner.exact_max_steps == 150
    assert planner.path_shortcut is True and planner.goal_any_vertex is True
    for key, text in (("range", "abc"), ("range", "-1"), ("exact_max_steps", "1.5"), ("path_shortcut", "yes")):
        with pytest.raises(ParameterError) as e:
            planner.set_param(key, text)
        assert e.value.field == key and e.value.value == text


def test_params_is_ompls_string_interface() -> None:
    _, planner = fresh()
    params = planner.params()
    assert params.setParam("range", "0.9") and planner.range == 0.9
    assert not params.setParam("range", "nope") and planner.range == 0.9
    assert not params.setParam("no_such", "1")
    assert params.getParam("range") == "0.9" and params.getParam("path_shortcut") == "1"
    assert params.hasParam("rewire_factor") and "range" in params.getParamNames()
    assert params.getParams()["max_iterations"] == "0"


def test_the_keyword_api_takes_typed_values_only() -> None:
    """Issue 22 bad #10: adaptive="false", rewire="no" were accepted as True."""
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    si = make_geometric_setup(scene, robot).getSpaceInformation()
    for kwargs, field in (({"adaptive": "false"}, "adaptive"), ({"rewire": "no"}, "rewire"),
                          ({"path_shortcut": "true"}, "path_shortcut"), ({"range": "0.8"}, "range")):
        with pytest.raises(ParameterError) as e:
            CBFRRTstar(si, scene, robot, **kwargs)
        assert e.value.field == field
    planner = CBFRRTstar(si, scene, robot, adaptive=np.bool_(False), rewire=1)
    assert planner.adaptive is False and planner.rewire is True
    with pytest.raises(ParameterError):
        planner.range = "0.8"  # properties and setX are the typed API too
    with pytest.raises(ParameterError):
        planner.setRange("0.8")


@pytest.mark.parametrize(
    ("args", "field"),
    [(("si", "SCENE", "ROBOT"), "si"), (("SI", None, "ROBOT"), "scene"), (("SI", "SCENE", "unicycle"), "robot")],
)
def test_wrong_argument_types_are_typed_errors(args: tuple[Any, ...], field: str) -> None:
    """Issue 22 weak: nanobind's bare TypeError and AttributeErrors named no argument."""
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    si = make_geometric_setup(scene, robot).getSpaceInformation()
    real = {"SI": si, "SCENE": scene, "ROBOT": robot}
    with pytest.raises(ParameterError) as e:
        CBFRRTstar(*[real.get(a, a) if isinstance(a, str) else a for a in args])
    assert e.value.field == field


def test_plan_prints_the_kl_value_as_an_estimate() -> None:
    """Issue 21 item 14: ``plan`` printed ``KL=-0.000239``, a Monte-Carlo estimate shown as a divergence."""
    from cbf_ompl.app.cli_commands import _cem_text

    cem = {"iterations": 4, "converged": False, "density_converged_vertices": None, "kl": -0.000239}
    text = _cem_text(cem)
    assert "KL=" not in text and "KL estimate=-0.000239 (below 0 is estimation noise" in text
    assert _cem_text({**cem, "kl": 0.06}).endswith("KL estimate=0.06")


def test_solution_vertex_skips_goal_vertices_the_setup_rejected() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    goal = LyingDisc(ss.getSpaceInformation(), robot, (8.0, 8.0), 0.5)
    ss.setGoal(goal)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=150)
    ss.setPlanner(planner)
    seed_ompl(1)
    ss.solve(30.0)
    v = planner.solution_vertex()
    assert v >= 0 and not planner.tree_goal_mask()[v]  # every goal vertex was rejected
    assert planner.best_goal_vertex() == -1 and planner.best_cost == math.inf


def test_a_benchmark_with_a_goal_the_planner_cannot_read_records_every_run(tmp_path: Any, monkeypatch: Any) -> None:
    """The typed goal error stays inside solve: OMPL's Benchmark records the runs instead of aborting."""
    from ompl import tools as ot

    monkeypatch.chdir(tmp_path)
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    goal = OpaqueRegion(ss.getSpaceInformation())
    goal.setThreshold(0.5)
    ss.setGoal(goal)
    b = ot.Benchmark(ss, "opaque-goal")
    b.addPlannerAllocator(lambda si_: CBFRRTstar(si_, scene, robot))
    b.benchmark(ot.Request(maxTime=0.2, maxMem=4096.0, runCount=2, displayProgress=False, saveConsoleOutput=False))
    (planner,) = b.getRecordedExperimentData().planners
    assert len(planner.runs) == 2
    assert all(run["solved BOOLEAN"] == "0" for run in planner.runs)
    assert {run["status ENUM"] for run in planner.runs} == {str(int(ob.PlannerStatus(ob.PlannerStatus.UNRECOGNIZED_GOAL_TYPE)))}


def test_a_setup_and_planner_leave_no_reference_cycle_through_cpp() -> None:
    """The validator sees si through the setup's SpaceInformationRef (held weakly); holding si itself leaked
    every setup until exit (nanobind's "leaked instances" report, which broke the bench's last line)."""
    import subprocess
    import sys

    code = (
        "from ompl import util as ou; ou.setLogLevel(ou.LOG_WARN)\n"
        "import cbf_ompl\n"
        "def main():\n"
        "    scene, robot = cbf_ompl.load_scene('empty'), cbf_ompl.make_robot('single-integrator')\n"
        "    ss = cbf_ompl.make_geometric_setup(scene, robot)\n"
        "    p = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=30)\n"
        "    ss.setPlanner(p); ss.solve(5.0)\n"
        "main()\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "leaked" not in proc.stderr, proc.stderr[:2000]
