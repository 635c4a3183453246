"""The obstacle inflation: the default one contains the robot disc's whole reach, the paper's does not."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl import Scene, SceneError, load_scene
from cbf_ompl.app.metrics import ellipse_distance
from cbf_ompl.geometry.shapes._ellipse_geometry import inflated_semi_axes


def parallel_body_points(a: float, b: float, r: float, n: int = 4001) -> np.ndarray:
    """Points at distance r outside the ellipse (a, b) along its outward normals."""
    th = np.linspace(0.0, 2.0 * math.pi, n)
    x, y = a * np.cos(th), b * np.sin(th)
    nx, ny = b * np.cos(th), a * np.sin(th)
    norm = np.hypot(nx, ny)
    return np.stack([x + r * nx / norm, y + r * ny / norm], axis=1)


def level(points: np.ndarray, semi: np.ndarray) -> np.ndarray:
    return (points[:, 0] / semi[0]) ** 2 + (points[:, 1] / semi[1]) ** 2


@settings(max_examples=200, deadline=None)
@given(
    a=st.floats(0.05, 10.0),
    b=st.floats(0.05, 10.0),
    r=st.floats(0.0, 2.0),
)
def test_contain_inflation_holds_every_point_whose_disc_touches(a: float, b: float, r: float) -> None:
    semi = inflated_semi_axes([[a, b]], r)[0]
    assert semi[0] >= a + r - 1e-12 and semi[1] >= b + r - 1e-12
    assert level(parallel_body_points(a, b, r), semi).max() <= 1.0 + 1e-9


@settings(max_examples=100, deadline=None)
@given(a=st.floats(0.1, 5.0), b=st.floats(0.1, 5.0), r=st.floats(0.05, 1.0), angle=st.floats(0.0, 180.0))
def test_points_outside_the_inflated_ellipse_keep_the_disc_clear(a: float, b: float, r: float, angle: float) -> None:
    """Independently of the support-function argument: the distance to the bare ellipse is at least r."""
    A, B = inflated_semi_axes([[a, b]], r)[0]
    th = np.linspace(0.0, 2.0 * math.pi, 721)
    local = np.stack([A * np.cos(th), B * np.sin(th)], axis=1) * (1.0 + 1e-9)
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    world = local @ np.array([[c, s], [-s, c]])
    assert ellipse_distance(world, (0.0, 0.0), (a, b), angle).min() >= r * (1.0 - 1e-9)


def test_paper_inflation_misses_points_of_an_elongated_ellipse() -> None:
    """The paper's (a + r, b + r) lets the disc overlap the (1.8, 0.4) ellipse of the paper scene."""
    a, b, r = 1.8, 0.4, 0.4
    paper = inflated_semi_axes([[a, b]], r, "paper")[0]
    np.testing.assert_array_equal(paper, [a + r, b + r])
    assert level(parallel_body_points(a, b, r), paper).max() > 1.1
    th = np.linspace(0.0, 2.0 * math.pi, 3601)
    boundary = np.stack([paper[0] * np.cos(th), paper[1] * np.sin(th)], axis=1)
    # The paper's boundary comes closer to the obstacle than r: by 6.5 cm here.
    assert r - ellipse_distance(boundary, (0.0, 0.0), (a, b), 0.0).min() == pytest.approx(0.065, abs=0.002)


def test_circles_are_inflated_exactly_in_both_modes() -> None:
    for mode in ("contain", "paper"):
        np.testing.assert_array_equal(inflated_semi_axes([[1.5, 1.5], [0.0, 0.0]], 0.4, mode), [[1.9, 1.9], [0.4, 0.4]])


def test_scene_key_round_trips_and_is_checked(tmp_path) -> None:  # type: ignore[no-untyped-def]
    base = load_scene("paper")
    assert base.inflation == "contain"
    paper = Scene(**{**_fields(base), "inflation": "paper"})
    path = tmp_path / "p.toml"
    paper.write(path)
    again = Scene.from_file(path)
    assert again.inflation == "paper" and again == paper
    # The paper's ellipses are smaller: a point between the two boundaries is free only there.
    ob = next(o for o in base.obstacles if o.kind == "ellipse" and o.semi_axes[0] != o.semi_axes[1])
    A = inflated_semi_axes([ob.semi_axes], base.robot_radius)[0][0]
    mid = 0.5 * (A + ob.semi_axes[0] + base.robot_radius)
    th = math.radians(ob.angle_deg)
    p = np.asarray(ob.center) + mid * np.array([math.cos(th), math.sin(th)])
    assert bool(paper.is_free(p[None, :])[0]) and not bool(base.is_free(p[None, :])[0])
    with pytest.raises(SceneError, match="inflation"):
        Scene(**{**_fields(base), "inflation": "exact"})


def _fields(scene: Scene) -> dict:
    keys = ("bounds", "obstacles", "robot_radius", "start", "goal", "goal_radius", "name", "start_yaw",
            "start_velocity", "map", "inflation")
    return {k: getattr(scene, k) for k in keys}

