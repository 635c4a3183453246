"""The report stops checking goal candidates once the termination condition holds and a solution is reported.

Each candidate check may replay a whole control path through the Python
propagator (a moving scene's control setup); the moving soak saw ``solve``
overrun its budget by 0.6 s of CPU while the final report checked up to
``_MAX_CANDIDATES`` rejected candidates.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from ompl import base as ob

import cbf_ompl
from cbf_ompl.ompl_edge.setups import seed_ompl
from cbf_ompl.planning import tree_planner


def _solved_planner() -> Any:
    scene = cbf_ompl.load_scene("empty")
    robot = cbf_ompl.make_robot("single-integrator")
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=300)
    ss.setPlanner(planner)
    seed_ompl(1)
    ss.solve(10.0)
    assert ss.getProblemDefinition().hasExactSolution()
    return ss, planner


@pytest.mark.parametrize(("stop", "expected"), [(True, 1), (False, tree_planner._MAX_CANDIDATES)])
def test_rejected_candidates_checked_after_the_stop(monkeypatch: pytest.MonkeyPatch, stop: bool, expected: int) -> None:
    ss, planner = _solved_planner()
    calls = []

    def reject(path: Any, vertex: int, approx: bool) -> None:
        calls.append(vertex)
        return None

    monkeypatch.setattr(planner, "_checked_path", reject)
    planner._reported = (False, math.inf)  # an exact solution is reported; every candidate is cheaper
    ptc = ob.PlannerTerminationCondition(lambda: stop)
    planner._report(ptc)
    assert len(calls) == expected
    calls.clear()
    planner._report()  # no termination condition: every candidate, as before
    assert len(calls) == tree_planner._MAX_CANDIDATES
