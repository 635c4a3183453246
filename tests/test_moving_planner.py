"""Our planners on moving scenes end to end: OMPL's SimpleSetup in space-time, paths safe at their own times.

The pieces are tested on their own elsewhere (the core's gate in
test_moving_core.py, the tree's times and the rewire rule in
test_moving_tree.py, the space-time checkers in test_moving_ompl.py); this
is the user's path through ``SimpleSetup.solve``: every returned path
passes OMPL's own ``check()`` with the space-time validity checker and
motion validator, the time of each state is the sequential sum of the
durations, and the independent verifier finds no state or segment inside
an obstacle where that obstacle is at the state's time.
"""

from __future__ import annotations

import numpy as np
import pytest

from cbf_ompl.app.planners import build
from cbf_ompl.app.verify import verify_path
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.ompl_edge.spacetime import is_space_time, read_state
from cbf_ompl.robots import robot_for_scene


def _solve(planner: str, scene_name: str, robot_name: str, seed: int, iterations: int):  # noqa: ANN202
    scene = load_scene(scene_name)
    robot = robot_for_scene(robot_name, scene)
    setup, obj = build(planner, scene, robot, seed=seed, params={"max_iterations": iterations})
    setup.solve(60.0)
    return scene, robot, setup, obj


@pytest.mark.parametrize("robot_name", ["single-integrator", "double-integrator", "unicycle"])
@pytest.mark.parametrize("planner", ["cbf-rrtstar", "adaptive-cbf-rrtstar"])
def test_paths_are_safe_at_their_own_times(planner: str, robot_name: str) -> None:
    scene, robot, setup, obj = _solve(planner, "corridor_crossing", robot_name, seed=3, iterations=600)
    si = setup.getSpaceInformation()
    assert is_space_time(si.getStateSpace())
    assert setup.haveExactSolutionPath()
    path = setup.getSolutionPath()
    assert path.check()  # OMPL's own: every state valid at its time, every motion forward and within the speed limit
    pairs = [read_state(robot, path.getState(i)) for i in range(path.getStateCount())]
    states = np.array([q for q, _ in pairs])
    times = np.array([t for _, t in pairs])
    # The tree's time rule: sequential sums of the step durations from t = 0.
    _, _, durations = obj.dense_solution(obj.solution_vertex())
    np.testing.assert_array_equal(times, np.concatenate([[0.0], np.cumsum(durations)]))
    report = verify_path(states, scene, robot, times=times)
    assert report.timed and report.unsafe_states == 0 and report.unsafe_segments == 0


def test_the_tree_is_safe_at_its_times_after_rewiring() -> None:
    scene, robot, setup, obj = _solve("cbf-rrtstar", "corridor_crossing", "single-integrator", seed=5, iterations=1500)
    stats = obj.statistics()
    assert stats["retime_checks"] > 0  # rewires happened and were re-verified
    parents = obj.tree_parents()
    times = obj.tree_times()
    for v in range(1, len(parents), 37):
        traj = obj.edge_trajectory(v)
        if traj is None:
            continue
        states, _, durations = traj
        t = times[parents[v]] + np.concatenate([[0.0], np.cumsum(durations)])
        report = verify_path(states, scene, robot, times=t)
        assert report.unsafe_states == 0 and report.unsafe_segments == 0, v
