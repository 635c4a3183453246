"""Tests of the CBF-RRT / CBF-RRT* / Adaptive CBF-RRT* OMPL planner.

Runs are short (iteration-bounded or stopped at the first exact solution) so
that the file stays well under a minute. Safety of returned paths is checked
by an ellipse test written here, independent of :mod:`cbf_ompl.geometry.barriers`.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import time
from typing import Any

import numpy as np
import pytest
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og
from ompl import tools as ot
from ompl import util as ou

from cbf_ompl import ParameterError, Scene, load_scene, make_robot
from cbf_ompl.app.metrics import ellipse_distance
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.ompl_edge.setups import make_control_setup, make_geometric_setup

ou.setLogLevel(ou.LOG_WARN)

ROBOTS = ("single-integrator", "unicycle", "double-integrator")


# ---------------------------------------------------------------- helpers


def independent_free(scene: Scene, pts: np.ndarray) -> np.ndarray:
    """Whether each point is free: in the bounds, and its robot disc clear of every bare obstacle.

    Written from the scene's obstacle list only, with the exact point-to-ellipse
    distance (:func:`cbf_ompl.app.metrics.ellipse_distance`): the physical
    property the scene's containing inflation guarantees, not the barrier
    arithmetic (the last 1e-9 relative is left to the distance's rounding).
    """
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    ok = (pts[:, 0] >= x_lo) & (pts[:, 0] <= x_hi) & (pts[:, 1] >= y_lo) & (pts[:, 1] <= y_hi)
    r = scene.robot_radius
    for obs in scene.obstacles:
        ok &= ellipse_distance(pts, obs.center, obs.semi_axes, obs.angle_deg) >= r * (1.0 - 1e-9)
    return ok


def assert_polyline_free(scene: Scene, xy: np.ndarray, resolution: float = 1e-3) -> None:
    """Every vertex and every segment (sampled at ``resolution``) of ``xy`` is free."""
    assert independent_free(scene, xy).all(), "a path state is in collision"
    for p0, p1 in zip(xy[:-1], xy[1:], strict=True):
        k = max(1, int(math.ceil(np.linalg.norm(p1 - p0) / resolution)))
        s = np.linspace(0.0, 1.0, k + 1)[:, None]
        pts = p0 + s * (p1 - p0)
        assert independent_free(scene, pts).all(), f"segment {p0} -> {p1} is in collision"


def path_xy_geometric(path: og.PathGeometric, robot) -> np.ndarray:
    return np.array([robot.position(robot.state_from_ompl(path.getState(i))[None, :])[0] for i in range(path.getStateCount())])


def iteration_ptc(planner: CBFRRTstar, n: int, seconds: float = 30.0) -> ob.PlannerTerminationCondition:
    """Stop after ``n`` more iterations (deterministic), with a time guard.

    Through ``max_iterations``: the core runs iterations in slices and polls
    a termination condition only between them, so a condition counting
    iterations would stop somewhere in the slice after the n-th.
    """
    planner.set_param("max_iterations", planner.iterations + n)
    return ob.timedPlannerTerminationCondition(seconds)


def solve_until_exact(ss, planner: CBFRRTstar, seconds: float) -> ob.PlannerStatus:
    pdef = ss.getProblemDefinition()
    cond = ob.plannerOrTerminationCondition(
        ob.timedPlannerTerminationCondition(seconds), ob.exactSolnPlannerTerminationCondition(pdef)
    )
    return ss.solve(cond)


def make_og(scene_name: str, robot_name: str, **params) -> tuple[og.SimpleSetup, CBFRRTstar, Scene, object]:
    scene = load_scene(scene_name)
    robot = make_robot(robot_name)
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, **params)
    ss.setPlanner(planner)
    return ss, planner, scene, robot


# ---------------------------------------------------------------- solving


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_solves_empty_scene_geometric(robot_name: str) -> None:
    ou.RNG.setSeed(11)
    ss, planner, scene, robot = make_og("empty", robot_name)
    status = solve_until_exact(ss, planner, 12.0)
    assert status == ob.PlannerStatus.EXACT_SOLUTION, planner.statistics()
    path = ss.getSolutionPath()
    xy = path_xy_geometric(path, robot)
    assert np.allclose(xy[0], scene.start_xy)
    assert scene.goal_contains(xy[-1:])[0]
    assert_polyline_free(scene, xy)
    # The reported path is the best goal vertex's dense trajectory.
    assert planner.best_cost == pytest.approx(float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()), rel=1e-9)
    assert planner.first_solution_time is not None and planner.first_solution_vertices is not None
    assert planner.num_goal_trajectories >= 1


@pytest.mark.parametrize(("scene_name", "robot_name", "seed"), [("paper", "double-integrator", 3), ("clutter", "unicycle", 4)])
def test_solves_obstacle_scenes(scene_name: str, robot_name: str, seed: int) -> None:
    ou.RNG.setSeed(seed)
    ss, planner, scene, robot = make_og(scene_name, robot_name)
    status = solve_until_exact(ss, planner, 20.0)
    assert status == ob.PlannerStatus.EXACT_SOLUTION, planner.statistics()
    xy = path_xy_geometric(ss.getSolutionPath(), robot)
    assert_polyline_free(scene, xy)
    assert np.allclose(xy[0], scene.start_xy)
    assert scene.goal_contains(xy[-1:])[0]


def test_solve_stops_steering_once_the_termination_condition_fires() -> None:
    # Deterministic stand-in for "returns promptly at the deadline": the
    # planner polls ptc between the stages of an iteration, so once ptc says
    # stop, no further steering call may start.
    ou.RNG.setSeed(12)
    ss, planner, _, _ = make_og("clutter", "unicycle")
    ss.setup()
    polls = {"n": 0, "fired": False, "steer_after": 0}

    def fn() -> bool:
        polls["n"] += 1
        polls["fired"] = polls["n"] > 60
        return polls["fired"]

    planner._ensure_steering()
    for obj in (planner._explore, planner._exact):
        inner = obj.steer

        def counting(*args: Any, _inner: Any = inner, **kwargs: Any) -> Any:
            if polls["fired"]:
                polls["steer_after"] += 1
            return _inner(*args, **kwargs)

        obj.steer = counting  # type: ignore[method-assign]
    status = planner.solve(ob.PlannerTerminationCondition(fn))
    assert polls["fired"]
    assert polls["steer_after"] == 0
    assert planner.iterations > 0
    assert int(status) in (int(ob.PlannerStatus(True, True)), int(ob.PlannerStatus(True, False)), int(ob.PlannerStatus(False, False)))


def test_solves_paper_scene_single_integrator_rrt() -> None:
    ou.RNG.setSeed(3)
    ss, planner, scene, robot = make_og("paper", "single-integrator", rewire=False)
    status = solve_until_exact(ss, planner, 15.0)
    assert status == ob.PlannerStatus.EXACT_SOLUTION, planner.statistics()
    xy = path_xy_geometric(ss.getSolutionPath(), robot)
    assert_polyline_free(scene, xy)
    assert scene.goal_contains(xy[-1:])[0]


def test_solves_control_setup_unicycle() -> None:
    ou.RNG.setSeed(5)
    scene = load_scene("empty")
    robot = make_robot("unicycle")
    ss = make_control_setup(scene, robot)
    si = ss.getSpaceInformation()
    assert isinstance(si, oc.SpaceInformation)
    planner = CBFRRTstar(si, scene, robot)
    ss.setPlanner(planner)
    status = solve_until_exact(ss, planner, 12.0)
    assert status == ob.PlannerStatus.EXACT_SOLUTION, planner.statistics()
    path = ss.getSolutionPath()
    assert isinstance(path, oc.PathControl)
    n = path.getStateCount()
    assert path.getControlCount() == n - 1
    xy = np.array([robot.state_from_ompl(path.getState(i))[:2] for i in range(n)])
    assert_polyline_free(scene, xy)
    assert scene.goal_contains(xy[-1:])[0]
    # Replaying the controls with the robot's exact integrator reproduces the states.
    q = robot.state_from_ompl(path.getState(0))
    for i in range(n - 1):
        w = robot.control_from_ompl(path.getControl(i))
        q = robot.integrate(q[None, :], w[None, :], path.getControlDuration(i))[0]
        nxt = robot.state_from_ompl(path.getState(i + 1))
        assert np.allclose(q[:2], nxt[:2], atol=1e-6)
        q = nxt


# ---------------------------------------------------------------- tree invariants


def check_tree_costs(planner: CBFRRTstar) -> None:
    """Cost of every vertex = parent's cost + its edge's arc length; edges attach exactly."""
    parents, costs, arcs, X = planner.tree_parents(), planner.tree_costs(), planner.edge_arc_lengths(), planner.tree_states()
    assert parents[0] == -1 and costs[0] == 0.0
    for i in range(1, len(parents)):
        p = parents[i]
        assert 0 <= p < len(parents)
        assert costs[i] == pytest.approx(costs[p] + arcs[i], abs=1e-9)
        states, inputs, durations = planner.edge_trajectory(i)
        assert np.array_equal(states[0], X[p]), "edge does not start at the parent"
        assert np.array_equal(states[-1], X[i]), "edge does not end at the vertex"
        assert len(inputs) == len(durations) == len(states) - 1
        seg = np.linalg.norm(np.diff(states[:, :2], axis=0), axis=1).sum()
        assert arcs[i] == pytest.approx(seg, abs=1e-9)
    # Summing arcs along the parent chain (independent of the cost array).
    for i in range(len(parents)):
        total, j = 0.0, i
        while parents[j] >= 0:
            total += arcs[j]
            j = parents[j]
        assert costs[i] == pytest.approx(total, abs=1e-9)


def test_rewiring_never_raises_costs_and_costs_are_arc_sums() -> None:
    ou.RNG.setSeed(21)
    ss, planner, scene, robot = make_og("clutter", "single-integrator")
    violations: list[tuple[int, float, float]] = []
    last: list[np.ndarray] = [np.zeros(0)]

    def hook(p: CBFRRTstar) -> None:
        now = p.tree_costs()
        before = last[0]
        worse = np.flatnonzero(now[: len(before)] > before + 1e-12)
        violations.extend((int(i), float(before[i]), float(now[i])) for i in worse)
        last[0] = now

    planner.iteration_hook = hook
    ss.setup()
    status = ss.solve(iteration_ptc(planner, 80))
    assert status  # at least an approximate solution
    assert not violations
    assert planner.rewires > 0, "expected some rewiring in 80 iterations"
    check_tree_costs(planner)
    # Every tree edge is free too (dense, checked independently).
    for i in range(1, planner.vertices):
        assert_polyline_free(scene, planner.edge_trajectory(i)[0][:, :2], resolution=5e-3)


def test_path_shortcut_keeps_the_tree_consistent_and_only_lowers_costs() -> None:
    # A seed whose first paths the walk shortens within 250 iterations (5 was,
    # before the planner drew its generator at setup instead of at solve).
    ou.RNG.setSeed(7)
    ss, planner, scene, robot = make_og("paper", "unicycle", path_shortcut=True, max_iterations=250)
    assert planner.getPathShortcut() is True
    last: list[np.ndarray] = [np.zeros(0)]
    raised: list[int] = []

    def hook(p: CBFRRTstar) -> None:
        now = p.tree_costs()
        raised.extend(np.flatnonzero(now[: len(last[0])] > last[0] + 1e-12).tolist())
        last[0] = now

    planner.iteration_hook = hook
    ss.solve(60.0)
    assert planner.iterations == 250 and not raised
    assert planner.shortcuts > 0, "expected the walk to shorten the first paths"
    assert planner.statistics()["shortcuts"] == planner.shortcuts
    check_tree_costs(planner)
    states = planner.solution_states()
    assert states is not None
    assert_polyline_free(scene, states[:, :2], resolution=5e-3)
    # Improvements are recorded as they happen: the series ends at the best cost.
    costs = [p["best_cost"] for p in planner.progress]
    assert costs == sorted(costs, reverse=True) and costs[-1] == planner.best_cost
    # Same seed, same tree.
    ou.RNG.setSeed(7)
    ss2, planner2, _, _ = make_og("paper", "unicycle", path_shortcut=True, max_iterations=250)
    ss2.solve(60.0)
    assert np.array_equal(planner2.tree_states(), planner.tree_states())
    assert np.array_equal(planner2.tree_costs(), planner.tree_costs())


def test_rrt_never_rewires() -> None:
    ou.RNG.setSeed(4)
    ss, planner, _, _ = make_og("clutter", "unicycle", rewire=False)
    assert planner.getName() == "CBFRRT"
    seen: dict[int, int] = {}

    def hook(p: CBFRRTstar) -> None:
        for i, par in enumerate(p.tree_parents()):
            assert seen.setdefault(i, int(par)) == int(par), "a parent changed"

    planner.iteration_hook = hook
    ss.solve(iteration_ptc(planner, 40))
    assert planner.rewires == 0
    assert planner.iterations == 40
    check_tree_costs(planner)


def test_names() -> None:
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    assert CBFRRTstar(si, scene, robot).getName() == "CBFRRTstar"
    assert CBFRRTstar(si, scene, robot, rewire=False).getName() == "CBFRRT"
    assert CBFRRTstar(si, scene, robot, adaptive=True).getName() == "AdaptiveCBFRRTstar"
    assert CBFRRTstar(si, scene, robot, name="X").getName() == "X"


# ---------------------------------------------------------------- lifecycle


def run_seeded(seed: int) -> tuple[np.ndarray, np.ndarray]:
    ou.RNG.setSeed(seed)
    ss, planner, _, robot = make_og("clutter", "unicycle")
    ss.setup()
    ss.solve(iteration_ptc(planner, 25))
    path = ss.getSolutionPath()
    xy = np.array([robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())])
    return planner.tree_states(), xy


def test_same_seed_same_path() -> None:
    t1, p1 = run_seeded(99)
    t2, p2 = run_seeded(99)
    assert np.array_equal(t1, t2)
    assert np.array_equal(p1, p2)


@pytest.mark.parametrize("adaptive", [False, True], ids=["cbf-rrtstar", "adaptive"])
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_same_seed_and_iterations_same_tree_for_every_robot(robot_name: str, adaptive: bool) -> None:
    """Every robot's steering runs on the native core; the tree still depends only on the seed."""
    trees = []
    for _ in range(2):
        ou.RNG.setSeed(7)
        ss, planner, _, _ = make_og("paper", robot_name, adaptive=adaptive, max_iterations=120)
        ss.solve(120.0)
        assert planner.iterations == 120
        trees.append((planner.tree_states(), planner.tree_parents(), planner.tree_costs()))
    for a, b in zip(*trees):
        np.testing.assert_array_equal(a, b)


def test_clear_gives_fresh_tree_and_continue_without_clear() -> None:
    ou.RNG.setSeed(8)
    ss, planner, scene, robot = make_og("empty", "single-integrator")
    ss.solve(iteration_ptc(planner, 10))
    n1, it1 = planner.vertices, planner.iterations
    assert n1 > 1 and it1 == 10
    # A second solve without clear() continues the same tree.
    ss.solve(iteration_ptc(planner, 5))
    assert planner.iterations == 15 and planner.vertices >= n1
    assert np.array_equal(planner.tree_states()[:n1], planner.tree_states()[:n1])
    ss.clear()
    assert planner.vertices == 0 and planner.iterations == 0 and planner.progress == []
    ss.solve(iteration_ptc(planner, 5))
    assert planner.iterations == 5
    assert np.allclose(planner.tree_states()[0], scene.start_state(robot.state_dim))


def test_invalid_start() -> None:
    scene = dataclasses.replace(load_scene("paper"), start=(5.2, 5.0))  # centre of a circle
    robot = make_robot("single-integrator")
    space = robot.make_state_space(np.asarray(scene.bounds))
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(scene.validity_checker(robot))
    si = ss.getSpaceInformation()
    st, gl = si.allocState(), si.allocState()
    robot.state_to_ompl(scene.start_state(2), st)
    robot.state_to_ompl(np.asarray(scene.goal), gl)
    ss.setStartAndGoalStates(st, gl, scene.goal_radius)
    planner = CBFRRTstar(si, scene, robot)
    ss.setPlanner(planner)
    ss.setup()
    status = ob.Planner.solve(planner, 0.5)
    assert status == ob.PlannerStatus.INVALID_START


def test_invalid_goal() -> None:
    # The problem definition's goal decides (issue 21), not the scene's: its centre is in a circle.
    scene = load_scene("paper")
    robot = make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    goal = ss.getSpaceInformation().allocState()
    robot.state_to_ompl(np.array([5.2, 5.0]), goal)
    ss.setGoalState(goal, scene.goal_radius)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot)
    ss.setPlanner(planner)
    ss.setup()
    assert ob.Planner.solve(planner, 0.3) == ob.PlannerStatus.INVALID_GOAL


def test_exception_in_solve_is_crash_status() -> None:
    ss, planner, _, _ = make_og("empty", "single-integrator")

    def boom(p: CBFRRTstar) -> None:
        raise RuntimeError("hook failure")

    planner.iteration_hook = boom
    assert ss.solve(1.0) == ob.PlannerStatus.CRASH


# ---------------------------------------------------------------- parameters and data


def test_parameters() -> None:
    ss, planner, _, _ = make_og("empty", "unicycle", range=1.0, goal_bias=0.1)
    assert planner.range == 1.0 and planner.getRange() == 1.0
    planner.setRewireFactor(4.0)
    assert planner.rewire_factor == 4.0 and planner.getRewireFactor() == 4.0
    planner.exact_max_steps = 60
    s = planner.settings()
    for key in CBFRRTstar.PARAMS:
        assert key in s
    assert s["exact_max_steps"] == 60 and s["goal_bias"] == 0.1
    assert set(CBFRRTstar.suggested_ranges()) == set(CBFRRTstar.PARAMS)
    bad: list[tuple[str, object]] = [
        ("range", 0.0),
        ("range", -1.0),
        ("goal_bias", 1.5),
        ("exact_max_steps", 2.5),
        ("time_step", float("nan")),
        ("qp_backend", "nope"),
        ("alpha1", 50.0),  # alpha1 * dt > 1 for the unicycle
        ("no_such_param", 1.0),
        ("path_shortcut", 2),
        ("path_shortcut", 0.5),
        ("path_shortcut", "yes"),
        ("shortcut_max_steps", 0),
    ]
    for key, value in bad:
        with pytest.raises(ParameterError) as err:
            planner.set_param(key, value)
        assert key in str(err.value)
    with pytest.raises(ParameterError):
        CBFRRTstar(ss.getSpaceInformation(), load_scene("empty"), make_robot("unicycle"), range=-2.0)


def test_planner_data_statistics_progress() -> None:
    ou.RNG.setSeed(2)
    ss, planner, _, _ = make_og("empty", "single-integrator")
    ss.solve(iteration_ptc(planner, 30))
    pd = planner.planner_data()
    assert pd.numVertices() == planner.vertices
    assert pd.numEdges() == planner.vertices - 1
    assert pd.numStartVertices() == 1
    assert pd.numGoalVertices() == int(planner.tree_goal_mask().sum())
    gc.collect()
    _ = [np.zeros(1000) for _ in range(100)]  # churn the allocator: states must be owned by pd
    X = planner.tree_states()
    robot = planner.robot
    for i in (0, 1, planner.vertices - 1):
        assert np.array_equal(robot.state_from_ompl(pd.getVertex(i).getState()), X[i])
    parents = planner.tree_parents()
    for i in range(1, planner.vertices):
        assert pd.edgeExists(int(parents[i]), i)
    stats = planner.statistics()
    assert stats["iterations"] == 30 and stats["vertices"] == planner.vertices
    assert stats["qp_solves"] > 0
    assert planner.progress and planner.progress[-1]["iterations"] == 30
    assert CBFRRTstar.progress_properties() == sorted(CBFRRTstar.progress_properties())
    rows = planner.progress_ompl()
    assert set(rows[0]) == {"time REAL", *CBFRRTstar.progress_properties()}


def test_adaptive_uses_sampler_hook() -> None:
    ou.RNG.setSeed(6)
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    fed: list[float] = []

    class RecordingSampler(ob.ValidStateSampler):
        def __init__(self, si_) -> None:
            super().__init__(si_)
            self.si_ = si_
            self.adaptations = 0
            self.inner = si_.allocStateSampler()

        def sample(self, s) -> bool:
            self.inner.sampleUniform(s)
            return True

        def sampleNear(self, s, near, d) -> bool:
            return self.sample(s)

        def add_goal_trajectory(self, states, cost) -> None:
            assert states.ndim == 2 and states.shape[1] == 2
            fed.append(float(cost))
            self.adaptations += 1

    si.setValidStateSamplerAllocator(lambda si_: RecordingSampler(si_))
    planner = CBFRRTstar(si, scene, robot, adaptive=True)
    ss.setPlanner(planner)
    ss.solve(iteration_ptc(planner, 60))
    assert planner.num_goal_trajectories == len(fed) > 0
    assert planner.sampler_adaptations == len(fed)
    assert [g.cost for g in planner.goal_trajectories] == fed


def test_adaptive_with_cross_entropy_sampler() -> None:
    from cbf_ompl.planning import cross_entropy as sampler

    ou.RNG.setSeed(13)
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    sampler.install(si, robot)
    planner = CBFRRTstar(si, scene, robot, adaptive=True)
    ss.setPlanner(planner)
    ss.solve(iteration_ptc(planner, 60))
    vss = planner._vss
    assert isinstance(vss, sampler.CrossEntropySampler)
    assert vss.num_goal_trajectories == planner.num_goal_trajectories > 0
    stats = planner.statistics()
    assert isinstance(stats["sampler_adaptations"], int)


# ---------------------------------------------------------------- Benchmark


def test_benchmark_next_to_rrtstar(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    ou.RNG.setSeed(1)
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    ss = make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    b = ot.Benchmark(ss, "cbf")
    b.addPlannerAllocator(lambda si_: CBFRRTstar(si_, scene, robot))
    b.addPlannerAllocator(lambda si_: CBFRRTstar(si_, scene, robot, rewire=False))
    b.addPlanner(og.RRTstar(si))
    stats: list[dict] = []

    def post(planner, run) -> None:
        if isinstance(planner, CBFRRTstar):
            stats.append(planner.statistics())

    b.setPostRunEvent(post)
    b.benchmark(ot.Request(maxTime=0.4, maxMem=4096.0, runCount=2, displayProgress=False, saveConsoleOutput=False))
    exp = b.getRecordedExperimentData()
    names = sorted(p.name for p in exp.planners)
    assert names == ["geometric_CBFRRT", "geometric_CBFRRTstar", "geometric_RRTstar"]
    for pl in exp.planners:
        assert len(pl.runs) == 2
        if "CBF" in pl.name:
            for run in pl.runs:
                # Status codes: 5 approximate, 6 exact, 7 crash.
                assert run["status ENUM"] in {str(int(ob.PlannerStatus(True, a))) for a in (False, True)}
                assert run["solved BOOLEAN"] == "1"
    assert len(stats) == 4 and all(s["vertices"] > 1 for s in stats)
    b.saveResultsToFile(str(tmp_path / "bench.log"))
    assert (tmp_path / "bench.log").stat().st_size > 0
    del b
    gc.collect()


@pytest.mark.parametrize("control", [False, True])
def test_stops_once_the_objectives_cost_threshold_is_met(control: bool) -> None:
    # As og.RRTstar does: a satisfied threshold ends solve() before the time or iteration limit.
    scene, robot = load_scene("empty"), make_robot("unicycle")
    ss = make_control_setup(scene, robot) if control else make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=3000)
    ss.setPlanner(planner)
    pdef = ss.getProblemDefinition()
    obj = pdef.getOptimizationObjective()
    straight = math.dist(scene.start[:2], scene.goal) - scene.goal_radius
    threshold = 1.25 * straight
    obj.setCostThreshold(ob.Cost(threshold))
    ou.RNG.setSeed(3)
    assert ss.solve(60.0)
    assert pdef.hasExactSolution()
    assert planner.iterations < 3000, "the threshold should have stopped the run"
    assert planner.best_cost <= threshold
    path = pdef.getSolutionPath()
    geometric = path.asGeometric() if control else path
    assert obj.isSatisfied(geometric.cost(obj))
    # Without a threshold the same seed runs to the iteration limit.
    obj.setCostThreshold(ob.Cost(0.0))
    planner.clear()
    ou.RNG.setSeed(3)
    planner.max_iterations = 200
    ss.solve(60.0)
    assert planner.iterations == 200
