"""The native search tree (cbf_ompl.planning.tree.SearchTree) against brute-force numpy.

Neighbour queries are compared with the numpy expressions the planner used
before the tree went native (einsum squared distances, goal leaves masked,
argmin / flatnonzero), for equality, ties included; cost propagation with a
recomputation from scratch; paths with the edges they are made of.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cbf_ompl
from cbf_ompl.ompl_edge.setups import seed_ompl
from cbf_ompl.planning.tree import SearchTree, near_radius

NX, NU = 3, 2


def _edge(a: np.ndarray, b: np.ndarray, steps: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A straight dense edge a -> b (last state exactly b) with made-up controls."""
    s = np.linspace(a, b, steps + 1)
    s[-1] = b
    return s, np.full((steps, NU), 0.5), np.full(steps, 0.05)


def _arc(edge: tuple[np.ndarray, np.ndarray, np.ndarray]) -> float:
    d = np.diff(edge[0][:, :2], axis=0)
    return float(np.sqrt((d * d).sum(axis=1)).sum())


def _random_tree(points: np.ndarray, goal_every: int, rng: np.random.Generator) -> SearchTree:
    """A tree over ``points`` (row 0 the root), each vertex hung on a random non-goal earlier one."""
    tree = SearchTree(NX, NU)
    tree.add_root(points[0])
    for i in range(1, len(points)):
        candidates = np.flatnonzero(~np.asarray(tree.goal_mask))
        parent = int(rng.choice(candidates))
        e = _edge(tree.state(parent), points[i])
        is_goal = goal_every > 0 and i % goal_every == 0
        tree.add_vertex(points[i], parent, tree.cost(parent) + _arc(e), e, is_goal, _arc(e))
    return tree


def _brute_d2(tree: SearchTree, q: np.ndarray) -> np.ndarray:
    P = np.array(tree.states[:, :2])
    d2 = np.einsum("ij,ij->i", P - q, P - q)
    d2[np.asarray(tree.goal_mask)] = np.inf
    return d2


coords = st.sampled_from([0.0, 0.5, 1.0, 2.0, -1.0, 3.25])  # a coarse lattice: many ties and duplicates


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 300),
    lattice=st.booleans(),
    goal_every=st.sampled_from([0, 2, 5]),
    seed=st.integers(0, 2**31 - 1),
    queries=st.lists(st.tuples(coords, coords), min_size=1, max_size=8),
)
def test_nearest_and_near_equal_brute_force(n: int, lattice: bool, goal_every: int, seed: int, queries) -> None:
    rng = np.random.default_rng(seed)
    if lattice:
        pts = np.zeros((n, NX))
        pts[:, :2] = rng.choice([0.0, 0.5, 1.0, 2.0, -1.0], size=(n, 2))
    else:
        pts = rng.uniform(-5.0, 5.0, (n, NX))
        pts[n // 2 :] = pts[: n - n // 2]  # duplicates
    tree = _random_tree(pts, goal_every, rng)
    qs = [np.array(q) for q in queries] + [rng.uniform(-6.0, 6.0, 2)]
    for q in qs:
        d2 = _brute_d2(tree, q)
        i, dq = tree.nearest(q)
        assert i == int(np.argmin(d2))  # lowest id among equals, as argmin
        assert dq == d2[i]
        for r in (0.0, 0.5, 1.0, 1.5, 4.0):
            ids, dn = tree.near(q, r)
            expected = np.flatnonzero(d2 <= r * r)
            np.testing.assert_array_equal(ids, expected)
            np.testing.assert_array_equal(dn, d2[expected])


def test_queries_on_many_points_use_several_index_levels() -> None:
    rng = np.random.default_rng(5)
    pts = rng.uniform(0.0, 100.0, (5000, NX))
    tree = _random_tree(pts, 0, rng)
    for q in rng.uniform(-10.0, 110.0, (100, 2)):
        d2 = _brute_d2(tree, q)
        assert tree.nearest(q)[0] == int(np.argmin(d2))
        np.testing.assert_array_equal(tree.near(q, 2.0)[0], np.flatnonzero(d2 <= 4.0))


def test_three_dimensional_reference_point() -> None:
    rng = np.random.default_rng(2)
    tree = SearchTree(6, 3, workspace_dim=3)
    pts = rng.uniform(-1.0, 1.0, (400, 6))
    tree.add_root(pts[0])
    for i in range(1, len(pts)):
        s = np.vstack([pts[i - 1], pts[i]])
        tree.add_vertex(pts[i], i - 1, float(i), (s, np.zeros((1, 3)), np.ones(1)), False, 1.0)
    assert tree.workspace_dim == 3
    for q in rng.uniform(-1.2, 1.2, (50, 3)):
        diff = pts[:, :3] - q
        d2 = ((diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1]) + diff[:, 2] * diff[:, 2])
        assert tree.nearest(q)[0] == int(np.argmin(d2))
        np.testing.assert_array_equal(tree.near(q, 0.3)[0], np.flatnonzero(d2 <= 0.09))
    with pytest.raises(ValueError, match="point"):
        tree.nearest(np.zeros(2))


def _recomputed_costs(tree: SearchTree) -> np.ndarray:
    parents, arcs = np.asarray(tree.parents), np.asarray(tree.edge_arcs)
    cost = np.full(len(tree), np.nan)
    cost[0] = 0.0
    for v in range(len(tree)):
        chain = tree.chain(v)
        cost[v] = float(np.sum(arcs[chain[1:]]))
        assert chain[0] == 0 and all(parents[b] == a for a, b in zip(chain[:-1], chain[1:]))
    return cost


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 120), rewires=st.integers(1, 200))
def test_reparent_propagates_costs_like_a_recomputation(seed: int, n: int, rewires: int) -> None:
    rng = np.random.default_rng(seed)
    tree = _random_tree(rng.uniform(0.0, 10.0, (n, NX)), 0, rng)
    for _ in range(rewires):
        j = int(rng.integers(1, n))
        descendants = set()
        stack = [j]
        while stack:
            v = stack.pop()
            descendants.add(v)
            stack.extend(int(c) for c in tree.children(v))
        allowed = [v for v in range(n) if v not in descendants]
        p = int(rng.choice(allowed))
        e = _edge(tree.state(p), tree.state(j))
        tree.reparent(j, p, tree.cost(p) + _arc(e), e, _arc(e))
        assert tree.parents[j] == p and j in tree.children(p)
    np.testing.assert_allclose(tree.costs, _recomputed_costs(tree), rtol=0.0, atol=1e-9)
    # Children lists agree with the parent array.
    parents = np.asarray(tree.parents)
    for v in range(n):
        np.testing.assert_array_equal(tree.children(v), np.flatnonzero(parents == v))


def test_reparent_refuses_cycles_and_the_root() -> None:
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.0, 1.0, (4, NX))
    tree = SearchTree(NX, NU)
    tree.add_root(pts[0])
    for i in (1, 2, 3):  # a chain 0 - 1 - 2 - 3
        tree.add_vertex(pts[i], i - 1, float(i), _edge(pts[i - 1], pts[i]), False, 1.0)
    with pytest.raises(ValueError, match="descendants"):
        tree.reparent(1, 3, 0.5, _edge(pts[3], pts[1]), 0.5)
    with pytest.raises(ValueError, match="descendants"):
        tree.reparent(2, 2, 0.5, _edge(pts[2], pts[2]), 0.5)
    with pytest.raises(ValueError, match="root"):
        tree.reparent(0, 1, 0.5, _edge(pts[1], pts[0]), 0.5)
    with pytest.raises(IndexError, match="out of range"):
        tree.reparent(9, 0, 0.5, _edge(pts[0], pts[1]), 0.5)
    np.testing.assert_array_equal(tree.parents, [-1, 0, 1, 2])  # nothing changed


def test_bad_edges_and_vertices_are_refused() -> None:
    tree = SearchTree(NX, NU)
    q = np.zeros(NX)
    with pytest.raises(ValueError, match="root"):
        tree.add_vertex(q, 0, 0.0, _edge(q, q), False, 0.0)
    tree.add_root(q)
    with pytest.raises(ValueError, match="controls"):
        tree.add_vertex(q, 0, 0.0, (np.zeros((3, NX)), np.zeros((3, NU)), np.zeros(2)), False, 0.0)
    with pytest.raises(ValueError, match="states"):
        tree.add_vertex(q, 0, 0.0, (np.zeros((1, NX)), np.zeros((0, NU)), np.zeros(0)), False, 0.0)
    with pytest.raises(IndexError):
        tree.add_vertex(q, 5, 0.0, _edge(q, q), False, 0.0)
    with pytest.raises(ValueError, match="q"):
        tree.add_vertex(np.zeros(2), 0, 0.0, _edge(q, q), False, 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        tree.add_vertex(np.array([0.0, np.nan, 0.0]), 0, 0.0, _edge(q, q), False, 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        tree.nearest(np.array([np.inf, 0.0]))
    with pytest.raises(ValueError, match="non-finite"):
        tree.near(np.array([np.nan, 0.0]), 1.0)
    assert len(tree) == 1


def test_paths_are_the_chain_of_edges() -> None:
    rng = np.random.default_rng(4)
    tree = _random_tree(rng.uniform(0.0, 5.0, (60, NX)), 7, rng)
    for v in (0, 13, 59):
        chain = tree.chain(v)
        states, controls, durations = tree.dense_trajectory(v)
        edges = [tree.edge(int(u)) for u in chain[1:]]
        assert tree.edge(0) is None
        expected = np.vstack([tree.state(0)[None, :]] + [e[0][1:] for e in edges])
        np.testing.assert_array_equal(states, expected)
        np.testing.assert_array_equal(tree.dense_states(v), expected)
        np.testing.assert_array_equal(states[-1], tree.state(v))
        assert controls.shape == (len(states) - 1, NU) and durations.shape == (len(states) - 1,)
        if edges:
            np.testing.assert_array_equal(controls, np.vstack([e[1] for e in edges]))
            np.testing.assert_array_equal(durations, np.concatenate([e[2] for e in edges]))


def test_edge_pool_compaction_keeps_every_edge() -> None:
    rng = np.random.default_rng(8)
    n = 50
    tree = _random_tree(rng.uniform(0.0, 5.0, (n, NX)), 0, rng)
    expected = {v: tree.edge(v) for v in range(1, n)}
    for k in range(3000):  # reparent leaves back and forth onto the root
        j = n - 1 - (k % 10)
        if len(tree.children(j)):
            continue
        p = 0 if k % 2 else int(tree.parents[j - 1]) if j - 1 > 0 else 0
        e = _edge(tree.state(p), tree.state(j), steps=2 + k % 5)
        tree.reparent(j, p, tree.cost(p) + _arc(e), e, _arc(e))
        expected[j] = e
    assert tree._core.pool_rows <= 2 * tree._core.live_pool_rows + 1024
    for v, e in expected.items():
        got = tree.edge(v)
        for a, b in zip(got, e):
            np.testing.assert_array_equal(a, b)


def test_views_are_read_only_and_survive_growth() -> None:
    tree = SearchTree(NX, NU)
    tree.add_root(np.zeros(NX))
    costs = tree.costs
    with pytest.raises(ValueError):
        costs[0] = 1.0
    for i in range(1, 2000):  # several buffer reallocations
        q = np.full(NX, float(i))
        tree.add_vertex(q, i - 1, float(i), _edge(tree.state(i - 1), q), False, 1.0)
    assert costs.shape == (1,) and costs[0] == 0.0  # the old view still reads its (old) buffer
    assert tree.costs.shape == (2000,) and tree.costs[-1] == 1999.0
    del tree
    assert costs[0] == 0.0


def test_goal_leaves_and_marked_solutions() -> None:
    tree = SearchTree(NX, NU)
    pts = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [2.0, 0, 0]])
    tree.add_root(pts[0])
    tree.add_vertex(pts[1], 0, 1.0, _edge(pts[0], pts[1]), False, 1.0)
    tree.add_vertex(pts[2], 1, 2.0, _edge(pts[1], pts[2]), True, 1.0)
    tree.add_vertex(pts[3], 1, 2.0, _edge(pts[1], pts[3]), True, 1.0)
    assert tree.best_goal() == 2 and tree.best_cost() == 2.0  # equal costs: the lowest id
    assert tree.nearest(np.array([2.0, 0.0]))[0] == 1  # goal leaves are not extended
    tree.mark_solution(1)
    tree.mark_solution(1)
    np.testing.assert_array_equal(tree.goal_indices(), [1, 2, 3])
    assert tree.best_goal() == 1 and tree.nearest(np.array([2.0, 0.0]))[0] == 1
    tree.clear()
    assert len(tree) == 0 and tree.best_goal() == -1 and math.isinf(tree.best_cost())
    assert tree.nearest(np.zeros(2))[0] == -1


def test_near_radius_rule() -> None:
    assert near_radius(0, 3, 6.0, 1.5) == near_radius(2, 3, 6.0, 1.5) == 1.5
    n = 100000
    assert near_radius(n, 3, 6.0, 1.5) == pytest.approx(6.0 * (math.log(n) / n) ** 0.25)


def _grown_tree(seed: int) -> tuple[np.ndarray, ...]:
    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot("unicycle")
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=150)
    ss.setPlanner(planner)
    seed_ompl(seed)
    ss.solve(600.0)
    return planner.tree_states(), planner.tree_parents(), planner.tree_costs(), planner.edge_arc_lengths()


def test_same_seed_same_tree() -> None:
    first, second = _grown_tree(11), _grown_tree(11)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)


def test_planner_tree_edges_end_at_their_vertices() -> None:
    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot("unicycle")
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=200)
    ss.setPlanner(planner)
    seed_ompl(5)
    ss.solve(600.0)
    X, parents = planner.tree_states(), planner.tree_parents()
    assert planner.rewires > 0
    for v in range(1, len(X)):
        states, _, _ = planner.edge_trajectory(v)
        np.testing.assert_array_equal(states[0], X[parents[v]])
        np.testing.assert_array_equal(states[-1], X[v])


def test_queries_inside_a_running_planner_equal_brute_force() -> None:
    """The index answers like a scan at every iteration of a real run (rewiring, goal leaves)."""
    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot("unicycle")
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=250)
    ss.setPlanner(planner)
    rng = np.random.default_rng(3)
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    checked = []

    def check(p: cbf_ompl.CBFRRTstar) -> None:
        tree = p._tree
        for q in np.column_stack([rng.uniform(x_lo, x_hi, 2), rng.uniform(y_lo, y_hi, 2)]):
            d2 = _brute_d2(tree, q)
            assert tree.nearest(q)[0] == int(np.argmin(d2))
            np.testing.assert_array_equal(tree.near(q, 1.5)[0], np.flatnonzero(d2 <= 2.25))
        checked.append(len(tree))

    planner.iteration_hook = check
    seed_ompl(3)
    ss.solve(600.0)
    assert len(checked) == 250 and planner.tree_goal_mask().any()


def test_rewire_skips_a_near_vertex_with_the_new_vertexs_own_state() -> None:
    """A duplicate state is reached with no step: no one-state edge goes to the tree (found on `office`, seed 6)."""
    from cbf_ompl import ExactSteering, load_scene, make_robot
    from cbf_ompl.planning.growth import Extension, rewire

    robot = make_robot("single-integrator")
    scene = load_scene("empty")
    exact = ExactSteering(robot, scene.barriers(), dt=0.05, max_steps=200)
    tree = SearchTree(robot.state_dim, robot.control_dim)
    root = tree.add_root(np.array([1.0, 1.0]))
    q = np.array([2.0, 1.0])
    far = np.array([[1.0, 1.0], [1.5, 2.0], [2.0, 1.0]])  # a detour: cost 2.62 m
    arc = float(np.sum(np.hypot(*np.diff(far, axis=0).T)))
    dup = tree.add_vertex(q, root, arc, (far, np.zeros((2, 2)), np.full(2, 0.5)), False, arc)
    straight = exact.steer(np.array([[1.0, 1.0]]), q[None, :])
    assert straight.reached[0]
    n = int(straight.num_states[0])
    edge = (straight.states[0, :n], straight.inputs[0, : n - 1], straight.durations[0, : n - 1])
    i_new = tree.add_vertex(q, root, float(straight.arc_length[0]), edge, False, float(straight.arc_length[0]))
    arc_new = float(straight.arc_length[0])
    ext = Extension(q, root, arc_new, arc_new, edge, np.array([dup]), np.array([0.0]), 0)
    rewires, _ = rewire(tree, exact, i_new, ext, lambda: False)
    assert rewires == 0
    assert tree.parents[dup] == root and tree.costs[dup] == pytest.approx(arc)
