"""A planner or propagator on a user's own spaces: every mismatch with the robot or scene is a typed error."""

from __future__ import annotations

from typing import Any

import pytest
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og

from cbf_ompl.exceptions import ParameterError
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.ompl_edge.propagator import CbfQpPropagator
from cbf_ompl.robots import make_robot
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.ompl_edge.setups import make_control_setup, make_geometric_setup
from cbf_ompl.ompl_edge.space_checks import check_space_information, describe_space

PAPER = load_scene("paper")  # bounds [[-1, 16], [-1, 16]]


def _real_vector(dim: int, bounds: list[tuple[float, float]]) -> Any:
    space = ob.RealVectorStateSpace(dim)
    b = ob.RealVectorBounds(dim)
    for i, (lo, hi) in enumerate(bounds):
        b.setLow(i, lo)
        b.setHigh(i, hi)
    space.setBounds(b)
    return space


def _compound(parts: list[list[tuple[float, float]]], weights: tuple[float, ...] = (1.0, 0.0)) -> Any:
    space = ob.CompoundStateSpace()
    for bounds, weight in zip(parts, weights):
        space.addSubspace(_real_vector(len(bounds), bounds), weight)
    return space


def _se2(lo: float = -1.0, hi: float = 16.0) -> Any:
    space = ob.SE2StateSpace()
    b = ob.RealVectorBounds(2)
    b.setLow(lo)
    b.setHigh(hi)
    space.setBounds(b)
    # OMPL's distance = the reference point's, which the planner requires (issue 21).
    space.setSubspaceWeight(1, 0.0)
    return space


def _control_si(space: Any, low: list[float], high: list[float]) -> Any:
    cspace = oc.RealVectorControlSpace(space, len(low))
    b = ob.RealVectorBounds(len(low))
    for i, (lo, hi) in enumerate(zip(low, high)):
        b.setLow(i, lo)
        b.setHigh(i, hi)
    cspace.setBounds(b)
    si = oc.SpaceInformation(space, cspace)
    si._keep = (space, cspace)  # type: ignore[attr-defined] - keep the spaces alive with si
    return si


SQUARE = [(-1.0, 16.0), (-1.0, 16.0)]
STATE_CASES = [
    ("unicycle-on-R2", "unicycle", lambda: _real_vector(2, SQUARE),
     "unicycle needs an SE2StateSpace (state of 3 components), got RealVectorStateSpace(2)"),
    ("unicycle-on-R3", "unicycle", lambda: _real_vector(3, [*SQUARE, (-4.0, 4.0)]), "got RealVectorStateSpace(3)"),
    ("single-integrator-on-SE2", "single-integrator", _se2,
     "single-integrator needs an RealVectorStateSpace(2) (state of 2 components), got SE2StateSpace"),
    ("double-integrator-on-R2", "double-integrator", lambda: _real_vector(2, SQUARE),
     "double-integrator needs an CompoundStateSpace(RealVectorStateSpace(2), RealVectorStateSpace(2))"),
    # The former space: its distance counted the velocity (issue 21, item 7).
    ("double-integrator-on-R4", "double-integrator", lambda: _real_vector(4, [*SQUARE, (-1.0, 1.0), (-1.0, 1.0)]),
     "got RealVectorStateSpace(4)"),
    ("unicycle-other-bounds", "unicycle", lambda: _se2(0.0, 10.0),
     "x bounds [0, 10] do not contain the [-1, 16] of scene 'paper'"),
    ("single-integrator-other-y-bounds", "single-integrator", lambda: _real_vector(2, [(-1.0, 16.0), (-1.0, 12.0)]),
     "y bounds [-1, 12] do not contain the [-1, 16] of scene 'paper'"),
    ("double-integrator-other-velocity-bounds", "double-integrator",
     lambda: _compound([SQUARE, [(-0.5, 0.5), (-1.0, 1.0)]]),
     "state[2] bounds [-0.5, 0.5] do not contain the [-1, 1] of the DoubleIntegrator("),
]


@pytest.mark.parametrize(("case", "robot", "space", "needle"), STATE_CASES, ids=[c[0] for c in STATE_CASES])
def test_planner_refuses_a_state_space_that_does_not_fit(case: str, robot: str, space: Any, needle: str) -> None:
    si = ob.SpaceInformation(space())
    with pytest.raises(ParameterError) as info:
        CBFRRTstar(si, PAPER, make_robot(robot))
    assert info.value.field == "state_space"
    assert needle in str(info.value), str(info.value)


@pytest.mark.parametrize(("case", "robot", "space", "needle"), STATE_CASES, ids=[c[0] for c in STATE_CASES])
def test_propagator_refuses_a_state_space_that_does_not_fit(case: str, robot: str, space: Any, needle: str) -> None:
    with pytest.raises(ParameterError, match=None) as info:
        CbfQpPropagator(PAPER, make_robot(robot), state_space=space())
    assert needle in str(info.value)


CONTROL_CASES = [
    ("one-input", [0.0], [1.0], "unicycle needs a RealVectorControlSpace(2) (inputs of 2 components), got RealVectorControlSpace(1)"),
    ("three-inputs", [0.0, -3.0, 0.0], [1.0, 3.0, 1.0], "got RealVectorControlSpace(3)"),
    ("other-speed-bounds", [0.0, -3.0], [0.5, 3.0], "input[0] bounds [0, 0.5] do not contain the [0, 1] of the unicycle's input box"),
    ("other-turn-bounds", [0.0, -1.0], [1.0, 1.0], "input[1] bounds [-1, 1] do not contain the [-3, 3] of the unicycle's input box"),
]


@pytest.mark.parametrize(("case", "low", "high", "needle"), CONTROL_CASES, ids=[c[0] for c in CONTROL_CASES])
def test_control_space_must_fit_the_robots_inputs(case: str, low: list[float], high: list[float], needle: str) -> None:
    robot = make_robot("unicycle")
    si = _control_si(_se2(), low, high)
    for build in (lambda: CBFRRTstar(si, PAPER, robot), lambda: CbfQpPropagator(PAPER, robot, si=si)):
        with pytest.raises(ParameterError) as info:
            build()
        assert info.value.field == "control_space"
        assert needle in str(info.value), str(info.value)


@pytest.mark.parametrize("robot", ["unicycle", "single-integrator", "double-integrator"])
def test_the_library_setups_pass_and_a_matching_own_space_works(robot: str) -> None:
    r = make_robot(robot)
    for setup in (make_geometric_setup(PAPER, r), make_control_setup(PAPER, r)):
        check_space_information(setup.getSpaceInformation(), PAPER, r)
    # A user's own space built the same way is accepted, also with bounds off by rounding.
    space = r.make_state_space([[-1.0, 16.0 + 1e-12], [-1.0, 16.0]])
    if isinstance(space, ob.SE2StateSpace):
        space.setSubspaceWeight(1, 0.0)  # as make_geometric_setup does (the planner refuses the yaw weight)
    CBFRRTstar(ob.SpaceInformation(space), PAPER, r)


def test_wider_bounds_are_accepted_with_a_warning(caplog: pytest.LogCaptureFixture) -> None:
    robot = make_robot("unicycle")
    with caplog.at_level("WARNING", logger="cbf_ompl.ompl_edge.space_checks"):
        CBFRRTstar(_control_si(_se2(-5.0, 20.0), [-1.0, -4.0], [2.0, 4.0]), PAPER, robot)
    text = caplog.text
    assert "x bounds [-5, 20] are wider than the [-1, 16] of scene 'paper'" in text
    assert "input[0] bounds [-1, 2] are wider" in text


def test_a_unicycle_on_its_own_se2_setup_solves() -> None:
    # The user's own SimpleSetup on an SE2 space: no crash, a solution.
    robot = make_robot("unicycle")
    scene = load_scene("empty")
    space = _se2(0.0, 10.0)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(scene.validity_checker(robot))
    si = ss.getSpaceInformation()
    start, goal = si.allocState(), si.allocState()
    robot.state_to_ompl([1.0, 1.0, 0.0], start)
    robot.state_to_ompl([9.0, 9.0, 0.0], goal)
    ss.setStartAndGoalStates(start, goal, 0.5)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=300)
    ss.setPlanner(planner)
    status = ss.solve(5.0)
    assert "Crash" not in str(status) and planner.statistics()["iterations"] > 0


def test_describe_space_names() -> None:
    assert describe_space(_se2()) == "SE2StateSpace"
    assert describe_space(_real_vector(4, [])) == "RealVectorStateSpace(4)"
