"""Tests of cbf_ompl.geometry.scene: file format, validation, free-space queries, built-ins."""

from __future__ import annotations

import collections
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl.exceptions import CbfOmplError, ParameterError, SceneError
from cbf_ompl.geometry.shapes._ellipse_geometry import inflated_semi_axes
from cbf_ompl.geometry.builtin_scenes import builtin_scene_names, builtin_scene_path, load_scene
from cbf_ompl.geometry.shapes.ellipse import Ellipse
from cbf_ompl.geometry.scene import Scene

EXAMPLE_TOML = """\
bounds = [[-1.0, 16.0], [-1.0, 16.0]]   # [x range, y range] for the robot's reference point
robot_radius = 0.4                      # inflates every obstacle's semi-axes (the paper's a~ = a + r_r)
start = [1.2, 2.55]                     # start position [m]
start_yaw = 0.0                         # optional: start heading [deg], for robots with one (unicycle)
start_velocity = [0.0, 0.0]             # optional: start velocity [m/s], for robots with one (double integrator)
goal = [15.65, 11.0]                    # goal position; the goal region is the disc of goal_radius around it
goal_radius = 0.5
[[obstacles]]
kind = "circle"
center = [9.16, 2.8]
radius = 1.5
[[obstacles]]
kind = "ellipse"
center = [10.0, 10.5]
semi_axes = [1.8, 0.4]
angle_deg = 60.0
"""

EXAMPLE_DICT: dict[str, Any] = {
    "bounds": [[-1.0, 16.0], [-1.0, 16.0]],
    "robot_radius": 0.4,
    "start": [1.2, 2.55],
    "start_yaw": 0.0,
    "start_velocity": [0.0, 0.0],
    "goal": [15.65, 11.0],
    "goal_radius": 0.5,
    "obstacles": [
        {"kind": "circle", "center": [9.16, 2.8], "radius": 1.5},
        {"kind": "ellipse", "center": [10.0, 10.5], "semi_axes": [1.8, 0.4], "angle_deg": 60.0},
    ],
}

REQUIRED_BUILTINS = ("clutter", "empty", "narrow", "paper")


def write(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def example_scene(tmp_path: Path) -> Scene:
    return Scene.from_file(write(tmp_path, EXAMPLE_TOML, "example.toml"))


def all_scenes(tmp_path: Path) -> list[Scene]:
    return [load_scene(n) for n in builtin_scene_names()] + [example_scene(tmp_path)]


def make_scene(obstacles: list[Ellipse] | None = None, robot_radius: float = 0.0, **kw: Any) -> Scene:
    args: dict[str, Any] = {
        "bounds": ((0.0, 10.0), (0.0, 10.0)),
        "obstacles": [] if obstacles is None else obstacles,
        "robot_radius": robot_radius,
        "start": (1.0, 1.0),
        "goal": (9.0, 9.0),
        "goal_radius": 0.5,
        "name": "test",
    }
    args.update(kw)
    return Scene(**args)


# ------------------------------------------------------------------ parsing


def test_example_parses_to_documented_values(tmp_path: Path) -> None:
    s = example_scene(tmp_path)
    assert s.bounds == ((-1.0, 16.0), (-1.0, 16.0))
    assert s.robot_radius == 0.4
    assert s.start == (1.2, 2.55) and s.start_yaw == 0.0 and s.start_velocity == (0.0, 0.0)
    assert s.goal == (15.65, 11.0)
    assert s.goal_radius == 0.5
    assert s.name == "example"  # default: file stem
    assert s.obstacles == (
        Ellipse("circle", (9.16, 2.8), (1.5, 1.5), 0.0),
        Ellipse("ellipse", (10.0, 10.5), (1.8, 0.4), 60.0),
    )
    ob = s.obstacle_barrier()
    np.testing.assert_array_equal(ob.centers, [[9.16, 2.8], [10.0, 10.5]])
    # The circle grows by the robot radius; the ellipse by the containing inflation
    # (cbf_ompl.geometry.inflation), the paper's (2.2, 0.8) with inflation = "paper".
    np.testing.assert_allclose(ob.semi_axes, [[1.9, 1.9], [2.3675190, 0.9765094]], rtol=0, atol=1e-7)
    paper = dataclasses.replace(s, inflation="paper").obstacle_barrier()
    np.testing.assert_allclose(paper.semi_axes, [[1.9, 1.9], [2.2, 0.8]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ob.angles, [0.0, math.radians(60.0)], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(s.start_state(4), [1.2, 2.55, 0.0, 0.0])


def test_example_json_equals_toml(tmp_path: Path) -> None:
    toml_scene = example_scene(tmp_path)
    json_scene = Scene.from_file(write(tmp_path, json.dumps(EXAMPLE_DICT), "example.json"))
    assert json_scene == toml_scene
    assert Scene.from_dict(EXAMPLE_DICT, source="example.toml") == toml_scene


def test_optional_keys_default(tmp_path: Path) -> None:
    text = "bounds = [[0, 1], [0, 1]]\nstart = [0.5, 0.5]\ngoal = [0.2, 0.2]\ngoal_radius = 0.1\n"
    s = Scene.from_file(write(tmp_path, text, "tiny.toml"))
    assert s.robot_radius == 0.0
    assert s.obstacles == ()
    assert s.name == "tiny"
    # Integers in the file are numbers too, stored as floats.
    assert s.bounds == ((0.0, 1.0), (0.0, 1.0)) and isinstance(s.bounds[0][0], float)
    assert Scene.from_dict({"bounds": [[0, 1], [0, 1]], "start": [0, 0], "goal": [0, 0], "goal_radius": 1}).name == ""


def test_circle_round_trips_as_radius() -> None:
    circle = Ellipse.circle((1.0, 2.0), 0.5)
    assert circle.to_entry() == {"kind": "circle", "center": [1.0, 2.0], "radius": 0.5}
    assert Ellipse.from_entry(circle.to_entry(), 2, "obstacle") == circle
    ellipse = Ellipse.ellipse((1.0, 2.0), (0.5, 0.2), 30.0)
    assert Ellipse.from_entry(ellipse.to_entry(), 2, "obstacle") == ellipse
    assert "radius" not in ellipse.to_entry()


@pytest.mark.parametrize("fmt", ["toml", "json"])
def test_round_trip_all_scenes(tmp_path: Path, fmt: str) -> None:
    for s in all_scenes(tmp_path):
        path = tmp_path / f"rt_{s.name}.{fmt}"
        s.write(path)
        back = Scene.from_file(path)
        assert back == s
        assert back.to_dict() == s.to_dict()
        text = s.to_toml() if fmt == "toml" else s.to_json()
        assert path.read_text(encoding="utf-8") == text


_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
# Wide enough to exercise every float spelling (1e-05, 1e+16, ...), narrow
# enough that squared inflated semi-axes stay representable.
_positive = st.floats(min_value=1e-100, max_value=1e100, allow_nan=False, allow_infinity=False)


@st.composite
def scenes(draw: st.DrawFn) -> Scene:
    lo = draw(st.floats(-1e6, 1e6, allow_nan=False))
    width = draw(st.floats(1e-3, 1e6, allow_nan=False))
    hi = lo + width
    if not lo < hi:
        hi = math.nextafter(lo, math.inf)
    obstacles = []
    for _ in range(draw(st.integers(0, 3))):
        center = (draw(_finite), draw(_finite))
        if draw(st.booleans()):
            obstacles.append(Ellipse.circle(center, draw(_positive)))
        else:
            obstacles.append(Ellipse.ellipse(center, (draw(_positive), draw(_positive)), draw(_finite)))
    start = tuple(draw(_finite) for _ in range(draw(st.integers(2, 4))))
    name = draw(st.text(max_size=12))
    return Scene(
        bounds=((lo, hi), (-hi, -lo)),
        obstacles=obstacles,
        robot_radius=draw(st.floats(0.0, 1e3, allow_nan=False)),
        start=start,
        goal=(draw(_finite), draw(_finite)),
        goal_radius=draw(_positive),
        name=name,
    )


@settings(max_examples=150, deadline=None)
@given(scenes())
def test_round_trip_exact_for_arbitrary_floats_and_names(s: Scene) -> None:
    import tomllib

    assert Scene.from_dict(tomllib.loads(s.to_toml())) == s
    assert Scene.from_dict(json.loads(s.to_json())) == s


# ----------------------------------------------------------------- bad files

_GOOD_LINES = [
    "bounds = [[0.0, 10.0], [0.0, 10.0]]",
    "robot_radius = 0.1",
    "start = [1.0, 1.0, 0.0]",
    "goal = [9.0, 9.0]",
    "goal_radius = 0.5",
    "[[obstacles]]",
    'kind = "circle"',
    "center = [5.0, 5.0]",
    "radius = 1.0",
    "[[obstacles]]",
    'kind = "ellipse"',
    "center = [3.0, 7.0]",
    "semi_axes = [1.0, 0.5]",
    "angle_deg = 30.0",
]


def toml_with(replace: dict[str, str] | None = None, drop: tuple[str, ...] = (), add: str = "") -> str:
    """The good scene with lines starting with a key replaced (in order of appearance) or dropped."""
    replace = dict(replace or {})
    out = []
    for line in _GOOD_LINES:
        key = line.split(" =")[0]
        if key in drop:
            drop = tuple(d for d in drop if d != key)
            continue
        if key in replace:
            out.append(replace.pop(key))
            continue
        out.append(line)
    text = "\n".join(out) + "\n"
    return (add + "\n" + text) if add else text


def test_good_scene_is_good(tmp_path: Path) -> None:
    s = Scene.from_file(write(tmp_path, toml_with()))
    s.check_problem(3)
    assert len(s.obstacles) == 2


BAD_TOML = [
    # (id, text, field, value)
    ("missing-goal-radius", toml_with(drop=("goal_radius",)), "goal_radius", None),
    ("missing-bounds", toml_with(drop=("bounds",)), "bounds", None),
    ("missing-obstacle-center", toml_with(drop=("center",)), "obstacles[0].center", None),
    ("goal-radius-string", toml_with({"goal_radius": 'goal_radius = "0.5"'}), "goal_radius", "0.5"),
    ("radius-bool", toml_with({"radius": "radius = true"}), "obstacles[0].radius", True),
    ("center-bool", toml_with({"center": "center = [true, 1.0]"}), "obstacles[0].center[0]", True),
    ("bounds-not-list", toml_with({"bounds": "bounds = 5"}), "bounds", 5),
    ("bounds-row-short", toml_with({"bounds": "bounds = [[0.0, 10.0], [0.0]]"}), "bounds[1]", [0.0]),
    ("goal-radius-nan", toml_with({"goal_radius": "goal_radius = nan"}), "goal_radius", math.nan),
    ("robot-radius-inf", toml_with({"robot_radius": "robot_radius = inf"}), "robot_radius", math.inf),
    ("center-minus-inf", toml_with({"center": "center = [-inf, 1.0]"}), "obstacles[0].center[0]", -math.inf),
    ("radius-negative", toml_with({"radius": "radius = -1.0"}), "obstacles[0].radius", -1.0),
    ("semi-axis-negative", toml_with({"semi_axes": "semi_axes = [1.0, -0.5]"}), "obstacles[1].semi_axes[1]", -0.5),
    ("angle-nan", toml_with({"angle_deg": "angle_deg = nan"}), "obstacles[1].angle_deg", math.nan),
    ("robot-radius-negative", toml_with({"robot_radius": "robot_radius = -0.1"}), "robot_radius", -0.1),
    ("goal-radius-zero", toml_with({"goal_radius": "goal_radius = 0.0"}), "goal_radius", 0.0),
    ("goal-radius-negative", toml_with({"goal_radius": "goal_radius = -2"}), "goal_radius", -2.0),
    ("bounds-inverted", toml_with({"bounds": "bounds = [[0.0, 10.0], [5.0, 1.0]]"}), "bounds[1]", [5.0, 1.0]),
    ("bounds-empty", toml_with({"bounds": "bounds = [[2.0, 2.0], [0.0, 10.0]]"}), "bounds[0]", [2.0, 2.0]),
    ("kind-unknown", toml_with({"kind": 'kind = "square"'}), "obstacles[0].kind", "square"),
    ("kind-not-string", toml_with({"kind": "kind = 3"}), "obstacles[0].kind", 3),
    ("top-key-unknown", toml_with(add="goal_radus = 0.5"), "goal_radus", 0.5),
    ("obstacle-key-unknown", toml_with({"radius": "radius = 1.0\nangle_deg = 10.0"}), "obstacles[0].angle_deg", 10.0),
    ("start-short", toml_with({"start": "start = [1.0]"}), "start", [1.0]),
    ("start-long", toml_with({"start": "start = [1, 2, 3, 4, 5]"}), "start", [1, 2, 3, 4, 5]),
    ("start-not-list", toml_with({"start": 'start = "origin"'}), "start", "origin"),
    ("yaw-nan", toml_with({"start": "start = [1.0, 1.0, nan]"}), "start[2]", math.nan),
    ("yaw-inf", toml_with({"start": "start = [1.0, 1.0, inf]"}), "start[2]", math.inf),
    ("goal-long", toml_with({"goal": "goal = [9.0, 9.0, 0.0]"}), "goal", [9.0, 9.0, 0.0]),
    ("name-not-string", toml_with(add="name = 7"), "name", 7),
    ("obstacles-not-tables", toml_with(add="obstacles = [1, 2]").split("[[obstacles]]")[0], "obstacles[0]", 1),
]


def _value_text(value: Any) -> str:
    return repr(value)


@pytest.mark.parametrize(("text", "field", "value"), [c[1:] for c in BAD_TOML], ids=[c[0] for c in BAD_TOML])
def test_bad_toml_names_field_and_value(tmp_path: Path, text: str, field: str, value: Any) -> None:
    path = write(tmp_path, text)
    with pytest.raises(SceneError) as info:
        Scene.from_file(path)
    err = info.value
    assert err.field == field
    if isinstance(value, float) and math.isnan(value):
        assert isinstance(err.value, float) and math.isnan(err.value)
    else:
        assert err.value == value
    msg = str(err)
    assert field in msg
    assert _value_text(value) in msg
    assert str(path) in msg
    assert err.source == str(path)


@pytest.mark.parametrize(("text", "field", "value"), [c[1:] for c in BAD_TOML], ids=[c[0] for c in BAD_TOML])
def test_bad_json_names_field_and_value(tmp_path: Path, text: str, field: str, value: Any) -> None:
    import tomllib

    # The same bad content in JSON: the JSON reader must apply the same checks.
    data = tomllib.loads(text)
    path = write(tmp_path, json.dumps(data), "scene.json")
    with pytest.raises(SceneError) as info:
        Scene.from_file(path)
    assert info.value.field == field
    assert field in str(info.value)


def test_toml_syntax_error_reports_line(tmp_path: Path) -> None:
    text = toml_with({"goal": "goal = [9.0, 9.0"})  # unclosed array on line 4
    path = write(tmp_path, text)
    with pytest.raises(SceneError) as info:
        Scene.from_file(path)
    err = info.value
    assert err.line is not None and 4 <= err.line <= 5  # tomllib may blame the next line
    assert f"line {err.line}" in str(err)
    assert f"{path}:{err.line}" in str(err)
    assert err.field == "toml"


def test_toml_syntax_error_exact_line(tmp_path: Path) -> None:
    text = toml_with({"robot_radius": "robot_radius = = 0.1"})  # line 2
    with pytest.raises(SceneError) as info:
        Scene.from_file(write(tmp_path, text))
    assert info.value.line == 2
    assert "line 2" in str(info.value)
    assert "robot_radius = = 0.1" in str(info.value)  # the offending line is the value


def test_json_syntax_error_reports_line(tmp_path: Path) -> None:
    text = '{\n  "bounds": [[0, 1], [0, 1]],\n  "start": [0, 0],\n  "goal": [0, 0] oops,\n  "goal_radius": 1\n}\n'
    path = write(tmp_path, text, "scene.json")
    with pytest.raises(SceneError) as info:
        Scene.from_file(path)
    assert info.value.line == 4
    assert "line 4" in str(info.value)
    assert info.value.field == "json"


def test_json_top_level_not_object(tmp_path: Path) -> None:
    with pytest.raises(SceneError) as info:
        Scene.from_file(write(tmp_path, "[1, 2]", "scene.json"))
    assert "[1, 2]" in str(info.value)


def test_missing_file_and_bad_extension(tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    with pytest.raises(SceneError) as info:
        Scene.from_file(missing)
    assert info.value.field == "path" and str(missing) in str(info.value) and "no such file" in str(info.value)
    yaml = write(tmp_path, toml_with(), "scene.yaml")
    with pytest.raises(SceneError) as info:
        Scene.from_file(yaml)
    assert info.value.field == "path" and "'.yaml'" in str(info.value)
    s = Scene.from_file(write(tmp_path, toml_with()))
    with pytest.raises(SceneError):
        s.write(tmp_path / "out.txt")
    assert not (tmp_path / "out.txt").exists()


def test_errors_are_library_errors() -> None:
    with pytest.raises(CbfOmplError):
        Scene.from_dict({"bounds": 1})
    with pytest.raises(ValueError):
        Scene.from_dict({"bounds": 1})


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"goal_radius": 0.0}, "goal_radius"),
        ({"goal_radius": True}, "goal_radius"),
        ({"robot_radius": -1.0}, "robot_radius"),
        ({"start": (1.0,)}, "start"),
        ({"start": (1.0, 2.0, float("nan"))}, "start[2]"),
        ({"goal": np.array([1.0, np.inf])}, "goal[1]"),
        ({"bounds": ((0.0, 1.0), (3.0, 3.0))}, "bounds[1]"),
        ({"obstacles": [{"kind": "circle"}]}, "obstacles[0]"),
        ({"obstacles": [Ellipse.circle((5, 5), 0.0)]}, "obstacles[0].radius"),
        ({"name": None}, "name"),
        ({"obstacles": [Ellipse.circle((5, 5), 1e-200)]}, "obstacles[0].radius"),
        ({"obstacles": [Ellipse.ellipse((5, 5), (1.0, 1e200))]}, "obstacles[0].semi_axes"),
    ],
)
def test_direct_construction_is_validated(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(SceneError) as info:
        make_scene(**kwargs)
    assert info.value.field == field


def test_zero_size_obstacle_allowed_with_robot_radius() -> None:
    s = make_scene([Ellipse.circle((5.0, 5.0), 0.0)], robot_radius=0.3)
    assert not s.is_free_xy(5.2, 5.0)
    assert s.is_free_xy(5.31, 5.0)


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (("circle", (0.0, 0.0), (1.0, 2.0)), "semi_axes"),
        (("circle", (0.0, 0.0), (1.0, 1.0), 45.0), "angle_deg"),
        (("ellipse", (0.0, 0.0), (1.0, -1.0)), "semi_axes[1]"),
        (("ellipse", (0.0, math.nan), (1.0, 1.0)), "center[1]"),
        (("blob", (0.0, 0.0), (1.0, 1.0)), "kind"),
        (("ellipse", (0.0, 0.0, 0.0), (1.0, 1.0)), "center"),
    ],
)
def test_obstacle_validation(args: tuple[Any, ...], field: str) -> None:
    with pytest.raises(SceneError) as info:
        Ellipse(*args)
    assert info.value.field == field


def test_scene_is_immutable_and_hashable(tmp_path: Path) -> None:
    s = example_scene(tmp_path)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.goal_radius = 1.0  # type: ignore[misc]
    assert hash(s) == hash(Scene.from_dict(s.to_dict(), source="example.toml"))
    moved = dataclasses.replace(s, goal=(14.0, 14.0))
    assert moved.goal == (14.0, 14.0) and moved != s
    assert s.barriers() is s.barriers()


# ---------------------------------------------------------------- problems


def test_check_problem_start_inside_obstacle() -> None:
    s = make_scene([Ellipse.circle((8.0, 8.0), 0.5), Ellipse.circle((1.2, 1.0), 0.1)], robot_radius=0.2)
    with pytest.raises(SceneError) as info:
        s.check_problem(3)
    assert info.value.field == "start"
    assert "inside obstacles[1] (circle)" in str(info.value)


def test_check_problem_start_inside_ellipse() -> None:
    s = make_scene([Ellipse.ellipse((2.0, 1.0), (1.5, 0.2), 0.0)])
    with pytest.raises(SceneError) as info:
        s.check_problem(2)
    assert info.value.field == "start" and "inside obstacles[0] (ellipse)" in str(info.value)


def test_check_problem_start_outside_bounds() -> None:
    s = make_scene([], start=(-0.5, 1.0, 0.0))
    with pytest.raises(SceneError) as info:
        s.check_problem(3)
    assert info.value.field == "start" and "outside the bounds" in str(info.value)


def test_check_problem_goal_outside_bounds() -> None:
    s = make_scene([], goal=(9.0, 10.5))
    with pytest.raises(SceneError) as info:
        s.check_problem(3)
    assert info.value.field == "goal" and "outside the bounds" in str(info.value)


def test_check_problem_goal_inside_obstacle() -> None:
    # The goal centre is covered but most of the disc is free.
    s = make_scene([Ellipse.circle((5.0, 5.0), 1.0), Ellipse.circle((9.0, 9.0), 0.1)], goal_radius=1.0)
    with pytest.raises(SceneError) as info:
        s.check_problem(3)
    assert info.value.field == "goal" and "inside obstacles[1] (circle)" in str(info.value)


def test_check_problem_goal_disc_covered() -> None:
    s = make_scene([Ellipse.ellipse((9.0, 9.0), (2.0, 1.0), 20.0)], goal_radius=0.5)
    with pytest.raises(SceneError) as info:
        s.check_problem(3)
    assert info.value.field == "goal" and "no free point" in str(info.value)


def test_check_problem_goal_near_edge_is_fine() -> None:
    # Goal centre free and inside bounds even though the disc pokes out of them.
    make_scene([], goal=(9.9, 9.9), goal_radius=0.5).check_problem(2)


def test_start_state_dimension() -> None:
    # A 3-entry start is the unicycle's (x, y, yaw [rad]); other robots refuse it and name the new keys.
    s = make_scene([], start=(1.0, 2.0, 0.5))
    np.testing.assert_array_equal(s.start_state(3), [1.0, 2.0, 0.5])
    for dim in (2, 4):
        with pytest.raises(SceneError, match="start_yaw") as info:
            s.start_state(dim)
        assert info.value.field == "start"
        with pytest.raises(SceneError) as info:
            s.check_problem(dim)
        assert info.value.field == "start"
    # A 4-entry start is the double integrator's (x, y, vx, vy).
    s4 = make_scene([], start=(1.0, 2.0, 0.5, -0.5))
    np.testing.assert_array_equal(s4.start_state(4), [1.0, 2.0, 0.5, -0.5])
    for dim in (2, 3):
        with pytest.raises(SceneError, match="start_velocity"):
            s4.start_state(dim)
    with pytest.raises(ParameterError):
        s.start_state(1)
    assert make_scene([]).start_state(2).tolist() == [1.0, 1.0]


def test_robot_agnostic_start_keys_serve_every_robot(caplog: pytest.LogCaptureFixture) -> None:
    s = make_scene([], start=(1.0, 2.0), start_yaw=90.0, start_velocity=(0.25, -0.5))
    with caplog.at_level("INFO", logger="cbf_ompl.geometry.scene"):
        np.testing.assert_array_equal(s.start_state(2), [1.0, 2.0])
        np.testing.assert_allclose(s.start_state(3), [1.0, 2.0, math.pi / 2], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(s.start_state(4), [1.0, 2.0, 0.25, -0.5])
        for dim in (2, 3, 4):
            s.check_problem(dim)
    ignored = [r.getMessage() for r in caplog.records if "ignored" in r.getMessage()]
    # One line per robot layout that leaves keys unused, however often the start is asked for.
    assert len(ignored) == 3, ignored
    assert "start_yaw and start_velocity" in ignored[0] and "(x, y)" in ignored[0]
    assert "start_velocity" in ignored[1] and "start_yaw" not in ignored[1]
    assert "start_yaw" in ignored[2] and "start_velocity" not in ignored[2]


@pytest.mark.parametrize(("deg", "rad"), [(0.0, 0.0), (180.0, -math.pi), (-90.0, -math.pi / 2), (450.0, math.pi / 2)])
def test_start_yaw_degrees_wrap_to_se2_range(deg: float, rad: float) -> None:
    yaw = make_scene([], start_yaw=deg).start_state(3)[2]
    assert -math.pi <= yaw < math.pi
    assert yaw == pytest.approx(rad, abs=1e-12)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"start": (1.0, 1.0, 0.0), "start_yaw": 10.0}, "start_yaw"),
        ({"start": (1.0, 1.0, 0.0, 0.0), "start_velocity": (0.0, 0.0)}, "start_velocity"),
        ({"start_yaw": float("nan")}, "start_yaw"),
        ({"start_yaw": "north"}, "start_yaw"),
        ({"start_velocity": (1.0,)}, "start_velocity"),
        ({"start_velocity": (1.0, float("inf"))}, "start_velocity[1]"),
    ],
)
def test_start_keys_are_validated(kw: dict[str, Any], field: str) -> None:
    with pytest.raises(SceneError) as info:
        make_scene([], **kw)
    assert info.value.field == field


def test_with_start_goal_overrides_like_the_file() -> None:
    s = make_scene([], start_yaw=30.0, start_velocity=(0.1, 0.0))
    t = s.with_start_goal(start=[2.0, 3.0], goal=[8.0, 7.0])
    assert (t.start, t.goal, t.start_yaw, t.start_velocity) == ((2.0, 3.0), (8.0, 7.0), 30.0, (0.1, 0.0))
    u = s.with_start_goal(start=[2.0, 3.0, 0.5])
    assert u.start_yaw is None and u.start_state(3)[2] == 0.5
    with pytest.raises(SceneError) as info:
        s.with_start_goal(goal=[1.0])
    assert info.value.field == "goal"


def test_goal_contains_closed_disc() -> None:
    s = make_scene([], goal=(5.0, 5.0), goal_radius=0.5)
    inside = s.goal_contains([[5.0, 5.0], [5.5, 5.0], [5.0, 4.5], [5.5000001, 5.0], [5.4, 5.4]])
    assert inside.tolist() == [True, True, True, False, False]
    assert s.goal_contains([5.1, 5.1]).tolist() == [True]


# ---------------------------------------------------------- free space


def _rotated_scene() -> Scene:
    return make_scene(
        [
            Ellipse.ellipse((3.0, 3.0), (2.0, 0.5), 37.0),
            Ellipse.ellipse((7.0, 6.0), (0.3, 1.7), -110.0),
            Ellipse.circle((5.0, 8.5), 0.9),
            Ellipse.ellipse((8.5, 2.0), (1.0, 1.0), 0.0),
        ],
        robot_radius=0.25,
    )


def _test_scenes(tmp_path: Path) -> list[Scene]:
    """The planar scenes of ellipses these checks are written for (3-D and other shapes: test_scene_3d.py, test_shape_*.py)."""
    scenes = [*all_scenes(tmp_path), _rotated_scene()]
    return [s for s in scenes if s.dim == 2 and all(ob.kind in ("circle", "ellipse") for ob in s.obstacles)]


# Radial factors that put points on, and a hair inside or outside, an ellipse.
_RADIAL_SCALES = [1.0, 1.0 - 1e-15, 1.0 + 1e-15, 1.0 - 1e-12, 1.0 + 1e-12, 1.0 - 1e-9, 1.0 + 1e-9]


def _boundary_points(s: Scene, rng: np.random.Generator, per_obstacle: int = 400) -> np.ndarray:
    """Points on, just inside and just outside every inflated ellipse and the bounds."""
    pts = []
    inflated = inflated_semi_axes([ob.semi_axes for ob in s.obstacles], s.robot_radius, s.inflation)
    for ob, (a, b) in zip(s.obstacles, inflated):
        phi = math.radians(ob.angle_deg)
        t = rng.uniform(0.0, 2.0 * np.pi, per_obstacle)
        scale = rng.choice(_RADIAL_SCALES, per_obstacle)
        u, v = a * np.cos(t) * scale, b * np.sin(t) * scale
        pts.append(
            np.stack(
                [
                    ob.center[0] + math.cos(phi) * u - math.sin(phi) * v,
                    ob.center[1] + math.sin(phi) * u + math.cos(phi) * v,
                ],
                -1,
            )
        )
    (x_lo, x_hi), (y_lo, y_hi) = s.bounds
    n = 200
    along_x = rng.uniform(x_lo, x_hi, n)
    along_y = rng.uniform(y_lo, y_hi, n)
    for edge in (x_lo, x_hi):
        for x in (edge, edge + 1e-12, edge - 1e-12, np.nextafter(edge, np.inf), np.nextafter(edge, -np.inf)):
            pts.append(np.stack([np.full(n, x), along_y], -1))
    for edge in (y_lo, y_hi):
        for y in (edge, edge + 1e-12, edge - 1e-12, np.nextafter(edge, np.inf), np.nextafter(edge, -np.inf)):
            pts.append(np.stack([along_x, np.full(n, y)], -1))
    pts.append(np.array([[x_lo, y_lo], [x_hi, y_hi], [x_lo, y_hi], [x_hi, y_lo]]))
    return np.vstack(pts)


def _uniform_points(s: Scene, rng: np.random.Generator, n: int) -> np.ndarray:
    (x_lo, x_hi), (y_lo, y_hi) = s.bounds
    mx, my = 0.05 * (x_hi - x_lo), 0.05 * (y_hi - y_lo)
    return np.stack([rng.uniform(x_lo - mx, x_hi + mx, n), rng.uniform(y_lo - my, y_hi + my, n)], -1)


def test_is_free_xy_agrees_with_is_free(tmp_path: Path) -> None:
    rng = np.random.default_rng(12345)
    for s in _test_scenes(tmp_path):
        pts = np.vstack([_uniform_points(s, rng, 4000), _boundary_points(s, rng)])
        batched = s.is_free(pts)
        scalar = np.array([s.is_free_xy(float(x), float(y)) for x, y in pts])
        mismatch = np.flatnonzero(batched != scalar)
        assert mismatch.size == 0, (s.name, pts[mismatch[:5]])
        # Both outcomes occur, so the comparison is not vacuous.
        assert batched.any() and (not s.obstacles or not batched.all())
        x0, y0 = (float(v) for v in pts[0])
        assert type(s.is_free_xy(x0, y0)) is bool


def test_is_free_rejects_non_finite_points(tmp_path: Path) -> None:
    s = _rotated_scene()
    bad = [(math.nan, 1.0), (1.0, math.nan), (math.inf, 1.0), (1.0, -math.inf)]
    assert not any(s.is_free_xy(x, y) for x, y in bad)
    with np.errstate(invalid="ignore", over="ignore"):
        assert not s.is_free(np.array(bad)).any()
    empty = load_scene("empty")
    assert not any(empty.is_free_xy(x, y) for x, y in bad)


def _independent_free(s: Scene, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Free-space test written from the definition; also a mask of points near any boundary."""
    x, y = pts[:, 0], pts[:, 1]
    (x_lo, x_hi), (y_lo, y_hi) = s.bounds
    free = (x >= x_lo) & (x <= x_hi) & (y >= y_lo) & (y <= y_hi)
    near = np.zeros(len(pts), bool)
    inflated = inflated_semi_axes([ob.semi_axes for ob in s.obstacles], s.robot_radius, s.inflation)
    for ob, (a, b) in zip(s.obstacles, inflated):
        phi = math.radians(ob.angle_deg)
        dx, dy = x - ob.center[0], y - ob.center[1]
        # Rotate into the ellipse's own frame.
        u = math.cos(phi) * dx + math.sin(phi) * dy
        v = -math.sin(phi) * dx + math.cos(phi) * dy
        q = (u / a) ** 2 + (v / b) ** 2
        free &= q > 1.0
        near |= np.abs(q - 1.0) < 1e-9
    return free, near


def test_is_free_matches_independent_ellipse_test(tmp_path: Path) -> None:
    rng = np.random.default_rng(2024)
    for s in _test_scenes(tmp_path):
        if s.map is not None:
            continue  # the grid's own free space: tests/test_maps.py
        pts = np.vstack([_uniform_points(s, rng, 5000), _boundary_points(s, rng)])
        expected, near = _independent_free(s, pts)
        got = s.is_free(pts)
        far = ~near
        assert far.sum() > 4000
        mismatch = np.flatnonzero((got != expected) & far)
        assert mismatch.size == 0, (s.name, pts[mismatch[:5]])


def test_segment_free_agrees_with_dense_sampling(tmp_path: Path) -> None:
    rng = np.random.default_rng(99)
    t = np.linspace(0.0, 1.0, 401)
    for s in _test_scenes(tmp_path):
        (x_lo, x_hi), (y_lo, y_hi) = s.bounds
        span = max(x_hi - x_lo, y_hi - y_lo)
        n = 1500
        p0 = _uniform_points(s, rng, n)
        # A mix of short steering-like steps and long segments.
        length = np.where(rng.random(n) < 0.5, 0.05, 0.5) * span * rng.random(n)
        ang = rng.uniform(0, 2 * np.pi, n)
        p1 = p0 + length[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
        seg = s.segment_free(p0, p1)
        samples = p0[:, None, :] + t[None, :, None] * (p1 - p0)[:, None, :]
        sampled_free = s.is_free(samples.reshape(-1, 2)).reshape(n, len(t)).all(axis=1)
        # Sampling finding an unsafe point is conclusive; the exact test must agree.
        assert not np.any(seg & ~sampled_free), s.name
        assert seg.any()
        if s.obstacles:
            assert (~seg).any()
        # The exact test may only be stricter than sampling by grazing
        # contacts that the samples step over; those segments come close.
        missed = np.flatnonzero(~seg & sampled_free)
        if missed.size:
            assert s.min_barrier(samples[missed].reshape(-1, 2)).min() < 0.05


def test_segment_free_catches_graze_between_samples() -> None:
    s = make_scene([Ellipse.circle((5.0, 5.0), 1.0)])
    # Both ends free, middle passes 0.999 from the centre.
    assert s.is_free([[3.0, 5.999], [7.0, 5.999]]).all()
    assert s.segment_free([3.0, 5.999], [7.0, 5.999]).tolist() == [False]
    assert s.segment_free([3.0, 6.001], [7.0, 6.001]).tolist() == [True]
    # Leaving the bounds is caught even though bounds are checked at the ends only.
    assert s.segment_free([9.0, 1.0], [10.5, 1.0]).tolist() == [False]
    assert s.segment_free([10.0, 1.0], [10.0, 2.0]).tolist() == [True]  # inclusive bounds


def test_min_barrier_and_barrier_order() -> None:
    s = make_scene([Ellipse.circle((5.0, 5.0), 1.0)])
    bs = s.barriers()
    assert bs.num_barriers == 1 + 4
    assert bs.barriers[0] is s.obstacle_barrier() and bs.barriers[1] is s.bounds_barrier()
    assert s.min_barrier([[1.0, 1.5]]).tolist() == [1.0]  # 1 from the x_lo wall
    np.testing.assert_allclose(s.min_barrier([[5.0, 7.0]]), [min(4 - 1, 3.0)])
    assert load_scene("empty").min_barrier([1.0, 1.0]).tolist() == [1.0]


# ------------------------------------------------------------ validity checker


class FakeRobot:
    """The two methods the scene needs from a robot, on RealVectorStateSpace(2)."""

    def __init__(self, limits_ok: bool = True) -> None:
        self.limits_ok = limits_ok
        self.calls = 0

    def position_ompl(self, state: Any) -> tuple[float, float]:
        self.calls += 1
        return (state[0], state[1])

    def state_limits_ok_ompl(self, state: Any) -> bool:
        return self.limits_ok


def test_validity_checker_with_ompl() -> None:
    ob = pytest.importorskip("ompl.base")
    s = _rotated_scene()
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(-1.0)
    bounds.setHigh(11.0)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    robot = FakeRobot()
    si.setStateValidityChecker(s.validity_checker(robot))
    si.setup()
    state = space.allocState()
    rng = np.random.default_rng(5)
    pts = np.vstack([_uniform_points(s, rng, 500), _boundary_points(s, rng, 50)])
    for x, y in pts:
        state[0] = float(x)
        state[1] = float(y)
        assert si.isValid(state) == s.is_free_xy(float(x), float(y))
    assert robot.calls >= len(pts)
    expected = s.is_free(pts)
    assert expected.any() and not expected.all()


def test_validity_checker_respects_robot_limits() -> None:
    s = load_scene("empty")
    state = [5.0, 5.0]
    assert s.validity_checker(FakeRobot(True))(state) is True
    assert s.validity_checker(FakeRobot(False))(state) is False
    assert s.validity_checker(FakeRobot(True))([50.0, 5.0]) is False


# ------------------------------------------------------------------ built-ins


def test_builtin_scene_names() -> None:
    names = builtin_scene_names()
    assert names == sorted(names)
    assert len(names) >= 4
    assert set(REQUIRED_BUILTINS) <= set(names)


@pytest.mark.parametrize("name", REQUIRED_BUILTINS)
def test_builtin_scene_loads_and_is_well_posed(name: str) -> None:
    path = builtin_scene_path(name)
    assert path.is_file() and path.suffix == ".toml"
    assert path.read_text(encoding="utf-8").startswith("#")  # a comment header describes it
    s = load_scene(name)
    assert s.name == name
    assert load_scene(path) == s
    assert load_scene(str(path)) == s
    for dim in (2, 3, 4):
        s.check_problem(dim)
    # Start and goal are free with margin.
    assert s.obstacle_barrier().compute_barrier([s.start_xy, s.goal]).min(initial=np.inf) > 0.2
    assert s.bounds_barrier().compute_barrier(s.start_xy).min() > 0.2


def test_builtin_scene_specifics() -> None:
    paper = load_scene("paper")
    assert paper.bounds == ((-1.0, 16.0), (-1.0, 16.0))
    assert paper.start_xy == (1.2, 2.55) and paper.goal == (15.65, 11.0) and paper.goal_radius == 0.5
    assert 6 <= len(paper.obstacles) <= 8
    assert Ellipse.circle((9.16, 2.8), 1.5) in paper.obstacles
    assert Ellipse.ellipse((10.0, 10.5), (1.8, 0.4), 60.0) in paper.obstacles
    for s in (paper, load_scene("clutter"), load_scene("narrow")):
        assert not s.segment_free(s.start_xy, s.goal)[0], s.name  # the straight line is blocked
    clutter = load_scene("clutter")
    assert 15 <= len(clutter.obstacles) <= 25 and {o.kind for o in clutter.obstacles} == {"circle"}
    assert clutter.bounds == ((0.0, 10.0), (0.0, 10.0))
    assert load_scene("empty").obstacles == ()


def test_narrow_gap_width() -> None:
    s = load_scene("narrow")
    # Scan vertical lines across the wall for the widest free run: the gap is
    # at least 0.6 wide and is the only way through.
    ys = np.linspace(s.bounds[1][0], s.bounds[1][1], 6001)
    walls = [o for o in s.obstacles if o.kind == "ellipse"]
    x_wall = walls[0].center[0]
    for x in np.linspace(x_wall - 0.05, x_wall + 0.05, 5):
        free = s.is_free(np.stack([np.full_like(ys, x), ys], -1))
        runs = np.diff(np.flatnonzero(np.diff(np.r_[0, free.astype(int), 0])).reshape(-1, 2), axis=1)
        assert len(runs) == 1
        assert runs[0, 0] * (ys[1] - ys[0]) >= 0.6


def _reachable(s: Scene, h: float) -> bool:
    """Breadth-first search on a grid whose edges are exact free segments."""
    (x_lo, x_hi), (y_lo, y_hi) = s.bounds
    xs = np.arange(x_lo, x_hi + 1e-9, h)
    ys = np.arange(y_lo, y_hi + 1e-9, h)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], -1)
    shape = gx.shape
    right = np.zeros(shape, bool)
    right[:-1, :] = s.segment_free(
        pts.reshape(*shape, 2)[:-1].reshape(-1, 2), pts.reshape(*shape, 2)[1:].reshape(-1, 2)
    ).reshape(shape[0] - 1, shape[1])
    up = np.zeros(shape, bool)
    up[:, :-1] = s.segment_free(
        pts.reshape(*shape, 2)[:, :-1].reshape(-1, 2), pts.reshape(*shape, 2)[:, 1:].reshape(-1, 2)
    ).reshape(shape[0], shape[1] - 1)
    d = np.hypot(pts[:, 0] - s.start_xy[0], pts[:, 1] - s.start_xy[1])
    order = np.argsort(d)
    first = next(int(i) for i in order[:16] if s.segment_free(s.start_xy, pts[i])[0])
    goal = s.goal_contains(pts).reshape(shape) & s.is_free(pts).reshape(shape)
    seen = np.zeros(shape, bool)
    start = np.unravel_index(first, shape)
    seen[start] = True
    queue = collections.deque([start])
    while queue:
        i, j = queue.popleft()
        if goal[i, j]:
            return True
        for ni, nj, ok in (
            (i + 1, j, right[i, j]),
            (i - 1, j, i > 0 and right[i - 1, j]),
            (i, j + 1, up[i, j]),
            (i, j - 1, j > 0 and up[i, j - 1]),
        ):
            if ok and not seen[ni, nj]:
                seen[ni, nj] = True
                queue.append((ni, nj))
    return False


@pytest.mark.parametrize("name", REQUIRED_BUILTINS)
def test_builtin_scene_is_solvable(name: str) -> None:
    assert _reachable(load_scene(name), 0.1)


def test_solvability_check_can_fail() -> None:
    # A wall across the whole box: the same search must report no path.
    s = make_scene([Ellipse.ellipse((5.0, 5.0), (0.3, 8.0), 0.0)])
    assert not _reachable(s, 0.1)


def test_load_scene_unknown_name(tmp_path: Path) -> None:
    with pytest.raises(SceneError) as info:
        load_scene("no-such-scene")
    err = info.value
    assert err.field == "scene" and err.value == "no-such-scene"
    for name in REQUIRED_BUILTINS:
        assert name in err.reason
    with pytest.raises(SceneError) as info:
        builtin_scene_path("no-such-scene")
    assert info.value.field == "scene"
    path = write(tmp_path, toml_with(), "mine.toml")
    assert load_scene(path).name == "mine"


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_start_keys_round_trip_through_files(tmp_path: Path, suffix: str) -> None:
    s = make_scene([], start_yaw=-37.5, start_velocity=(0.125, -0.25))
    path = tmp_path / f"keys{suffix}"
    s.write(path)
    back = Scene.from_file(path)
    assert back == s and back.start_yaw == -37.5 and back.start_velocity == (0.125, -0.25)
    plain = make_scene([])
    assert "start_yaw" not in plain.to_dict() and "start_velocity" not in plain.to_toml()
