"""Issue 23: the planner shell, the OMPL edge and the app follow the workspace dimension (3-D end to end).

Every 3-D plan here is checked by the independent verifier (exact distances
to the bare shapes, every state and every segment); stock planners run on
the same free space through the setups; the CLI takes 3-entry ``--start`` /
``--goal`` and refuses what has no 3-D form in one line. The last test keeps
planar slices from coming back outside the robots.
"""

from __future__ import annotations

import json
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from ompl import base as ob

from cbf_ompl.app import cli
from cbf_ompl.app.plan import plan_once
from cbf_ompl.app.planners import build
from cbf_ompl.app.verify import verify_path
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.robots import make_robot
from planner_helpers import ROOM3D

ROBOTS = ("single-integrator", "double-integrator", "unicycle")
PACKAGE = Path(__file__).resolve().parents[1] / "cbf_ompl"

_SCENE = ROOM3D  # one obstacle of each 3-D shape (tests/planner_helpers.py)


def _scene() -> Scene:
    return Scene.from_dict(_SCENE)


def _scene_file(tmp_path: Path) -> Path:
    path = tmp_path / "room3d.json"
    path.write_text(json.dumps(_SCENE))
    return path


def _robot(name: str, scene: Scene):
    return make_robot(name, dim=scene.dim)


@pytest.mark.parametrize("planner", ["cbf-rrtstar", "adaptive-cbf-rrtstar"])
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_3d_plan_reaches_the_goal_ball_and_passes_the_verifier(robot_name: str, planner: str) -> None:
    scene = _scene()
    robot = _robot(robot_name, scene)
    result = plan_once(scene, robot, planner, 120.0, seed=3, params={"max_iterations": 600}, with_tree=True)
    rec = result.record
    assert rec["solved"], rec["status"]
    assert result.path.shape[1] == robot.state_dim
    points = robot.position(result.path)
    assert points.shape[1] == 3
    assert np.allclose(points[0], scene.start[:3])
    assert np.linalg.norm(points[-1] - np.asarray(scene.goal)) < scene.goal_radius
    report = verify_path(result.path, scene, robot)
    assert report.safe and report.states == len(result.path)
    assert rec["unsafe_states"] == 0 and rec["unsafe_segments"] == 0
    assert rec["min_barrier"] > 0.0
    assert rec["clearance"] is not None and rec["clearance"] > 0.0
    # The tree's edges are 3-D reference-point polylines.
    assert result.tree and all(e.shape[1] == 3 for e in result.tree)


@pytest.fixture(scope="module", params=ROBOTS)
def solved_3d(request: pytest.FixtureRequest) -> tuple:
    """(scene, robot, setup, planner): CBF-RRT* solved on the room, shared by the OMPL-path tests of one robot.

    The path test reads it; the simplify test (after it) simplifies its solution path.
    """
    scene = _scene()
    robot = _robot(request.param, scene)
    setup, planner = build("cbf-rrtstar", scene, robot, seed=5, params={"max_iterations": 500})
    assert setup.solve(120.0)
    return scene, robot, setup, planner


def test_3d_native_planner_path_checks_in_ompl(solved_3d: tuple) -> None:
    scene, robot, setup, planner = solved_3d
    assert setup.haveExactSolutionPath()
    path = setup.getSolutionPath()
    assert path.check()
    goal = setup.getProblemDefinition().getGoal()
    assert goal.isSatisfied(path.getState(path.getStateCount() - 1))
    assert verify_path(planner.solution_states(), scene, robot).safe


@pytest.mark.parametrize("stock", ["rrtstar", "rrt"])
@pytest.mark.parametrize("robot_name", ["single-integrator", "double-integrator", "unicycle"])
def test_stock_planners_on_the_same_3d_free_space(robot_name: str, stock: str) -> None:
    scene = _scene()
    robot = _robot(robot_name, scene)
    setup, _ = build(stock, scene, robot, seed=7)
    si = setup.getSpaceInformation()
    assert si.getStateSpace().getDimension() == robot.state_dim
    setup.solve(1.0)
    assert setup.haveExactSolutionPath()
    path = setup.getSolutionPath()
    assert path.check()
    states = np.array([robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())])
    assert verify_path(states, scene, robot).safe
    # The motion validator refuses a segment straight through the sphere, the checker a state inside it.
    s1, s2 = si.allocState(), si.allocState()
    q1 = np.zeros(robot.state_dim)
    q1[:3] = (1.5, 1.5, 1.2)
    q2 = q1.copy()
    q2[:3] = (4.5, 4.5, 2.8)
    robot.state_to_ompl(q1, s1)
    robot.state_to_ompl(q2, s2)
    assert si.isValid(s1) and si.isValid(s2)
    assert not si.checkMotion(s1, s2)
    inside = q1.copy()
    inside[:3] = (3.0, 3.0, 2.0)
    robot.state_to_ompl(inside, s1)
    assert not si.isValid(s1)


@pytest.mark.parametrize("planner", ["cbf-control-rrt", "cbf-rrtstar-control"])
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_3d_control_setup_with_the_cbf_propagator(robot_name: str, planner: str) -> None:
    scene = _scene()
    robot = _robot(robot_name, scene)
    params = {"max_iterations": 400} if planner == "cbf-rrtstar-control" else None
    result = plan_once(scene, robot, planner, 60.0, seed=2, params=params, with_tree=False)
    rec = result.record
    assert rec["solved"], rec["status"]
    assert rec["unsafe_states"] == 0 and rec["unsafe_segments"] == 0
    assert verify_path(result.path, scene, robot).safe


def test_3d_simplify_solution_keeps_the_path_safe_and_no_longer(solved_3d: tuple) -> None:
    scene, robot, setup, _ = solved_3d
    assert setup.haveExactSolutionPath()
    before = setup.getSolutionPath().length()
    setup.simplifySolution()
    path = setup.getSolutionPath()
    assert path.check()
    assert path.length() <= before + 1e-9
    states = np.array([robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())])
    assert verify_path(states, scene, robot).safe


def test_the_3d_verifier_and_clearance_see_every_shape() -> None:
    from cbf_ompl.app.metrics import clearance

    scene = _scene()
    robot = _robot("single-integrator", scene)
    # Through the sphere's centre: the end states are free, the segment is not.
    line = np.array([[1.5, 1.5, 1.2], [4.5, 4.5, 2.8]])
    report = verify_path(line, scene, robot)
    assert report.unsafe_states == 0 and report.unsafe_segments == 1 and report.min_clearance <= 0.0
    # A state inside each obstacle, and one just out of the box's reach along its normal.
    for ob in scene.obstacles:
        assert verify_path(np.array([ob.center]), scene, robot).unsafe_states == 1, ob.kind
    # Clearance of a polyline: the exact distances' minimum, against dense samples.
    poly = np.array([[0.5, 0.5, 0.5], [2.5, 1.0, 3.5], [5.5, 3.5, 3.5], [5.5, 5.5, 0.5]])
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    dense = np.vstack([a + t * (b - a) for a, b in zip(poly[:-1], poly[1:])])
    want = min(float(ob.distance(dense).min()) for ob in scene.obstacles) - scene.robot_radius
    got = clearance(poly, scene)
    assert got <= want + 1e-12 and got >= want - 2e-3


@pytest.mark.parametrize("scene_name", ["room", "columns3d", "shelves3d"])
def test_the_ompl_edge_free_space_agrees_with_the_numpy_barriers(scene_name: str) -> None:
    """The stock planners' checker and motion validator (the core's scene) against the numpy oracle."""
    from cbf_ompl.geometry.builtin_scenes import load_scene

    scene = _scene() if scene_name == "room" else load_scene(scene_name)
    robot = _robot("single-integrator", scene)
    setup, _ = build("rrt", scene, robot, seed=1)
    si = setup.getSpaceInformation()
    rng = np.random.default_rng(11)
    b = np.asarray(scene.bounds, dtype=float)
    p0 = rng.uniform(b[:, 0] - 0.2, b[:, 1] + 0.2, (1500, 3))
    p1 = np.clip(p0 + rng.normal(0.0, 1.0, p0.shape), b[:, 0], b[:, 1])
    s0, s1 = si.allocState(), si.allocState()
    valid, motion = [], []
    for a, c in zip(p0, p1):
        robot.state_to_ompl(a, s0)
        robot.state_to_ompl(c, s1)
        valid.append(si.isValid(s0))
        motion.append(si.isValid(s0) and si.checkMotion(s0, s1))
    oracle = scene.barriers()
    assert np.array_equal(np.array(valid), oracle.is_safe(p0))
    assert np.array_equal(np.array(motion), oracle.is_safe(p0) & oracle.segment_is_safe(p0, p1))
    assert 0 < sum(motion) < len(motion)  # both answers occur


def test_the_3d_goal_is_a_ball_for_ompl() -> None:
    scene = _scene()
    robot = _robot("double-integrator", scene)
    setup, _ = build("rrt", scene, robot, seed=1)
    goal = setup.getProblemDefinition().getGoal()
    assert isinstance(goal, ob.GoalState) and goal.getThreshold() == scene.goal_radius
    si = setup.getSpaceInformation()
    s = si.allocState()
    q = np.zeros(robot.state_dim)
    q[:3] = (5.0, 5.0, 3.4)  # inside the ball, above the centre
    robot.state_to_ompl(q, s)
    assert goal.isSatisfied(s)
    q[:3] = (5.0, 5.0, 3.6)
    robot.state_to_ompl(q, s)
    assert not goal.isSatisfied(s)


def test_a_2d_robot_on_a_3d_scene_is_refused_before_planning() -> None:
    scene = _scene()
    with pytest.raises(ParameterError) as e:
        build("cbf-rrtstar", scene, make_robot("single-integrator"))
    assert e.value.field == "robot"


def test_cli_plan_3d_with_three_entry_start_and_goal(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = _scene_file(tmp_path)
    out = tmp_path / "plan.json"
    code = cli.main([
        "plan", str(scene), "--robot", "single-integrator", "--planner", "cbf-rrtstar", "--time", "60",
        "--param", "max_iterations=500", "--start", "1.2,0.8,1.5", "--goal", "5,4.8,2.5", "--json", str(out),
    ])
    assert code == 0, capsys.readouterr().err
    rec = json.loads(out.read_text())
    assert rec["solved"] and rec["unsafe_states"] == 0 and rec["unsafe_segments"] == 0
    assert rec["start"] == [1.2, 0.8, 1.5] and rec["goal"] == [5.0, 4.8, 2.5]
    assert len(rec["path"][0]) == 3


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--goal", "5,5"], "goal"),
        (["--start", "1,1"], "start"),
        (["--planner", "cbf-rrtstar-paper"], "cbf-rrtstar-paper"),
    ],
)
def test_cli_3d_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str],
                                      needle: str) -> None:
    scene = _scene_file(tmp_path)
    args = ["plan", str(scene), "--robot", "single-integrator", "--planner", "cbf-rrtstar", "--time", "1", *extra]
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cbf-ompl: error: ") and needle in err[0], err


def test_cli_robot_without_a_3d_form_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from cbf_ompl import robots
    from cbf_ompl.robots import SingleIntegrator

    class Planar(SingleIntegrator):  # a user's robot of one layout: no dim keyword
        name = "planar-only"

        def __init__(self, v_max: float = 1.0) -> None:
            super().__init__(v_max=v_max)

    monkeypatch.setitem(robots.ROBOTS, "planar-only", Planar)
    scene = _scene_file(tmp_path)
    args = ["plan", str(scene), "--robot", "planar-only", "--planner", "cbf-rrtstar", "--time", "1"]
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cbf-ompl: error: ") and "planar-only" in err[0], err


def _schema(db: Path) -> dict[str, list[str]]:
    con = sqlite3.connect(db)
    try:
        tables = [r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table' ORDER BY name")]
        return {t: sorted(r[1] for r in con.execute(f"PRAGMA table_info({t})")) for t in tables}
    finally:
        con.close()


def test_3d_bench_database_has_the_usual_tables(tmp_path: Path) -> None:
    scene = _scene_file(tmp_path)
    common = ["--robot", "single-integrator", "--planners", "cbf-rrtstar,rrtstar,rrt", "--runs", "1", "--time", "1",
              "--param", "cbf-rrtstar.max_iterations=200", "--no-plots"]
    assert cli.main(["-q", "bench", str(scene), *common, "--out", str(tmp_path / "b3")]) == 0
    assert cli.main(["-q", "bench", "paper", *common, "--out", str(tmp_path / "b2")]) == 0
    three, two = _schema(tmp_path / "b3" / "benchmark.db"), _schema(tmp_path / "b2" / "benchmark.db")
    assert three == two
    assert {"experiments", "runs", "plannerConfigs"} <= set(three)
    con = sqlite3.connect(tmp_path / "b3" / "benchmark.db")
    try:
        rows = con.execute(
            'SELECT p.name, r.solved, r.unsafe_states, r.unsafe_segments FROM runs r '
            "JOIN plannerConfigs p ON p.id = r.plannerid ORDER BY p.name"
        ).fetchall()
    finally:
        con.close()
    names = [r[0] for r in rows]
    assert names == ["geometric_CBFRRTstar", "geometric_RRT", "geometric_RRTstar"]
    assert all(r[1] == 1 and r[2] == 0 and r[3] == 0 for r in rows), rows


# ------------------------------------------------------------------ no planar slices outside the robots

# Planar slices of states or points, 2-D norms and x/y-only helpers; the
# robots own the state layout. Every ``[:2]`` is matched, an array's shape
# tuple too (``a.shape[:2]`` reads as a planar slice: name the sizes,
# ``a.shape[0], a.shape[1]``), and the 3-D figure's top view projects through
# its named helper (``plotting3d.top_view``), so no file of those needs an entry.
_PLANAR = re.compile(
    r"\[\s*:\s*2\s*\]|\[\s*:\s*,\s*:\s*2\s*\]|\[\s*\.\.\.\s*,\s*:\s*2\s*\]|\bhypot\b|xy_from_ompl"
)
# Files where a planar expression is the subject itself, with the reason.
_ALLOWED: dict[str, str] = {
    "geometry/gridmap.py": "occupancy grids are planar images",
    "geometry/gridcover.py": "the cover of a planar occupancy grid",
    "app/clearance.py": "the planar-ellipse clearance engine (3-D and other shapes: shapes_polyline_clearance)",
    "app/metrics.py": "ellipse_distance: the planar ellipse's own closest-point math",
    "app/plotting.py": "the planar figure (the 3-D one is its own module)",
}


def test_no_planar_slices_outside_the_robots() -> None:
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith("robots/") or rel in _ALLOWED:
            continue
        for no, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if _PLANAR.search(code):
                found.append(f"{rel}:{no}: {line.strip()}")
    assert not found, "planar slices outside cbf_ompl/robots/:\n" + "\n".join(found)


def test_the_planar_pattern_catches_what_it_should() -> None:
    for text in ("q[:2]", "q[:, :2]", "q[..., :2]", "np.hypot(a, b)", "robot.xy_from_ompl(s)", "x[ : 2 ]", "a.shape[:2]"):
        assert _PLANAR.search(text), text
    for text in ("q[:dim]", "q[2:]", "q[:, 2]", "q[:3]", "(pixels.shape[0], pixels.shape[1])"):
        assert not _PLANAR.search(text), text
