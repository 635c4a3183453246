"""The native core in 3-D workspaces: the 3-D robots' steering and planner bindings.

Scenes are built as the core's arrays directly (rotated ellipsoids, the box's
six half-planes; ``tests/native/core3d.py``, shared with the sanitizer
driver), so these tests need no 3-D scene file; safety is checked
independently of the core (``core3d.assert_safe``).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl.native import _core

sys.path.insert(0, str(Path(__file__).resolve().parent / "native"))
from core3d import (  # noqa: E402
    BOUNDS,
    ROBOTS,
    STATUS,
    STRICT_FLOOR,
    UNICYCLE_PARAMS,
    assert_safe,
    ellipsoid_values,
    make_core,
    make_planner,
    random_free_states,
    random_scene,
    trajectories,
)

@settings(max_examples=12, deadline=None)
@given(st.sampled_from(sorted(ROBOTS)), st.integers(0, 2**31 - 1))
def test_3d_steering_is_safe(robot: str, seed: int) -> None:
    """Exploratory and exact steering in a random ellipsoid scene: every state and segment admissible."""
    rng = np.random.default_rng(seed)
    scene = random_scene(rng, int(rng.integers(3, 25)))
    core = make_core(robot, scene)
    starts = random_free_states(rng, robot, scene, 12)
    targets = random_free_states(rng, robot, scene, 12)
    # Short pairs (the planner's) and long ones (through obstacles).
    targets[:6, :3] = starts[:6, :3] + rng.uniform(-1.5, 1.5, (6, 3))
    targets[:, :3] = np.clip(targets[:, :3], BOUNDS[:, 0] + 0.05, BOUNDS[:, 1] - 0.05)
    targets = np.ascontiguousarray(targets)
    opts = _core.ExactOptions()
    opts.max_steps = 400
    for arrays in (
        core.explore(starts, targets, 400),
        core.exact(starts, targets, opts, np.zeros(12), np.full(12, np.inf), False),
    ):
        for i, (states, inputs, durations, status, arc) in enumerate(trajectories(arrays)):
            np.testing.assert_array_equal(states[0], starts[i])
            assert status != STATUS["RUNNING"]
            assert_safe(robot, scene, states, inputs, durations)
            assert math.isclose(arc, float(np.linalg.norm(np.diff(states[:, :3], axis=0), axis=1).sum()),
                                rel_tol=1e-9, abs_tol=1e-12)


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_3d_steering_reaches_in_free_space(robot: str) -> None:
    """Not vacuous: with no obstacle, exact steering reaches a 3-D target (height change included) exactly."""
    scene = random_scene(np.random.default_rng(0), 0)
    core = make_core(robot, scene)
    rng = np.random.default_rng(1)
    starts = random_free_states(rng, robot, scene, 8)
    # Away from the walls, rest to rest: the double integrator's exact steering
    # stalls near a wall (its HOCBF rows brake), in 2-D as in 3-D.
    starts[:, :3] = rng.uniform([2.0, 2.0, 1.5], [8.0, 8.0, 2.5], (8, 3))
    if robot == "double-integrator":
        starts[:, 3:] = 0.0
    targets = starts.copy()
    targets[:, :3] += rng.uniform(-1.0, 1.0, (8, 3))
    targets = np.ascontiguousarray(targets)
    arrays = core.exact(starts, targets, _core.ExactOptions(), np.zeros(8), np.full(8, np.inf), False)
    for i, (states, inputs, durations, status, _) in enumerate(trajectories(arrays)):
        assert status == STATUS["REACHED"]
        np.testing.assert_array_equal(states[-1], targets[i])
        assert abs(states[-1, 2] - starts[i, 2]) > 0.0
        assert_safe(robot, scene, states, inputs, durations)


def test_3d_unicycle_climb_rate_is_bounded() -> None:
    """The 3-D unicycle never climbs faster than vz_max, and its inputs keep the box."""
    scene = random_scene(np.random.default_rng(4), 10)
    core = make_core("unicycle", scene)
    rng = np.random.default_rng(5)
    starts = random_free_states(rng, "unicycle", scene, 10)
    targets = random_free_states(rng, "unicycle", scene, 10)
    for arrays in (core.explore(starts, targets, 300),
                   core.exact(starts, targets, _core.ExactOptions(), np.zeros(10), np.full(10, np.inf), False)):
        for states, inputs, durations, _, _ in trajectories(arrays):
            if len(inputs) == 0:
                continue
            v_min, v_max, om_min, om_max, _, _, vz_max = UNICYCLE_PARAMS
            assert np.all((inputs[:, 0] >= v_min) & (inputs[:, 0] <= v_max))
            assert np.all((inputs[:, 1] >= om_min) & (inputs[:, 1] <= om_max))
            assert np.all(np.abs(inputs[:, 2]) <= vz_max)
            climb = np.abs(np.diff(states[:, 2])) / durations
            assert np.all(climb <= vz_max * (1.0 + 1e-12))
            assert np.all((states[:, 3] >= -math.pi) & (states[:, 3] < math.pi))


def test_3d_double_integrator_keeps_the_speed_box() -> None:
    scene = random_scene(np.random.default_rng(6), 10)
    core = make_core("double-integrator", scene)
    rng = np.random.default_rng(7)
    starts = random_free_states(rng, "double-integrator", scene, 10)
    targets = random_free_states(rng, "double-integrator", scene, 10)
    for states, inputs, _, _, _ in trajectories(core.explore(starts, targets, 400)):
        assert np.all(np.abs(states[:, 3:]) <= 1.0) and np.all(np.abs(inputs) <= 1.0)


def test_3d_cull_constants() -> None:
    """sqrt(3) in 3-D where 2-D has sqrt(2): |p'| over every admissible input."""
    scene = random_scene(np.random.default_rng(0), 2)
    assert make_core("single-integrator", scene).cull_constants == (True, 1.0, math.sqrt(3.0))
    assert make_core("unicycle", scene).cull_constants == (True, 1.0, math.sqrt(1.0 + 0.25))
    on, c_h, c_g = make_core("double-integrator", scene).cull_constants
    assert on and c_h == 1.0 and c_g == math.sqrt(3.0) * 1.0 + 2.0 * math.sqrt(3.0)


def test_3d_culling_keeps_what_the_linear_scan_keeps() -> None:
    """The 3-D shape grid through the _testing hook: the same kept barriers as asking every shape,
    and not vacuous (a short run in a 400-sphere field keeps a few, not all)."""
    rng = np.random.default_rng(11)
    n = 400
    centers = rng.uniform([0.0, 0.0, 0.0], [60.0, 60.0, 20.0], (n, 3))
    scene = {
        "centers": np.ascontiguousarray(centers),
        "E": np.ascontiguousarray(np.tile(np.eye(3) / 0.3**2, (n, 1, 1))),
        "lambda_min": np.full(n, 0.3**-2),
        "lambda_max": np.full(n, 0.3**-2),
        "normals": np.vstack([np.eye(3), -np.eye(3)]),
        "offsets": np.array([60.0, 60.0, 20.0, 0.0, 0.0, 0.0]),
    }
    for robot in sorted(ROBOTS):
        core = make_core(robot, scene)
        cells, always = _core._testing.cull_grid_cells(core)
        assert cells >= 1 and always == []
        sizes = []
        for _ in range(40):
            p = tuple(float(v) for v in rng.uniform([0.0, 0.0, 0.0], [60.0, 60.0, 20.0]))
            reach = float(rng.exponential(1.0))
            grid = _core._testing.kept_barriers(core, p, reach)
            assert grid == _core._testing.kept_barriers(core, p, reach, brute_force=True)
            assert grid["ellipse"] == sorted(grid["ellipse"])
            sizes.append(len(grid["ellipse"]))
        assert max(sizes) > 0 and max(sizes) < n // 4, (robot, sizes)


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_3d_planner_grows_a_safe_deterministic_tree(robot: str) -> None:
    """The 3-D planner binding: a tree grows, every edge is safe, and the same seed grows the same tree."""
    scene = random_scene(np.random.default_rng(21), 15)
    tree, planner = make_planner(robot, scene, seed=5)
    while planner.iterations < 150:  # a slice ends early at a solution
        planner.run(150 - planner.iterations, 1e9)
    assert len(tree) > 40
    states = np.array(tree.states())
    assert np.all(ellipsoid_values(scene, states[:, :3]) > STRICT_FLOOR)
    assert np.ptp(states[:, 2]) > 1.0  # it grows in height too
    for i in range(1, len(tree)):
        es, ec, ed = tree.edge(i)
        assert_safe(robot, scene, np.asarray(es), np.asarray(ec), np.asarray(ed))
    tree2, planner2 = make_planner(robot, scene, seed=5)
    planner2.run(150, 1e9)  # one slice or several: the same tree
    while planner2.iterations < 150:
        planner2.run(150 - planner2.iterations, 1e9)
    np.testing.assert_array_equal(np.array(tree2.states()), states)


def test_3d_planner_reaches_the_goal_ball() -> None:
    """In a free 3-D box the single integrator's tree reaches the goal ball and records the solution."""
    scene = random_scene(np.random.default_rng(0), 0)
    tree, planner = make_planner("single-integrator", scene, seed=1, goal_radius=0.5)
    solutions = []
    for _ in range(20):
        done, end, sol = planner.run(200, 1e9)
        solutions.extend(sol.tolist())
        if solutions:
            break
    assert solutions
    v = solutions[0][0]
    p = np.array(tree.states())[v, :3]
    assert np.linalg.norm(p - [9.5, 9.5, 3.5]) <= 0.5
