"""Dynamics-aware ``simplifySolution`` and the comparable path metrics.

A simplified path of our planner must be one the robot can drive: every
step is the robot's own motion (its exact integration) under an input in
its box, and the independent verifier finds nothing unsafe.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from ompl import geometric as og

import cbf_ompl
from cbf_ompl.app.metrics import ellipse_distance, path_metrics, resample_polyline
from cbf_ompl.ompl_edge.setups import seed_ompl
from cbf_ompl.ompl_edge.simplify import planner_path, simplify_planner_path


def _solved(robot_name: str, seed: int = 1, iterations: int = 600) -> tuple[object, object, object, object]:
    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot(robot_name)
    seed_ompl(seed)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=iterations)
    ss.setPlanner(planner)
    ss.solve(60.0)
    assert ss.haveExactSolutionPath()
    return scene, robot, ss, planner


def _dynamics_error(robot: object, states: np.ndarray, inputs: np.ndarray, durations: np.ndarray) -> float:
    """Largest gap between a state and the robot's exact motion from the previous one."""
    worst = 0.0
    for k in range(len(durations)):
        nxt = robot.integrate(states[k][None], inputs[k][None], float(durations[k]))[0]
        gap = robot.wrap((nxt - states[k + 1])[None])[0] if robot.name == "unicycle" else nxt - states[k + 1]
        if robot.name == "unicycle":
            gap[2] = math.remainder(float(nxt[2] - states[k + 1][2]), 2 * math.pi)
        worst = max(worst, float(np.max(np.abs(gap))))
    return worst


@pytest.mark.parametrize("robot_name", ["unicycle", "double-integrator", "single-integrator"])
def test_simplified_path_is_drivable_safe_and_shorter(robot_name: str) -> None:
    scene, robot, _, planner = _solved(robot_name)
    before = planner_path(planner)
    out = simplify_planner_path(planner)
    states, inputs, durations = out.states, out.inputs, out.durations
    assert len(inputs) == len(durations) == len(states) - 1
    assert np.all(durations > 0)
    assert _dynamics_error(robot, states, inputs, durations) < 1e-9
    report = cbf_ompl.verify_path(states, scene, robot, inputs)
    assert report.safe and report.unsafe_inputs == 0
    assert np.allclose(states[0], before.vertices[0]) and np.allclose(states[-1], before.vertices[-1])
    assert out.costs()[-1] <= before.costs()[-1] + 1e-9
    assert len(out.vertices) <= len(before.vertices)


def test_dynamics_check_catches_a_straight_line_shortcut() -> None:
    """The consistency check can fail: OMPL's own simplifier's unicycle path is not driven motion."""
    scene, robot, ss, planner = _solved("unicycle")
    path = og.PathGeometric(ss.getSolutionPath())
    og.PathSimplifier(ss.getSpaceInformation()).simplifyMax(path)
    q = np.array([robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())])
    # Fit the best input for each straight segment: a constant (v, omega) over
    # the segment's chord cannot turn and translate along a straight line.
    worst = 0.0
    for k in range(len(q) - 1):
        d = q[k + 1, :2] - q[k, :2]
        heading = math.atan2(d[1], d[0])
        worst = max(worst, abs(math.remainder(heading - q[k, 2], 2 * math.pi)))
    assert worst > 0.05  # some segment leaves in a direction the robot is not facing


def test_simplify_solution_on_the_setup_replaces_the_path_in_place() -> None:
    scene, robot, ss, planner = _solved("unicycle", seed=2)
    before = ss.getSolutionPath().length()
    ss.simplifySolution()
    path = ss.getSolutionPath()
    q = np.array([robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())])
    assert path.length() <= before + 1e-9
    assert cbf_ompl.verify_path(q, scene, robot).safe
    expected = simplify_planner_path(planner).states
    assert np.allclose(q, expected)
    assert ss.getLastSimplificationTime() > 0.0


def test_stock_planner_keeps_ompls_simplifier() -> None:
    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot("single-integrator")
    seed_ompl(3)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    ss.setPlanner(og.RRT(ss.getSpaceInformation()))
    ss.solve(5.0)
    before = ss.getSolutionPath().length()
    ss.simplifySolution()
    assert ss.getSolutionPath().length() <= before + 1e-9


# ------------------------------------------------------------------ metrics


def test_resampling_is_at_fixed_arc_length() -> None:
    xy = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.55]])
    p = resample_polyline(xy, 0.1)
    steps = np.hypot(*np.diff(p, axis=0).T)
    # Along the path (the corner is cut by the chord at 1.0 m).
    assert len(p) == 17 and np.allclose(p[-1], xy[-1])
    assert np.allclose(steps[:10], 0.1) and steps[-1] == pytest.approx(0.05)


def test_metrics_do_not_depend_on_how_densely_a_path_is_stored() -> None:
    scene = cbf_ompl.load_scene("paper")
    t = np.linspace(0.0, math.pi / 2, 5001)
    arc = np.stack([3.0 + 2.0 * np.cos(t), 3.0 + 2.0 * np.sin(t)], axis=1)
    dense, sparse = path_metrics(arc, scene), path_metrics(arc[::50], scene)
    assert dense.smoothness == pytest.approx(sparse.smoothness, rel=0.02)
    assert dense.max_curvature == pytest.approx(0.5, rel=0.01)  # radius 2 m
    assert dense.total_turning == pytest.approx(math.pi / 2, rel=0.05)
    line = path_metrics(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), scene)
    # Rounding leaves arccos a hair below pi on collinear points (as in OMPL).
    assert line.smoothness == pytest.approx(0.0, abs=1e-9) and line.total_turning == pytest.approx(0.0, abs=1e-6)


def test_clearance_is_the_distance_of_the_robot_disc() -> None:
    scene = cbf_ompl.Scene.from_dict(
        {
            "bounds": [[0.0, 10.0], [0.0, 10.0]],
            "robot_radius": 0.25,
            "start": [1.0, 1.0],
            "goal": [9.0, 9.0],
            "goal_radius": 0.5,
            "obstacles": [{"kind": "circle", "center": [5.0, 5.0], "radius": 1.0}],
        }
    )
    # A segment passing 2.0 m from the centre between two far samples: the
    # closest point is mid-segment.
    m = path_metrics(np.array([[1.0, 7.0], [9.0, 7.0]]), scene)
    assert m.clearance == pytest.approx(2.0 - 1.0 - 0.25, abs=1e-9)
    ellipse = ellipse_distance(np.array([[4.0, 0.0], [0.0, 3.0], [0.0, 0.0]]), (0.0, 0.0), (2.0, 1.0), 0.0)
    assert np.allclose(ellipse, [2.0, 2.0, 0.0])


def test_plan_record_and_summary_carry_the_metrics(capsys: pytest.CaptureFixture[str]) -> None:
    from cbf_ompl.app import cli
    from cbf_ompl.app.plan import plan_once

    scene = cbf_ompl.load_scene("paper")
    rec = plan_once(scene, cbf_ompl.make_robot("single-integrator"), "rrt", 2.0, seed=2, with_tree=False).record
    assert rec["solved"]
    expected = path_metrics(np.asarray(rec["path"]), scene)
    for key in ("smoothness", "total_turning", "max_curvature", "clearance"):
        assert rec[key] == pytest.approx(getattr(expected, key))
    assert rec["clearance"] > 0.0
    assert cli.main(["-q", "plan", "paper", "--robot", "single-integrator", "--planner", "rrt", "--time", "2"]) == 0
    line = capsys.readouterr().out
    assert "smoothness=" in line and "turning=" in line and "max_curvature=" in line and "clearance=" in line


def test_ompls_benchmark_calls_the_cpp_simplifier_not_the_override(monkeypatch: pytest.MonkeyPatch) -> None:
    """Why instrument_benchmark exists: Benchmark's own simplify step bypasses GeometricSetup."""
    from ompl import tools as ot

    from cbf_ompl.ompl_edge.simplify import GeometricSetup

    calls: list[int] = []
    original = GeometricSetup.simplifySolution
    monkeypatch.setattr(GeometricSetup, "simplifySolution", lambda self, *a: calls.append(1) or original(self, *a))
    scene = cbf_ompl.load_scene("paper")
    robot = cbf_ompl.make_robot("unicycle")
    seed_ompl(1)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    b = ot.Benchmark(ss, "plain")
    b.addPlannerAllocator(lambda si_: cbf_ompl.CBFRRTstar(si_, scene, robot, max_iterations=400))
    b.benchmark(ot.Request(maxTime=30.0, maxMem=4096.0, runCount=1, displayProgress=False, saveConsoleOutput=False))
    run = b.getRecordedExperimentData().planners[0].runs[0].to_dict()
    assert calls == []
    if run.get("solved BOOLEAN") in ("1", "true"):
        # OMPL's straight-line simplifier collapsed the dense path.
        assert int(run["simplified solution segments INTEGER"]) < int(run["solution segments INTEGER"]) / 10
