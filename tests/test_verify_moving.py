"""verify_path at the path's times against moving obstacles (app/verify.py)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from cbf_ompl.app.verify import verify_path
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.geometry.scene import Scene

from moving_helpers import RISING_CIRCLE, corridor

# The circle crosses y = 2.5 at t = 3 (from y = 1 at 0.5 m/s).
DATA = corridor(RISING_CIRCLE, {"kind": "box", "center": [8, 4], "size": [0.5, 0.5]})


def scene() -> Scene:
    return Scene.from_dict(copy.deepcopy(DATA))


def test_times_are_required_and_checked() -> None:
    s = scene()
    states = np.array([[4.0, 2.5], [6.0, 2.5]])
    for bad, why in (
        (None, "give the time"),
        ([0.0], "shape"),
        ([0.0, np.nan], "finite"),
        ([1.0, 0.5], "decrease"),
    ):
        with pytest.raises(ParameterError, match=why) as info:
            verify_path(states, s, times=bad)
        assert info.value.field == "times"


def test_static_scene_ignores_times() -> None:
    s = scene().snapshot(0.0)
    states = np.array([[4.0, 2.5], [6.0, 2.5]])
    a = verify_path(states, s)
    b = verify_path(states, s, times=[5.0, 1.0])  # not even increasing: ignored
    assert a == b and not a.timed


def test_a_state_and_a_segment_at_their_times() -> None:
    s = scene()
    states = np.array([[5.0, 2.5], [5.0, 2.5], [5.0, 2.5]])
    # At t = 0 and t = 10 the circle is far (y = 1, y = 6); at t = 3 it covers the point.
    early_late = verify_path(states, s, times=[0.0, 10.0, 10.0])
    assert early_late.timed and early_late.unsafe_states == 0 and early_late.unsafe_segments == 1
    assert early_late.min_clearance == pytest.approx(-0.2, abs=1e-3)
    at_three = verify_path(states, s, times=[0.0, 3.0, 10.0])
    assert at_three.unsafe_states == 1 and at_three.unsafe_segments == 2
    # The snapshot at t = 0 sees nothing wrong with any of it.
    assert verify_path(states, s.snapshot(0.0)).safe


def test_passing_behind_the_obstacle_is_safe() -> None:
    s = scene()
    # Cross x = 5 at y = 2.5 at t = 8 s, long after the circle passed (at y = 5 it is at t = 8: above).
    states = np.array([[1.0, 2.5], [5.0, 2.5], [9.0, 2.5]])
    times = np.array([0.0, 8.0, 16.0])
    report = verify_path(states, s, times=times)
    assert report.safe and report.timed
    # Crossing at t = 3 instead is not.
    assert not verify_path(states, s, times=[0.0, 3.0, 6.0]).safe


def test_knot_samples_catch_a_brief_visit() -> None:
    data = copy.deepcopy(DATA)
    # The circle dashes up to y = 2.2 at t = 1.0 and straight back: its edge reaches y = 2.7 for an instant.
    data["obstacles"][0] = {"kind": "circle", "radius": 0.5, "path": [[0, 5, 0.6], [1.0, 5, 2.2], [1.05, 5, 0.6]]}
    s = Scene.from_dict(data)
    states = np.array([[5.0, 2.85], [5.0, 2.85]])
    # The robot disc (0.2) reaches down to 2.65 < 2.7: unsafe only around t = 1.
    report = verify_path(states, s, times=[0.0, 2.0])
    assert report.unsafe_segments == 1 and report.unsafe_states == 0
