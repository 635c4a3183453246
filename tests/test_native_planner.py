"""The core's planner loop against the Python reference loop, and its own contract.

Fed the same samples, the native loop (``cbf_ompl/native/src/plan/planner.hpp``)
and :class:`cbf_ompl.planning.growth.ReferenceLoop` must grow the same tree: both call
the same core steering, so parents, goal flags, states and costs are compared
exactly (the tolerances below are only there to name what would be rounding).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ompl import util as ou

from cbf_ompl import Scene, load_scene, make_robot, verify_path
from cbf_ompl.native import _core
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.ompl_edge.setups import make_geometric_setup
from budgets import examples
from planner_helpers import (
    ROBOTS,
    ScriptedSampler,
    assert_same_tree,
    assert_valid_tree,
    core_loop,
    grow,
    scenes,
    scripted_samples,
)

ou.setLogLevel(ou.LOG_WARN)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_native_loop_grows_the_reference_tree(robot_name: str) -> None:
    scene = load_scene("paper")
    rows = scripted_samples(make_robot(robot_name), scene, 250, seed=3)
    native = grow(scene, robot_name, rows, native=True)
    reference = grow(scene, robot_name, rows, native=False)
    assert native.rewires > 0 and len(native.goal_trajectories) > 0
    assert_same_tree(native, reference)


def test_native_loop_matches_with_every_option() -> None:
    scene = load_scene("paper")
    rows = scripted_samples(make_robot("unicycle"), scene, 150, seed=4)
    opts = dict(goal_any_vertex=True, clf="paper", exact_reference="plan", exact_connect_on_stall=False, range=2.0)
    assert_same_tree(grow(scene, "unicycle", rows, True, **opts), grow(scene, "unicycle", rows, False, **opts))


def test_cbf_rrt_without_rewiring_matches() -> None:
    scene = load_scene("paper")
    rows = scripted_samples(make_robot("unicycle"), scene, 200, seed=5)
    native = grow(scene, "unicycle", rows, True, rewire=False)
    assert native.rewires == 0 and native.rewire is False
    assert_same_tree(native, grow(scene, "unicycle", rows, False, rewire=False))


# ---------------------------------------------------------------- the core planner alone


def _core_planner(seed: int, scene: Scene | None = None, robot_name: str = "unicycle") -> tuple[Any, Any]:
    _, loop, tree, _ = core_loop(seed, scene or load_scene("paper"), robot_name)
    return loop, tree


def test_slices_do_not_change_the_tree() -> None:
    """Deadlines end slices between whole iterations only: one long slice == many one-iteration slices."""
    one, t1 = _core_planner(seed=11)
    many, t2 = _core_planner(seed=11)
    done = 0
    while done < 400:  # slices end at solutions and at the deadline (never here)
        part = one.run(400 - done, 1e9)
        assert part.iterations >= 1
        done += part.iterations
    done = 0
    while done < 400:
        part = many.run(400 - done, 0.0)  # a deadline already passed: one iteration per slice
        assert part.iterations == 1
        done += part.iterations
    np.testing.assert_array_equal(t1.parents, t2.parents)
    np.testing.assert_array_equal(t1.states, t2.states)
    np.testing.assert_array_equal(t1.costs, t2.costs)


def test_seed_fixes_the_tree_and_another_seed_changes_it() -> None:
    a, ta = _core_planner(seed=5)
    b, tb = _core_planner(seed=5)
    c, tc = _core_planner(seed=6)
    for loop in (a, b, c):
        loop.run(200, 1e9)
    np.testing.assert_array_equal(ta.states, tb.states)
    assert len(ta) != len(tc) or not np.array_equal(ta.states, tc.states)


def test_slice_ends_after_a_solution() -> None:
    loop, tree = _core_planner(seed=2)
    ends = []
    for _ in range(200):
        part = loop.run(10**6, 1e9)
        ends.append(part)
        if part.solutions:
            break
    last = ends[-1]
    assert last.solutions, "no solution in 200 slices"
    vertex, offset, size = last.solutions[-1]
    assert offset == last.iterations - 1  # the slice stopped after the iteration that found it
    assert tree.goal_mask[vertex] or vertex in tree.goal_indices()
    assert size <= len(tree)


def test_tree_invariants_after_native_growth() -> None:
    loop, tree = _core_planner(seed=9)
    loop.run(1500, 1e9)
    parents, costs, arcs = tree.parents, tree.costs, tree.edge_arcs
    assert parents[0] == -1 and costs[0] == 0.0
    for v in range(1, len(tree)):
        p = parents[v]
        assert 0 <= p < len(tree) and not tree.goal_mask[p]
        assert math.isclose(costs[v], costs[p] + arcs[v], rel_tol=0, abs_tol=1e-9)
        states, _, _ = tree.edge(v)
        np.testing.assert_array_equal(states[0], tree.states[p])
        np.testing.assert_array_equal(states[-1], tree.states[v])


# ---------------------------------------------------------------- the termination condition inside a slice (issue 22)


def test_stop_that_stays_false_changes_no_tree() -> None:
    """The core polls ``stop`` inside iterations; while it is False the tree is the one grown without it."""
    a, ta = _core_planner(seed=13, robot_name="double-integrator")
    b, tb = _core_planner(seed=13, robot_name="double-integrator")
    polls = []
    a.run(150, 1e9)
    b.run(150, 1e9, lambda: polls.append(1) is not None)  # appends, returns False
    assert polls, "stop was never polled"
    np.testing.assert_array_equal(ta.parents, tb.parents)
    np.testing.assert_array_equal(ta.states, tb.states)
    np.testing.assert_array_equal(ta.costs, tb.costs)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_stop_ends_the_iteration_under_way(robot_name: str) -> None:
    """A stop that fires inside an iteration ends it at once and leaves a consistent, safe tree."""
    scene = load_scene("office")
    loop, tree = _core_planner(seed=4, scene=scene, robot_name=robot_name)
    loop.run(60, 1e9)
    n = len(tree)
    # Fires at the first poll: the exploratory steering of the next iteration stops at step 0.
    part = loop._core.run(10, 1e9, lambda: True)  # noqa: SLF001
    assert (part[0], part[1]) == (1, _core.SLICE_END["STOPPED"])
    assert len(tree) == n
    # Fires at some later poll, inside steering or between near rows, whichever comes first. Every
    # other poll up to the 39th (as the shortcut walk's stop test does): each slice grows the tree
    # by up to 150 iterations, and the office verifier's cost is per edge.
    for k in range(1, 40, 2):
        calls = iter(range(k))
        done, end, _ = loop._core.run(10**6, 1e9, lambda: next(calls, None) is None)  # noqa: SLF001, B023
        # (or the slice ended at a solution before the stop fired)
        assert end in (_core.SLICE_END["STOPPED"], _core.SLICE_END["SOLUTION"]) and done >= 1
    assert_valid_tree(tree, scene, robot_name)


def test_solve_honours_the_condition_inside_a_slice() -> None:
    """OMPL's condition reaches the core: true from its second evaluation on, the solve runs one iteration.

    The shell evaluates it once before the first slice (False); the core
    polls it at the first steering step (True), so that iteration adds
    nothing and the solve ends. Polled between slices only, the slice would
    have run its 10 ms of iterations.
    """
    from ompl import base as ob

    scene, robot = load_scene("paper"), make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot)
    ss.setPlanner(planner)
    calls = []
    ss.solve(ob.PlannerTerminationCondition(lambda: calls.append(1) is None and len(calls) > 1))
    assert planner.native_loop
    assert planner.iterations == 1
    assert len(planner._tree) == 1  # noqa: SLF001


def test_config_is_checked() -> None:
    scene = load_scene("paper")
    robot = make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    p = CBFRRTstar(ss.getSpaceInformation(), scene, robot)
    p._ensure_steering()  # noqa: SLF001
    steer = p._explore.core  # noqa: SLF001
    cfg = _core.PlannerConfig()
    cfg.goal = [19.0, 19.0]
    cfg.sample_low, cfg.sample_high = [0.0], [1.0]
    with pytest.raises(ValueError, match="sample_low"):
        _core.UnicyclePlanner(p._tree.native, steer, steer, cfg, 0)  # noqa: SLF001
    cfg.sample_low, cfg.sample_high = [0.0] * 3, [1.0] * 3
    with pytest.raises(ValueError, match="dimensions"):
        _core.UnicyclePlanner(_core.Tree(4, 2, 2), steer, steer, cfg, 0)
    planner = _core.UnicyclePlanner(p._tree.native, steer, steer, cfg, 0)  # noqa: SLF001
    with pytest.raises(ValueError, match="root"):
        planner.run(1, 1.0)


# ---------------------------------------------------------------- safety over random scenes


@pytest.mark.parametrize("robot_name", ROBOTS)
@settings(max_examples=examples(ci=3, dev=12), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene=scenes(), seed=st.integers(0, 2**32))
def test_every_native_edge_is_safe(robot_name: str, scene: Scene, seed: int) -> None:
    """Every edge the core's planner inserts (rewired ones included) passes the independent verifier."""
    loop, tree = _core_planner(seed, scene, robot_name)
    loop.run(300, 1e9)
    robot = make_robot(robot_name)
    for v in range(1, len(tree)):
        states, controls, _ = tree.edge(v)
        report = verify_path(states, scene, robot, controls)
        assert report.safe, (v, report)
