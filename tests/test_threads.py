"""Planners solving at once in Python threads (issue 22).

The core releases the GIL inside a slice of iterations, so two planners in
two threads really run at the same time. Each must grow exactly the tree it
grows alone: nothing is shared between planners (the core keeps no global
state) and each planner's generator is drawn from OMPL's RNG when the
planner is set up, in the thread that sets it up, not when a thread reaches
its first slice (which would hand the seeds out in the threads' race order).
Iteration-bounded runs (``max_iterations``) make the trees deterministic.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
import pytest
from ompl import base as ob
from ompl import util as ou

from cbf_ompl import load_scene, make_robot
from cbf_ompl.ompl_edge.setups import make_geometric_setup
from cbf_ompl.planning.planner import CBFRRTstar

ou.setLogLevel(ou.LOG_WARN)

#: (scene, robot, planner options): the planners of one group, built in this order.
GROUP = (
    ("paper", "unicycle", {"max_iterations": 700}),
    ("paper", "double-integrator", {"adaptive": True, "max_iterations": 500}),
    ("office", "single-integrator", {"max_iterations": 400}),
)


def build(seed: int) -> list[tuple[Any, CBFRRTstar]]:
    """Seed OMPL, build every planner of :data:`GROUP` and set each up, in order, in this thread."""
    ou.RNG.setSeed(seed)
    out = []
    for scene_name, robot_name, opts in GROUP:
        scene, robot = load_scene(scene_name), make_robot(robot_name)
        ss = make_geometric_setup(scene, robot)
        planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, **opts)
        ss.setPlanner(planner)
        ss.setup()
        out.append((ss, planner))
    return out


def solve(ss: Any) -> Any:
    return ss.solve(ob.timedPlannerTerminationCondition(120.0))


def tree_arrays(planner: CBFRRTstar) -> dict[str, np.ndarray]:
    tree = planner._tree  # noqa: SLF001
    return {
        "states": np.array(tree.states),
        "parents": np.array(tree.parents),
        "costs": np.array(tree.costs),
        "goal": np.array(tree.goal_mask),
        "counts": np.array([planner.iterations, planner.rewires, planner.qp_solves, len(planner.goal_trajectories)]),
    }


def assert_same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def sequential(seed: int) -> list[dict[str, np.ndarray]]:
    out = []
    for ss, planner in build(seed):
        assert solve(ss)
        assert planner.native_loop
        out.append(tree_arrays(planner))
    return out


SEED = 20261223


@pytest.fixture(scope="module")
def expected() -> list[dict[str, np.ndarray]]:
    """The trees of :data:`GROUP` solved one after another in this thread, seed :data:`SEED` (read only)."""
    return sequential(SEED)


@pytest.mark.parametrize("order", ["forward", "reverse"])
def test_concurrent_solves_grow_the_sequential_trees(order: str, expected: list[dict[str, np.ndarray]]) -> None:
    group = build(SEED)
    start = threading.Barrier(len(group))
    errors: list[BaseException] = []
    statuses: list[Any] = [None] * len(group)

    def work(k: int) -> None:
        try:
            start.wait()
            statuses[k] = solve(group[k][0])
        except BaseException as e:  # noqa: BLE001 - reported in the main thread
            errors.append(e)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(len(group))]
    # Threads started against the build order reach their first slice in another order.
    for t in threads if order == "forward" else threads[::-1]:
        t.start()
    for t in threads:
        t.join(300.0)
        assert not t.is_alive(), "a solve thread hung"
    assert not errors, errors
    for k, (ss, planner) in enumerate(group):
        assert statuses[k], statuses[k]
        assert planner.iterations == GROUP[k][2]["max_iterations"]
        assert_same(tree_arrays(planner), expected[k])


def test_sequential_runs_repeat(expected: list[dict[str, np.ndarray]]) -> None:
    """The comparison above is meaningful: the same seed repeats, another seed changes the trees."""
    a, b = expected, sequential(SEED)
    for x, y in zip(a, b, strict=True):
        assert_same(x, y)
    c = sequential(SEED + 1)
    assert any(not np.array_equal(x["states"], z["states"]) for x, z in zip(a, c, strict=True))
