"""Issue 25, item 7 (the shown failure): a corridor crossed by moving obstacles, planned as if they stood still.

Today's static planner, given ``scene.snapshot(0)`` (every obstacle held
where it is at t = 0), returns a path the independent verifier passes
against that snapshot, and that collides with the obstacles where they
really are when the robot gets there: the path's times are its durations
summed in order.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from ompl import base as ob

from cbf_ompl.app.planners import build
from cbf_ompl.app.verify import verify_path
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.robots import make_robot


def sweep(x: float, phase: float, period: float = 6.0, lo: float = 0.6, hi: float = 3.4, until: float = 60.0) -> list[list[float]]:
    """Waypoints ``[t, x, y]`` of a circle sweeping across the corridor and back, ``phase`` seconds ahead."""
    points, t, up = [], -phase, True
    while t <= until:
        points.append([t, x, lo if up else hi])
        t += period / 2
        up = not up
    return points


def crossing_corridor() -> Scene:
    """12 x 4 m, start left, goal right, four circles sweeping across it at x = 3, 5, 7, 9."""
    return Scene.from_dict({
        "name": "crossing",
        "bounds": [[0, 12], [0, 4]],
        "start": [0.6, 2.0],
        "goal": [11.4, 2.0],
        "goal_radius": 0.4,
        "robot_radius": 0.2,
        "obstacles": [
            {"kind": "circle", "radius": 0.5, "path": sweep(x, phase)}
            for x, phase in ((3.0, 0.0), (5.0, 1.5), (7.0, 3.0), (9.0, 4.5))
        ],
    })


def plan_static(scene: Scene, seed: int, iterations: int = 80) -> tuple[Any, np.ndarray, np.ndarray]:
    """CBF-RRT* with the single integrator on ``scene`` (static), a fixed number of iterations (deterministic)."""
    robot = make_robot("single-integrator")
    setup, planner = build("cbf-rrtstar", scene, robot, seed=seed)
    setup.setup()
    planner.set_param("max_iterations", iterations)
    ob.Planner.solve(planner, ob.timedPlannerTerminationCondition(60.0))
    assert setup.haveExactSolutionPath()
    states, _, durations = planner.solution_trajectory()
    return robot, np.asarray(states), np.asarray(durations)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_planned_as_if_standing_still_collides(seed: int) -> None:
    scene = crossing_corridor()
    assert scene.is_moving
    snapshot = scene.snapshot(0.0)
    robot, states, durations = plan_static(snapshot, seed)
    times = np.concatenate([[0.0], np.cumsum(durations)])
    still = verify_path(states, snapshot, robot)
    assert still.safe and not still.timed
    moving = verify_path(states, scene, robot, times=times)
    assert moving.timed
    assert moving.unsafe_states > 0 and moving.unsafe_segments > 0
    assert moving.min_clearance < 0.0


def test_the_static_verifier_refuses_a_moving_scene_without_times() -> None:
    scene = crossing_corridor()
    robot, states, _ = plan_static(scene.snapshot(0.0), 1, iterations=20)
    from cbf_ompl.exceptions import ParameterError

    with pytest.raises(ParameterError, match="times"):
        verify_path(states, scene, robot)
