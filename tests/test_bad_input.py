"""A catalogue of bad input: every kind is answered by the library's own error.

Three groups, each one parametrised test:

* **API**: a call with a bad argument raises a :class:`CbfOmplError`
  subclass whose message names the offending field and value;
* **status**: where OMPL expects a status (a planner's ``solve``), the
  answer is ``INVALID_START`` / ``INVALID_GOAL``;
* **CLI**: ``cbf_ompl.app.cli.main`` returns a non-zero exit code and prints one
  ``cbf-ompl ...: error: ...`` line naming the field, never a traceback.

Plus one unsolvable problem (goal enclosed by obstacles), which must end at
its time limit with no path or a safe approximate one.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ompl import base as ob

from cbf_ompl.app import cli
from cbf_ompl.exceptions import BackendError, CbfOmplError, ParameterError, SceneError
from cbf_ompl.app.plan import plan_once
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.app.planners import build
from cbf_ompl.app.plotting import plot_benchmark
from cbf_ompl.qp import get_backend
from cbf_ompl.robots import make_robot
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.ompl_edge.setups import make_geometric_setup
from cbf_ompl.app.verify import verify_path

# A valid scene as a dict; each case breaks one field.
GOOD: dict[str, Any] = {
    "name": "good",
    "bounds": [[0.0, 10.0], [0.0, 10.0]],
    "robot_radius": 0.1,
    "start": [1.0, 1.0],
    "goal": [9.0, 9.0],
    "goal_radius": 0.5,
    "obstacles": [{"kind": "circle", "center": [5.0, 5.0], "radius": 1.0}],
}

GOOD_TOML = """\
name = "good"
bounds = [[0.0, 10.0], [0.0, 10.0]]
robot_radius = 0.1
start = [1.0, 1.0]
goal = [9.0, 9.0]
goal_radius = 0.5

[[obstacles]]
kind = "circle"
center = [5.0, 5.0]
radius = 1.0
"""


#: Marks a key to remove in :func:`scene_with`.
_DROP = object()


def scene_with(**changes: Any) -> Scene:
    """:data:`GOOD` with ``changes`` applied (``_DROP`` removes a key), through ``Scene.from_dict``."""
    data = {k: v for k, v in GOOD.items() if k not in changes}
    data.update({k: v for k, v in changes.items() if v is not _DROP})
    return Scene.from_dict(data)


def _toml(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


@dataclass(frozen=True)
class Case:
    """One bad input: ``call`` must raise ``error`` with every word of ``words`` in its message."""

    id: str
    call: Callable[[Path], Any]
    error: type[Exception]
    words: tuple[str, ...]


def _write(tmp: Path, text: str, name: str = "bad.toml") -> Path:
    p = tmp / name
    p.write_text(text, encoding="utf-8")
    return p


def _write_bytes(tmp: Path, data: bytes, name: str) -> Path:
    p = tmp / name
    p.write_bytes(data)
    return p


def _planner(**params: Any) -> CBFRRTstar:
    scene = load_scene("empty")
    robot = make_robot("single-integrator")
    setup = make_geometric_setup(scene, robot)
    return CBFRRTstar(setup.getSpaceInformation(), scene, robot, **params)


def _enclosed_goal_scene() -> Scene:
    """Goal disc (free centre) ringed by overlapping circles: reachable by nothing."""
    ring = [
        {
            "kind": "circle",
            "center": [5.0 + 1.3 * math.cos(2 * math.pi * k / 14), 5.0 + 1.3 * math.sin(2 * math.pi * k / 14)],
            "radius": 0.5,
        }
        for k in range(14)
    ]
    return scene_with(name="enclosed", goal=[5.0, 5.0], goal_radius=0.3, obstacles=ring)


API_CASES: list[Case] = [
    # --- scene files (TOML) ---------------------------------------------------------
    Case(
        "toml-syntax-error-with-line",
        lambda t: load_scene(_write(t, _toml(GOOD_TOML, "goal = [9.0, 9.0]", "goal == [9.0, 9.0]"))),
        SceneError,
        ("bad.toml:5", "toml"),
    ),
    Case(
        "toml-missing-key",
        lambda t: load_scene(_write(t, _toml(GOOD_TOML, "goal_radius = 0.5\n", ""))),
        SceneError,
        ("goal_radius", "missing"),
    ),
    Case(
        "toml-wrong-type",
        lambda t: load_scene(_write(t, _toml(GOOD_TOML, "goal_radius = 0.5", 'goal_radius = "big"'))),
        SceneError,
        ("goal_radius", "'big'"),
    ),
    Case(
        "toml-nan",
        lambda t: load_scene(_write(t, _toml(GOOD_TOML, "start = [1.0, 1.0]", "start = [nan, 1.0]"))),
        SceneError,
        ("start[0]", "nan", "finite"),
    ),
    Case(
        "toml-infinite",
        lambda t: load_scene(_write(t, _toml(GOOD_TOML, "robot_radius = 0.1", "robot_radius = inf"))),
        SceneError,
        ("robot_radius", "inf", "finite"),
    ),
    Case(
        "toml-unknown-obstacle-kind",
        lambda t: load_scene(_write(t, _toml(GOOD_TOML, 'kind = "circle"', 'kind = "box"'))),
        SceneError,
        ("obstacles[0].kind", "'box'"),
    ),
    Case(
        "toml-unknown-key",
        lambda t: load_scene(_write(t, "colour = 3\n" + GOOD_TOML)),
        SceneError,
        ("colour", "unknown key"),
    ),
    Case(
        "scene-file-not-utf8",
        lambda t: load_scene(_write_bytes(t, b'name = "\xff\xfe"\n', "bad.toml")),
        SceneError,
        ("bad.toml", "UTF-8"),
    ),
    Case("scene-unknown-name", lambda t: load_scene("no-such-scene"), SceneError, ("no-such-scene",)),
    # --- scene fields (API) ---------------------------------------------------------
    Case("missing-goal", lambda t: scene_with(goal=_DROP), SceneError, ("goal", "missing")),
    Case("nan-goal", lambda t: scene_with(goal=[math.nan, 1.0]), SceneError, ("goal[0]", "nan")),
    Case("negative-robot-radius", lambda t: scene_with(robot_radius=-1.0), SceneError, ("robot_radius", "-1.0")),
    Case(
        "negative-obstacle-radius",
        lambda t: scene_with(obstacles=[{"kind": "circle", "center": [5.0, 5.0], "radius": -0.5}]),
        SceneError,
        ("obstacles[0].radius", "-0.5"),
    ),
    Case("zero-goal-radius", lambda t: scene_with(goal_radius=0.0), SceneError, ("goal_radius", "0.0")),
    Case("negative-goal-radius", lambda t: scene_with(goal_radius=-2.0), SceneError, ("goal_radius", "-2.0")),
    Case(
        "inverted-bounds",
        lambda t: scene_with(bounds=[[10.0, 0.0], [0.0, 10.0]]),
        SceneError,
        ("bounds[0]", "[10.0, 0.0]"),
    ),
    Case(
        "empty-bounds",
        lambda t: scene_with(bounds=[[0.0, 10.0], [3.0, 3.0]]),
        SceneError,
        ("bounds[1]", "[3.0, 3.0]"),
    ),
    Case(
        "bounds-wrong-shape",
        lambda t: scene_with(bounds=[[0.0, 10.0]]),
        SceneError,
        ("bounds", "length"),
    ),
    Case(
        "start-inside-obstacle",
        lambda t: scene_with(start=[5.0, 5.0]).check_problem(2),
        SceneError,
        ("start", "[5.0, 5.0]", "obstacles[0]"),
    ),
    Case(
        "start-outside-bounds",
        lambda t: scene_with(start=[-1.0, 1.0]).check_problem(2),
        SceneError,
        ("start", "-1.0", "bounds"),
    ),
    Case(
        "goal-outside-bounds",
        lambda t: scene_with(goal=[11.0, 9.0]).check_problem(2),
        SceneError,
        ("goal", "11.0", "bounds"),
    ),
    Case(
        "goal-centre-inside-obstacle",
        lambda t: scene_with(goal=[5.0, 5.0], goal_radius=2.0).check_problem(2),
        SceneError,
        ("goal", "[5.0, 5.0]", "obstacles[0]"),
    ),
    Case(
        "goal-region-entirely-inside-obstacles",
        lambda t: scene_with(
            goal=[9.0, 9.0], obstacles=[{"kind": "circle", "center": [9.0, 9.0], "radius": 1.0}]
        ).check_problem(2),
        SceneError,
        ("goal", "[9.0, 9.0]", "no free point"),
    ),
    Case(
        "start-wrong-dimension-for-robot",
        lambda t: scene_with(start=[1.0, 1.0, 0.0, 0.0]).check_problem(make_robot("unicycle").state_dim),
        SceneError,
        ("start", "[1.0, 1.0, 0.0, 0.0]", "4 entries"),
    ),
    Case(
        "scene-too-large-for-state-space",
        lambda t: scene_with(bounds=[[-1e308, 1e308], [0.0, 10.0]]),
        SceneError,
        ("bounds[0]",),
    ),
    # --- robots -----------------------------------------------------------------------
    Case("unicycle-zero-v-max", lambda t: make_robot("unicycle", v_max=0.0), ParameterError, ("v_max", "0.0")),
    Case("unicycle-zero-lookahead", lambda t: make_robot("unicycle", lookahead=0.0), ParameterError, ("lookahead",)),
    Case("unicycle-nan-omega", lambda t: make_robot("unicycle", omega_max=math.nan), ParameterError, ("omega_max",)),
    Case(
        "double-integrator-negative-a-max",
        lambda t: make_robot("double-integrator", a_max=-1.0),
        ParameterError,
        ("a_max", "-1.0"),
    ),
    Case("single-integrator-inf-v-max", lambda t: make_robot("single-integrator", v_max=math.inf), ParameterError,
         ("v_max", "inf")),
    Case("unknown-robot", lambda t: make_robot("tank"), ParameterError, ("robot", "'tank'")),
    Case("unknown-robot-parameter", lambda t: make_robot("unicycle", wheels=3), ParameterError, ("wheels", "3")),
    # --- planners -----------------------------------------------------------------------
    Case("zero-range", lambda t: _planner(range=0.0), ParameterError, ("range", "0.0")),
    Case("negative-range", lambda t: _planner(range=-1.0), ParameterError, ("range", "-1.0")),
    Case("nan-range", lambda t: _planner(range=math.nan), ParameterError, ("range", "nan")),
    Case("zero-time-step", lambda t: _planner(time_step=0.0), ParameterError, ("time_step", "0.0")),
    Case("quantile-zero", lambda t: _planner(sampler_rho=0.0), ParameterError, ("sampler_rho", "0.0")),
    Case("quantile-above-one", lambda t: _planner(sampler_rho=1.5), ParameterError, ("sampler_rho", "1.5")),
    Case(
        "negative-bandwidth",
        lambda t: _planner(sampler_bandwidth=-0.1),
        ParameterError,
        ("sampler_bandwidth", "-0.1"),
    ),
    Case("wrong-type-parameter", lambda t: _planner(range="far"), ParameterError, ("range", "'far'")),
    Case("unknown-planner-parameter", lambda t: _planner(speed=3), ParameterError, ("speed", "unknown")),
    Case("unknown-planner", lambda t: build("rrt-sharp", load_scene("empty"), make_robot("unicycle")), ParameterError,
         ("planner", "'rrt-sharp'")),
    Case("unknown-qp-backend-param", lambda t: _planner(qp_backend="mosek"), ParameterError, ("qp_backend", "'mosek'")),
    Case("unknown-qp-backend", lambda t: get_backend("mosek"), BackendError, ("mosek",)),
    # --- budgets, seeds -----------------------------------------------------------------
    Case(
        "zero-time-budget",
        lambda t: plan_once(load_scene("empty"), make_robot("unicycle"), "cbf-rrt", 0.0),
        ParameterError,
        ("time", "0.0"),
    ),
    Case(
        "negative-time-budget",
        lambda t: plan_once(load_scene("empty"), make_robot("unicycle"), "rrt", -1.0),
        ParameterError,
        ("time", "-1.0"),
    ),
    Case(
        "infinite-time-budget",
        lambda t: plan_once(load_scene("empty"), make_robot("unicycle"), "rrt", math.inf),
        ParameterError,
        ("time", "inf"),
    ),
    Case(
        "zero-seed",
        lambda t: plan_once(load_scene("empty"), make_robot("unicycle"), "rrt", 0.1, seed=0),
        ParameterError,
        ("seed", "0"),
    ),
    Case(
        "bench-zero-runs",
        lambda t: __import__("cbf_ompl.app.benchmark", fromlist=["run_benchmark"]).run_benchmark(
            ["empty"], "unicycle", ["rrt"], 0, 0.1, t / "out", plots=False, progress_bar=False
        ),
        ParameterError,
        ("runs", "0"),
    ),
    # --- outputs, databases, verifier ---------------------------------------------------
    Case(
        "bench-unwritable-output-folder",
        lambda t: __import__("cbf_ompl.app.benchmark", fromlist=["run_benchmark"]).run_benchmark(
            ["empty"], "unicycle", ["rrt"], 1, 0.1, _write(t, "x", "a-file") / "out", plots=False, progress_bar=False
        ),
        ParameterError,
        ("out", "a-file"),
    ),
    Case("plot-missing-db", lambda t: plot_benchmark(t / "none.db"), ParameterError, ("db", "none.db", "no such file")),
    Case(
        "plot-corrupt-db",
        lambda t: plot_benchmark(_write(t, "this is not SQLite\n" * 50, "corrupt.db")),
        ParameterError,
        ("db", "corrupt.db", "not a benchmark database"),
    ),
    Case(
        "plot-foreign-db",
        lambda t: plot_benchmark(_foreign_db(t)),
        ParameterError,
        ("db", "foreign.db", "not a benchmark database"),
    ),
    Case(
        "verify-wrong-shape",
        lambda t: verify_path(np.zeros((3, 1)), load_scene("empty")),
        ParameterError,
        ("states", "(3, 1)"),
    ),
    Case(
        "verify-controls-wrong-shape",
        lambda t: verify_path(np.ones((3, 2)), load_scene("empty"), make_robot("unicycle"), np.zeros((3, 2))),
        ParameterError,
        ("controls", "(3, 2)"),
    ),
]

# Cases that need a fix outside the files of this test's author; strict, so
# the mark must be removed once the fix lands.
_NEEDS_FIX: dict[str, str] = {}


def _foreign_db(tmp: Path) -> Path:
    p = tmp / "foreign.db"
    con = sqlite3.connect(p)
    con.execute("CREATE TABLE customers (id INTEGER, name TEXT)")
    con.execute("INSERT INTO customers VALUES (1, 'x')")
    con.commit()
    con.close()
    return p


def _params(cases: list[Case]) -> list[Any]:
    out = []
    for c in cases:
        marks = [pytest.mark.xfail(strict=True, reason=_NEEDS_FIX[c.id])] if c.id in _NEEDS_FIX else []
        out.append(pytest.param(c, id=c.id, marks=marks))
    return out


def test_catalogue_is_large_and_unique() -> None:
    ids = [c.id for c in API_CASES] + [c[0] for c in CLI_CASES] + STATUS_IDS
    assert len(ids) == len(set(ids))
    assert len(ids) >= 25


@pytest.mark.parametrize("case", _params(API_CASES))
def test_api_bad_input(case: Case, tmp_path: Path) -> None:
    with pytest.raises(case.error) as info:
        case.call(tmp_path)
    assert isinstance(info.value, CbfOmplError)
    message = str(info.value)
    for word in case.words:
        assert word in message, f"{word!r} not in {message!r}"
    if isinstance(info.value, (SceneError, ParameterError)):
        # The structured fields carry what the message shows.
        assert info.value.field in message


# --------------------------------------------------------------------------- status


def _geometric_problem(scene: Scene, planner_scene: Scene) -> tuple[Any, CBFRRTstar]:
    robot = make_robot("single-integrator")
    space = robot.make_state_space(np.asarray(scene.bounds))
    from ompl import geometric as og

    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(scene.validity_checker(robot))
    si = ss.getSpaceInformation()
    st, gl = si.allocState(), si.allocState()
    robot.state_to_ompl(np.asarray(scene.start[:2], dtype=float), st)
    robot.state_to_ompl(np.asarray(scene.goal, dtype=float), gl)
    ss.setStartAndGoalStates(st, gl, scene.goal_radius)
    planner = CBFRRTstar(si, planner_scene, robot)
    ss.setPlanner(planner)
    ss.setup()
    return ss, planner


STATUS_IDS = ["status-start-inside-obstacle", "status-start-outside-bounds", "status-goal-inside-obstacle"]


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"start": (5.0, 5.0)}, ob.PlannerStatus.INVALID_START),
        ({"start": (-2.0, 1.0)}, ob.PlannerStatus.INVALID_START),
        ({"goal": (5.0, 5.0)}, ob.PlannerStatus.INVALID_GOAL),
    ],
    ids=STATUS_IDS,
)
def test_planner_answers_with_status(change: dict[str, Any], expected: Any) -> None:
    # The scene itself is well-formed; only the problem is not, and
    # check_problem refuses it.
    good = scene_with()
    bad = dataclasses.replace(good, **change)
    with pytest.raises(SceneError):
        bad.check_problem(2)
    # The OMPL problem definition is posed on a space that holds the bad
    # start (wide bounds), so OMPL itself does not refuse it first.
    wide = dataclasses.replace(bad, bounds=((-5.0, 10.0), (-5.0, 10.0)), obstacles=())
    ss, planner = _geometric_problem(wide, bad)
    status = ob.Planner.solve(planner, 0.2)
    assert status == expected
    assert not ss.haveSolutionPath()


# --------------------------------------------------------------------------- CLI


def _cli_toml(tmp: Path, old: str, new: str) -> str:
    return str(_write(tmp, _toml(GOOD_TOML, old, new)))


GOOD_TOML_3D = """\
name = "good3d"
bounds = [[0.0, 10.0], [0.0, 10.0], [0.0, 4.0]]
robot_radius = 0.1
start = [1.0, 1.0, 1.0]
goal = [9.0, 9.0, 2.0]
goal_radius = 0.5

[[obstacles]]
kind = "sphere"
center = [5.0, 5.0, 1.0]
radius = 1.0
"""


def _cli_toml3(tmp: Path, old: str, new: str) -> str:
    assert old in GOOD_TOML_3D, old
    return str(_write(tmp, GOOD_TOML_3D.replace(old, new, 1), "bad3d.toml"))


def _plan(scene: str, *extra: str) -> list[str]:
    return ["plan", scene, "--robot", "single-integrator", "--planner", "cbf-rrt", "--time", "0.05", *extra]


CLI_CASES: list[tuple[str, Callable[[Path], list[str]], tuple[str, ...]]] = [
    ("cli-toml-syntax-error", lambda t: _plan(_cli_toml(t, "goal = [9.0, 9.0]", "goal == [9.0, 9.0]")),
     ("bad.toml:5",)),
    ("cli-missing-key", lambda t: _plan(_cli_toml(t, "goal_radius = 0.5\n", "")), ("goal_radius", "missing")),
    ("cli-wrong-type", lambda t: _plan(_cli_toml(t, "robot_radius = 0.1", "robot_radius = [0.1]")),
     ("robot_radius",)),
    ("cli-nan-number", lambda t: _plan(_cli_toml(t, "goal = [9.0, 9.0]", "goal = [9.0, nan]")), ("goal[1]", "nan")),
    ("cli-zero-goal-radius", lambda t: _plan(_cli_toml(t, "goal_radius = 0.5", "goal_radius = 0.0")),
     ("goal_radius", "0.0")),
    ("cli-inverted-bounds", lambda t: _plan(_cli_toml(t, "[0.0, 10.0], [0.0, 10.0]", "[0.0, 10.0], [10.0, 0.0]")),
     ("bounds[1]",)),
    ("cli-unknown-obstacle-kind", lambda t: _plan(_cli_toml(t, 'kind = "circle"', 'kind = "polygon"')),
     ("obstacles[0].kind", "polygon")),
    ("cli-start-in-obstacle", lambda t: _plan(_cli_toml(t, "start = [1.0, 1.0]", "start = [5.0, 5.0]")),
     ("start", "obstacles[0]")),
    ("cli-goal-out-of-bounds", lambda t: _plan(_cli_toml(t, "goal = [9.0, 9.0]", "goal = [19.0, 9.0]")),
     ("goal", "19.0")),
    ("cli-start-wrong-dimension", lambda t: _plan(_cli_toml(t, "start = [1.0, 1.0]", "start = [1.0, 1.0, 0.0, 0.0]")),
     ("start", "4 entries", "start_velocity")),
    ("cli-unknown-planner", lambda t: ["plan", "empty", "--robot", "unicycle", "--planner", "nope", "--time", "0.1"],
     ("planner", "'nope'")),
    ("cli-unknown-robot", lambda t: ["plan", "empty", "--robot", "tank", "--planner", "rrt", "--time", "0.1"],
     ("robot", "'tank'")),
    ("cli-missing-scene-file", lambda t: _plan(str(t / "nowhere.toml")), ("nowhere.toml",)),
    ("cli-zero-time", lambda t: ["plan", "empty", "--robot", "unicycle", "--planner", "rrt", "--time", "0"],
     ("--time", "'0'")),
    ("cli-negative-time", lambda t: ["bench", "empty", "--robot", "unicycle", "--planners", "rrt", "--runs", "1",
                                     "--time", "-1", "--out", str(t)], ("--time", "'-1'")),
    ("cli-zero-seed", lambda t: ["plan", "empty", "--robot", "unicycle", "--planner", "rrt", "--time", "0.1",
                                 "--seed", "0"], ("--seed", "'0'")),
    ("cli-unwritable-json", lambda t: _plan("empty", "--json", str(_write(t, "x", "a-file") / "out.json")),
     ("--json", "a-file")),
    ("cli-unwritable-plot", lambda t: _plan("empty", "--plot", str(_write(t, "x", "a-file") / "out.png")),
     ("--plot", "a-file")),
    ("cli-unwritable-bench-out", lambda t: ["bench", "empty", "--robot", "unicycle", "--planners", "rrt", "--runs",
                                            "1", "--time", "0.05", "--out", str(_write(t, "x", "a-file") / "o")],
     ("--out", "a-file")),
    ("cli-plot-corrupt-db", lambda t: ["plot", str(_write(t, "garbage" * 100, "corrupt.db"))],
     ("db", "corrupt.db", "not a benchmark database")),
    ("cli-plot-foreign-db", lambda t: ["plot", str(_foreign_db(t))], ("db", "foreign.db", "not a benchmark database")),
    ("cli-plot-missing-db", lambda t: ["plot", str(t / "none.db")], ("db", "none.db")),
    # issue 22
    ("cli-time-beyond-ompls-timer", lambda t: ["plan", "empty", "--robot", "unicycle", "--planner", "rrt", "--time",
                                               "1e10"], ("--time", "'1e10'", "at most")),
    ("cli-double-integrator-start-above-v-max",
     lambda t: ["plan", "double_integrator", "--robot", "double-integrator", "--planner", "cbf-control-rrt", "--time",
                "0.5", "--start", "1.2,2.55,5,5"], ("start", "v_max")),
    ("cli-json-onto-the-scene", lambda t: _plan(str(_write(t, json.dumps(GOOD), "s.json")), "--json",
                                                str(t / "s.json")), ("--json", "is an input")),
    ("cli-scene-is-a-directory", lambda t: _plan(str(t)), ("is a directory",)),
    ("cli-bench-seed-beyond-2-32", lambda t: ["bench", "empty", "--robot", "unicycle", "--planners", "rrt", "--runs",
                                              "2", "--time", "0.05", "--out", str(t / "o"), "--seed", "4294967295"],
     ("seed", "4294967295", "2**32")),
    # issue 23: 3-D keys in a 2-D scene and the reverse, lengths, sizes, rpy_deg
    ("cli-3d-kind-in-2d-scene", lambda t: _plan(_cli_toml(t, 'kind = "circle"\ncenter = [5.0, 5.0]',
                                                        'kind = "sphere"\ncenter = [5.0, 5.0, 1.0]')),
     ("obstacles[0].kind", "sphere", "2-D scene")),
    ("cli-2d-kind-in-3d-scene", lambda t: _plan(_cli_toml3(t, 'kind = "sphere"\ncenter = [5.0, 5.0, 1.0]',
                                                         'kind = "circle"\ncenter = [5.0, 5.0]')),
     ("obstacles[0].kind", "circle", "3-D scene")),
    ("cli-3d-start-velocity-in-2d", lambda t: _plan(_cli_toml(t, "start = [1.0, 1.0]",
                                                            "start = [1.0, 1.0]\nstart_velocity = [0.0, 0.0, 0.1]")),
     ("start_velocity", "length 2")),
    ("cli-2d-goal-in-3d", lambda t: _plan(_cli_toml3(t, "goal = [9.0, 9.0, 2.0]", "goal = [9.0, 9.0]")),
     ("goal", "length 3")),
    ("cli-negative-sphere-radius", lambda t: _plan(_cli_toml3(t, "radius = 1.0", "radius = -1.0")),
     ("obstacles[0].radius", "-1.0", "non-negative")),
    ("cli-infinite-semi-axis", lambda t: _plan(_cli_toml3(t, 'kind = "sphere"\ncenter = [5.0, 5.0, 1.0]\nradius = 1.0',
                                                        'kind = "ellipsoid"\ncenter = [5.0, 5.0, 1.0]\n'
                                                        'semi_axes = [1.0, inf, 1.0]')),
     ("obstacles[0].semi_axes[1]", "inf", "finite")),
    ("cli-rpy-wrong-length", lambda t: _plan(_cli_toml3(t, 'kind = "sphere"\ncenter = [5.0, 5.0, 1.0]\nradius = 1.0',
                                                      'kind = "ellipsoid"\ncenter = [5.0, 5.0, 1.0]\n'
                                                      'semi_axes = [1.0, 2.0, 1.0]\nrpy_deg = [0.0, 30.0]')),
     ("obstacles[0].rpy_deg", "length 3")),
]


@pytest.mark.parametrize(("case_id", "argv", "words"), CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input(
    case_id: str, argv: Callable[[Path], list[str]], words: tuple[str, ...], tmp_path: Path, capsys: Any
) -> None:
    args = argv(tmp_path)
    capsys.readouterr()
    code = cli.main(["-q", *args])
    out, err = capsys.readouterr()
    assert code != 0, case_id
    assert "Traceback" not in err and "Traceback" not in out
    error_lines = [line for line in err.splitlines() if line.startswith("cbf-ompl") and "error:" in line]
    assert len(error_lines) == 1, err
    line = error_lines[0]
    for word in words:
        assert word in line, f"{word!r} not in {line!r}"
    if code == cli.EXIT_ERROR and not line.startswith(("cbf-ompl plan:", "cbf-ompl bench:", "cbf-ompl plot:")):
        # A library error (not argparse's usage error) is the only output.
        assert err.strip() == line


# --------------------------------------------------------------------------- unsolvable


@pytest.mark.parametrize("planner", ["cbf-rrtstar", "rrtstar"])
def test_goal_enclosed_by_obstacles_ends_without_unsafe_path(planner: str) -> None:
    scene = _enclosed_goal_scene()
    robot = make_robot("single-integrator")
    scene.check_problem(robot.state_dim)  # a well-posed, but unsolvable, problem
    result = plan_once(scene, robot, planner, 0.3, seed=5, with_tree=False)
    rec = result.record
    assert rec["solved"] is False
    assert "crash" not in rec["status"].lower()
    if len(result.path):
        assert rec["approximate"] is True
        assert verify_path(result.path, scene, robot).safe
        assert rec["unsafe_states"] == 0 and rec["unsafe_segments"] == 0
