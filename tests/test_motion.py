"""The moving-obstacle model (geometry/motion.py) and its scene-file keys."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl.exceptions import SceneError
from cbf_ompl.geometry.motion import Motion
from cbf_ompl.geometry.scene import Scene

from moving_helpers import PACING_CIRCLE, RISING_CIRCLE, STATIC_CIRCLE, corridor

BASE = corridor(RISING_CIRCLE, PACING_CIRCLE, STATIC_CIRCLE)


def scene(**obstacle0: object) -> Scene:
    data = copy.deepcopy(BASE)
    if obstacle0:
        data["obstacles"] = [obstacle0]
    return Scene.from_dict(data)


def test_positions_over_time() -> None:
    s = scene()
    assert s.is_moving and s.motion(2) is None
    at = s.obstacles_at(2.0)
    assert at[0].center == (5.0, 2.0)
    assert at[1].center == (3.0, 2.5)  # half way from (3, 4) to (3, 1)
    assert at[2] is s.obstacles[2]
    # Held after the last waypoint; extrapolated for a velocity.
    assert s.obstacles_at(100.0)[1].center == (3.0, 4.0)
    assert s.obstacles_at(10.0)[0].center == (5.0, 6.0)


def test_velocity_is_right_continuous() -> None:
    m = scene().motion(1)
    assert m is not None
    v = m.velocity([0.0, 3.99, 4.0, 7.99, 8.0, 9.0])
    np.testing.assert_array_equal(v[:, 1], [-0.75, -0.75, 0.75, 0.75, 0.0, 0.0])
    assert m.knots_between(0.0, 4.0).size == 0
    np.testing.assert_array_equal(m.knots_between(3.0, 8.5), [4.0, 8.0])
    assert m.max_speed() == pytest.approx(0.75)


@given(
    st.lists(st.floats(-5, 5), min_size=2, max_size=5, unique=True),
    st.floats(-3, 12),
)
@settings(max_examples=60, deadline=None)
def test_offset_is_linear_between_knots(ts: list[float], t: float) -> None:
    times = sorted(ts)
    if min(np.diff(times)) < 1e-3:
        return
    rng = np.random.default_rng(len(ts))
    pts = rng.uniform(-1, 1, (len(times), 2))
    m = Motion.waypoints(times, pts)
    origin = Motion.origin_of(times, pts)
    np.testing.assert_allclose(m.offset(0.0), 0.0, atol=1e-12)
    expect = np.array([np.interp(t, times, pts[:, i]) for i in range(2)]) - origin
    np.testing.assert_allclose(m.offset(t), expect, atol=1e-12)
    # The velocity integrates the offset over each piece.
    h = 1e-6
    if all(abs(t - k) > 2 * h for k in times):
        fd = (m.offset(t + h) - m.offset(t - h)) / (2 * h)
        np.testing.assert_allclose(m.velocity(t), fd, atol=1e-5)


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_round_trip(tmp_path, suffix: str) -> None:
    s = scene()
    path = tmp_path / f"moving{suffix}"
    s.write(path)
    back = Scene.from_file(path)
    assert back == s and back.motions == s.motions


def test_snapshot_is_static() -> None:
    s = scene()
    frozen = s.snapshot(0.0)
    assert not frozen.is_moving and frozen.obstacles == s.obstacles
    assert s.snapshot(2.0).obstacles[0].center == (5.0, 2.0)


def test_3d_velocity() -> None:
    data = {
        "bounds": [[0, 4], [0, 4], [0, 4]],
        "start": [0.5, 0.5, 0.5],
        "goal": [3.5, 3.5, 3.5],
        "goal_radius": 0.3,
        "obstacles": [{"kind": "sphere", "center": [2, 2, 2], "radius": 0.5, "velocity": [0, 0, 0.25]}],
    }
    s = Scene.from_dict(data)
    assert s.obstacles_at(4.0)[0].center == (2.0, 2.0, 3.0)


@pytest.mark.parametrize(
    ("keys", "field", "words"),
    [
        ({"center": [5, 1], "velocity": [1, 0], "path": [[0, 5, 1]]}, "obstacles[0].velocity", "not both"),
        ({"path": [[0, 1, 1], [0, 2, 2]]}, "obstacles[0].path[1]", "increase"),
        ({"path": [[1, 1, 1], [0.5, 2, 2]]}, "obstacles[0].path[1]", "increase"),
        ({"path": [[0, 1]]}, "obstacles[0].path[0]", "3 numbers"),
        ({"path": []}, "obstacles[0].path", "non-empty"),
        ({"path": "fast"}, "obstacles[0].path", "non-empty"),
        ({"center": [5, 1], "velocity": [math.nan, 0]}, "obstacles[0].velocity", "finite"),
        ({"center": [5, 1], "velocity": [math.inf, 0]}, "obstacles[0].velocity", "finite"),
        ({"center": [5, 1], "velocity": [1, 0, 0]}, "obstacles[0].velocity", "2 numbers"),
        ({"center": [5, 1], "velocity": [True, 0]}, "obstacles[0].velocity", "finite"),
        ({"path": [[0, 1, 1], [1, math.nan, 2]]}, "obstacles[0].path[1]", "finite"),
        ({"center": [9, 9], "path": [[0, 1, 1], [1, 2, 2]]}, "obstacles[0].center", "t = 0"),
    ],
)
def test_bad_motion_keys(keys: dict, field: str, words: str) -> None:
    with pytest.raises(SceneError) as err:
        scene(kind="circle", radius=0.3, **keys)
    assert err.value.field == field
    assert words in str(err.value)


def test_moving_obstacle_over_the_start_at_t0() -> None:
    s = scene(kind="circle", radius=0.5, path=[[0, 0.5, 2.5], [5, 5, 5]])
    with pytest.raises(SceneError) as err:
        s.check_problem(2)
    assert err.value.field == "start" and "obstacles[0]" in str(err.value)
    # Where it is later does not matter to the start.
    scene(kind="circle", radius=0.5, path=[[0, 5, 2.5], [5, 0.5, 2.5]]).check_problem(2)


def test_require_static_names_the_key() -> None:
    with pytest.raises(SceneError) as err:
        scene().require_static("og.RRTstar")
    assert err.value.field == "obstacles[0].velocity"
    scene().snapshot(0.0).require_static("og.RRTstar")
