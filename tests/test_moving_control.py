"""Control setups on moving scenes: ``oc.SimpleSetup`` in space-time (docs/moving-ompl.md, "Control setups").

The state space is ``ob.SpaceTimeStateSpace(robot space, vMax, 0)``, the
propagators advance time (result time = start time + duration, CBF sub-steps
filtered and gated at their own start times), and a CBF motion with a refused
sub-step is invalid (its result at t = +inf): standing still is not safe when
obstacles move. Every returned path passes OMPL's own ``PathControl.check()``,
its durations match its states' times, and the independent verifier finds it
free at those times.
"""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ompl import control as oc

from cbf_ompl.app import cli
from cbf_ompl.app.planners import build
from cbf_ompl.app.verify import verify_path
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.geometry import timed
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.ompl_edge import spacetime as st
from cbf_ompl.ompl_edge.propagator import REFUSED_TIME, CbfQpPropagator
from cbf_ompl.ompl_edge.setups import make_control_setup, setup_parts
from cbf_ompl.robots import DoubleIntegrator, SingleIntegrator, Unicycle, robot_for_scene
from planner_helpers import EXPERIMENT_COLUMNS

ROBOTS = ["single-integrator", "double-integrator", "unicycle"]
DT = 0.05
# |duration_i - (t_{i+1} - t_i)|: both are sums of the same step in floats (times up to ~60 s).
DURATION_TOL = 1e-9

# A circle driving at 3 m/s (three times the robot's speed limit) head-on into the start.
RAM = {
    "name": "ram",
    "bounds": [[0.0, 10.0], [0.0, 5.0]],
    "start": [2.0, 2.5],
    "goal": [9.0, 2.5],
    "goal_radius": 0.5,
    "robot_radius": 0.2,
    "obstacles": [{"kind": "circle", "center": [5.0, 2.5], "radius": 0.5, "velocity": [-3.0, 0.0]}],
}


def _path_pairs(setup: Any, robot: Any, path: Any) -> tuple[np.ndarray, np.ndarray]:
    reader = st.StateReader(setup.getStateSpace())
    pairs = [reader.read(robot, path.getState(i)) for i in range(path.getStateCount())]
    return np.array([q for q, _ in pairs]), np.array([t for _, t in pairs])


def _check_path(setup: Any, scene: Scene, robot: Any) -> oc.PathControl:
    """The returned path (exact or approximate): OMPL's check, durations = time differences, safe at its times."""
    assert setup.haveSolutionPath()
    path = setup.getSolutionPath()
    assert path.check()  # OMPL's own replay through the propagator at the states' times
    _, times = _path_pairs(setup, robot, path)
    assert times[0] == 0.0
    durations = np.array(path.getControlDurations())
    np.testing.assert_allclose(durations, np.diff(times), rtol=0.0, atol=DURATION_TOL)
    dense = oc.PathControl(path)
    dense.interpolate()  # one propagation step per state: the robot's motion between them
    states, dense_times = _path_pairs(setup, robot, dense)
    report = verify_path(states, scene, robot, times=dense_times)
    assert report.timed and report.unsafe_states == 0 and report.unsafe_segments == 0
    return path


# --------------------------------------------------------------------------- setups


@pytest.mark.parametrize("robot", [SingleIntegrator(), DoubleIntegrator(), Unicycle()], ids=lambda r: r.name)
def test_a_moving_scene_control_setup_is_in_space_time(robot: Any) -> None:
    scene = load_scene("corridor_crossing")
    ss = make_control_setup(scene, robot)
    parts = setup_parts(ss)
    space = ss.getStateSpace()
    assert st.is_space_time(space)
    assert parts.horizon == pytest.approx(st.default_horizon(scene, robot))
    assert space.getSubspace(1).getMinTimeBound() == 0.0 and space.getSubspace(1).getMaxTimeBound() == parts.horizon
    assert parts.control_space.getDimension() == robot.control_dim  # the robot's own control space
    assert parts.propagator.space_time
    q0, t0 = st.read_state(robot, parts.start)
    assert t0 == 0.0 and np.array_equal(q0, scene.start_state(robot.state_dim))
    si = ss.getSpaceInformation()
    s = si.allocState()
    st.write_state(robot, q0, parts.horizon + 1.0, s)
    assert not si.isValid(s)  # beyond the horizon
    goal = ss.getProblemDefinition().getGoal()
    st.write_state(robot, np.r_[scene.goal, np.zeros(robot.state_dim - 2)], 7.0, s)
    assert goal.isSatisfied(s)  # the goal disc at any time


def test_static_control_setups_are_unchanged() -> None:
    scene = load_scene("paper")
    robot = Unicycle()
    ss = make_control_setup(scene, robot)
    parts = setup_parts(ss)
    assert not st.is_space_time(ss.getStateSpace()) and parts.horizon is None
    assert not parts.propagator.space_time
    # The static propagator: the same sub-steps as the steering, robot standing where one is refused.
    q0 = scene.start_state(robot.state_dim)
    w = np.array([1.0, 0.3])
    q = q0[None, :]
    steering = parts.propagator.steering
    for _ in range(3):
        q, _, status = steering.safe_step(q, robot.input_to_control(q, w[None, :]), DT)
    np.testing.assert_array_equal(parts.propagator.propagate(q0, w, 3 * DT), q[0])


def test_bad_horizons_are_refused() -> None:
    scene = load_scene("corridor_crossing")
    robot = SingleIntegrator()
    for bad in (-1.0, 0.0, math.inf, "10"):
        with pytest.raises(ParameterError) as err:
            make_control_setup(scene, robot, horizon=bad)
        assert err.value.field == "horizon"
    with pytest.raises(ParameterError, match="is shorter than"):
        make_control_setup(scene, robot, horizon=2.0)
    with pytest.raises(ParameterError, match="is shorter than"):
        build("cbf-control-rrt", scene, robot, horizon=2.0)
    with pytest.raises(ParameterError) as err:
        make_control_setup(load_scene("paper"), robot, horizon=30.0)
    assert err.value.field == "horizon"
    with pytest.raises(ParameterError) as err:
        CbfQpPropagator(scene, robot)  # a moving scene's propagator without its space-time space
    assert err.value.field == "state_space"


# --------------------------------------------------------------------------- propagators


def test_the_propagator_advances_time_and_gates_each_sub_step_at_its_own_time(monkeypatch: pytest.MonkeyPatch) -> None:
    scene = load_scene("corridor_crossing")
    robot = SingleIntegrator()
    ss = make_control_setup(scene, robot)
    prop = setup_parts(ss).propagator
    seen: list[float] = []
    real = prop.steering.safe_step

    def spy(q: Any, u: Any, dt: Any = None, t0: Any = 0.0) -> Any:
        seen.append(float(t0))
        return real(q, u, dt, t0)

    monkeypatch.setattr(prop.steering, "safe_step", spy)
    si = ss.getSpaceInformation()
    start, result = si.allocState(), si.allocState()
    st.write_state(robot, [1.0, 2.0], 3.0, start)
    control = si.allocControl()
    robot.control_to_ompl(np.array([0.5, 0.0]), control)
    prop(start, control, 3 * DT, result)
    q, t = st.read_state(robot, result)
    assert t == 3.0 + 3 * DT
    np.testing.assert_allclose(q, [1.0 + 0.5 * 3 * DT, 2.0], atol=1e-12)
    np.testing.assert_allclose(seen, [3.0, 3.0 + DT, 3.0 + 2 * DT], atol=1e-12)


def test_the_plain_propagator_integrates_exactly_and_advances_time() -> None:
    scene = load_scene("corridor_crossing")
    robot = Unicycle()
    ss = make_control_setup(scene, robot, cbf=False)
    si = ss.getSpaceInformation()
    start, result = si.allocState(), si.allocState()
    q0 = np.array([1.0, 2.0, 0.3])
    st.write_state(robot, q0, 1.5, start)
    control = si.allocControl()
    w = np.array([0.8, 0.4])
    robot.control_to_ompl(w, control)
    setup_parts(ss).propagator(start, control, 0.2, result)
    q, t = st.read_state(robot, result)
    assert t == 1.5 + 0.2
    np.testing.assert_allclose(q, robot.integrate(q0[None], w[None], 0.2)[0], atol=1e-12)


@pytest.mark.parametrize("robot", [SingleIntegrator(), Unicycle()], ids=lambda r: r.name)
def test_a_refused_sub_step_makes_the_motion_invalid(robot: Any) -> None:
    """The refused-step rule: standing still in front of a circle at 3 m/s is not a safe motion.

    At t0 = 0.6 s the circle is 0.5 m from contact: the CBF-QP cannot hold
    the barrier (it closes faster than the robot can flee), so the sub-step
    is refused; the robot standing there would still be free at t0 + dt, and
    a static scene's rule (stop at the last safe state) would hand OMPL that
    valid-looking wait. The result must be invalid instead, so OMPL never
    keeps the motion.
    """
    scene = Scene.from_dict(RAM)
    ss = make_control_setup(scene, robot)
    si = ss.getSpaceInformation()
    prop = setup_parts(ss).propagator
    q0 = scene.start_state(robot.state_dim)
    start, result = si.allocState(), si.allocState()
    st.write_state(robot, q0, 0.6, start)
    assert si.isValid(start)
    waited = si.allocState()
    st.write_state(robot, q0, 0.6 + DT, waited)
    assert si.isValid(waited)  # standing there is free at t0 + dt, but doomed
    control = si.allocControl()
    robot.control_to_ompl(np.zeros(robot.control_dim), control)
    prop(start, control, DT, result)
    q, t = st.read_state(robot, result)
    assert prop.refused_steps == 1 and t == REFUSED_TIME
    np.testing.assert_array_equal(q, q0)
    assert not si.isValid(result)
    assert si.propagateWhileValid(start, control, 1, result) == 0  # what oc.RRT and check() call
    # A path that contains the refused motion fails OMPL's check.
    path = oc.PathControl(si)
    path.append(start)
    path.append(waited, control, DT)
    assert not path.check()


def test_cbf_control_rrt_never_keeps_a_refused_motion() -> None:
    """oc.RRT with the CBF propagator on the ram scene keeps no motion: the filter cannot save the robot.

    With the default gains the circle closes faster than the rows allow from
    t = 0 on, so every sub-step is refused. A static scene's rule would give
    OMPL valid-looking waits at the start (free until the circle arrives)
    and a tree, even an approximate path, of them; the refused-step rule
    leaves the start alone and reports no path.
    """
    from ompl import base as ob

    scene = Scene.from_dict(RAM)
    robot = SingleIntegrator()
    setup, _ = build("cbf-control-rrt", scene, robot, seed=2)
    setup.solve(0.5)
    prop = setup_parts(setup).propagator
    assert prop.calls > 0 and prop.refused_steps == prop.steps
    pd = ob.PlannerData(setup.getSpaceInformation())
    setup.getPlannerData(pd)
    assert pd.numVertices() == 1
    assert not setup.haveSolutionPath()


def test_first_unreplayed_state_is_check_state_by_state() -> None:
    """OMPL's check() criterion per control, at the states' own times (what the planner reports by)."""
    from cbf_ompl.ompl_edge.control_path import first_unreplayed_state

    scene = load_scene("corridor_crossing")
    robot = SingleIntegrator()
    ss = make_control_setup(scene, robot)
    si = ss.getSpaceInformation()
    a, b = si.allocState(), si.allocState()
    st.write_state(robot, [1.0, 2.0], 0.0, a)
    control = si.allocControl()
    robot.control_to_ompl(np.array([0.5, 0.0]), control)
    si.propagate(a, control, 1, b)
    good = oc.PathControl(si)
    good.append(a)
    good.append(b, control, DT)
    assert good.check() and first_unreplayed_state(si, good) == 2
    for q, t, ompl_check in (([1.0 + 0.5 * DT + 1e-3, 2.0], DT, False), ([1.0 + 0.5 * DT, 2.0], 2 * DT, True)):
        st.write_state(robot, q, t, b)
        bad = oc.PathControl(si)
        bad.append(a)
        bad.append(b, control, DT)
        # A wrong place fails both; a wrong time only ours (OMPL's distance ignores time: DEVELOPERS.md).
        assert first_unreplayed_state(si, bad) == 1
        assert bad.check() is ompl_check


# --------------------------------------------------------------------------- planners


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_cbf_control_rrt_paths_replay_at_their_times(robot_name: str) -> None:
    scene = load_scene("corridor_crossing")
    robot = robot_for_scene(robot_name, scene)
    setup, _ = build("cbf-control-rrt", scene, robot, seed=3)
    setup.solve(1.5)
    _check_path(setup, scene, robot)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_cbf_rrtstar_control_paths_replay_at_their_times(robot_name: str) -> None:
    scene = load_scene("corridor_crossing")
    robot = robot_for_scene(robot_name, scene)
    setup, obj = build("cbf-rrtstar-control", scene, robot, seed=5, params={"max_iterations": 400})
    setup.solve(60.0)
    path = _check_path(setup, scene, robot)
    if robot_name == "single-integrator":
        assert setup.haveExactSolutionPath()
    _, times = _path_pairs(setup, robot, path)
    # Every control one propagation step; the tree's times where it made no fractional step.
    np.testing.assert_allclose(path.getControlDurations(), DT, rtol=0.0, atol=1e-15)
    tree_times = st.path_times(obj.dense_solution(obj.solution_vertex())[2])
    n = min(len(times), len(tree_times))
    if robot_name == "double-integrator":
        np.testing.assert_array_equal(times[:n], tree_times[:n])  # whole steps only: the tree's times
    else:
        assert np.all(times[:n] >= tree_times[:n] - 1e-12)  # fractional steps driven slower, later


def test_plan_json_writes_times_for_cbf_rrtstar_control(tmp_path: Path) -> None:
    out = tmp_path / "run.json"
    argv = ["plan", "corridor_crossing", "--robot", "single-integrator", "--planner", "cbf-rrtstar-control",
            "--time", "5", "--param", "max_iterations=300", "--json", str(out)]
    assert cli.main(argv) == 0
    rec = json.loads(out.read_text())
    assert rec["solved"]
    t = np.array(rec["times"])
    assert len(t) == len(rec["path"]) >= 2 and t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), DT, rtol=0.0, atol=DURATION_TOL)
    assert (rec["unsafe_states"], rec["unsafe_segments"]) == (0, 0)
    scene = load_scene("corridor_crossing")
    p = np.array(rec["path"])[:, :2]
    assert timed.point_free_at(scene, p, t).all()
    assert timed.segment_free_at(scene, p[:-1], t[:-1], p[1:], t[1:]).all()


def test_bench_runs_the_control_planners_on_a_moving_scene(tmp_path: Path) -> None:
    from cbf_ompl.app.benchmark import run_benchmark

    out = tmp_path / "bench"
    summary = run_benchmark(
        ["corridor_crossing"], "single-integrator", ["cbf-rrtstar-control", "cbf-control-rrt", "control-rrt"],
        1, 1.0, out, plots=False, progress_bar=False,
    )
    assert not summary["crashed"]
    con = sqlite3.connect(out / "benchmark.db")
    columns = [r[1] for r in con.execute("PRAGMA table_info(experiments)")]
    assert columns == EXPERIMENT_COLUMNS
    rows = con.execute(
        "SELECT p.name, r.solved, r.correct_solution, r.unsafe_states, r.unsafe_segments "
        "FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid"
    ).fetchall()
    assert sorted(r[0] for r in rows) == ["control_CBFControlRRT", "control_CBFRRTstarControl", "control_ControlRRT"]
    for name, solved, correct, bad_states, bad_segments in rows:
        if solved:
            assert correct == 1, name
        if name != "control_ControlRRT":  # the plain baseline's segments are the checker's business
            assert (bad_states, bad_segments) in ((0, 0), (None, None)), name
