"""End-to-end tests of ``cbf-ompl plan``, the planner registry and the independent path check."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cbf_ompl.app import cli
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.app.planners import PLANNERS, get_spec, planner_names
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.geometry.shapes.ellipse import Ellipse
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.app import verify
from cbf_ompl.app.verify import verify_path

EXPECTED_NAMES = [
    "rrt",
    "rrtconnect",
    "rrtstar",
    "informed-rrtstar",
    "bitstar",
    "cbf-rrt",
    "cbf-rrtstar",
    "adaptive-cbf-rrtstar",
    "cbf-rrtstar-shortcut",
    "adaptive-cbf-rrtstar-shortcut",
    "cbf-rrt-paper",
    "cbf-rrtstar-paper",
    "adaptive-cbf-rrtstar-paper",
    "exact-clf-cbf-qp",
    "control-rrt",
    "cbf-control-rrt",
    "cbf-rrtstar-control",
]

RECORD_TYPES: dict[str, tuple[type, ...]] = {
    "planner": (str,),
    "robot": (str,),
    "scene": (str,),
    "seed": (int,),
    "status": (str,),
    "solved": (bool,),
    "cost": (float, type(None)),
    "time": (float,),
    "first_solution_time": (float, type(None)),
    "first_solution_vertices": (int, type(None)),
    "vertices": (int, type(None)),
    "iterations": (int, type(None)),
    "qp_solves": (int, type(None)),
    "min_barrier": (float, type(None)),
    "path": (list,),
}



def _plan(tmp_path: Path, planner: str, robot: str = "unicycle", scene: str = "paper", time: str = "0.3") -> dict:
    out = tmp_path / f"{planner}.json"
    argv = ["plan", scene, "--robot", robot, "--planner", planner, "--time", time, "--seed", "3", "--json", str(out)]
    assert cli.main(argv) == 0
    return json.loads(out.read_text())


def _check_record(rec: dict, planner: str, dim: int) -> None:
    for key, types in RECORD_TYPES.items():
        assert key in rec, key
        assert isinstance(rec[key], types), (key, rec[key])
    assert rec["planner"] == planner
    assert rec["seed"] == 3
    assert rec["time"] > 0
    if rec["path"]:
        assert all(len(s) == dim for s in rec["path"])
        assert rec["cost"] is not None and rec["cost"] > 0
        assert rec["min_barrier"] is not None
    if rec["solved"]:
        assert rec["first_solution_time"] is not None


def test_registry_names_and_error() -> None:
    assert planner_names() == EXPECTED_NAMES
    assert {PLANNERS[n].kind for n in ("control-rrt", "cbf-control-rrt", "cbf-rrtstar-control")} == {"control"}
    with pytest.raises(ParameterError, match="choose one of rrt, rrtconnect, rrtstar"):
        get_spec("rrt-connect")


@pytest.mark.parametrize(
    ("planner", "robot", "dim"),
    [
        ("rrtstar", "unicycle", 3),
        ("cbf-rrtstar", "unicycle", 3),
        ("cbf-control-rrt", "unicycle", 3),
        ("rrt", "single-integrator", 2),
        ("cbf-rrtstar-control", "double-integrator", 4),
    ],
)
def test_plan_json_record(tmp_path: Path, planner: str, robot: str, dim: int, capsys: pytest.CaptureFixture[str]) -> None:
    rec = _plan(tmp_path, planner, robot=robot)
    _check_record(rec, planner, dim)
    line = capsys.readouterr().out.strip()
    assert len(line.splitlines()) == 1 and line.startswith(planner)


def test_plan_stock_rrtstar_solves_and_is_safe(tmp_path: Path) -> None:
    rec = _plan(tmp_path, "rrtstar", time="0.4")
    assert rec["solved"] and rec["status"] == "Exact solution"
    assert rec["unsafe_states"] == 0 and rec["unsafe_segments"] == 0
    assert rec["first_solution_vertices"] <= rec["vertices"]
    xy = np.asarray(rec["path"])[:, :2]
    assert math.isclose(rec["cost"], float(np.hypot(*np.diff(xy, axis=0).T).sum()), rel_tol=1e-9)


def test_plan_plot_writes_png(tmp_path: Path) -> None:
    png = tmp_path / "p.png"
    assert cli.main(["plan", "narrow", "--robot", "unicycle", "--planner", "rrt", "--time", "0.3", "--plot", str(png)]) == 0
    assert png.stat().st_size > 1000


def test_unsolvable_ends_with_valid_record(tmp_path: Path) -> None:
    # A wall across the whole box: no path exists.
    scene = Scene(
        bounds=((0.0, 10.0), (0.0, 4.0)),
        obstacles=(Ellipse.ellipse((5.0, 2.0), (0.3, 3.0)),),
        robot_radius=0.1,
        start=(1.0, 2.0),
        goal=(9.0, 2.0),
        goal_radius=0.3,
        name="wall",
    )
    path = tmp_path / "wall.toml"
    scene.write(path)
    rec = _plan(tmp_path, "rrt", robot="single-integrator", scene=str(path), time="0.3")
    assert rec["solved"] is False
    assert rec["time"] >= 0.25
    assert rec["unsafe_states"] in (0, None)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["plan", "paper", "--robot", "unicycle", "--planner", "nope", "--time", "1"], "unknown planner"),
        (["plan", "paper", "--robot", "car", "--planner", "rrt", "--time", "1"], "unknown robot"),
        (["plan", "paper", "--robot", "unicycle", "--planner", "rrt", "--time", "0"], "--time"),
        (["plan", "paper", "--robot", "unicycle", "--planner", "rrt", "--time", "-1"], "--time"),
        (["plan", "paper", "--robot", "unicycle", "--planner", "rrt", "--time", "1", "--seed", "0"], "--seed"),
        (["plan", "no/such/file.toml", "--robot", "unicycle", "--planner", "rrt", "--time", "1"], "scene"),
    ],
)
def test_plan_bad_arguments(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert needle in err
    assert len([ln for ln in err.splitlines() if "error" in ln]) == 1


@pytest.mark.parametrize(
    "text",
    [
        "bounds = [[0, 1]\n",  # TOML syntax error
        'bounds = [[0.0, 10.0], [0.0, 10.0]]\nrobot_radius = 0.1\nstart = [1, 1]\ngoal = [9, 9]\n',  # no goal_radius
        'bounds = [[0.0, 10.0], [0.0, 10.0]]\nrobot_radius = 0.1\nstart = [1, 1]\ngoal = [9, 9]\ngoal_radius = 0.5\n'
        '[[obstacles]]\nkind = "circle"\ncenter = [1, 1]\nradius = 0.5\n',  # start inside an obstacle
    ],
)
def test_plan_bad_scene_file(tmp_path: Path, text: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert cli.main(["plan", str(path), "--robot", "unicycle", "--planner", "rrt", "--time", "0.2"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cbf-ompl: error: ") and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_plan_subprocess_error_has_no_traceback(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "cbf_ompl", "plan", "paper", "--robot", "unicycle", "--planner", "x", "--time", "1"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("cbf-ompl: error: planner = 'x': unknown planner")
    assert "Traceback" not in proc.stderr


# ------------------------------------------------------------- verify_path


def test_verify_path_counts_states_and_segments() -> None:
    scene = load_scene("paper")
    ob = scene.obstacles[0]
    cx, cy = ob.center
    a = ob.semi_axes[0] + scene.robot_radius
    # Two free end points left and right of the first obstacle: the states
    # are safe, the segment through the centre is not.
    far = max(a, ob.semi_axes[1] + scene.robot_radius) + 0.2
    states = np.array([[cx - far, cy, 0.0], [cx + far, cy, 0.0]])
    if scene.is_free(states[:, :2]).all():
        rep = verify_path(states, scene)
        assert rep.unsafe_states == 0 and rep.unsafe_segments == 1 and rep.min_clearance < 0
    inside = np.array([[cx, cy, 0.0]])
    assert verify_path(inside, scene).unsafe_states == 1
    assert verify_path(np.zeros((0, 3)), scene).safe


def test_verify_path_agrees_with_scene_on_random_points() -> None:
    scene = load_scene("paper")
    rng = np.random.default_rng(0)
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    pts = np.column_stack([rng.uniform(x_lo - 1, x_hi + 1, 3000), rng.uniform(y_lo - 1, y_hi + 1, 3000)])
    free = scene.is_free(pts)
    # The verifier's per-state value for all points at once (what verify_path counts a state
    # unsafe by); one verify_path call per point costs ~40 ms, so the public call is checked to
    # give the same verdict on every tenth point.
    mine = verify._clearance(pts, scene) > 0.0
    for p, m in zip(pts[::10], mine[::10]):
        assert (verify_path(p[None, :], scene).unsafe_states == 0) == m, p
    # The verifier checks the robot's exact footprint (shape.distance > r); the
    # barriers' contain inflation covers it, so every point the scene calls
    # free is safe, and they differ only in the inflation's thin excess.
    assert not np.any(free & ~mine)
    assert (free == mine).mean() > 0.98


# --------------------------------------------------------------------- demo


def test_demo_compares_adaptive_cbf_rrtstar_with_rrtstar(tmp_path: Path) -> None:
    from cbf_ompl.app.demo import run_demo

    out = tmp_path / "fig" / "demo.png"
    summary = run_demo(out, time_limit=1.0, seed=2)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert summary["figure"] == str(out) and summary["scene"] == "paper" and summary["robot"] == "unicycle"
    assert set(summary["planners"]) == {"Adaptive CBF-RRT*", "RRT*"}
    for label, res in summary["planners"].items():
        assert all(v is None or isinstance(v, (str, bool, int, float)) for v in res.values()), res
    assert summary["planners"]["RRT*"]["solved"]
    assert summary["planners"]["Adaptive CBF-RRT*"]["qp_solves"] > 0
    with pytest.raises(ParameterError, match="time_limit"):
        run_demo(out, time_limit=-1.0)


def test_registry_adaptive_planner_uses_its_own_sampler_parameters() -> None:
    # The registry must not install a sampler with other defaults than the planner's.
    from cbf_ompl import load_scene, make_robot
    from cbf_ompl.app.planners import build

    ss, planner = build("adaptive-cbf-rrtstar", load_scene("paper"), make_robot("unicycle"))
    ss.setup()
    est = planner.sampler.estimator
    assert est.freeze is planner.sampler_freeze is False
    assert est.density_probability == planner.sampler_density_probability
