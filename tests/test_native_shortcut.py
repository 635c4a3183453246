"""Path shortcutting in the core (``native/src/plan/shortcut.hpp``) against the Python reference.

:class:`cbf_ompl.planning.shortcut.PathShortcutter` is the specification.
On the same tree and the same best path, the core's walk must apply the same
shortcuts: with the reference on the core's exact steering (rows one by one,
the same pruning) the trees are compared exactly, as in
``tests/test_native_planner.py``; with the reference on the numpy lockstep
steering (no pruning) the same pairs are chosen and the costs agree within
the core-vs-numpy steering tolerance. The planner runs the walk inside the
core's slices; fed the same samples it grows the tree the reference loop plus
the Python walk grows, counts the shortcuts in ``statistics()`` and reports
each improvement to the problem definition.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ompl import base as ob
from ompl import util as ou

from cbf_ompl import load_scene, make_robot, verify_path
from cbf_ompl.native import _core
from cbf_ompl.native.steering import exact_options
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.ompl_edge.setups import make_geometric_setup, seed_ompl
from cbf_ompl.planning.native_loop import NativeLoop
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.planning.shortcut import PathShortcutter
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

EPS = _core.COST_EPS
# Core vs numpy exact steering: test_steering.py::test_core_agrees_with_numpy_reference
# holds the states to 1e-9..1e-7 per step; over the hundreds of steps of a
# path's edges the costs then agree to this relative tolerance.
STEER_RTOL = 1e-6


def _grown(seed: int, robot_name: str, scene_name: str = "paper", iterations: int = 600, scene: Any = None) -> tuple:
    """A tree grown by the core without shortcutting, until it has a solution, and its planner."""
    scene = scene or load_scene(scene_name)
    p, loop, tree, robot = core_loop(seed, scene, robot_name, path_shortcut=False)
    done = 0
    while done < iterations:
        done += loop.run(iterations - done, 1e9).iterations
    return p, tree, scene, robot


def _reference_walk(p: CBFRRTstar, tree: Any, native: bool, walker: PathShortcutter | None = None) -> list:
    if walker is None:
        steering = p.exact_steering(int(p.get_param("shortcut_max_steps")))
        if not native:
            steering.core = None  # the numpy lockstep reference
        walker = PathShortcutter(steering, EPS, "tried", _span(p))
    best = tree.best_goal()
    found = walker.shortcuts(tree.chain(best), tree.states, tree.costs)
    for sc in found:
        tree.reparent(sc.vertex, sc.parent, sc.cost, sc.edge, sc.arc)
    return found


def _span(p: CBFRRTstar, max_steps: int | None = None) -> float:
    """The core's candidate span for this planner's shortcut steering (the reference gets the same)."""
    steering = p.exact_steering(int(max_steps or p.get_param("shortcut_max_steps")))
    return float(_core._testing.shortcut_span(steering.core, exact_options(steering)))


def _core_walk(
    p: CBFRRTstar, tree: Any, max_steps: int | None = None, walks: int = 1, budget: float = math.inf
) -> Any:
    """(shortcuts, attempts, qp_solves, pairs remembered, steps, work, last attempt's work, complete) of a walk.

    A list of them for ``walks`` > 1 (one walker, each walk with ``budget`` units of steering work).
    """
    steering = p.exact_steering(int(max_steps or p.get_param("shortcut_max_steps")))
    out = _core._testing.shortcut_walk(
        tree.native, steering.core, exact_options(steering), tree.best_goal(), EPS, walks, budget
    )
    return out[0] if walks == 1 else out


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("seed", [1, 2])
def test_core_walk_applies_the_reference_shortcuts(robot_name: str, seed: int) -> None:
    """Same tree, same best path: the core's walk and the Python walk (on core steering) give the same tree."""
    p, ref_tree, _, _ = _grown(seed, robot_name)
    _, core_tree, _, _ = _grown(seed, robot_name)
    assert ref_tree.best_goal() >= 0, "no solution to shortcut"
    np.testing.assert_array_equal(ref_tree.parents, core_tree.parents)
    before = core_tree.cost(core_tree.best_goal())
    found = _reference_walk(p, ref_tree, native=True)
    shortcuts, attempts, *_ = _core_walk(p, core_tree)
    assert shortcuts == len(found) and attempts > 0
    np.testing.assert_array_equal(ref_tree.parents, core_tree.parents)
    np.testing.assert_array_equal(ref_tree.states, core_tree.states)
    np.testing.assert_allclose(ref_tree.costs, core_tree.costs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ref_tree.edge_arcs, core_tree.edge_arcs, rtol=0, atol=1e-12)
    if shortcuts:
        assert core_tree.cost(core_tree.best_goal()) < before - EPS


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_core_walk_applies_the_reference_shortcuts_in_3d(robot_name: str) -> None:
    """The same in a 3-D scene: the lower bound is over the three workspace components on both sides."""
    p, ref_tree, _, _ = _grown(1, robot_name, "columns3d", iterations=500)
    _, core_tree, _, _ = _grown(1, robot_name, "columns3d", iterations=500)
    assert ref_tree.best_goal() >= 0, "no solution to shortcut"
    walker = PathShortcutter(p.exact_steering(int(p.get_param("shortcut_max_steps"))), EPS, "tried", _span(p))
    found = _reference_walk(p, ref_tree, True, walker)
    shortcuts, attempts, *_ = _core_walk(p, core_tree)
    assert (shortcuts, attempts) == (len(found), walker.attempts)
    np.testing.assert_array_equal(ref_tree.parents, core_tree.parents)
    np.testing.assert_allclose(ref_tree.costs, core_tree.costs, rtol=0, atol=1e-12)


def test_core_walk_shortcuts_some_path() -> None:
    """The comparison above is not vacuous: on these trees the walk does reparent vertices."""
    total = 0
    for seed in (1, 2):
        p, tree, _, _ = _grown(seed, "unicycle")
        total += _core_walk(p, tree)[0]
    assert total > 0


@pytest.mark.parametrize("robot_name", ["single-integrator", "unicycle"])
def test_core_walk_matches_the_numpy_reference(robot_name: str, libm_transcendentals: None) -> None:
    """Against the numpy lockstep steering: the same (vertex, parent) pairs, costs within the steering tolerance."""
    p, ref_tree, _, _ = _grown(1, robot_name)
    _, core_tree, _, _ = _grown(1, robot_name)
    found = _reference_walk(p, ref_tree, native=False)
    shortcuts = _core_walk(p, core_tree)[0]
    assert shortcuts == len(found)
    np.testing.assert_array_equal(ref_tree.parents, core_tree.parents)
    np.testing.assert_allclose(ref_tree.costs, core_tree.costs, rtol=STEER_RTOL, atol=1e-9)
    assert shortcuts > 0


def test_failed_pairs_are_remembered_as_the_reference_does() -> None:
    """Two walks with one memory and a short budget: the core attempts what the reference attempts, walk by walk."""
    p, ref_tree, _, _ = _grown(2, "unicycle")
    _, core_tree, _, _ = _grown(2, "unicycle")
    steps = 30  # a short budget: many pairs fail (BUDGET_EXHAUSTED, an intrinsic failure)
    walker = PathShortcutter(p.exact_steering(steps), EPS, "tried", _span(p, steps))
    attempts, failed = [], []
    for _ in range(2):
        before = walker.attempts
        _reference_walk(p, ref_tree, True, walker)
        attempts.append(walker.attempts - before)
        failed.append(len(walker._failed))  # noqa: SLF001
    walks = _core_walk(p, core_tree, max_steps=steps, walks=2)
    assert [w[1] for w in walks] == attempts
    assert [w[3] for w in walks] == failed and failed[0] > 0
    # The second walk over the (mostly) same path skips the remembered pairs.
    assert walks[1][1] < walks[0][1]
    np.testing.assert_array_equal(ref_tree.parents, core_tree.parents)


@pytest.mark.parametrize("robot_name", ["single-integrator", "unicycle"])
def test_a_walk_over_an_unchanged_path_steers_nothing(robot_name: str) -> None:
    """After a walk, walking the path it left again attempts no pair, in the core and in the reference.

    Every attempt that ran to its end is remembered ("tried"): on a tree the
    path between two vertices only gets cheaper, so an attempt that gave no
    shortcut gives none later (issue 24 target 4; before, every pruned pair
    was steered again on every walk: on these trees main's second walk made
    36 and 1 attempts).
    """
    p, ref_tree, _, _ = _grown(2, robot_name)
    _, core_tree, _, _ = _grown(2, robot_name)
    walks = _core_walk(p, core_tree, walks=3)
    assert walks[0][1] > 0
    assert [w[1] for w in walks[1:]] == [0, 0]
    assert walks[0][3] == walks[0][1], "every finished attempt is remembered"
    walker = PathShortcutter(p.exact_steering(int(p.get_param("shortcut_max_steps"))), EPS, "tried", _span(p))
    _reference_walk(p, ref_tree, True, walker)
    first = walker.attempts
    assert first == walks[0][1]
    assert _reference_walk(p, ref_tree, True, walker) == [] and walker.attempts == first
    np.testing.assert_array_equal(ref_tree.parents, core_tree.parents)


@pytest.mark.parametrize("fraction", [0.0, 0.3])
def test_the_budget_ends_a_walk_at_its_first_row_past_it(fraction: float) -> None:
    """A walk with a work budget stops before the first row once its rows did that work; later walks resume it."""
    p, tree, _, _ = _grown(1, "unicycle")
    full = _core_walk(p, tree)
    assert full[7] and full[1] > 6, "the unbudgeted walk is too short to budget"
    budget = max(1.0, fraction * full[5])
    _, tree, _, _ = _grown(1, "unicycle")
    walks = _core_walk(p, tree, walks=12 if fraction else 3 * full[1], budget=budget)
    first = walks[0]
    assert not first[7]
    # Rows start only while the walk's work is below the budget.
    assert first[5] - first[6] < budget <= first[5]
    done = [k for k, w in enumerate(walks) if w[7]]
    if fraction == 0.0:
        assert all(w[1] == 1 for w in walks[: done[0] if done else None]), "one row per walk"
    assert done, "the budgeted walks never finished the path"
    for w in walks[: done[0]]:
        assert w[5] - w[6] < budget <= w[5]
    # Once a walk finished, the path is done: no further attempt.
    assert all(w[1] == 0 for w in walks[done[0] + 1 :])
    assert walks[done[0]][3] == sum(w[1] for w in walks), "each pair attempted once over the walks"


def _budgeted_run(share: float, iterations: int = 800, seed: int = 5) -> CBFRRTstar:
    scene, robot = load_scene("paper"), make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, shortcut_share=share, max_iterations=iterations)
    ss.setPlanner(planner)
    seed_ompl(seed)
    ss.solve(600.0)
    assert planner.native_loop and planner.iterations == iterations
    return planner


def test_the_planner_keeps_its_walks_within_their_share() -> None:
    """The core's walks do at most shortcut_share of the iterations' steering work, plus one row; deterministic."""
    share = 0.005
    budgeted = _budgeted_run(share)
    core = budgeted._loop._core  # noqa: SLF001
    assert core.shortcut_walks >= 2 and core.shortcut_attempts > 0
    # One row: at most shortcut_max_steps steps plus its terminal connection, each over every barrier.
    row = 2 * 400 * (_core.SHORTCUT_STEP_WORK + len(load_scene("paper").obstacles) + 4)
    head = _core.SHORTCUT_HEADSTART
    assert core.shortcut_work <= share * (head + core.growth_work) + row
    # Not vacuous: without the budget the walks do more than that.
    free = _budgeted_run(math.inf)._loop._core  # noqa: SLF001
    assert free.shortcut_work > share * (head + free.growth_work) + row
    # Deterministic: the same seed grows the same tree with the same walks.
    again = _budgeted_run(share)
    assert again._loop._core.shortcut_work == core.shortcut_work  # noqa: SLF001
    np.testing.assert_array_equal(again._tree.parents, budgeted._tree.parents)  # noqa: SLF001
    np.testing.assert_array_equal(again._tree.costs, budgeted._tree.costs)  # noqa: SLF001


def test_shortcut_share_is_checked() -> None:
    scene, robot = load_scene("paper"), make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    with pytest.raises(ParameterError) as err:
        CBFRRTstar(ss.getSpaceInformation(), scene, robot, shortcut_share=0.0)
    assert err.value.field == "shortcut_share"


# ---------------------------------------------------------------- inside the planner


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_native_loop_with_shortcuts_grows_the_reference_tree(robot_name: str) -> None:
    """The core's walk inside its slices == the Python walk after the reference loop's slices, same samples."""
    scene = load_scene("paper")
    rows = scripted_samples(make_robot(robot_name), scene, 250, seed=3)
    native = grow(scene, robot_name, rows, native=True, path_shortcut=True)
    reference = grow(scene, robot_name, rows, native=False, path_shortcut=True)
    assert native.shortcuts == reference.shortcuts
    assert_same_tree(native, reference)
    assert native.statistics()["shortcuts"] == native.shortcuts == native._loop.shortcuts  # noqa: SLF001


def test_shortcuts_are_counted_and_off_in_the_paper_preset() -> None:
    scene = load_scene("paper")
    rows = scripted_samples(make_robot("unicycle"), scene, 250, seed=3)
    on = grow(scene, "unicycle", rows, native=True)
    off = grow(scene, "unicycle", rows, native=True, path_shortcut=False)
    assert on.get_param("path_shortcut") is True and on.statistics()["shortcuts"] > 0
    assert off.statistics()["shortcuts"] == 0
    scene_p, robot = load_scene("paper"), make_robot("unicycle")
    ss = make_geometric_setup(scene_p, robot)
    paper = CBFRRTstar(ss.getSpaceInformation(), scene_p, robot, preset="paper", max_iterations=400)
    ss.setPlanner(paper)
    ss.solve(30.0)
    assert paper.get_param("path_shortcut") is False
    assert paper.statistics()["shortcuts"] == 0 and paper._loop.shortcuts == 0  # noqa: SLF001


def test_a_shortcut_improvement_reaches_the_problem_definition() -> None:
    """A cost only a shortcut reaches, as the objective's threshold: solve stops there with that path reported.

    The first run records the best cost after the first slice whose core walk
    reparented vertices (and the cost before it); the second run, on the same
    samples, has a threshold between the two, so only the shortcut meets it:
    the solve must end in that slice with the shortened path in the problem
    definition.
    """
    scene, robot_name = load_scene("paper"), "unicycle"
    rows = scripted_samples(make_robot(robot_name), scene, 400, seed=3)
    seen: list[tuple[float, float, int]] = []

    def hook(pl: CBFRRTstar) -> None:
        seen.append((pl.best_cost, float(pl.shortcuts), pl.iterations))

    first = _grow_with(scene, robot_name, rows, hook=hook)
    k = next(i for i in range(1, len(seen)) if seen[i][1] > seen[i - 1][1])
    after, before = seen[k][0], seen[k - 1][0]
    assert after < before - 1e-6
    assert first.shortcuts > 0
    threshold = after + 1e-7
    second = _grow_with(scene, robot_name, rows, threshold=threshold)
    assert second.iterations == seen[k][2]
    pdef = second.getProblemDefinition()
    assert pdef.hasExactSolution()
    cost = pdef.getSolutionPath().cost(pdef.getOptimizationObjective()).value()
    assert cost <= threshold + 1e-6 and second.reported_cost == pytest.approx(cost)


def _grow_with(scene: Any, robot_name: str, rows: np.ndarray, hook: Any = None, threshold: float | None = None) -> Any:
    robot = make_robot(robot_name)
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(
        ss.getSpaceInformation(), scene, robot, adaptive=True, goal_bias=0.0, max_iterations=len(rows)
    )
    ss.setPlanner(planner)
    ss.setup()
    if threshold is not None:
        ss.getOptimizationObjective().setCostThreshold(ob.Cost(threshold))
    sampler = ScriptedSampler(rows)
    sampler.planner = planner
    planner._vss = sampler  # noqa: SLF001
    planner.iteration_hook = hook
    # Both runs must grow the same tree: the core's generator (informed draws) is seeded from OMPL's.
    seed_ompl(3)
    ss.solve(60.0)
    return planner


# ---------------------------------------------------------------- safety


@pytest.mark.parametrize("robot_name", ROBOTS)
@settings(max_examples=examples(ci=3, dev=12), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene=scenes(), seed=st.integers(0, 2**32))
def test_shortcut_paths_are_safe(robot_name: str, scene: Any, seed: int) -> None:
    """Every edge of a tree the core shortcut (and the whole best path) passes the independent verifier."""
    p, tree, scene, robot = _grown(seed, robot_name, iterations=400, scene=scene)
    if tree.best_goal() < 0:
        return
    _core_walk(p, tree)
    parents, costs, arcs = tree.parents, tree.costs, tree.edge_arcs
    for v in range(1, len(tree)):
        assert math.isclose(costs[v], costs[parents[v]] + arcs[v], rel_tol=0, abs_tol=1e-9)
    for v in tree.chain(tree.best_goal())[1:]:
        states, controls, _ = tree.edge(int(v))
        np.testing.assert_array_equal(states[0], tree.states[parents[v]])
        np.testing.assert_array_equal(states[-1], tree.states[v])
        report = verify_path(states, scene, robot, controls)
        assert report.safe, (int(v), report)
    states, controls, _ = tree.dense_trajectory(tree.best_goal())
    assert verify_path(states, scene, robot, controls).safe


def test_a_stop_inside_shortcut_walks_leaves_a_consistent_safe_tree() -> None:
    """Stops that fire at the k-th poll, with the walk on: every slice ends whole, the tree stays consistent and safe."""
    scene, robot_name = load_scene("paper"), "unicycle"
    p, tree, _, robot = _grown(3, robot_name, iterations=50)
    loop = NativeLoop(tree, p._explore, p._exact, robot, scene, p._growth_config(), 8, shortcut_max_steps=400)  # noqa: SLF001
    for k in range(1, 40, 2):
        calls = iter(range(k))
        done, end, _ = loop._core.run(10**6, 1e9, lambda: next(calls, None) is None)  # noqa: SLF001, B023
        assert done >= 1 and end in (_core.SLICE_END["STOPPED"], _core.SLICE_END["SOLUTION"])
        loop._core.take_shortcut_events()  # noqa: SLF001
    assert loop.shortcuts > 0, "no walk ran: the stops were not tested inside one"
    assert_valid_tree(tree, scene, robot_name)
