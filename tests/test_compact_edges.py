"""Compact edges (issue 24 item 5): the tree stores controls and durations and re-integrates the states.

The core planner registers its robot's step function with the tree
(``PlannerConfig.compact_edges``, on by default); the tree keeps only the
states re-integration does not reproduce bit for bit (the snapped end of an
exact terminal connection). Re-integrated edges must equal the steered ones
exactly (``==``): the same seed grown with and without compact storage gives
the same tree and the same edges, for every robot in 2-D and 3-D, and every
returned path passes the independent verifier and OMPL's ``check()``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ompl import util as ou

from cbf_ompl import load_scene, make_robot, verify_path
from cbf_ompl.native import _core
from cbf_ompl.ompl_edge.setups import make_geometric_setup
from cbf_ompl.planning.native_loop import _PLANNERS, _config
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.planning.tree import SearchTree

sys.path.insert(0, str(Path(__file__).resolve().parent / "native"))
from core3d import ROBOTS as ROBOTS_3D  # noqa: E402
from core3d import make_planner, random_scene  # noqa: E402

from planner_helpers import ROBOTS, prepared_planner  # noqa: E402

ou.setLogLevel(ou.LOG_WARN)


def _planner_2d(robot_name: str, seed: int, compact: bool, tree: SearchTree | None = None) -> tuple[Any, SearchTree]:
    scene = load_scene("paper")
    robot = make_robot(robot_name)
    p = prepared_planner(scene, robot, root=tree is None)
    if tree is None:
        tree = p._tree  # noqa: SLF001
    cfg = _config(p._explore, p._exact, robot, scene, p._growth_config(), False)  # noqa: SLF001
    cfg.compact_edges = compact
    core = _PLANNERS[type(p._explore.core)](tree.native, p._explore.core, p._exact.core, cfg, seed)  # noqa: SLF001
    return core, tree


def _run(core: Any, iterations: int) -> None:
    while core.iterations < iterations:  # a slice ends early at a solution
        core.run(iterations - core.iterations, 1e9)


def _assert_same_edges(a: Any, b: Any) -> None:
    """Same tree, and every edge and solution path equal exactly (no tolerance)."""
    assert len(a) == len(b)
    np.testing.assert_array_equal(np.asarray(a.parents()), np.asarray(b.parents()))
    np.testing.assert_array_equal(np.asarray(a.states()), np.asarray(b.states()))
    np.testing.assert_array_equal(np.asarray(a.costs()), np.asarray(b.costs()))
    for v in range(1, len(a)):
        for x, y in zip(a.edge(v), b.edge(v)):
            assert x.shape == y.shape and np.array_equal(x, y), v
    for g in a.goal_ids():
        for x, y in zip(a.dense_path(int(g)), b.dense_path(int(g))):
            assert np.array_equal(x, y)


def _assert_compact(compact: Any, dense: Any) -> None:
    assert compact.has_integrator and not dense.has_integrator
    # Without an integrator every state but each edge's first (its parent's) is kept.
    assert dense.kept_state_rows == dense.live_pool_rows
    # With one, at most the snapped end of each edge.
    assert compact.kept_state_rows <= len(compact) - 1
    assert compact.kept_state_rows < 0.2 * compact.live_pool_rows


@pytest.fixture(scope="module", params=ROBOTS)
def grown_2d(request: pytest.FixtureRequest) -> tuple[Any, SearchTree, Any, SearchTree]:
    """One seed grown 400 iterations on the paper scene with compact and with dense storage (read only)."""
    a, ta = _planner_2d(request.param, 7, compact=True)
    b, tb = _planner_2d(request.param, 7, compact=False)
    _run(a, 400)
    _run(b, 400)
    return a, ta, b, tb


def test_compact_edges_reintegrate_exactly_2d(grown_2d: tuple[Any, SearchTree, Any, SearchTree]) -> None:
    a, ta, _, tb = grown_2d
    assert a.rewires > 0 and len(ta.goal_indices()) > 0
    _assert_same_edges(ta.native, tb.native)
    _assert_compact(ta.native, tb.native)


@pytest.mark.parametrize("robot", sorted(ROBOTS_3D))
def test_compact_edges_reintegrate_exactly_3d(robot: str) -> None:
    scene = random_scene(np.random.default_rng(21), 15)
    ta, a = make_planner(robot, scene, seed=5, compact=True)
    tb, b = make_planner(robot, scene, seed=5, compact=False)
    _run(a, 200)
    _run(b, 200)
    assert a.rewires > 0
    _assert_same_edges(ta, tb)
    _assert_compact(ta, tb)


def _random_edge(rng: np.random.Generator, start: np.ndarray, nu: int, steps: int) -> tuple[np.ndarray, ...]:
    states = np.vstack([start, rng.uniform(0.0, 5.0, (steps, len(start)))])
    return states, rng.uniform(-1.0, 1.0, (steps, nu)), np.full(steps, 0.05)


def test_edges_the_integrator_does_not_reproduce_are_kept_exactly() -> None:
    """Edges given from Python (the numpy reference loop's) need not follow the core's integration.

    Some are added before a planner registers its integrator (re-stored then),
    some after (kept as given); both come back exactly as given.
    """
    rng = np.random.default_rng(3)
    scene = load_scene("paper")
    robot = make_robot("unicycle")
    tree = SearchTree(robot.state_dim, robot.control_dim)
    tree.add_root(scene.start_state(robot.state_dim))
    given = {}
    for _ in range(5):
        e = _random_edge(rng, tree.state(0), robot.control_dim, 6)
        given[tree.add_vertex(e[0][-1], 0, 1.0, e, False, 1.0)] = e
    assert not tree.native.has_integrator
    core, _ = _planner_2d("unicycle", 3, compact=True, tree=tree)
    assert tree.native.has_integrator
    _run(core, 100)
    e = _random_edge(rng, tree.state(7), robot.control_dim, 4)
    given[tree.add_vertex(e[0][-1], 7, tree.cost(7) + 1.0, e, False, 1.0)] = e
    for v, e in given.items():
        for x, y in zip(tree.edge(v), e):
            assert np.array_equal(x, y)


def test_compact_edges_survive_rewiring_and_pool_compaction() -> None:
    """A long run reparents many vertices (abandoned rows, in-place compaction): its edges still re-integrate."""
    a, ta = _planner_2d("single-integrator", 2, compact=True)
    b, tb = _planner_2d("single-integrator", 2, compact=False)
    _run(a, 1500)
    _run(b, 1500)
    assert a.rewires > 200
    assert ta.native.pool_rows <= 2 * ta.native.live_pool_rows + 1024
    _assert_same_edges(ta.native, tb.native)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_paths_of_compact_trees_pass_the_verifier_and_check(robot_name: str) -> None:
    scene = load_scene("paper")
    robot = make_robot(robot_name)
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=600)
    ss.setPlanner(planner)
    ss.setup()
    assert ss.solve(60.0) and ss.haveExactSolutionPath()
    assert planner._tree.native.has_integrator  # noqa: SLF001 - the default is compact
    assert ss.getSolutionPath().check()
    states, controls, _ = planner._tree.dense_trajectory(planner._tree.best_goal())  # noqa: SLF001
    assert verify_path(states, scene, robot, controls).safe
    assert verify_path(planner.solution_states(), scene, robot).safe


def test_compact_pool_holds_about_the_controls_alone(grown_2d: tuple[Any, SearchTree, Any, SearchTree]) -> None:
    """Memory grows with the steps' controls: a step costs nu doubles, plus few durations and kept states.

    Dense storage took nx + nu + 1 doubles a step; storing the controls and
    every duration would still take nu + 1.
    """
    _, ta, _, _ = grown_2d
    tree = ta.native
    nx, nu, steps = tree.state_dim, tree.control_dim, tree.pool_rows
    per_vertex = 40 * len(tree)  # offsets and counts
    assert tree.pool_bytes - per_vertex <= 8 * steps * (nu + 0.5), (tree.pool_bytes, steps)
    assert tree.pool_bytes < 8 * steps * (nx + nu + 1) / 2


def _unicycle_planner(compact: bool) -> tuple[Any, Any]:
    """The unicycle's core planner whose exact steerer has other parameters than its exploratory one."""
    normals = np.vstack([np.eye(2), -np.eye(2)])
    rows = {"ellipse": np.ascontiguousarray([[4.0, 4.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0],
                                             [7.0, 2.5, 4.0, 0.0, 0.0, 1.0, 1.0, 4.0]]),
            "half_plane": np.ascontiguousarray(np.hstack([normals, np.array([[10.0], [10.0], [0.0], [0.0]])]))}
    kw = dict(dt=0.05, alpha1=1.0, alpha2=1.0, margin=1e-8, clf_rate=2.0, slack_weight=1e3, max_backtracks=4)
    explore = _core.UnicycleSteering([0.0, 1.0, -3.0, 3.0, 0.2, 0.0], rows, **kw)
    exact = _core.UnicycleSteering([0.0, 0.8, -2.0, 2.5, 0.3, 1.0], rows, **kw)  # paper CLF, other limits and d
    tree = _core.Tree(3, 2, 2)
    tree.add_root(np.array([0.5, 0.5, 0.0]))
    cfg = _core.PlannerConfig()
    cfg.sample_low, cfg.sample_high = [0.0, 0.0, -np.pi], [10.0, 10.0, np.pi]
    cfg.goal, cfg.goal_radius = [9.5, 9.5], 0.6
    cfg.compact_edges = compact
    return _core.UnicyclePlanner(tree, explore, exact, cfg, 11), tree


def test_edges_vouched_for_by_either_steerer_reintegrate_exactly() -> None:
    """The planner's edges vouch for their states (uni-bound): also those of an exact steerer with other parameters."""
    a, ta = _unicycle_planner(True)
    b, tb = _unicycle_planner(False)
    _run(a, 400)
    _run(b, 400)
    assert a.rewires > 0
    _assert_same_edges(ta, tb)
    _assert_compact(ta, tb)
