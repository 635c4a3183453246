"""Stock optimizing planners' first-solution times are taken inside solve, not at the end of a slice (issue 21 #11)."""

from __future__ import annotations

import pytest
from ompl import base as ob

import cbf_ompl
from cbf_ompl.app import plan
from cbf_ompl.app.first_solution import FirstSolutionClock


def test_the_wheel_refuses_a_python_intermediate_solution_callback() -> None:
    # The reason for FirstSolutionClock (recorded in DEVELOPERS.md).
    ss = cbf_ompl.make_geometric_setup(cbf_ompl.load_scene("paper"), cbf_ompl.make_robot("single-integrator"))
    with pytest.raises(TypeError, match="std::function"):
        ss.getProblemDefinition().setIntermediateSolutionCallback(lambda planner, states, cost: None)


@pytest.mark.parametrize("planner", ["rrtstar", "informed-rrtstar"])
def test_first_solution_time_is_not_the_end_of_a_poll_slice(planner: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # One slice for the whole run: polling between slices could only say "by the end".
    monkeypatch.setattr(plan, "POLL_PERIOD", 100.0)
    scene, robot = cbf_ompl.load_scene("paper"), cbf_ompl.make_robot("single-integrator")
    rec = plan.plan_once(scene, robot, planner, 0.4, 1).record
    assert rec["solved"]
    assert rec["first_solution_time"] < rec["time"] - 0.1


def test_the_clock_is_inactive_for_planners_without_a_best_cost() -> None:
    ss = cbf_ompl.make_geometric_setup(cbf_ompl.load_scene("paper"), cbf_ompl.make_robot("single-integrator"))
    from ompl import geometric as og

    clock = FirstSolutionClock(og.RRT(ss.getSpaceInformation()), 0.0)
    assert not clock.active
    assert isinstance(clock.condition(0.1), ob.PlannerTerminationCondition)
