"""Tests of cbf_ompl.ompl_edge.setups and cbf_ompl.app.demo: OMPL setups that solve, stay safe and benchmark."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og
from ompl import util as ou

from cbf_ompl.exceptions import ParameterError, SceneError
from cbf_ompl.robots import Robot, make_robot
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.ompl_edge.setups import (
    ExactMotionValidator,
    PositionDiscGoal,
    make_control_setup,
    make_geometric_setup,
    seed_ompl,
    setup_parts,
)

ROBOTS = ("single-integrator", "unicycle", "double-integrator")
SEGMENT_SPACING = 1e-3  # [m], dense sampling of straight segments

ou.setLogLevel(ou.LOG_WARN)


# ------------------------------------------------------------------ helpers


def free_points(scene: Scene, xy: np.ndarray) -> np.ndarray:
    """Independent free-space test of points ``(N, 2)``.

    Rotates into each obstacle's frame and compares with the inflated
    semi-axes, (x'/a)^2 + (y'/b)^2 > 1; the bounds are inclusive.
    """
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    ok = (xy[:, 0] >= x_lo) & (xy[:, 0] <= x_hi) & (xy[:, 1] >= y_lo) & (xy[:, 1] <= y_hi)
    r = scene.robot_radius
    for obs in scene.obstacles:
        phi = math.radians(obs.angle_deg)
        dx, dy = xy[:, 0] - obs.center[0], xy[:, 1] - obs.center[1]
        xr = math.cos(phi) * dx + math.sin(phi) * dy
        yr = -math.sin(phi) * dx + math.cos(phi) * dy
        a, b = obs.semi_axes[0] + r, obs.semi_axes[1] + r
        ok &= (xr / a) ** 2 + (yr / b) ** 2 > 1.0
    return ok  # type: ignore[no-any-return]


def dense_segments(xy: np.ndarray, spacing: float = SEGMENT_SPACING) -> np.ndarray:
    """Points every ``spacing`` metres along the polyline ``xy``, end points included."""
    pieces = [xy[:1]]
    for p0, p1 in zip(xy[:-1], xy[1:]):
        n = max(1, math.ceil(np.linalg.norm(p1 - p0) / spacing))
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        pieces.append(p0 + s * (p1 - p0))
    return np.concatenate(pieces)


def path_xy(path: Any, robot: Robot) -> np.ndarray:
    return np.array([robot.position_ompl(path.getState(i)) for i in range(path.getStateCount())], dtype=float)


def solve_until(setup: Any, total: float, chunk: float = 1.0) -> float:
    """Call ``solve`` in chunks (continuing the tree) until exact or ``total`` seconds; the time used."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < total:
        setup.solve(chunk)
        if setup.haveExactSolutionPath():
            break
    return time.perf_counter() - t0


@pytest.fixture(scope="module")
def clutter() -> Scene:
    return load_scene("clutter")


@pytest.fixture(scope="module")
def paper() -> Scene:
    return load_scene("paper")


# ------------------------------------------------------------------ control


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_cbf_rrt_solves_clutter_with_a_safe_path(clutter: Scene, robot_name: str) -> None:
    robot = make_robot(robot_name)
    seed_ompl(1)
    setup = make_control_setup(clutter, robot)
    setup.setPlanner(oc.RRT(setup.getSpaceInformation()))
    solve_until(setup, total=20.0)
    assert setup.haveExactSolutionPath()
    path = setup.getSolutionPath()
    coarse = path_xy(path, robot)
    assert free_points(clutter, coarse).all()
    assert np.linalg.norm(coarse[-1] - np.array(clutter.goal)) <= clutter.goal_radius
    # A path state is the end of a whole tree motion (up to 20 steps); the
    # safety gate certifies the straight segment between consecutive
    # propagation steps, so the path is re-propagated step by step.
    fine = oc.PathControl(path)
    fine.interpolate()
    xy = path_xy(fine, robot)
    assert len(xy) > len(coarse)
    dense = dense_segments(xy)
    bad = ~free_points(clutter, dense)
    assert not bad.any(), dense[bad][:5]
    for i in range(fine.getStateCount()):
        assert robot.state_limits_ok_ompl(fine.getState(i))
    parts = setup_parts(setup)
    assert parts.propagator is not None and parts.propagator.errors == 0
    assert parts.propagator.qp_solves > 0  # the filter did shape the motions
    # The dense check does catch a crossing: the straight start-goal line
    # passes through several obstacles.
    assert not free_points(clutter, dense_segments(np.array([clutter.start_xy, clutter.goal]))).all()


def test_seed_makes_control_planning_reproducible(clutter: Scene) -> None:
    robot = make_robot("single-integrator")
    runs = []
    for _ in range(2):
        seed_ompl(11)
        setup = make_control_setup(clutter, robot, cbf=False)
        setup.setPlanner(oc.RRT(setup.getSpaceInformation()))
        setup.solve(10.0)  # RRT stops at its first solution
        assert setup.haveExactSolutionPath()
        runs.append(path_xy(setup.getSolutionPath(), robot))
    np.testing.assert_array_equal(runs[0], runs[1])
    with pytest.raises(ParameterError, match="seed"):
        seed_ompl(0)


BENCHMARK_SCRIPT = """
import json, sys
from ompl import control as oc, tools as ot, util as ou
from cbf_ompl.robots import make_robot
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.ompl_edge.setups import make_control_setup, setup_parts

ou.setLogLevel(ou.LOG_WARN)
out = {}
for name in ("unicycle", "double-integrator"):  # C++ GoalState / Python PositionDiscGoal
    setup = make_control_setup(load_scene("clutter"), make_robot(name))
    bench = ot.Benchmark(setup, "cbf-rrt-" + name)
    bench.addPlanner(oc.RRT(setup.getSpaceInformation()))
    req = ot.Request(maxTime=0.3, maxMem=4096.0, runCount=3, displayProgress=False, saveConsoleOutput=False)
    bench.benchmark(req)
    exp = bench.getRecordedExperimentData()
    bench.saveResultsToFile(name + ".log")
    prop = setup_parts(setup).propagator
    out[name] = {"runs": [len(p.runs) for p in exp.planners], "calls": prop.calls, "errors": prop.errors}
print(json.dumps(out))
sys.stdout.flush()
"""


def test_control_setup_runs_in_benchmark(tmp_path: Path) -> None:
    # In a child process: a crash (abort) or a deadlock inside OMPL must
    # fail this test, not take the whole session down or hang it.
    proc = subprocess.run(
        [sys.executable, "-c", BENCHMARK_SCRIPT],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for name in ("unicycle", "double-integrator"):
        assert result[name]["runs"] == [3], result
        assert result[name]["calls"] > 0 and result[name]["errors"] == 0, result
        assert (tmp_path / f"{name}.log").stat().st_size > 0


def test_control_setup_pieces(paper: Scene) -> None:
    robot = make_robot("unicycle")
    setup = make_control_setup(paper, robot, dt=0.1, min_steps=2, max_steps=7, cbf=False)
    si = setup.getSpaceInformation()
    assert si.getPropagationStepSize() == pytest.approx(0.1)
    assert si.getMinControlDuration() == 2 and si.getMaxControlDuration() == 7
    parts = setup_parts(setup)
    assert parts.propagator is not None and not parts.propagator.cbf
    assert parts.state_space.getSubspaceWeight(1) == 0.0
    start = robot.state_from_ompl(parts.start)
    np.testing.assert_array_equal(start, paper.start_state(3))
    with pytest.raises(ParameterError):
        setup_parts(oc.SimpleSetup(parts.control_space))


def test_bad_problems_raise(paper: Scene) -> None:
    robot = make_robot("unicycle")
    inside = dataclasses.replace(paper, start=(9.16, 2.8))  # centre of obstacles[0]
    with pytest.raises(SceneError, match="start"):
        make_control_setup(inside, robot)
    with pytest.raises(SceneError, match="start"):
        make_geometric_setup(inside, robot)
    with pytest.raises(ParameterError, match="min_steps"):
        make_control_setup(paper, robot, min_steps=5, max_steps=2)
    with pytest.raises(ParameterError, match="max_steps"):
        make_control_setup(paper, robot, max_steps=0)


# ------------------------------------------------------------------ goal and motions


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_setup_goal_is_a_position_disc(paper: Scene, robot_name: str) -> None:
    robot = make_robot(robot_name)
    setup = make_control_setup(paper, robot, cbf=False)
    si = setup.getSpaceInformation()
    goal = setup.getProblemDefinition().getGoal()
    # A C++ GoalState: OMPL's distance is the position distance on every robot's
    # space (the double integrator's compound space too, issue 21 item 7).
    assert isinstance(goal, ob.GoalState)
    assert goal is setup_parts(setup).goal
    gx, gy = paper.goal
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = np.zeros(robot.state_dim)
        r = rng.uniform(0.0, 2.0 * paper.goal_radius)
        t = rng.uniform(-math.pi, math.pi)
        q[:2] = (gx + r * math.cos(t), gy + r * math.sin(t))
        q[2:] = rng.uniform(-1.0, 1.0, robot.state_dim - 2)  # yaw or velocity: ignored
        s = _state(si, robot, q)
        assert goal.distanceGoal(s) == pytest.approx(r, abs=1e-12)
        if abs(r - paper.goal_radius) > 1e-9:
            assert goal.isSatisfied(s) == (r <= paper.goal_radius)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_position_disc_goal_samples(paper: Scene, robot_name: str) -> None:
    robot = make_robot(robot_name)
    setup = make_geometric_setup(paper, robot)
    si = setup.getSpaceInformation()
    goal = PositionDiscGoal(si, paper, robot)
    gx, gy = paper.goal
    s = si.allocState()
    samples = []
    for _ in range(300):
        goal.sampleGoal(s)
        samples.append(robot.state_from_ompl(s))
        assert goal.isSatisfied(s)
    arr = np.array(samples)
    d = np.hypot(arr[:, 0] - gx, arr[:, 1] - gy)
    assert (d <= paper.goal_radius + 1e-12).all()
    assert np.median(d) > 0.5 * paper.goal_radius  # spread over the disc, not at its centre
    assert free_points(paper, arr[:, :2]).all()
    assert all(si.satisfiesBounds(_state(si, robot, x)) for x in arr)
    if robot.state_dim > 2:  # the other components spread over their bounds
        assert arr[:, 2].std() > 0.1
    assert 0 < goal.maxSampleCount() <= 1000 and goal.couldSample()


def _state(si: Any, robot: Robot, q: np.ndarray) -> Any:
    s = si.allocState()
    robot.state_to_ompl(q, s)
    return s


def test_exact_motion_validator_agrees_with_scene(paper: Scene) -> None:
    robot = make_robot("single-integrator")
    setup = make_geometric_setup(paper, robot)
    mv = setup_parts(setup).motion_validator
    assert isinstance(mv, ExactMotionValidator)
    rng = np.random.default_rng(0)
    p0 = rng.uniform(-1.5, 16.5, (3000, 2))
    p1 = p0 + rng.normal(0.0, 2.0, (3000, 2))
    expected = paper.segment_free(p0, p1)
    got = np.array([mv.segment_free(a[0], a[1], b[0], b[1]) for a, b in zip(p0, p1)])
    assert 0.1 < expected.mean() < 0.9
    np.testing.assert_array_equal(got, expected)
    si = setup.getSpaceInformation()
    # A segment whose ends are free but whose middle crosses obstacles[2].
    a, b = _state(si, robot, np.array([2.0, 5.0])), _state(si, robot, np.array([8.5, 5.0]))
    assert si.isValid(a) and si.isValid(b)
    assert not si.checkMotion(a, b)


# ------------------------------------------------------------------ geometric


def test_geometric_rrtstar_empty_and_paper(paper: Scene) -> None:
    robot = make_robot("unicycle")
    empty = load_scene("empty")
    for scene in (empty, paper):
        seed_ompl(3)
        setup = make_geometric_setup(scene, robot)
        setup.setPlanner(og.RRTstar(setup.getSpaceInformation()))
        solve_until(setup, total=10.0, chunk=0.5)
        assert setup.haveExactSolutionPath(), scene.name
        path = setup.getSolutionPath()
        xy = path_xy(path, robot)
        assert np.linalg.norm(xy[-1] - np.array(scene.goal)) <= scene.goal_radius
        assert free_points(scene, dense_segments(xy)).all()
        # Yaw weight 0: OMPL's path length is the reference point's arc length.
        arc = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
        assert path.length() == pytest.approx(arc, rel=1e-12)
        obj = ob.PathLengthOptimizationObjective(setup.getSpaceInformation())
        assert path.cost(obj).value() == pytest.approx(arc, rel=1e-12)
        if scene is empty:  # nearly the straight line
            direct = math.dist(scene.start_xy, scene.goal) - scene.goal_radius
            assert arc < 1.2 * direct


# ------------------------------------------------------------------ demo


