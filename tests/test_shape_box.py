"""The box shape (2-D rotated rectangle, 3-D rotated cuboid) and its distance barrier.

References are independent of the module: rotations by hand (Rodrigues),
dense samples of the box's faces, finite differences, and ternary search of
the convex ``h`` along segments (tests/shape_checks.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl.exceptions import SceneError
from cbf_ompl.geometry.shapes import box as box_module
from cbf_ompl.geometry.shapes.box import Box, BoxBarrier, rotation_of

from shape_checks import (
    ball_points,
    check_culling,
    check_native_agreement,
    finite_difference_gradient,
    reference_rotation,
    sampled_distance,
    segment_reference,
)

coord = st.floats(-3.0, 3.0)
edge = st.floats(0.05, 4.0)
angle = st.floats(-180.0, 180.0)
radius = st.floats(0.0, 1.0)


@st.composite
def boxes(draw: st.DrawFn, dim: int | None = None) -> Box:
    d = draw(st.sampled_from([2, 3])) if dim is None else dim
    center = tuple(draw(coord) for _ in range(d))
    size = tuple(draw(edge) for _ in range(d))
    if d == 2:
        return Box(center, size, angle_deg=draw(angle))
    return Box(center, size, rpy_deg=(draw(angle), draw(angle), draw(angle)))


def _angles(b: Box) -> tuple[float, ...]:
    return (b.angle_deg,) if b.dim == 2 else tuple(b.rpy_deg)


def _local(b: Box, pts: np.ndarray) -> np.ndarray:
    return (pts - np.array(b.center)) @ reference_rotation(_angles(b))


def _faces(b: Box, per_edge: int = 41, scale: float = 1.0) -> np.ndarray:
    """Points on every face of the box (world frame), from the reference rotation; ``scale`` < 1 shrinks it."""
    half = np.array(b.size) / 2.0 * scale
    grids = [np.linspace(-h, h, per_edge) for h in half]
    out = []
    for i in range(b.dim):
        others = [grids[j] for j in range(b.dim) if j != i]
        mesh = np.stack(np.meshgrid(*others, indexing="ij"), -1).reshape(-1, b.dim - 1)
        for sign in (-1.0, 1.0):
            face = np.insert(mesh, i, sign * half[i], axis=1)
            out.append(face)
    return np.vstack(out) @ reference_rotation(_angles(b)).T + np.array(b.center)


def _points(rng: np.random.Generator, dim: int, n: int) -> np.ndarray:
    return rng.uniform(-6.0, 6.0, (n, dim))


# --- rotations ------------------------------------------------------------------


@given(angle, angle, angle)
def test_rotation_is_rz_ry_rx_about_fixed_axes(roll: float, pitch: float, yaw: float) -> None:
    np.testing.assert_allclose(rotation_of((roll, pitch, yaw)), reference_rotation((roll, pitch, yaw)), atol=1e-14)


def test_rotation_examples() -> None:
    # yaw 90: local x is world y; pitch 90: local x is world -z; roll 90: local y is world z.
    np.testing.assert_allclose(rotation_of((0, 0, 90))[:, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(rotation_of((0, 90, 0))[:, 0], [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(rotation_of((90, 0, 0))[:, 1], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(rotation_of((30,)), reference_rotation((30.0,)), atol=1e-15)


def test_rotated_box_extends_along_its_local_axes() -> None:
    b = Box((1.0, 2.0, 3.0), (4.0, 2.0, 1.0), rpy_deg=(0.0, 0.0, 90.0))
    # Its 4 m edge lies along world y after the yaw: (1, 2 + 2 + 0.5, 3) is 0.5 m away.
    assert b.distance([[1.0, 4.5, 3.0]])[0] == pytest.approx(0.5)
    assert b.distance([[3.5, 2.0, 3.0]])[0] == pytest.approx(1.5)


# --- distance and the contain rule ----------------------------------------------------


@settings(max_examples=30)
@given(boxes(), st.integers(0, 2**32 - 1))
def test_distance_matches_dense_sampling_of_the_faces(b: Box, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = _points(rng, b.dim, 40)
    d = b.distance(pts)
    inside = np.all(np.abs(_local(b, pts)) <= np.array(b.size) / 2.0, axis=1)
    assert np.all(d[inside] == 0.0)
    surface = _faces(b, 41 if b.dim == 2 else 25)
    spacing = max(b.size) / (40 if b.dim == 2 else 24)
    ref = sampled_distance(pts[~inside], surface)
    assert np.all(d[~inside] <= ref + 1e-12)
    assert np.all(d[~inside] >= ref - spacing * math.sqrt(b.dim - 1) / 2.0 - 1e-12)


@settings(max_examples=40)
@given(boxes(), radius, st.integers(0, 2**32 - 1))
def test_contain_rule_every_touching_robot_is_unsafe(b: Box, r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Box.barrier([b], r, "contain")
    # Reference points whose robot (radius r) touches a sampled point of the box
    # (shrunk by 1e-9, so that rounding cannot put the point outside).
    surface = _faces(b, 9, 1.0 - 1e-9)
    x = surface[rng.integers(0, len(surface), 300)]
    u = rng.normal(size=x.shape)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    touching = x + u * (r * rng.random(300) * (1.0 - 1e-9))[:, None]
    assert np.all(bar.compute_barrier(touching) <= 0.0)
    # And as the design states it: distance(p) <= r => h(p) <= 0; h(p) > 0 => distance(p) > r.
    pts = _points(rng, b.dim, 500)
    h = bar.compute_barrier(pts)[:, 0]
    d = b.distance(pts)
    assert np.all(h[d <= r] <= 0.0)
    assert np.all(d[h > 0.0] > r)


@settings(max_examples=25)
@given(boxes(), st.floats(0.05, 1.0), st.integers(0, 2**32 - 1))
def test_no_excess_every_unsafe_point_has_a_box_point_within_r(b: Box, r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Box.barrier([b], r, "contain")
    pts = _points(rng, b.dim, 400)
    unsafe = pts[bar.compute_barrier(pts)[:, 0] <= 0.0]
    local = _local(b, unsafe)
    outside = ~np.all(np.abs(local) <= np.array(b.size) / 2.0, axis=1)
    surface = _faces(b, 41 if b.dim == 2 else 25)
    spacing = max(b.size) / (40 if b.dim == 2 else 24)
    assert np.all(sampled_distance(unsafe[outside], surface) <= r + spacing * math.sqrt(b.dim - 1) / 2.0 + 1e-12)


# --- gradient and Hessian -----------------------------------------------------------


def _clear_of_region_boundaries(b: Box, pts: np.ndarray, gap: float = 1e-3) -> np.ndarray:
    q = np.abs(_local(b, pts)) - np.array(b.size) / 2.0
    return np.all(np.abs(q) > gap, axis=1) & np.any(q > 0.0, axis=1)


@settings(max_examples=30)
@given(boxes(), radius, st.integers(0, 2**32 - 1))
def test_gradient_and_hessian_match_finite_differences(b: Box, r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Box.barrier([b], r, "contain")
    pts = _points(rng, b.dim, 60)
    pts = pts[_clear_of_region_boundaries(b, pts)]
    h = lambda p: bar.compute_barrier(p)[:, 0]  # noqa: E731
    g = bar.compute_gradient(pts)[:, 0]
    H = bar.compute_hessian(pts)[:, 0]
    for p, gp, Hp in zip(pts, g, H):
        np.testing.assert_allclose(gp, finite_difference_gradient(h, p), atol=1e-6)
        assert np.linalg.norm(gp) == pytest.approx(1.0, abs=1e-12)
        fd = np.stack([finite_difference_gradient(lambda x: bar.compute_gradient(x)[:, 0, i], p, 1e-6)
                       for i in range(b.dim)])
        np.testing.assert_allclose(Hp, fd, atol=1e-4 * (1.0 + np.abs(Hp).max()))
        assert np.linalg.eigvalsh(Hp).min() >= -1e-12  # convex


def test_face_region_hessian_is_zero_and_edge_region_is_curved() -> None:
    b = Box((0.0, 0.0), (2.0, 2.0))
    bar = Box.barrier([b], 0.1)
    np.testing.assert_array_equal(bar.compute_hessian([[3.0, 0.5]])[0, 0], np.zeros((2, 2)))
    # Beyond the corner (1, 1), at (2, 2): distance sqrt(2), H = (I - n n^T) / d.
    n = np.array([1.0, 1.0]) / math.sqrt(2.0)
    np.testing.assert_allclose(bar.compute_hessian([[2.0, 2.0]])[0, 0], (np.eye(2) - np.outer(n, n)) / math.sqrt(2))


@given(boxes(), st.integers(0, 2**32 - 1))
def test_gradient_inside_is_the_nearest_faces_outward_normal(b: Box, seed: int) -> None:
    rng = np.random.default_rng(seed)
    half = np.array(b.size) / 2.0
    local = rng.uniform(-1.0, 1.0, (50, b.dim)) * half
    rot = reference_rotation(_angles(b))
    pts = local @ rot.T + np.array(b.center)
    bar = Box.barrier([b], 0.3)
    assert np.all(bar.compute_barrier(pts) == -0.3)
    g = bar.compute_gradient(pts)[:, 0]
    face = np.argmax(np.abs(local) - half, axis=1)
    want = rot[:, face].T * np.where(local[np.arange(50), face] < 0.0, -1.0, 1.0)[:, None]
    np.testing.assert_allclose(g, want, atol=1e-12)
    np.testing.assert_array_equal(bar.compute_hessian(pts), 0.0)


# --- segment minimum and tube bound ---------------------------------------------------


@settings(max_examples=40)
@given(boxes(), radius, st.integers(0, 2**32 - 1))
def test_segment_minimum_is_exact(b: Box, r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Box.barrier([b], r)
    h = lambda p: bar.compute_barrier(p)[:, 0]  # noqa: E731
    p0 = _points(rng, b.dim, 12)
    p1 = np.where(rng.random((12, 1)) < 0.5, _points(rng, b.dim, 12), p0 + rng.normal(0, 0.3, (12, b.dim)))
    seg = bar.segment_minimum(p0, p1)[:, 0]
    for a, c, m in zip(p0, p1, seg):
        sampled, spacing, refined = segment_reference(h, a, c)
        assert m <= sampled + 1e-12  # never above any sampled value
        assert m >= sampled - spacing / 2.0 - 1e-12  # 1-Lipschitz between samples
        assert m == pytest.approx(refined, abs=1e-9)


def test_segment_minimum_through_a_corner_region_and_past_an_edge() -> None:
    b = Box((0.0, 0.0), (2.0, 2.0))
    bar = Box.barrier([b], 0.0)
    # The line x + y = 3 passes the corner (1, 1) at distance 1/sqrt(2).
    m = bar.segment_minimum([[3.0, 0.0]], [[0.0, 3.0]])[0, 0]
    assert m == pytest.approx(1.0 / math.sqrt(2.0), abs=1e-15)
    # Both ends far beyond the same face, the segment crossing a side region: exact piece minimum.
    m = bar.segment_minimum([[3.0, -5.0]], [[3.0, 5.0]])[0, 0]
    assert m == pytest.approx(2.0, abs=1e-15)
    assert bar.segment_minimum([[-3.0, 0.2]], [[3.0, 0.1]])[0, 0] == 0.0


@settings(max_examples=30)
@given(boxes(), radius, st.floats(0.0, 0.5), st.integers(0, 2**32 - 1))
def test_tube_bound_is_below_every_point_of_the_tube(b: Box, r: float, dev: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Box.barrier([b], r)
    p0 = _points(rng, b.dim, 8)
    p1 = p0 + rng.normal(0, 1.0, (8, b.dim))
    deviation = np.full(8, dev)
    bound = bar.tube_lower_bound(p0, p1, bar.segment_minimum(p0, p1), deviation)[:, 0]
    for a, c, lb in zip(p0, p1, bound):
        s = rng.random(400)
        tube = np.vstack([ball_points(a + t * (c - a), dev, 3, rng) for t in s])
        assert lb <= bar.compute_barrier(tube)[:, 0].min() + 1e-12


# --- file entries ------------------------------------------------------------------


@given(boxes())
def test_file_round_trip(b: Box) -> None:
    entry = b.to_entry()
    assert Box.from_entry(entry, b.dim, "obstacles[0]") == b
    assert box_module.SHAPE is Box and Box.native_name == "box" and Box.kinds == ("box",)


def test_entries_parse() -> None:
    b = Box.from_entry({"kind": "box", "center": [1, 2], "size": [3, 4]}, 2, "obstacles[0]")
    assert b == Box((1.0, 2.0), (3.0, 4.0)) and b.angle_deg == 0.0 and b.rpy_deg is None
    b3 = Box.from_entry({"kind": "box", "center": [1, 2, 3], "size": [3, 4, 5]}, 3, "obstacles[0]")
    assert b3.rpy_deg == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(b.outline()[[0, -1]], [[-0.5, 0.0], [-0.5, 0.0]])
    assert b3.surface_faces().shape == (6, 4, 3) and b3.surface()[0].shape == (4, 5)


_BAD = [
    (2, {"kind": "box", "center": [0, 0], "size": [1, 1], "colour": "red"}, "o.colour", "red"),
    (2, {"kind": "box", "center": [0, 0]}, "o.size", None),
    (2, {"kind": "box", "center": [0, 0], "size": [1, 1], "rpy_deg": [0, 0, 10]}, "o.rpy_deg", [0, 0, 10]),
    (3, {"kind": "box", "center": [0, 0, 0], "size": [1, 1, 1], "angle_deg": 10}, "o.angle_deg", 10),
    (2, {"kind": "box", "center": [0, 0, 0], "size": [1, 1]}, "o.center", [0, 0, 0]),
    (3, {"kind": "box", "center": [0, 0, 0], "size": [1, 1]}, "o.size", [1, 1]),
    (2, {"kind": "box", "center": [0, 0], "size": [1, 0]}, "o.size[1]", 0.0),
    (2, {"kind": "box", "center": [0, 0], "size": [-1, 1]}, "o.size[0]", -1.0),
    (2, {"kind": "box", "center": [0, 0], "size": [1, math.inf]}, "o.size[1]", math.inf),
    (2, {"kind": "box", "center": [0, 0], "size": [math.nan, 1]}, "o.size[0]", None),
    (2, {"kind": "box", "center": [0, 0], "size": [1, 1e200]}, "o.size[1]", 1e200),
    (2, {"kind": "box", "center": [0, True], "size": [1, 1]}, "o.center[1]", True),
    (3, {"kind": "box", "center": [0, 0, 0], "size": [1, 1, 1], "rpy_deg": [0, 10]}, "o.rpy_deg", [0, 10]),
    (3, {"kind": "box", "center": [0, 0, 0], "size": [1, 1, 1], "rpy_deg": [0, 10, "a"]}, "o.rpy_deg[2]", "a"),
    (2, {"kind": "box", "center": [0, 0], "size": [1, 1], "angle_deg": math.inf}, "o.angle_deg", math.inf),
    (2, {"kind": "box", "center": [0, 0], "size": "1 1"}, "o.size", "1 1"),
    (4, {"kind": "box", "center": [0, 0], "size": [1, 1]}, "o.dim", 4),
]


@pytest.mark.parametrize(("dim", "entry", "field", "value"), _BAD)
def test_bad_entries_name_the_key_and_value(dim: int, entry: dict, field: str, value: object) -> None:
    with pytest.raises(SceneError) as err:
        Box.from_entry(entry, dim, "o")
    assert err.value.field == field
    if value is not None:
        assert err.value.value == value
    assert field in str(err.value)


def test_direct_construction_is_checked() -> None:
    with pytest.raises(SceneError, match="size"):
        Box((0.0, 0.0), (1.0, 0.0))
    with pytest.raises(SceneError, match="rpy_deg"):
        Box((0.0, 0.0), (1.0, 1.0), rpy_deg=(0.0, 0.0, 0.0))
    with pytest.raises(SceneError, match="angle_deg"):
        Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), angle_deg=5.0)


# --- the C++ header --------------------------------------------------------------------


@settings(max_examples=30)
@given(st.lists(boxes(2), min_size=1, max_size=4) | st.lists(boxes(3), min_size=1, max_size=4), radius,
       st.integers(0, 2**32 - 1))
def test_native_header_agrees_with_the_numpy_reference(bs: list[Box], r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Box.barrier(bs, r)
    dim = bs[0].dim
    p0 = _points(rng, dim, 200)
    p1 = np.where(rng.random((200, 1)) < 0.5, _points(rng, dim, 200), p0 + rng.normal(0, 0.2, (200, dim)))
    check_native_agreement(bar, "box", p0, p1, rng.uniform(0.0, 0.05, 200) * (rng.random(200) < 0.7))


@settings(max_examples=30)
@given(st.lists(boxes(2), min_size=1, max_size=4) | st.lists(boxes(3), min_size=1, max_size=4), radius,
       st.floats(0.0, 3.0), st.floats(0.1, 2.0), st.floats(0.1, 3.0), st.floats(0.0, 0.3), st.integers(0, 2**32 - 1))
def test_native_culling_is_sound(bs: list[Box], r: float, reach: float, c_h: float, c_g: float, margin: float,
                                 seed: int) -> None:
    rng = np.random.default_rng(seed)
    p0s = rng.uniform(-8.0, 8.0, (48, bs[0].dim))
    reaches = np.concatenate([[reach], rng.uniform(0.0, 3.0, 47)])
    check_culling(Box.barrier(bs, r), "box", p0s, reaches, c_h, c_g, margin, rng)


def test_native_rows_layout() -> None:
    b = Box((1.0, 2.0), (4.0, 2.0), angle_deg=90.0)
    rows = Box.barrier([b], 0.25).native_rows()
    assert rows.shape == (1, 9)
    np.testing.assert_allclose(rows[0, :4], [1.0, 2.0, 2.0, 1.0])
    np.testing.assert_allclose(rows[0, 4:8], rotation_of((90.0,)).ravel())
    assert rows[0, 8] == 0.25
    assert Box.barrier([Box((0, 0, 0), (1, 1, 1))], 0.0).native_rows().shape == (1, 16)
    assert isinstance(Box.barrier([b], 0.1), BoxBarrier)


# --- scenes and steering -----------------------------------------------------------------

_SCENE_2D = {
    "name": "boxes",
    "bounds": [[0.0, 10.0], [0.0, 10.0]],
    "start": [1.0, 1.0],
    "goal": [9.0, 9.0],
    "goal_radius": 0.5,
    "robot_radius": 0.3,
    "obstacles": [
        {"kind": "box", "center": [5.0, 5.0], "size": [4.0, 1.0], "angle_deg": 45.0},
        {"kind": "circle", "center": [3.0, 7.0], "radius": 1.0},
        {"kind": "box", "center": [7.0, 3.0], "size": [1.0, 3.0]},
    ],
}


def test_scene_file_with_boxes_round_trips_and_groups_barriers(tmp_path) -> None:
    from cbf_ompl.geometry.scene import Scene

    scene = Scene.from_dict(_SCENE_2D)
    assert [type(b).__name__ for b in scene.obstacle_barriers()][:2] == ["EllipseBarrier", "BoxBarrier"]
    assert scene.obstacle_index("box", 0) == 0 and scene.obstacle_index("box", 1) == 2
    path = tmp_path / "boxes.toml"
    scene.write(path)
    again = Scene.from_file(path)
    assert again.obstacles == scene.obstacles
    bad = dict(_SCENE_2D, obstacles=[{"kind": "box", "center": [5.0, 5.0], "size": [4.0, -1.0]}])
    with pytest.raises(SceneError, match=r"obstacles\[0\]\.size\[1\]"):
        Scene.from_dict(bad)


@pytest.mark.parametrize("robot_name", ["single-integrator", "unicycle", "double-integrator"])
def test_native_steering_on_boxes_matches_the_reference_and_stays_clear(robot_name: str) -> None:
    """The core (Box<2> rows) and the numpy reference (BoxBarrier) steer alike; every state is clear.

    Exploratory steering for all three robots, exact steering for the
    first-order ones: same statuses and lengths, states within 1e-7 (seen:
    1.2e-14 exploratory, 1.1e-7 for the unicycle's exact steering pressing
    along a box). The double integrator's exact steering is chaotic near
    any obstacle (ties at its speed bound; the same with circles in the box
    places), so it is compared only for safety there.
    """
    from cbf_ompl.geometry.scene import Scene
    from cbf_ompl.robots import make_robot
    from cbf_ompl.steering import ExactSteering, ExploratorySteering

    scene = Scene.from_dict(_SCENE_2D)
    robot = make_robot(robot_name)
    rng = np.random.default_rng(5)
    free: list[np.ndarray] = []
    while len(free) < 24:
        p = rng.uniform(0.5, 9.5, 2)
        if scene.barriers().is_safe(p[None])[0]:
            free.append(p)
    starts, targets = np.zeros((12, robot.state_dim)), np.zeros((12, robot.state_dim))
    starts[:, 0:2], targets[:, 0:2] = free[:12], free[12:]  # positions first, zero yaw or velocity
    for cls in (ExploratorySteering, ExactSteering):
        core = cls(robot, scene.barriers(), max_steps=200)
        assert core.core is not None
        out = core.steer(starts, targets)
        for i in range(12):
            states = out.trajectory(i).states
            clearance = min(ob.distance(robot.position(states)).min() for ob in scene.obstacles)
            assert clearance > scene.robot_radius
        if cls is ExactSteering and robot.relative_degree == 2:
            continue
        ref = cls(robot, scene.barriers(), max_steps=200, native=False).steer(starts, targets)
        np.testing.assert_array_equal(out.status, ref.status)
        np.testing.assert_array_equal(out.num_states, ref.num_states)
        for i in range(12):
            np.testing.assert_allclose(out.trajectory(i).states, ref.trajectory(i).states, rtol=0, atol=1e-6)
