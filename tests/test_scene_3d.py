"""3-D scenes: the file keys, exact round trips, the free-space queries and the bad input of issue 23."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from cbf_ompl import Scene, SceneError
from cbf_ompl.geometry.shapes.ellipse import Ellipse

SCENE_3D = """
name = "floating"
bounds = [[0.0, 10.0], [0.0, 8.0], [0.0, 4.0]]
robot_radius = 0.25
start = [1.0, 1.0, 1.0]
start_yaw = 30.0
start_velocity = [0.1, 0.0, -0.05]
goal = [9.0, 7.0, 3.0]
goal_radius = 0.5

[[obstacles]]
kind = "sphere"
center = [5.0, 4.0, 2.0]
radius = 1.0

[[obstacles]]
kind = "ellipsoid"
center = [2.5, 6.0, 2.0]
semi_axes = [1.5, 0.5, 0.75]
rpy_deg = [10.0, -20.0, 45.0]

[[obstacles]]
kind = "ellipsoid"
center = [7.5, 2.0, 1.0]
semi_axes = [0.5, 0.5, 2.0]
"""


def _scene(tmp_path: Any, text: str = SCENE_3D, suffix: str = ".toml") -> Scene:
    path = tmp_path / f"s{suffix}"
    path.write_text(text)
    return Scene.from_file(path)


def test_a_3d_scene_reads_with_its_keys(tmp_path: Any) -> None:
    s = _scene(tmp_path)
    assert s.dim == 3
    assert s.bounds == ((0.0, 10.0), (0.0, 8.0), (0.0, 4.0))
    assert s.start == (1.0, 1.0, 1.0) and s.goal == (9.0, 7.0, 3.0)
    assert s.start_velocity == (0.1, 0.0, -0.05)
    assert [o.kind for o in s.obstacles] == ["sphere", "ellipsoid", "ellipsoid"]
    assert s.obstacles[2].rpy_deg == (0.0, 0.0, 0.0)
    assert s.barriers().num_barriers == 3 + 6
    assert s.bounds_barrier().num_barriers == 6
    # Positions of the start state layouts.
    np.testing.assert_allclose(s.start_state(3), [1.0, 1.0, 1.0])
    np.testing.assert_allclose(s.start_state(4), [1.0, 1.0, 1.0, np.radians(30.0)])
    np.testing.assert_allclose(s.start_state(6), [1.0, 1.0, 1.0, 0.1, 0.0, -0.05])
    s.check_problem(3)


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_3d_scenes_round_trip_exactly(tmp_path: Any, suffix: str) -> None:
    s = _scene(tmp_path)
    out = tmp_path / f"again{suffix}"
    s.write(out)
    back = Scene.from_file(out)
    assert back == s
    assert back.to_dict() == s.to_dict()
    if suffix == ".json":
        assert json.loads(out.read_text())["obstacles"][1]["rpy_deg"] == [10.0, -20.0, 45.0]


def test_3d_free_space_queries(tmp_path: Any) -> None:
    s = _scene(tmp_path)
    pts = np.array([[5.0, 4.0, 2.0], [5.0, 4.0, 3.0 + 0.2], [5.0, 4.0, 3.0 + 0.3], [1.0, 1.0, 1.0], [1.0, 1.0, 4.5]])
    np.testing.assert_array_equal(s.is_free(pts), [False, False, True, True, False])
    # A segment through the sphere is blocked although both ends are free.
    assert not s.segment_free([[5.0, 1.0, 2.0]], [[5.0, 7.0, 2.0]])[0]
    assert s.segment_free([[1.0, 1.0, 1.0]], [[1.0, 1.0, 3.0]])[0]
    np.testing.assert_array_equal(s.min_barrier(pts), s.barriers().min_value(pts))
    assert s.goal_contains(np.array([[9.0, 7.0, 3.4], [9.0, 7.0, 3.6]])).tolist() == [True, False]
    assert s.obstacle_index("ellipse", 1) == 1


def test_check_problem_names_the_blocking_obstacle_and_probes_the_goal_ball(tmp_path: Any) -> None:
    s = _scene(tmp_path)
    with pytest.raises(SceneError, match=r"obstacles\[0\] \(sphere\)") as info:
        s.with_start_goal(start=[5.0, 4.0, 2.5]).check_problem(3)
    assert info.value.field == "start"
    # A fully covered goal ball is refused, with the ball named.
    covered = Scene(**{**_fields(s), "goal": (5.0, 4.0, 2.0), "goal_radius": 0.2})
    with pytest.raises(SceneError, match="goal ball"):
        covered.check_problem(3)


def _fields(s: Scene) -> dict[str, Any]:
    return {f: getattr(s, f) for f in ("bounds", "obstacles", "robot_radius", "start", "goal", "goal_radius", "name",
                                       "start_yaw", "start_velocity", "inflation")}


# ------------------------------------------------------------------ bad input

_OK_2D = {"bounds": [[0, 10], [0, 10]], "start": [1, 1], "goal": [9, 9], "goal_radius": 0.5}
_OK_3D = {"bounds": [[0, 10], [0, 10], [0, 4]], "start": [1, 1, 1], "goal": [9, 9, 2], "goal_radius": 0.5}


@pytest.mark.parametrize(
    ("base", "change", "field", "value"),
    [
        # 3-D keys in a 2-D scene and the reverse
        (_OK_2D, {"obstacles": [{"kind": "sphere", "center": [5, 5, 1], "radius": 1}]}, "obstacles[0].kind", "sphere"),
        (_OK_3D, {"obstacles": [{"kind": "circle", "center": [5, 5], "radius": 1}]}, "obstacles[0].kind", "circle"),
        (_OK_2D, {"obstacles": [{"kind": "ellipse", "center": [5, 5], "semi_axes": [1, 2], "rpy_deg": [0, 0, 9]}]},
         "obstacles[0].rpy_deg", [0, 0, 9]),
        (_OK_3D, {"obstacles": [{"kind": "ellipsoid", "center": [5, 5, 1], "semi_axes": [1, 2, 1], "angle_deg": 9}]},
         "obstacles[0].angle_deg", 9),
        (_OK_2D, {"start_velocity": [0.1, 0.0, 0.0]}, "start_velocity", [0.1, 0.0, 0.0]),
        (_OK_3D, {"start_velocity": [0.1, 0.0]}, "start_velocity", [0.1, 0.0]),
        # wrong vector lengths
        (_OK_3D, {"start": [1, 1]}, "start", [1, 1]),
        (_OK_3D, {"start": [1, 1, 1, 0]}, "start", [1, 1, 1, 0]),
        (_OK_3D, {"goal": [9, 9]}, "goal", [9, 9]),
        (_OK_2D, {"goal": [9, 9, 1]}, "goal", [9, 9, 1]),
        (_OK_3D, {"bounds": [[0, 10], [0, 10], [0, 4], [0, 1]]}, "bounds", [[0, 10], [0, 10], [0, 4], [0, 1]]),
        (_OK_3D, {"bounds": [[0, 10], [0, 10], [4]]}, "bounds[2]", [4]),
        (_OK_3D, {"obstacles": [{"kind": "sphere", "center": [5, 5], "radius": 1}]}, "obstacles[0].center", [5, 5]),
        (_OK_3D, {"obstacles": [{"kind": "ellipsoid", "center": [5, 5, 1], "semi_axes": [1, 2]}]},
         "obstacles[0].semi_axes", [1, 2]),
        # zero, negative, non-finite sizes
        (_OK_3D, {"obstacles": [{"kind": "sphere", "center": [5, 5, 1], "radius": -1}]}, "obstacles[0].radius", -1.0),
        (_OK_3D, {"obstacles": [{"kind": "sphere", "center": [5, 5, 1], "radius": 0}]}, "obstacles[0].radius", 0.0),
        (_OK_3D, {"obstacles": [{"kind": "ellipsoid", "center": [5, 5, 1], "semi_axes": [1, float("inf"), 1]}]},
         "obstacles[0].semi_axes[1]", float("inf")),
        (_OK_3D, {"obstacles": [{"kind": "ellipsoid", "center": [5, 5, 1], "semi_axes": [1, -2, 1]}]},
         "obstacles[0].semi_axes[1]", -2.0),
        (_OK_3D, {"obstacles": [{"kind": "sphere", "center": [5, 5, float("nan")], "radius": 1}]},
         "obstacles[0].center[2]", None),
        # rpy_deg of the wrong length
        (_OK_3D, {"obstacles": [{"kind": "ellipsoid", "center": [5, 5, 1], "semi_axes": [1, 2, 1], "rpy_deg": [0, 9]}]},
         "obstacles[0].rpy_deg", [0, 9]),
        (_OK_3D, {"obstacles": [{"kind": "sphere", "center": [5, 5, 1], "radius": 1, "rpy_deg": [0, 0, 9]}]},
         "obstacles[0].rpy_deg", [0, 0, 9]),
        # a map is 2-D
        (_OK_3D, {"map": "office.yaml"}, "map", None),
    ],
)
def test_bad_3d_input_is_one_scene_error_naming_key_and_value(
    base: dict[str, Any], change: dict[str, Any], field: str, value: Any, tmp_path: Any
) -> None:
    data = {**base, **change}
    if "map" in change:
        (tmp_path / "office.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes([254] * 16))
        (tmp_path / "office.yaml").write_text(
            "image: office.pgm\nresolution: 1.0\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
        )
    with pytest.raises(SceneError) as info:
        Scene.from_dict(data, source=str(tmp_path / "scene.toml"))
    err = info.value
    assert err.field == field
    if value is not None:
        assert err.value == value
    assert "\n" not in str(err)


def test_shapes_of_the_other_dimension_are_refused_in_direct_construction() -> None:
    with pytest.raises(SceneError) as info:
        Scene(bounds=((0, 10), (0, 10), (0, 4)), obstacles=(Ellipse.circle((1.0, 1.0), 1.0),), robot_radius=0.1,
              start=(5, 5, 1), goal=(9, 9, 2), goal_radius=0.5)
    assert info.value.field == "obstacles[0].kind"
    with pytest.raises(SceneError) as info:
        Ellipse("sphere", (0.0, 0.0, 0.0), (1.0, 2.0, 1.0))
    assert info.value.field == "semi_axes"

