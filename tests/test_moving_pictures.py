"""Moving obstacles in pictures and built-in scenes: the animations, the time-coloured figures, the scenes."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from scene_recipes_moving import scene_text

from cbf_ompl.app import animation, cli
from cbf_ompl.app.plotting_moving import (
    centre_trace,
    nominal_times,
    plan_times,
    positions_at,
    times_from_durations,
)
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.geometry.builtin_scenes import builtin_scene_names, builtin_scene_path, load_scene
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.robots import make_robot

Image = pytest.importorskip("PIL.Image")

MOVING = ("corridor_crossing", "spheres3d_moving")
ROBOTS = ("single-integrator", "unicycle", "double-integrator")


# ------------------------------------------------------------------ scenes


@pytest.mark.parametrize("name", MOVING)
def test_moving_scene_matches_its_recipe(name: str) -> None:
    assert builtin_scene_path(name).read_text(encoding="utf-8") == scene_text(name), (
        f"{name}.toml differs from its recipe; regenerate with tests/scene_recipes_moving.py:write_all"
    )


@pytest.mark.parametrize("name", MOVING)
def test_moving_scene_parses_moves_and_poses_a_problem_for_every_robot(name: str) -> None:
    assert name in builtin_scene_names()
    text = builtin_scene_path(name).read_text(encoding="utf-8")
    assert text.startswith(f"# {name}:")
    scene = load_scene(name)
    assert scene.name == name and scene.is_moving
    for robot in ROBOTS:
        scene.check_problem(make_robot(robot, dim=scene.dim).state_dim, make_robot(robot, dim=scene.dim))
    # Sensible speeds: slower than the robots' default v_max of 1 m/s.
    speeds = [scene.motion(i).max_speed() for i in range(len(scene.obstacles)) if scene.motion(i) is not None]
    assert all(0.3 <= s <= 0.8 for s in speeds), speeds
    # Both motion keys appear in the file.
    assert "velocity = " in text and "path = " in text


def test_corridor_has_four_mixed_moving_obstacles() -> None:
    scene = load_scene("corridor_crossing")
    assert scene.dim == 2 and len(scene.obstacles) == 4
    assert all(scene.motion(i) is not None for i in range(4))
    assert sorted(ob.kind for ob in scene.obstacles) == ["box", "circle", "circle", "ellipse"]
    assert scene.start_xy[0] < 2.0 and scene.goal[0] > 14.0  # left to right


def _straight_at_top_speed(scene: Scene, speed: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    points = np.linspace(scene.start_position, scene.goal, 141)
    return points, nominal_times(points, speed)


def test_corridor_planned_as_if_standing_still_collides() -> None:
    # The straight line is free among the obstacles held at t = 0 ...
    scene = load_scene("corridor_crossing")
    frozen = scene.snapshot(0.0)
    assert bool(frozen.segment_free(np.array([scene.start_position]), np.array([scene.goal]))[0])
    # ... but driven at 1 m/s it meets all four on the way.
    points, times = _straight_at_top_speed(scene)
    hit = set()
    for p, t in zip(points, times):
        snap = scene.snapshot(float(t))
        if not bool(snap.is_free(p[None, :])[0]):
            hit.update(i for i, ob in enumerate(snap.obstacles)
                       if float(ob.distance(p[None, :])[0]) <= scene.robot_radius)
    assert hit == {0, 1, 2, 3}, hit


def reach_time(scene: Scene, h: float, horizon: float = 60.0) -> float | None:
    """A space-time reachability witness: when a robot at <= 1 m/s on a grid of ``h`` first reaches the goal.

    Every ``h`` seconds the reachable grid points grow by one point along an
    axis (``h`` metres: 1 m/s) or stay (waiting), and keep only those free
    at that time for a robot ``h`` larger than the scene's (the margin covers
    the robot's and the obstacles' motion between the checked times). None
    if it does not get there by ``horizon``.
    """
    grown = dataclasses.replace(scene, robot_radius=scene.robot_radius + h)
    axes = [np.arange(lo + 2 * h, hi - 2 * h + 1e-9, h) for lo, hi in scene.bounds]
    grid = np.meshgrid(*axes, indexing="ij")
    cells = np.column_stack([g.ravel() for g in grid])
    d_start = np.linalg.norm(cells - scene.start_position, axis=1)
    reach = d_start <= d_start.min() + 1e-9  # the grid point nearest the start, within h of it
    assert d_start.min() < h
    goal = np.linalg.norm(cells - np.asarray(scene.goal), axis=1) <= scene.goal_radius
    for k in range(1, int(horizon / h) + 1):
        r = reach.reshape(grid[0].shape)
        nxt = r.copy()
        for axis in range(scene.dim):
            lo, hi = [slice(None)] * scene.dim, [slice(None)] * scene.dim
            lo[axis], hi[axis] = slice(1, None), slice(None, -1)
            nxt[tuple(lo)] |= r[tuple(hi)]
            nxt[tuple(hi)] |= r[tuple(lo)]
        reach = nxt.ravel() & grown.snapshot(h * k).is_free(cells)
        if (reach & goal).any():
            return h * k
    return None


@pytest.mark.parametrize(("name", "h"), [("corridor_crossing", 0.2), ("spheres3d_moving", 0.4)])
def test_moving_scene_is_solvable_by_waiting_and_passing(name: str, h: float) -> None:
    scene = load_scene(name)
    t = reach_time(scene, h)
    assert t is not None, f"no robot at 1 m/s gets through {name}"
    if name == "corridor_crossing":
        # Longer than the straight drive at full speed: it has to wait or go round.
        assert t > 14.0 - scene.goal_radius


def test_the_witness_sees_a_blocked_corridor() -> None:
    # A wall across the corridor in front of the goal leaves no way through: the witness can say no.
    scene = load_scene("corridor_crossing")
    wall = {"kind": "box", "center": [12.0, 2.0], "size": [0.4, 4.0]}
    data = {**scene.to_dict(), "obstacles": [*scene.to_dict()["obstacles"], wall]}
    assert reach_time(Scene.from_dict(data), 0.2, horizon=30.0) is None


# ------------------------------------------------------------------ time rule


def test_times_are_the_sequential_sum_of_durations() -> None:
    rng = np.random.default_rng(5)
    d = rng.uniform(0.01, 0.3, 500)
    t = times_from_durations(d)
    acc, expect = 0.0, [0.0]
    for x in d:
        acc = acc + float(x)
        expect.append(acc)
    assert t.tolist() == expect  # bit for bit
    with pytest.raises(ParameterError) as err:
        times_from_durations([0.1, -0.1])
    assert err.value.field == "durations"


def test_plan_times_prefers_the_plans_own() -> None:
    robot = make_robot("single-integrator")
    pts = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]])
    t, own = plan_times({"times": [0.0, 7.0, 9.0]}, pts, robot)
    assert own and t.tolist() == [0.0, 7.0, 9.0]
    t, own = plan_times({"durations": [2.0, 0.5]}, pts, robot)
    assert own and t.tolist() == [0.0, 2.0, 2.5]
    t, own = plan_times({}, pts, make_robot("single-integrator", v_max=0.5))
    assert not own and t.tolist() == [0.0, 10.0, 12.0]


def test_positions_are_linear_in_time_between_states() -> None:
    p = positions_at([[0.0, 0.0], [2.0, 2.0], [2.0, 2.0]], [0.0, 2.0, 5.0], [-1.0, 0.5, 3.0, 9.0])
    np.testing.assert_allclose(p, [[0, 0], [0.5, 0.5], [2, 2], [2, 2]])


def test_frame_count_is_bounded() -> None:
    assert len(animation.frame_times(3.0, fps=10)) == 31
    t = animation.frame_times(1000.0, fps=10)
    assert len(t) == animation.MAX_FRAMES and t[0] == 0.0 and t[-1] == 1000.0
    assert animation.frame_times(0.05, fps=10).tolist() == [0.0, 0.05]  # start and end
    assert animation.frame_times(5.0, max_frames=1).tolist() == [0.0]
    with pytest.raises(ParameterError):
        animation.frame_times(3.0, max_frames=animation.MAX_FRAMES + 1)
    with pytest.raises(ParameterError):
        animation.frame_times(3.0, fps=0)


# ------------------------------------------------------------------ animations


def _frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB"), dtype=np.int16))
        return out


def _red(frame: np.ndarray) -> int:
    # tab:red is (214, 39, 40): the robot touching an obstacle.
    r, g, b = frame[..., 0], frame[..., 1], frame[..., 2]
    return int(np.count_nonzero((r > 180) & (g < 80) & (b < 80)))


def test_gif_has_the_frames_and_size_and_shows_collisions(tmp_path: Path) -> None:
    scene = load_scene("corridor_crossing")
    robot = make_robot("single-integrator")
    points, times = _straight_at_top_speed(scene)
    out = animation.animate_plan(scene, points, times, robot, tmp_path / "run.gif", fps=5, max_frames=15, dpi=40)
    frames = _frames(out)
    assert len(frames) == 15
    with Image.open(out) as im:
        assert im.size == (8 * 40, int(round(float(np.clip(8.0 * 4 / 16 + 1.0, 2.5, 8.0)) * 40)))
    assert _red(frames[0]) == 0  # free at the start
    assert max(_red(f) for f in frames) > 0  # the straight drive hits a crossing obstacle


def test_frames_differ_where_obstacles_move(tmp_path: Path) -> None:
    data = {
        "bounds": [[0, 10], [0, 10]],
        "start": [1, 5],
        "goal": [9, 9],
        "goal_radius": 0.4,
        "obstacles": [
            {"kind": "circle", "center": [2.5, 2.0], "radius": 0.8},  # static, left
            {"kind": "box", "size": [1, 1], "path": [[0, 8, 2], [4, 8, 8]]},  # moving, right
        ],
    }
    scene = Scene.from_dict(data)
    out = animation.animate_plan(scene, np.zeros((0, 2)), np.zeros(0), make_robot("single-integrator"),
                                 tmp_path / "moving.gif", fps=2, max_frames=4, dpi=40)
    frames = _frames(out)
    assert len(frames) == 4
    h, w = frames[0].shape[:2]
    body = slice(int(0.15 * h), h)  # below the title (the time changes there)
    diff = np.abs(frames[0] - frames[-1]).sum(axis=2)[body]
    assert diff[:, : w // 2].max() == 0  # the static half is unchanged
    assert diff[:, w // 2 :].max() > 0  # the moving box's half is not


def test_3d_animation(tmp_path: Path) -> None:
    scene = load_scene("spheres3d_moving")
    robot = make_robot("single-integrator", dim=3)
    points = np.linspace(scene.start_position, scene.goal, 20)
    out = animation.animate_plan(scene, points, nominal_times(points, 1.0), robot, tmp_path / "run3d.gif",
                                 fps=1, max_frames=3, dpi=30)
    frames = _frames(out)
    assert len(frames) == 3
    assert np.abs(frames[0] - frames[-1]).max() > 0


def test_mp4_needs_ffmpeg(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from matplotlib import animation as mpl_animation

    monkeypatch.setattr(mpl_animation.writers, "is_available", lambda name: False)
    out = tmp_path / "run.mp4"
    with pytest.raises(ParameterError) as err:
        animation.animate_plan(load_scene("corridor_crossing"), np.zeros((0, 2)), np.zeros(0),
                               make_robot("single-integrator"), out)
    assert err.value.field == "out" and err.value.value == str(out) and "ffmpeg" in str(err.value)
    assert not out.exists()


def test_bad_times_are_refused(tmp_path: Path) -> None:
    scene = load_scene("corridor_crossing")
    with pytest.raises(ParameterError) as err:
        animation.animate_plan(scene, np.zeros((3, 2)), [0.0, 2.0, 1.0], make_robot("single-integrator"),
                               tmp_path / "x.gif")
    assert err.value.field == "times"


# ------------------------------------------------------------------ still figures


def _captured_figure(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    from cbf_ompl.app import plotting

    seen: dict[str, Any] = {}
    real = plotting._save

    def save(fig: Any, out: Path, tight: bool = True) -> Path:
        seen["fig"] = fig
        return real(fig, out, tight)

    monkeypatch.setattr(plotting, "_save", save)
    return seen


def _labels(fig: Any) -> list[str]:
    """The axis labels of every axes of ``fig``, the colour bars' insets too."""
    axes = [*fig.axes, *(child for ax in fig.axes for child in ax.child_axes)]
    return [ax.get_ylabel() for ax in axes] + [ax.get_xlabel() for ax in axes]


def _record(scene: Scene) -> dict[str, Any]:
    return {"planner": "rrt", "robot": "single-integrator", "scene": scene.name, "status": "Exact solution",
            "cost": 14.0}


@pytest.mark.parametrize("name", MOVING)
def test_moving_png_is_coloured_by_time(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from cbf_ompl.app.plotting import plot_plan

    seen = _captured_figure(monkeypatch)
    scene = load_scene(name)
    points = np.linspace(scene.start_position, scene.goal, 30)
    times = nominal_times(points, 1.0)
    out = plot_plan(scene, _record(scene), [], tmp_path / "moving.png", path=points, times=times)
    assert Image.open(out).size[0] > 500
    fig = seen["fig"]
    assert "time [s]" in _labels(fig)
    # One dashed trace per moving obstacle, ending where the obstacle is at the path's last time.
    ax = fig.axes[0] if scene.dim == 2 else fig.axes[1]
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    moving = [i for i in range(len(scene.obstacles)) if scene.motion(i) is not None]
    assert len(dashed) == len(moving)
    for line, i in zip(dashed, moving):
        end = np.asarray(scene.obstacles_at(float(times[-1]))[i].center[:2])
        np.testing.assert_allclose(line.get_xydata()[-1], end)
        np.testing.assert_allclose(centre_trace(scene, i, float(times[-1]))[-1, :2], end)


def test_png_marks_where_the_path_collides_at_its_times(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from cbf_ompl.app.plotting import plot_plan

    seen = _captured_figure(monkeypatch)
    scene = load_scene("corridor_crossing")
    points, times = _straight_at_top_speed(scene)
    plot_plan(scene, _record(scene), [], tmp_path / "hit.png", path=points, times=times)
    marked = [ln for ln in seen["fig"].axes[0].get_lines() if ln.get_label().startswith("touches an obstacle")]
    assert len(marked) == 1 and len(marked[0].get_xdata()) > 0
    # Standing at the start the whole time touches nothing: no marks.
    still = np.array([scene.start_position] * 3)
    plot_plan(scene, _record(scene), [], tmp_path / "still.png", path=still, times=[0.0, 7.0, 14.0])
    assert not [ln for ln in seen["fig"].axes[0].get_lines() if ln.get_label().startswith("touches")]


def test_static_png_has_no_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from cbf_ompl.app import plotting_moving
    from cbf_ompl.app.plotting import plot_plan

    seen = _captured_figure(monkeypatch)
    monkeypatch.setattr(plotting_moving, "plot_plan_moving", lambda *a, **k: pytest.fail("static scene drawn in time"))
    scene = load_scene("paper")
    points = np.linspace(scene.start_position, scene.goal, 10)
    plot_plan(scene, _record(scene), [], tmp_path / "static.png", path=points, times=nominal_times(points, 1.0))
    assert "time [s]" not in _labels(seen["fig"])


# ------------------------------------------------------------------ CLI


def _fake_result(scene: Scene, robot: Any) -> Any:
    points = np.linspace(scene.start_position, scene.goal, 12)
    rec = {**_record(scene), "robot": robot.name}
    return SimpleNamespace(record=rec, tree=[], path=points)


def test_write_plan_picture_dispatches_on_the_suffix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    scene = load_scene("corridor_crossing")
    robot = make_robot("single-integrator")
    calls: list[tuple[str, int]] = []
    real = animation.animate_plan

    def spy(*args: Any, **kw: Any) -> Path:
        calls.append((Path(args[4]).suffix, len(args[2])))
        return real(*args, **{**kw, "max_frames": 3, "dpi": 30})

    monkeypatch.setattr(animation, "animate_plan", spy)
    animation.write_plan_picture(scene, robot, _fake_result(scene, robot), tmp_path / "run.gif")
    assert calls == [(".gif", 12)]
    png = animation.write_plan_picture(scene, robot, _fake_result(scene, robot), tmp_path / "run.png")
    assert png.exists() and calls == [(".gif", 12)]


@pytest.mark.parametrize(("name", "needle"), [("run.avi", "'.avi'"), ("run", "no extension")])
def test_bad_plot_suffix_is_one_line(name: str, needle: str, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / name
    argv = ["plan", "corridor_crossing", "--robot", "single-integrator", "--planner", "rrt", "--time", "1",
            "--plot", str(out)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"cbf-ompl: error: --plot = '{out}'") and needle in err and ".gif" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_plot_mp4_without_ffmpeg_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    from matplotlib import animation as mpl_animation

    monkeypatch.setattr(mpl_animation.writers, "is_available", lambda name: False)
    out = tmp_path / "run.mp4"
    argv = ["plan", "paper", "--robot", "single-integrator", "--planner", "rrt", "--time", "1", "--plot", str(out)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"cbf-ompl: error: --plot = '{out}'") and "ffmpeg" in err[0]


def test_plan_plot_gif_end_to_end(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = animation.animate_plan
    # Few small frames: the wiring is under test here, not the frame count.
    monkeypatch.setattr(animation, "animate_plan", lambda *a, **k: real(*a, **{**k, "max_frames": 4, "dpi": 30}))
    out = tmp_path / "run.gif"
    argv = ["plan", "empty", "--robot", "single-integrator", "--planner", "rrt", "--time", "0.3", "--plot", str(out)]
    assert cli.main(argv) == 0
    with Image.open(out) as im:
        assert im.n_frames == 4


@pytest.mark.parametrize("name", MOVING)
def test_each_frame_is_drawn_once(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # With a layout engine left on the figure, savefig draws every frame twice.
    from matplotlib.figure import Figure

    draws = []
    real = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, renderer: (draws.append(1), real(self, renderer))[1])
    scene = load_scene(name)
    robot = make_robot("single-integrator", dim=scene.dim)
    points = np.linspace(scene.start_position, scene.goal, 5)
    animation.animate_plan(scene, points, nominal_times(points, 1.0), robot, tmp_path / "d.gif", max_frames=3, dpi=30)
    assert len(draws) == 3


def test_mp4_where_ffmpeg_is(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib
    from matplotlib import animation as mpl_animation

    if not mpl_animation.writers.is_available("ffmpeg"):
        # The ffmpeg binary of imageio-ffmpeg, where that is installed (not a dependency).
        imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="no ffmpeg on the PATH")
        monkeypatch.setitem(matplotlib.rcParams, "animation.ffmpeg_path", imageio_ffmpeg.get_ffmpeg_exe())
        assert mpl_animation.writers.is_available("ffmpeg")
    scene = load_scene("corridor_crossing")
    points = np.linspace(scene.start_position, scene.goal, 10)
    out = animation.animate_plan(scene, points, nominal_times(points, 1.0), make_robot("single-integrator"),
                                 tmp_path / "run.mp4", max_frames=6, dpi=37)  # an odd frame height too
    assert out.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    try:
        import imageio_ffmpeg
    except ImportError:
        return
    assert imageio_ffmpeg.count_frames_and_secs(str(out))[0] == 6


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_animation_takes_every_robots_states(robot_name: str, tmp_path: Path) -> None:
    scene = load_scene("corridor_crossing")
    robot = make_robot(robot_name)
    start = robot.start_state(scene)
    states = np.stack([start, start])
    states[1, 0] += 3.0  # 3 m along x; the other state components as at the start
    out = animation.animate_plan(scene, states, [0.0, 3.0], robot, tmp_path / "r.gif", fps=1, max_frames=4, dpi=20)
    assert len(_frames(out)) == 4
