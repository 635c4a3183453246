"""Moving scenes at the OMPL boundary: the space-time setup, its checkers, the baseline, the CLI.

The "free at times" oracle is :mod:`cbf_ompl.geometry.timed`; every path is
checked at its own times with it, and with OMPL's own ``PathGeometric.check()``.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from ompl import geometric as og

from cbf_ompl.app import cli
from cbf_ompl.app.planners import get_spec
from cbf_ompl.exceptions import ParameterError, SceneError
from cbf_ompl.geometry import timed
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.ompl_edge import spacetime as st
from cbf_ompl.planning.state_io import planner_handles_time
from cbf_ompl.ompl_edge.setups import make_control_setup, make_geometric_setup, seed_ompl, setup_parts
from cbf_ompl.robots import DoubleIntegrator, SingleIntegrator, Unicycle

from moving_helpers import PACING_CIRCLE, RISING_CIRCLE, STATIC_CIRCLE, corridor
from planner_helpers import EXPERIMENT_COLUMNS

# A corridor crossed by two moving circles (one at constant velocity, one on
# waypoints) and one static circle.
CROSSING = corridor({**RISING_CIRCLE, "radius": 0.6}, {**PACING_CIRCLE, "radius": 0.5}, STATIC_CIRCLE, name="crossing")

CROSSING_TOML = """\
name = "crossing"
bounds = [[0.0, 10.0], [0.0, 5.0]]
robot_radius = 0.2
start = [0.5, 2.5]
goal = [9.5, 2.5]
goal_radius = 0.5

[[obstacles]]
kind = "circle"
center = [5.0, 1.0]
radius = 0.6
velocity = [0.0, 0.5]

[[obstacles]]
kind = "circle"
radius = 0.5
path = [[0.0, 3.0, 4.0], [4.0, 3.0, 1.0], [8.0, 3.0, 4.0]]
"""


@pytest.fixture(scope="module")
def scene() -> Scene:
    return Scene.from_dict(CROSSING)


@pytest.fixture()
def crossing_file(tmp_path: Path) -> Path:
    path = tmp_path / "crossing.toml"
    path.write_text(CROSSING_TOML, encoding="utf-8")
    return path


def _state(si, robot, p, t):  # noqa: ANN001, ANN202
    s = si.allocState()
    q = np.zeros(robot.state_dim)
    q[: len(p)] = p
    st.write_state(robot, q, t, s)
    return s


# --------------------------------------------------------------------------- the space


def test_space_time_space(scene: Scene) -> None:
    robot = SingleIntegrator(v_max=1.0)
    ss = make_geometric_setup(scene, robot, horizon=30.0)
    space = ss.getStateSpace()
    assert st.is_space_time(space)
    assert space.getTimeComponent().isBounded()
    # vMax: the box's diagonal speed, so OMPL's cone contains every motion the validator accepts.
    assert space.getVMax() == pytest.approx(np.sqrt(2.0))
    assert list(space.getSubspaceWeights()) == [1.0, 0.0]
    parts = setup_parts(ss)
    assert parts.horizon == 30.0
    q, t = st.read_state(robot, parts.start)
    assert t == 0.0 and q.tolist() == [0.5, 2.5]
    # Static scene: the robot's own space, as before.
    static = make_geometric_setup(scene.snapshot(0.0), robot)
    assert not st.is_space_time(static.getStateSpace())


def test_wheel_distance_is_symmetric_in_time(scene: Scene) -> None:
    """OMPL 2.0.1's SpaceTimeStateSpace.distance ignores the time direction: the validator must not."""
    robot = SingleIntegrator()
    ss = make_geometric_setup(scene, robot)
    si, space = ss.getSpaceInformation(), ss.getStateSpace()
    a, b = _state(si, robot, (1.0, 2.5), 2.0), _state(si, robot, (1.5, 2.5), 1.0)
    assert np.isfinite(space.distance(a, b)) and np.isfinite(space.distance(b, a))
    assert not si.checkMotion(a, b)
    assert si.checkMotion(b, a)


def test_horizon_checks(scene: Scene) -> None:
    robot = SingleIntegrator()
    with pytest.raises(ParameterError) as err:
        make_geometric_setup(scene, robot, horizon=2.0)
    assert err.value.field == "horizon" and "needs to reach the goal" in str(err.value)
    for bad in (0.0, -1.0, float("nan"), float("inf"), True):
        with pytest.raises(ParameterError):
            make_geometric_setup(scene, robot, horizon=bad)
    with pytest.raises(ParameterError) as err:
        make_geometric_setup(scene.snapshot(0.0), robot, horizon=10.0)
    assert err.value.field == "horizon"
    with pytest.raises(SceneError) as serr:
        make_geometric_setup(scene, robot, space_time=False)
    assert serr.value.field == "obstacles[0].velocity"


# --------------------------------------------------------------------------- checkers


def test_validity_at_the_state_time(scene: Scene) -> None:
    robot = SingleIntegrator()
    ss = make_geometric_setup(scene, robot, horizon=30.0)
    si = ss.getSpaceInformation()
    # Obstacle 0 starts at (5, 1) and moves up at 0.5 m/s: at (5, 2.5) at t = 3.
    assert si.isValid(_state(si, robot, (5.0, 2.5), 0.0))
    assert not si.isValid(_state(si, robot, (5.0, 2.5), 3.0))
    assert si.isValid(_state(si, robot, (5.0, 2.5), 8.0))
    # Outside the time bounds.
    assert not si.isValid(_state(si, robot, (1.0, 2.5), -0.1))
    assert not si.isValid(_state(si, robot, (1.0, 2.5), 30.5))


def test_motion_validator(scene: Scene) -> None:
    robot = SingleIntegrator(v_max=1.0)
    ss = make_geometric_setup(scene, robot, horizon=30.0)
    si = ss.getSpaceInformation()
    a = _state(si, robot, (1.0, 2.5), 1.0)
    # A wait (same place, later time) is a motion; back in time is not.
    assert si.checkMotion(a, _state(si, robot, (1.0, 2.5), 4.0))
    assert not si.checkMotion(a, _state(si, robot, (1.0, 2.5), 0.5))
    assert not si.checkMotion(a, _state(si, robot, (1.2, 2.5), 0.9))
    # The speed limit is the single integrator's box: 0.9 m on each axis in 1 s
    # is allowed (Euclidean 1.27 m/s), 1.1 m on one axis is not.
    assert si.checkMotion(a, _state(si, robot, (1.9, 3.4), 2.0))
    assert not si.checkMotion(a, _state(si, robot, (2.1, 2.5), 2.0))
    # Collision at time: across obstacle 0's track x = 5 (radius 0.6 + 0.2),
    # a crossing at y = 2.5 from t = 2 to t = 3.2 meets it; the same crossing
    # after it has passed (t = 9 to 10.2) does not.
    assert not si.checkMotion(_state(si, robot, (4.4, 2.5), 2.0), _state(si, robot, (5.6, 2.5), 3.2))
    assert si.checkMotion(_state(si, robot, (4.4, 2.5), 9.0), _state(si, robot, (5.6, 2.5), 10.2))
    # ... and so does a motion whose end points are both free: only the segment at its times meets it.
    p0, p1 = _state(si, robot, (4.0, 2.5), 2.6), _state(si, robot, (6.0, 2.5), 4.6)
    assert si.isValid(p0) and si.isValid(p1)
    assert not si.checkMotion(p0, p1)
    assert not timed.segment_free_at(scene, [[4.0, 2.5]], 2.6, [[6.0, 2.5]], 4.6)[0]


def test_unicycle_speed_is_euclidean(scene: Scene) -> None:
    robot = Unicycle(v_max=1.0)
    ss = make_geometric_setup(scene, robot, horizon=30.0)
    si = ss.getSpaceInformation()
    a = _state(si, robot, (1.0, 2.5), 1.0)
    assert si.checkMotion(a, _state(si, robot, (1.6, 3.3), 2.0))  # 1.0 m in 1 s
    assert not si.checkMotion(a, _state(si, robot, (1.7, 3.3), 2.0))  # 1.06 m


def test_goal_at_any_time(scene: Scene) -> None:
    robot = SingleIntegrator()
    seed_ompl(5)
    ss = make_geometric_setup(scene, robot, horizon=25.0)
    si = ss.getSpaceInformation()
    goal = setup_parts(ss).goal
    assert goal.isSatisfied(_state(si, robot, (9.4, 2.5), 3.0))
    assert goal.isSatisfied(_state(si, robot, (9.4, 2.5), 24.0))
    assert not goal.isSatisfied(_state(si, robot, (8.0, 2.5), 24.0))
    s = si.allocState()
    for _ in range(50):
        goal.sampleGoal(s)
        q, t = st.read_state(robot, s)
        assert np.hypot(q[0] - 9.5, q[1] - 2.5) <= 0.5
        # Never earlier than the robot can get there, never after the horizon.
        assert st.min_duration(robot, (0.5, 2.5), q[:2]) <= t <= 25.0


# --------------------------------------------------------------------------- the baseline


def _path_arrays(ss, robot):  # noqa: ANN001, ANN202
    path = ss.getSolutionPath()
    reader = st.StateReader(ss.getStateSpace())
    rows = [reader.read(robot, path.getState(i)) for i in range(path.getStateCount())]
    return np.array([q for q, _ in rows]), np.array([t for _, t in rows])


@pytest.mark.parametrize("cls", [og.RRT, og.RRTConnect])
@pytest.mark.parametrize("robot", [SingleIntegrator(), DoubleIntegrator(), Unicycle()], ids=lambda r: r.name)
def test_stock_planners_in_space_time(scene: Scene, cls: type, robot) -> None:  # noqa: ANN001
    seed_ompl(3)
    ss = make_geometric_setup(scene, robot)
    si = ss.getSpaceInformation()
    planner = cls(si)
    st.configure_stock_planner(planner, si)
    ss.setPlanner(planner)
    ss.solve(5.0)
    assert ss.haveExactSolutionPath()
    assert ss.getSolutionPath().check()
    q, t = _path_arrays(ss, robot)
    p = robot.position(q)
    assert t[0] == 0.0 and np.all(np.diff(t) >= 0.0)
    assert np.hypot(*(p[-1] - np.array([9.5, 2.5]))) < 0.5
    # Free at their own times (the numpy reference), every state and every straight segment.
    assert timed.point_free_at(scene, p, t).all()
    assert timed.segment_free_at(scene, p[:-1], t[:-1], p[1:], t[1:]).all()
    for k in range(len(p) - 1):
        assert st.min_duration(robot, p[k], p[k + 1]) <= (t[k + 1] - t[k]) * (1.0 + st.SPEED_RTOL)


def test_planners_that_cannot_plan_in_time_refuse(scene: Scene) -> None:
    for name in ("rrtstar", "informed-rrtstar", "bitstar", "exact-clf-cbf-qp"):
        with pytest.raises(SceneError) as err:
            get_spec(name).check_scene(scene)
        assert err.value.field == "obstacles[0].velocity"
        assert "rrt, rrtconnect" in str(err.value)
        assert "control-rrt, cbf-control-rrt, cbf-rrtstar-control" in str(err.value)
    # The control planners plan in the space-time control setup (tests/test_moving_control.py).
    for name in ("rrt", "rrtconnect", "control-rrt", "cbf-control-rrt", "cbf-rrtstar-control"):
        get_spec(name).check_scene(scene)
    assert st.is_space_time(make_control_setup(scene, SingleIntegrator()).getStateSpace())


def test_our_planner_refuses_moving_scenes_with_a_core_built_without_time(
    scene: Scene, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A stale core without the timed gate and tree: a refusal, never a plan as if the obstacles stood still."""
    import cbf_ompl.planning.planner as planner_module
    from cbf_ompl.planning import state_io
    from cbf_ompl.planning.planner import CBFRRTstar

    assert planner_handles_time()  # this build plans in time
    monkeypatch.setattr(planner_module, "planner_handles_time", lambda: False)
    monkeypatch.setattr(state_io, "planner_handles_time", lambda: False)
    ss = make_geometric_setup(scene, SingleIntegrator())
    with pytest.raises(SceneError) as err:
        CBFRRTstar(ss.getSpaceInformation(), scene, SingleIntegrator())
    assert err.value.field == "obstacles[0].velocity"
    with pytest.raises(SceneError):
        get_spec("cbf-rrtstar").check_scene(scene)


def test_our_solution_path_carries_times_from_durations() -> None:
    """_build_path in a space-time space: times from the durations, and OMPL's check() passes."""
    from cbf_ompl.geometry.builtin_scenes import load_scene
    from cbf_ompl.planning.planner import CBFRRTstar

    scene = load_scene("empty")
    robot = SingleIntegrator()
    seed_ompl(2)
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, rewire=False, max_iterations=300)
    ss.setPlanner(planner)
    ss.solve(5.0)
    assert ss.haveExactSolutionPath()
    vertex = planner.solution_vertex()
    states, _, durations = planner.dense_solution(vertex)
    # The same static problem in space-time (time added, nothing moves).
    st_setup = make_geometric_setup(scene, robot, space_time=True, horizon=60.0)
    planner.si_ = st_setup.getSpaceInformation()
    path = planner._build_path(vertex)
    q, t = _path_arrays_of(path, st_setup, robot)
    np.testing.assert_array_equal(q, states)
    # Bit for bit the design's rule.
    np.testing.assert_array_equal(t, np.concatenate([[0.0], np.cumsum(durations)]))
    assert path.check()


def _path_arrays_of(path, ss, robot):  # noqa: ANN001, ANN202
    reader = st.StateReader(ss.getStateSpace())
    rows = [reader.read(robot, path.getState(i)) for i in range(path.getStateCount())]
    return np.array([q for q, _ in rows]), np.array([t for _, t in rows])


# --------------------------------------------------------------------------- bench and CLI


def test_bench_runs_the_baseline_on_a_moving_scene(crossing_file: Path, tmp_path: Path) -> None:
    from cbf_ompl.app.benchmark import run_benchmark

    out = tmp_path / "bench"
    # Three runs each on one cached setup: from the second Benchmark run on, the
    # wheel wraps some space-time states as another type (StateReader).
    summary = run_benchmark(
        [str(crossing_file)], "single-integrator", ["rrt", "rrtconnect"], 3, 1.0, out,
        plots=False, progress_bar=False,
    )
    assert not summary["crashed"]
    con = sqlite3.connect(out / "benchmark.db")
    columns = [r[1] for r in con.execute("PRAGMA table_info(experiments)")]
    # No extra experiment columns (Planner Arena 1.0.1 reads them as problem parameters).
    assert columns == EXPERIMENT_COLUMNS
    rows = con.execute(
        "SELECT p.name, r.solved, r.correct_solution, r.unsafe_states, r.unsafe_segments, r.solution_clearance "
        "FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid"
    ).fetchall()
    assert sorted({r[0] for r in rows}) == ["geometric_RRT", "geometric_RRTConnect"]
    assert len(rows) == 6
    for name, solved, correct, bad_states, bad_segments, clearance in rows:
        assert (solved, correct, bad_states, bad_segments) == (1, 1, 0, 0), name
        assert clearance is None  # a static distance: not defined on a moving scene


def test_plan_json_times_on_a_moving_scene(crossing_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.json"
    argv = ["plan", str(crossing_file), "--robot", "single-integrator", "--planner", "rrtconnect",
            "--time", "2", "--horizon", "30", "--json", str(out)]
    assert cli.main(argv) == 0
    rec = json.loads(out.read_text())
    assert rec["solved"]
    assert len(rec["times"]) == len(rec["path"]) >= 2
    assert rec["times"][0] == 0.0 and rec["times"][-1] <= 30.0
    assert (rec["unsafe_states"], rec["unsafe_segments"]) == (0, 0)
    assert rec["clearance"] is None
    p = np.array(rec["path"])[:, :2]
    t = np.array(rec["times"])
    assert timed.segment_free_at(Scene.from_file(crossing_file), p[:-1], t[:-1], p[1:], t[1:]).all()


@pytest.mark.parametrize(
    ("planner", "has_times"), [("cbf-rrt", True), ("rrt", False), ("control-rrt", True)]
)
def test_plan_json_times_on_a_static_scene(tmp_path: Path, planner: str, has_times: bool) -> None:
    out = tmp_path / "run.json"
    argv = ["plan", "empty", "--robot", "single-integrator", "--planner", planner, "--time", "1", "--json", str(out)]
    assert cli.main(argv) == 0
    rec = json.loads(out.read_text())
    assert rec["path"]
    if not has_times:
        assert rec["times"] is None  # straight-line paths without durations
        return
    t = np.array(rec["times"])
    assert len(t) == len(rec["path"]) and t[0] == 0.0 and np.all(np.diff(t) > 0.0)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--planner", "rrtstar"], "obstacles[0].velocity = [0.0, 0.5]: planner 'rrtstar'"),
        (["--planner", "bitstar"], "obstacles[0].velocity"),
        (["--planner", "cbf-rrtstar-control", "--horizon", "2"], "--horizon = 2.0: is shorter than"),
        (["--planner", "rrt", "--horizon", "2"], "--horizon = 2.0: is shorter than"),
        (["--planner", "rrt", "--horizon", "-1"], "--horizon"),
    ],
)
def test_plan_bad_moving_input_is_one_line(
    crossing_file: Path, extra: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["plan", str(crossing_file), "--robot", "single-integrator", "--time", "0.2", *extra]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cbf-ompl: error: ") and needle in err[0], err


def test_horizon_on_a_static_scene_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["plan", "empty", "--robot", "single-integrator", "--planner", "rrt", "--time", "0.2", "--horizon", "9"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--horizon = 9.0: applies to moving scenes only" in err[0]


def test_state_reader_survives_stale_wrappers() -> None:
    """Component wrappers kept past their states make nanobind mistype later states; StateReader reads through."""
    from ompl import base as ob

    from cbf_ompl.robots import SingleIntegrator as SI

    robot = SI()
    sp = robot.make_state_space(np.array([[0.0, 10.0], [0.0, 10.0]]))
    space = st.make_space_time_space(sp, robot, 10.0)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    ss.setStateValidityChecker(lambda s: True)
    start, goal = si.allocState(), si.allocState()
    st.write_state(robot, [1.0, 1.0], 0.0, start)
    st.write_state(robot, [9.0, 9.0], 9.0, goal)
    ss.setStartAndGoalStates(start, goal, 0.5)
    reader = st.StateReader(space)
    kept = []
    for _ in range(3):
        ss.clear()
        ss.setPlanner(og.RRT(si))
        ss.solve(0.1)
        pd = ob.PlannerData(si)
        ss.getPlannerData(pd)
        for i in range(pd.numVertices()):
            q, t = reader.read(robot, pd.getVertex(i).getState())
            assert 0.0 <= t <= 10.0 and np.all((q >= 0.0) & (q <= 10.0))
            s = pd.getVertex(i).getState()
            if isinstance(s, ob.CompoundState):
                kept.append(s[1])  # what a careless reader keeps: the wrapper outlives its state
    del kept


def test_wheel_space_time_facts() -> None:
    """What DEVELOPERS.md records about ob.SpaceTimeStateSpace on the OMPL 2.0.1 wheel."""
    import math

    from ompl import base as ob

    sp = ob.RealVectorStateSpace(2)
    b = ob.RealVectorBounds(2)
    b.setLow(0.0)
    b.setHigh(10.0)
    sp.setBounds(b)
    with pytest.raises(RuntimeError, match="Time weight"):
        ob.SpaceTimeStateSpace(sp, 1.0, 1.5)
    space = ob.SpaceTimeStateSpace(sp, 2.0, 0.0)
    assert not space.getTimeComponent().isBounded() and not space.isMetricSpace()
    assert math.isinf(space.getMaximumExtent())
    si = ob.SpaceInformation(space)
    s = si.allocState()
    si.allocStateSampler().sampleUniform(s)
    assert s[1].position == 0.0  # unbounded time: the sampler draws t = 0 only
    a, c, m = si.allocState(), si.allocState(), si.allocState()
    a[0][0], a[0][1], a[1].position = 1.0, 2.0, 3.5
    c[0][0], c[0][1], c[1].position = 3.0, 2.0, 4.5
    space.interpolate(a, c, 0.5, m)
    assert (m[0][0], m[0][1], m[1].position) == (2.0, 2.0, 4.0)
    assert ob.SpaceTimeStateSpace.getStateTime(m) == 4.0
    assert isinstance(si.getStateSpace(), ob.SpaceTimeStateSpace)
    assert not hasattr(og.PathGeometric(si), "getSpaceInformation")


class _StubNative:
    """A native scene's one-point questions answered by geometry.timed on a given scene."""

    def __init__(self, scene: Scene, fail: bool = False) -> None:
        self.scene, self.fail, self.calls = scene, fail, 0

    def point_free_at(self, p, t):  # noqa: ANN001, ANN201
        if self.fail:
            raise TypeError("another signature")
        self.calls += 1
        return bool(timed.point_free_at(self.scene, np.asarray([p]), t)[0])

    def segment_free_at(self, p0, t0, p1, t1):  # noqa: ANN001, ANN201
        self.calls += 1
        return bool(timed.segment_free_at(self.scene, np.asarray([p0]), t0, np.asarray([p1]), t1)[0])


@pytest.mark.parametrize(
    ("answers", "used"), [("moving", True), ("static", False), ("raises", False)]
)
def test_native_questions_only_when_they_answer_in_time(
    scene: Scene, monkeypatch: pytest.MonkeyPatch, answers: str, used: bool
) -> None:
    """The checkers take the native one-point questions only if they agree with timed.py at the moving obstacles."""
    stub = _StubNative(scene if answers != "static" else scene.snapshot(0.0), fail=answers == "raises")
    monkeypatch.setattr(Scene, "native_scene", lambda self: stub)
    point, segment = st.timed_questions(scene)
    before = stub.calls
    assert point((5.0, 2.5), 3.0) is False and point((5.0, 2.5), 0.0) is True
    assert segment((4.0, 2.5), 2.6, (6.0, 2.5), 4.6) is False
    assert (stub.calls > before) is used


def test_motion_validator_honours_a_replaced_checker(scene: Scene) -> None:
    robot = SingleIntegrator()
    ss = make_geometric_setup(scene, robot, horizon=30.0)
    si = ss.getSpaceInformation()
    a, b = _state(si, robot, (1.0, 2.5), 1.0), _state(si, robot, (1.5, 2.5), 2.0)
    assert si.checkMotion(a, b)
    ss.setStateValidityChecker(lambda s: False)
    assert not si.checkMotion(a, b)
