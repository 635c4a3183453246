"""Goals and robots declare what the planner reads from them (issue 23, item 7: protocols, not probes)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from ompl import base as ob

from cbf_ompl import load_scene, make_robot
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.ompl_edge.goal import PositionDiscGoal
from cbf_ompl.ompl_edge.problem_goal import DeclaresPositionDisc, goal_disc
from cbf_ompl.ompl_edge.setups import make_geometric_setup
from cbf_ompl.planning.growth import sample_box
from cbf_ompl.robots.double_integrator import DoubleIntegrator


def test_the_built_in_goal_declares_the_position_disc_protocol() -> None:
    scene, robot = load_scene("paper"), make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    goal = PositionDiscGoal(ss.getSpaceInformation(), scene, robot)
    assert isinstance(goal, DeclaresPositionDisc)
    assert not isinstance(ob.GoalState(ss.getSpaceInformation()), DeclaresPositionDisc)
    disc = goal_disc(goal, ss.getSpaceInformation(), robot)
    assert disc.center == tuple(float(v) for v in scene.goal) and disc.radius == scene.goal_radius


class AttributeDisc(ob.GoalRegion):
    """A goal whose position_disc is data, not the protocol's method."""

    def __init__(self, si: Any) -> None:
        super().__init__(si)
        self.position_disc = ((5.0, 5.0), 0.5)
        self.setThreshold(0.5)

    def distanceGoal(self, state: Any) -> float:  # noqa: N802
        return 1.0


def test_a_position_disc_that_is_not_a_method_is_named_as_such() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    with pytest.raises(ParameterError) as info:
        goal_disc(AttributeDisc(ss.getSpaceInformation()), ss.getSpaceInformation(), robot)
    assert info.value.field == "goal" and "position_disc is not a method" in info.value.reason


class NarrowVelocity(DoubleIntegrator):
    """A double integrator that samples only slow velocities (its own internal bounds)."""

    def internal_state_bounds(self, velocity_fraction: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        v = 0.25 * velocity_fraction
        return np.full(self.workspace_dim, -v), np.full(self.workspace_dim, v)


def test_sample_box_reads_the_robots_declared_internal_bounds() -> None:
    scene = load_scene("paper")
    low, high = sample_box(NarrowVelocity(v_max=2.0), scene)
    assert low[2:].tolist() == [-0.25, -0.25] and high[2:].tolist() == [0.25, 0.25]
    low, high = sample_box(DoubleIntegrator(v_max=0.7), scene)
    assert high[2:].tolist() == [0.7, 0.7] and low[2:].tolist() == [-0.7, -0.7]
    low, high = sample_box(NarrowVelocity(v_max=2.0), scene, 0.5)
    assert low[2:].tolist() == [-0.125, -0.125] and high[2:].tolist() == [0.125, 0.125]
    low, high = sample_box(make_robot("unicycle"), scene)
    assert (low[2], high[2]) == (-math.pi, math.pi)
    assert low[:2].tolist() == [b[0] for b in scene.bounds] and high[:2].tolist() == [b[1] for b in scene.bounds]


class BadBounds(DoubleIntegrator):
    def internal_state_bounds(self, velocity_fraction: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(1), np.ones(1)


def test_internal_bounds_of_the_wrong_size_are_a_typed_error() -> None:
    with pytest.raises(ParameterError) as info:
        sample_box(BadBounds(), load_scene("paper"))
    assert info.value.field == "internal_state_bounds" and "BadBounds must give 2" in info.value.reason
