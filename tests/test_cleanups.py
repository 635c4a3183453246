"""Issue 23 item 7: the review's clean-ups (dead code, the import layering, shared constants, validating once)."""

from __future__ import annotations

from typing import Any

import pytest
from ompl import base as ob
from ompl import geometric as og

from cbf_ompl import CBFRRTstar, load_scene, make_geometric_setup, make_robot
from cbf_ompl.app.metrics import PathMetrics
from cbf_ompl.ompl_edge.simplify import TreePathPlanner
from cbf_ompl.planning.adaptive_sampling import AdaptiveSampler, ArraySampler
from cbf_ompl.planning.cross_entropy import CrossEntropySampler
from cbf_ompl.qp.solution import QPSolution
from cbf_ompl.steering.settings import SettingsView


@pytest.mark.parametrize(
    ("owner", "name"),
    [(PathMetrics, "as_dict"), (SettingsView, "backend_name"), (QPSolution, "num_found")],
)
def test_dead_code_is_gone(owner: type, name: str) -> None:
    # Unused anywhere (package, tests, docs, benchmarks) when removed.
    assert name not in vars(owner) and not any(name in vars(base) for base in owner.__mro__)


def _setup_and_planner(adaptive: bool) -> tuple[Any, Any]:
    scene = load_scene("paper")
    robot = make_robot("single-integrator")
    setup = make_geometric_setup(scene, robot)
    return setup, CBFRRTstar(setup.getSpaceInformation(), scene, robot, adaptive=adaptive)


class _LearningOnly(ob.ValidStateSampler):
    """A user's adaptive sampler without the array fast path."""

    def sample(self, state: Any) -> bool:
        return False

    def add_goal_trajectory(self, states: Any, cost: float) -> None:
        pass


def test_sampler_protocols_are_declared() -> None:
    setup, planner = _setup_and_planner(adaptive=True)
    si = setup.getSpaceInformation()
    cem = CrossEntropySampler(si, planner.robot)
    assert isinstance(cem, AdaptiveSampler) and isinstance(cem, ArraySampler)
    user = _LearningOnly(si)
    assert isinstance(user, AdaptiveSampler) and not isinstance(user, ArraySampler)
    assert not isinstance(ob.UniformValidStateSampler(si), AdaptiveSampler)


def test_simplification_reads_planners_through_a_protocol() -> None:
    setup, planner = _setup_and_planner(adaptive=False)
    assert isinstance(planner, TreePathPlanner)
    assert not isinstance(og.RRTstar(setup.getSpaceInformation()), TreePathPlanner)
