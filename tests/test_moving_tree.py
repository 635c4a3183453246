"""The planner's tree in time (issue 25): vertex times, the rewire rule, arrival-time costs.

Times follow design-25.md's rule: the root at 0, a child at its parent's time
plus its edge's durations summed one by one, so along a path they are
``np.concatenate([[0], np.cumsum(durations)])`` bit for bit
(:func:`cbf_ompl.planning.tree.trajectory_times`).

The rewire rule (``native/src/plan/retime.hpp``): in a scene with moving
obstacles a rewire (or shortcut) is accepted only when every edge of the
re-timed subtree passes the gate again at its new times. Until the steering's
time-aware gate exists (``_core.TIMED_GATE``), the rule is exercised with the
``_testing.WindowGate`` stand-in: a disc the reference point may not enter
during a time window, asked of every fresh edge and of every re-timed one.
The tests on real moving scenes are skipped while ``TIMED_GATE`` is false.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from ompl import util as ou

from cbf_ompl import Scene, make_robot
from cbf_ompl.exceptions import ParameterError, SceneError
from cbf_ompl.native import _core
from cbf_ompl.ompl_edge.setups import make_geometric_setup
from cbf_ompl.planning.goal_disc import GoalDisc
from cbf_ompl.planning.growth import GrowthConfig
from cbf_ompl.planning.native_loop import native_loop
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.planning.tree import SearchTree, trajectory_times
from cbf_ompl.steering import ExactSteering, ExploratorySteering

ou.setLogLevel(ou.LOG_WARN)

OPEN = {
    "bounds": [[0, 10], [0, 6]],
    "start": [0.5, 3.0],
    "goal": [9.5, 3.0],
    "goal_radius": 0.5,
    "robot_radius": 0.2,
    "obstacles": [{"kind": "circle", "center": [5.0, 1.0], "radius": 0.6}],
}

# The window of the rewire tests: a disc on the straight route, closed to
# the robot for the first 9 s, so routes that reach it after the window
# closes exist, and a rewire that shortens them re-times them into it.
WINDOW = ([5.0, 3.0], 1.6, 0.0, 9.0)


def build(robot_name: str = "single-integrator", iterations: int = 300, seed: int = 7, **params: Any):
    """A CBFRRTstar on OPEN with its native loop built (not yet solved)."""
    ou.RNG.setSeed(seed)
    scene = Scene.from_dict(OPEN)
    robot = make_robot(robot_name)
    ss = make_geometric_setup(scene, robot)
    params.setdefault("path_shortcut", False)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=iterations, **params)
    ss.setPlanner(planner)
    ss.setup()
    return ss, planner


def solve(ss: Any, planner: CBFRRTstar, gate: Any = None) -> CBFRRTstar:
    if gate is not None:
        loop = planner._ensure_loop()  # noqa: SLF001 - install the test gate before the first iteration
        _core._testing.set_timed_gate(loop.core, gate)
    ss.solve(120.0)
    assert planner.native_loop
    return planner


def vertex_positions_in_path(tree: SearchTree, v: int) -> np.ndarray:
    """Index of each chain vertex's state in the dense path root -> v."""
    steps = [0] + [len(tree.edge(int(u))[2]) for u in tree.chain(v)[1:]]
    return np.cumsum(steps)


def edges_blocked(tree: SearchTree, gate: Any) -> list[int]:
    """Vertices whose edge has a state in the gate's window at the tree's current times."""
    bad = []
    times = np.array(tree.times)
    parents = np.array(tree.parents)
    for v in range(1, len(tree)):
        states, _, durations = tree.edge(v)
        # The sequential sum from the parent's time, exactly as the core's.
        ts = [times[parents[v]]]
        for d in durations:
            ts.append(ts[-1] + d)
        assert ts[-1] == times[v]
        if any(gate.blocked(list(map(float, q)), float(tk)) for q, tk in zip(states, ts)):
            bad.append(v)
    return bad


# ---------------------------------------------------------------- the time rule in the tree


def test_tree_times_are_summed_again_on_reparent() -> None:
    tree = SearchTree(2, 2, 2)
    tree.add_root(np.array([0.0, 0.0]))

    def edge(a: list[float], b: list[float], durations: list[float]):
        n = len(durations) + 1
        states = np.linspace(a, b, n)
        return states, np.zeros((n - 1, 2)), np.array(durations)

    # Durations whose sums depend on the order of the additions.
    a = tree.add_vertex(np.array([1.0, 0.0]), 0, 1.0, edge([0, 0], [1, 0], [0.1, 0.2, 0.3]), False, 1.0)
    b = tree.add_vertex(np.array([2.0, 0.0]), a, 2.0, edge([1, 0], [2, 0], [0.7, 0.1]), False, 1.0)
    c = tree.add_vertex(np.array([3.0, 0.0]), b, 3.0, edge([2, 0], [3, 0], [0.3, 0.3, 0.3]), False, 1.0)
    for v in (a, b, c):
        assert tree.time(v) == tree.path_times(v)[-1]
    assert tree.time(0) == 0.0
    # b reparented to the root: b's and c's times are summed again from 0, not shifted.
    tree.reparent(b, 0, 1.5, edge([0, 0], [2, 0], [0.2, 0.1, 0.4]), 2.0)
    for v in (a, b, c):
        assert tree.time(v) == trajectory_times(tree.dense_trajectory(v)[2])[-1]
    expected = ((((((0.0 + 0.2) + 0.1) + 0.4) + 0.3) + 0.3) + 0.3)
    assert tree.time(c) == expected
    assert list(tree.subtree(b)) == [b, c]
    # Arrival-time costs: every cost is the time, also after a reparent.
    tree.native.cost_is_time = True
    np.testing.assert_array_equal(tree.costs, tree.times)
    tree.reparent(c, a, 0.0, edge([1, 0], [3, 0], [0.5, 0.5]), 2.0)
    np.testing.assert_array_equal(tree.costs, tree.times)
    assert tree.cost(c) == (tree.time(a) + 0.5) + 0.5


@pytest.mark.parametrize("robot_name", ["single-integrator", "unicycle", "double-integrator"])
def test_vertex_times_are_the_cumsum_of_durations(robot_name: str) -> None:
    ss, planner = build(robot_name, iterations=200)
    solve(ss, planner)
    tree = planner._tree  # noqa: SLF001
    assert planner.rewires > 0  # re-timed subtrees are covered
    assert tree.native.has_integrator  # compact edges: durations and controls re-integrated
    times = np.array(tree.times)
    for v in range(len(tree)):
        path_t = tree.path_times(v)
        at = vertex_positions_in_path(tree, v)
        # Bit for bit at every vertex of the chain, not only at v.
        assert np.array_equal(path_t[at], times[tree.chain(v)]), v


def test_solution_times_equal_the_core_vertex_times() -> None:
    ss, planner = build(iterations=250)
    solve(ss, planner)
    g = planner.solution_vertex()
    assert g >= 0 and planner.tree_goal_mask()[g]
    t = planner.solution_times()
    states, inputs, durations = planner.solution_trajectory()
    assert len(t) == len(states) == len(durations) + 1 and t[0] == 0.0
    tree = planner._tree  # noqa: SLF001
    at = vertex_positions_in_path(tree, g)
    at = at[at < len(t)]  # a trimmed final turn drops the last states only
    assert np.array_equal(t[at], planner.tree_times()[tree.chain(g)][: len(at)])


# ---------------------------------------------------------------- cost = arrival time


def test_arrival_time_cost_is_the_path_time() -> None:
    ss, planner = build(iterations=250, cost="arrival_time", path_shortcut=True)
    solve(ss, planner)
    tree = planner._tree  # noqa: SLF001
    assert tree.cost_is_time
    np.testing.assert_array_equal(tree.costs, tree.times)
    g = tree.best_goal()
    assert g >= 0
    assert planner.statistics()["tree_cost"] == tree.path_times(g)[-1] == tree.time(g)
    # path_shortcut compares lengths: it does not run with arrival-time costs.
    assert planner.statistics()["shortcuts"] == 0
    assert planner.rewires > 0


# The robots' reach_speed (the core's bound on the reference point's speed) with the default limits.
REACH_SPEED = {"single-integrator": 2**0.5, "unicycle": 1.0, "double-integrator": 2**0.5}


@pytest.mark.parametrize("robot_name", sorted(REACH_SPEED))
def test_arrival_time_bounds_rest_on_a_speed_bound_that_holds(robot_name: str) -> None:
    # distance / v bounds a time from below only if no edge moves faster than v.
    ss, planner = build(robot_name, iterations=150, cost="arrival_time")
    solve(ss, planner)
    tree = planner._tree  # noqa: SLF001
    t, parents, arcs = np.array(tree.times), np.array(tree.parents), np.array(tree.edge_arcs)
    assert np.all(arcs[1:] <= REACH_SPEED[robot_name] * (t[1:] - t[parents[1:]]) * (1 + 1e-12))


def test_length_cost_is_unchanged_by_times() -> None:
    ss, planner = build(iterations=150)
    solve(ss, planner)
    tree = planner._tree  # noqa: SLF001
    assert not tree.cost_is_time
    # Costs stay the arc lengths: each vertex's is its parent's plus its edge's arc.
    costs = np.array(tree.costs)
    arcs = np.array(tree.edge_arcs)
    parents = np.array(tree.parents)
    np.testing.assert_allclose(costs[1:], costs[parents[1:]] + arcs[1:], rtol=0, atol=1e-9)


def test_cost_parameter_checks() -> None:
    with pytest.raises(ParameterError) as err:
        build(cost="speed")
    assert err.value.field == "cost" and err.value.value == "speed"
    with pytest.raises(ParameterError) as err:
        build(retime_max_subtree=0)
    assert err.value.field == "retime_max_subtree"
    ss, planner = build(cost="arrival_time")
    assert planner.get_param("cost") == "arrival_time"
    # The numpy reference loop has no arrival-time costs: a typed error before any iteration.
    planner.use_native_loop = False
    with pytest.raises(ParameterError) as err:
        planner._ensure_loop()  # noqa: SLF001
    assert err.value.field == "cost"


def test_paper_preset_keeps_length() -> None:
    _, planner = build(preset="paper")
    assert planner.get_param("cost") == "length"


# ---------------------------------------------------------------- the rewire rule in time


def test_reverification_that_never_refuses_changes_nothing() -> None:
    plain_ss, plain = build(iterations=250)
    solve(plain_ss, plain)
    ss, planner = build(iterations=250)
    # A "moving" gate whose window never opens: every re-timing is checked, none refused.
    gate = _core._testing.WindowGate(2, [5.0, 3.0], 1.0, 1e9, 1e9 + 1.0)
    solve(ss, planner, gate)
    a, b = plain._tree, planner._tree  # noqa: SLF001
    assert np.array_equal(a.parents, b.parents)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.costs, b.costs)
    assert np.array_equal(a.times, b.times)
    stats = planner.statistics()
    assert stats["retime_checks"] > 0 and stats["retime_edges"] > 0
    assert stats["retime_refusals"] == 0 and stats["retime_cap_refusals"] == 0
    # Static scenes check nothing.
    assert plain.statistics()["retime_checks"] == 0


def test_rewire_into_a_moving_obstacle_is_refused() -> None:
    ss, planner = build(iterations=400, seed=11)
    gate = _core._testing.WindowGate(2, *WINDOW)
    solve(ss, planner, gate)
    tree = planner._tree  # noqa: SLF001
    stats = planner.statistics()
    # The constructed case happened: rewires that would re-time a subtree into the window.
    assert stats["retime_refusals"] > 0
    assert planner.rewires > 0
    # And none got through: every edge is outside the window at its own (final) times.
    assert edges_blocked(tree, gate) == []


def test_retime_cap_refuses_large_subtrees() -> None:
    free = (*WINDOW[:2], 1e9, 1e9 + 1.0)
    ss, capped = build(iterations=250, retime_max_subtree=1)
    solve(ss, capped, _core._testing.WindowGate(2, *free))
    ss2, uncapped = build(iterations=250)
    solve(ss2, uncapped, _core._testing.WindowGate(2, *free))
    assert capped.statistics()["retime_cap_refusals"] > 0
    assert uncapped.statistics()["retime_cap_refusals"] == 0
    assert capped.rewires < uncapped.rewires


def test_shortcut_walks_keep_the_rewire_rule() -> None:
    ss, planner = build(iterations=400, seed=11, path_shortcut=True)
    gate = _core._testing.WindowGate(2, *WINDOW)
    solve(ss, planner, gate)
    assert planner.statistics()["shortcuts"] > 0
    assert planner.statistics()["retime_checks"] > 0
    assert edges_blocked(planner._tree, gate) == []  # noqa: SLF001


# ---------------------------------------------------------------- real moving scenes (the time-aware gate)


MOVING = {
    **OPEN,
    "obstacles": [
        {"kind": "circle", "center": [5.0, 0.5], "radius": 0.6, "velocity": [0.0, 0.5]},
        {"kind": "circle", "center": [3.0, 5.5], "radius": 0.5, "velocity": [0.0, -0.4]},
    ],
}


@pytest.mark.parametrize("native", [True, False])
def test_moving_scene_is_refused_without_a_timed_gate(native: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """The numpy reference loop (no clock) always refuses; the core loop does when built without the gate."""
    import cbf_ompl.planning.native_loop as native_loop_module

    monkeypatch.setattr(native_loop_module._core, "TIMED_GATE", False)  # noqa: SLF001 - a core built without time
    scene = Scene.from_dict(MOVING)
    robot = make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=10)
    planner.use_native_loop = native
    ss.setPlanner(planner)
    ss.setup()
    # Planning the obstacles as standing still would be an unsafe answer: a SceneError naming the motion.
    with pytest.raises(SceneError) as err:
        planner._ensure_loop()  # noqa: SLF001
    assert err.value.field == "obstacles[0].velocity"


def grow_core(scene: Scene, iterations: int, cost: str, seed: int = 5) -> tuple[SearchTree, Any]:
    """The core loop alone on ``scene`` with the single integrator.

    No OMPL setup: its time-less checks are branch mv-edge's to make time-aware.
    """
    robot = make_robot("single-integrator")
    explore = ExploratorySteering(robot, scene.barriers(), hold_steps=3)
    exact = ExactSteering(robot, scene.barriers(), max_steps=100, tolerance=0.1)
    tree = SearchTree(robot.state_dim, robot.control_dim, robot.workspace_dim)
    tree.add_root(np.asarray(scene.start, dtype=float))
    config = GrowthConfig(
        range=1.5, rewire_factor=6.0, goal_bias=0.05, goal_extension_range=4.0, goal_any_vertex=False,
        rewire=True, ext_to_goal=True, goal=GoalDisc(tuple(scene.goal), scene.goal_radius), min_extension=0.05,
        informed_fraction=0.5, goal_edge_cut=True, cost=cost,
    )
    loop = native_loop(tree, explore, exact, robot, scene, config, seed, shortcut_max_steps=400)
    assert loop is not None
    done = 0
    while done < iterations:
        done += loop.run(iterations - done, 60.0).iterations
    return tree, loop


@pytest.mark.skipif(
    not getattr(_core, "TIMED_GATE", False),
    reason="the core's steering has no time-aware gate yet (TIMED_GATE false: branch mv-core's Steerer::"
    "set_time / gate_at, plan/retime.hpp), so moving obstacles are not real in the core",
)
@pytest.mark.parametrize("cost", ["length", "arrival_time"])
def test_moving_scene_trees_are_free_at_their_times(cost: str) -> None:
    scene = Scene.from_dict(MOVING)
    tree, loop = grow_core(scene, 400, cost)
    times = np.array(tree.times)
    parents = np.array(tree.parents)
    assert loop.retime_counts["retime_checks"] > 0  # rewires re-timed subtrees and were re-verified
    # Every state of every edge is free at its own time (the time rule from its parent's time),
    # against the circles moved by their motions (numpy, not the core).
    points, at = [], []
    for v in range(1, len(tree)):
        states, _, durations = tree.edge(v)
        ts = [times[parents[v]]]
        for d in durations:
            ts.append(ts[-1] + d)
        assert ts[-1] == times[v]
        points.append(states[:, :2])
        at.extend(ts)
    p, t = np.concatenate(points), np.asarray(at)
    for i, ob in enumerate(scene.obstacles):
        m = scene.motion(i)
        centre = np.asarray(ob.center) + (np.asarray(m.offset(t)) if m is not None else 0.0)
        clearance = np.linalg.norm(p - centre, axis=1) - (ob.radius + scene.robot_radius)
        assert clearance.min() > 0.0, (i, clearance.min())
    g = tree.best_goal()
    assert g >= 0
    states, _, durations = tree.dense_trajectory(g)
    path_t = trajectory_times(durations)
    assert path_t[-1] == times[g]
    if cost == "arrival_time":
        assert tree.cost(g) == path_t[-1]
    # The solution once more through the scene's own barriers, obstacles placed at each state's time.
    for q, tk in zip(states, path_t):
        assert np.all(scene.snapshot(float(tk)).barriers().min_value(q[None, :2]) > 0.0)
