"""The finite cylinder shape (3-D) and its distance barrier.

References are independent of the module (tests/shape_checks.py): rotations
by hand, dense samples of the side and caps, finite differences, ternary
search of the convex ``h`` along segments.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl.exceptions import SceneError
from cbf_ompl.geometry.shapes import cylinder as cylinder_module
from cbf_ompl.geometry.shapes.cylinder import Cylinder, CylinderBarrier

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
angle = st.floats(-180.0, 180.0)
radius = st.floats(0.0, 1.0)


@st.composite
def cylinders(draw: st.DrawFn) -> Cylinder:
    return Cylinder(
        (draw(coord), draw(coord), draw(coord)),
        draw(st.floats(0.05, 2.0)),
        draw(st.floats(0.05, 4.0)),
        (draw(angle), draw(angle), draw(angle)),
    )


def _local(c: Cylinder, pts: np.ndarray) -> np.ndarray:
    return (pts - np.array(c.center)) @ reference_rotation(c.rpy_deg)


def _surface(c: Cylinder, n: int = 96, scale: float = 1.0) -> np.ndarray:
    """Points of the side and both caps (world frame); ``scale`` < 1 shrinks the cylinder."""
    rho, half = c.radius * scale, 0.5 * c.length * scale
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t)], -1)
    zs = np.linspace(-half, half, n // 2)
    side = np.concatenate([np.column_stack([rho * ring, np.full(n, z)]) for z in zs])
    caps = np.concatenate([
        np.column_stack([f * rho * ring, np.full(n, z)]) for z in (-half, half) for f in np.linspace(0, 1, n // 4)
    ])
    return np.vstack([side, caps]) @ reference_rotation(c.rpy_deg).T + np.array(c.center)


def _spacing(c: Cylinder, n: int = 96) -> float:
    return max(2.0 * np.pi * c.radius / n, c.length / (n // 2 - 1), c.radius / (n // 4 - 1))


def _points(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(-6.0, 6.0, (n, 3))


@settings(max_examples=30)
@given(cylinders(), st.integers(0, 2**32 - 1))
def test_distance_matches_dense_sampling(c: Cylinder, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = _points(rng, 40)
    q = _local(c, pts)
    inside = (np.hypot(q[:, 0], q[:, 1]) <= c.radius) & (np.abs(q[:, 2]) <= c.length / 2)
    d = c.distance(pts)
    assert np.all(d[inside] == 0.0)
    ref = sampled_distance(pts[~inside], _surface(c))
    assert np.all(d[~inside] <= ref + 1e-12)
    assert np.all(d[~inside] >= ref - _spacing(c) - 1e-12)


@settings(max_examples=40)
@given(cylinders(), radius, st.integers(0, 2**32 - 1))
def test_contain_rule_every_touching_robot_is_unsafe(c: Cylinder, r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Cylinder.barrier([c], r, "contain")
    surface = _surface(c, 24, 1.0 - 1e-9)
    x = surface[rng.integers(0, len(surface), 300)]
    u = rng.normal(size=x.shape)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    touching = x + u * (r * rng.random(300) * (1.0 - 1e-9))[:, None]
    assert np.all(bar.compute_barrier(touching) <= 0.0)
    pts = _points(rng, 500)
    h = bar.compute_barrier(pts)[:, 0]
    d = c.distance(pts)
    assert np.all(h[d <= r] <= 0.0)
    assert np.all(d[h > 0.0] > r)


@settings(max_examples=25)
@given(cylinders(), st.floats(0.05, 1.0), st.integers(0, 2**32 - 1))
def test_no_excess_every_unsafe_point_has_a_cylinder_point_within_r(c: Cylinder, r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = _points(rng, 400)
    unsafe = pts[Cylinder.barrier([c], r).compute_barrier(pts)[:, 0] <= 0.0]
    assert np.all(sampled_distance(unsafe, np.vstack([_surface(c), [c.center]])) <= r + c.radius + c.length)
    q = _local(c, unsafe)
    outside = ~((np.hypot(q[:, 0], q[:, 1]) <= c.radius) & (np.abs(q[:, 2]) <= c.length / 2))
    assert np.all(sampled_distance(unsafe[outside], _surface(c)) <= r + _spacing(c) + 1e-12)


def _clear_of_region_boundaries(c: Cylinder, pts: np.ndarray, gap: float = 1e-3) -> np.ndarray:
    q = _local(c, pts)
    rq = np.hypot(q[:, 0], q[:, 1])
    dr, dz = rq - c.radius, np.abs(q[:, 2]) - c.length / 2
    return (np.abs(dr) > gap) & (np.abs(dz) > gap) & (rq > gap) & ((dr > 0) | (dz > 0))


@settings(max_examples=30)
@given(cylinders(), radius, st.integers(0, 2**32 - 1))
def test_gradient_and_hessian_match_finite_differences(c: Cylinder, r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Cylinder.barrier([c], r)
    pts = _points(rng, 60)
    pts = pts[_clear_of_region_boundaries(c, pts)]
    h = lambda p: bar.compute_barrier(p)[:, 0]  # noqa: E731
    for p, gp, Hp in zip(pts, bar.compute_gradient(pts)[:, 0], bar.compute_hessian(pts)[:, 0]):
        np.testing.assert_allclose(gp, finite_difference_gradient(h, p), atol=1e-6)
        assert np.linalg.norm(gp) == pytest.approx(1.0, abs=1e-12)
        fd = np.stack([finite_difference_gradient(lambda x: bar.compute_gradient(x)[:, 0, i], p, 1e-6)
                       for i in range(3)])
        np.testing.assert_allclose(Hp, fd, atol=1e-4 * (1.0 + np.abs(Hp).max()))
        assert np.linalg.eigvalsh(Hp).min() >= -1e-12


def test_hessian_per_region() -> None:
    c = Cylinder((0.0, 0.0, 0.0), 1.0, 2.0)
    bar = Cylinder.barrier([c], 0.0)
    # Cap region: a plane's distance.
    np.testing.assert_array_equal(bar.compute_hessian([[0.2, 0.1, 3.0]])[0, 0], np.zeros((3, 3)))
    # Side region at (2, 0, 0): radial curvature t t^T / rq along y only.
    np.testing.assert_allclose(bar.compute_hessian([[2.0, 0.0, 0.0]])[0, 0], np.diag([0.0, 0.5, 0.0]), atol=1e-15)
    # Rim region at (2, 0, 2): distance sqrt(2) to the rim point (1, 0, 1).
    n = np.array([1.0, 0.0, 1.0]) / math.sqrt(2.0)
    want = (np.eye(3) - np.outer(n, n) - np.diag([0.0, 1.0, 0.0])) / math.sqrt(2) + np.diag([0, 1.0 / (math.sqrt(2) * 2), 0])
    np.testing.assert_allclose(bar.compute_hessian([[2.0, 0.0, 2.0]])[0, 0], want, atol=1e-15)
    # Inside: the nearest face's outward normal, h = -r, Hessian 0.
    bar = Cylinder.barrier([c], 0.3)
    np.testing.assert_allclose(bar.compute_gradient([[0.9, 0.0, 0.0], [0.0, 0.1, -0.8]])[:, 0],
                               [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    assert np.all(bar.compute_barrier([[0.9, 0.0, 0.0]]) == -0.3)


@settings(max_examples=40)
@given(cylinders(), radius, st.integers(0, 2**32 - 1))
def test_segment_minimum_is_a_tight_certified_lower_bound(c: Cylinder, r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Cylinder.barrier([c], r)
    h = lambda p: bar.compute_barrier(p)[:, 0]  # noqa: E731
    p0 = _points(rng, 12)
    p1 = np.where(rng.random((12, 1)) < 0.5, _points(rng, 12), p0 + rng.normal(0, 0.3, (12, 3)))
    for a, b, m in zip(p0, p1, bar.segment_minimum(p0, p1)[:, 0]):
        sampled, spacing, refined = segment_reference(h, a, b)
        assert m <= refined + 1e-12  # never above the (refined) minimum, so never above any sampled value
        assert m >= sampled - spacing / 2.0 - 1e-12
        assert m == pytest.approx(refined, abs=1e-9)


def test_segment_minimum_past_the_rim_needs_no_closed_form() -> None:
    # A line passing the rim circle of (rho, L) = (1, 1) above and beside it: the
    # minimum lies in the rim region (d_r, d_z > 0), where d(s) has no closed form.
    c = Cylinder((0.0, 0.0, 0.0), 1.0, 2.0)
    bar = Cylinder.barrier([c], 0.0)
    p0, p1 = np.array([[-3.0, 1.6, 1.4]]), np.array([[3.0, 1.2, 1.9]])
    m = bar.segment_minimum(p0, p1)[0, 0]
    _, _, refined = segment_reference(lambda p: c.distance(p), p0[0], p1[0], 20001)
    assert m <= refined and m == pytest.approx(refined, abs=1e-11)
    # A segment through the cylinder: exact 0 (h = -r).
    assert bar.segment_minimum([[0.0, 0.0, -5.0]], [[0.1, 0.0, 5.0]])[0, 0] == 0.0


@settings(max_examples=30)
@given(cylinders(), radius, st.floats(0.0, 0.5), st.integers(0, 2**32 - 1))
def test_tube_bound_is_below_every_point_of_the_tube(c: Cylinder, r: float, dev: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Cylinder.barrier([c], r)
    p0 = _points(rng, 8)
    p1 = p0 + rng.normal(0, 1.0, (8, 3))
    bound = bar.tube_lower_bound(p0, p1, bar.segment_minimum(p0, p1), np.full(8, dev))[:, 0]
    for a, b, lb in zip(p0, p1, bound):
        tube = np.vstack([ball_points(a + t * (b - a), dev, 3, rng) for t in rng.random(400)])
        assert lb <= bar.compute_barrier(tube)[:, 0].min() + 1e-12


@given(cylinders())
def test_file_round_trip(c: Cylinder) -> None:
    assert Cylinder.from_entry(c.to_entry(), 3, "obstacles[1]") == c
    assert cylinder_module.SHAPE is Cylinder and Cylinder.native_name == "cylinder"
    np.testing.assert_allclose(c.axis, reference_rotation(c.rpy_deg)[:, 2], atol=1e-14)
    assert c.surface(12)[0].shape == (4, 13)


_BAD = [
    (2, {"kind": "cylinder", "center": [0, 0], "radius": 1, "length": 1}, "o.kind", "cylinder"),
    (3, {"kind": "cylinder", "center": [0, 0, 0], "radius": 1}, "o.length", None),
    (3, {"kind": "cylinder", "center": [0, 0, 0], "radius": 1, "length": 1, "height": 2}, "o.height", 2),
    (3, {"kind": "cylinder", "center": [0, 0, 0], "radius": 1, "length": 1, "angle_deg": 3}, "o.angle_deg", 3),
    (3, {"kind": "cylinder", "center": [0, 0], "radius": 1, "length": 1}, "o.center", [0, 0]),
    (3, {"kind": "cylinder", "center": [0, 0, 0], "radius": 0, "length": 1}, "o.radius", 0),
    (3, {"kind": "cylinder", "center": [0, 0, 0], "radius": 1, "length": -2}, "o.length", -2),
    (3, {"kind": "cylinder", "center": [0, 0, 0], "radius": math.inf, "length": 1}, "o.radius", math.inf),
    (3, {"kind": "cylinder", "center": [0, 0, 0], "radius": 1, "length": 1, "rpy_deg": [1, 2]}, "o.rpy_deg", [1, 2]),
    (3, {"kind": "cylinder", "center": [0, 0, math.nan], "radius": 1, "length": 1}, "o.center[2]", None),
    (3, {"kind": "cylinder", "center": [0, 0, 0], "radius": False, "length": 1}, "o.radius", False),
]


@pytest.mark.parametrize(("dim", "entry", "field", "value"), _BAD)
def test_bad_entries_name_the_key_and_value(dim: int, entry: dict, field: str, value: object) -> None:
    with pytest.raises(SceneError) as err:
        Cylinder.from_entry(entry, dim, "o")
    assert err.value.field == field
    if value is not None:
        assert err.value.value == value
    assert field in str(err.value)


@settings(max_examples=30)
@given(st.lists(cylinders(), min_size=1, max_size=4), radius, st.integers(0, 2**32 - 1))
def test_native_header_agrees_with_the_numpy_reference(cs: list[Cylinder], r: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bar = Cylinder.barrier(cs, r)
    p0 = _points(rng, 200)
    p1 = np.where(rng.random((200, 1)) < 0.5, _points(rng, 200), p0 + rng.normal(0, 0.2, (200, 3)))
    check_native_agreement(bar, "cylinder", p0, p1, rng.uniform(0.0, 0.05, 200) * (rng.random(200) < 0.7))


@settings(max_examples=30)
@given(st.lists(cylinders(), min_size=1, max_size=4), radius, st.floats(0.0, 3.0), st.floats(0.1, 2.0),
       st.floats(0.1, 3.0), st.floats(0.0, 0.3), st.integers(0, 2**32 - 1))
def test_native_culling_is_sound(cs: list[Cylinder], r: float, reach: float, c_h: float, c_g: float, margin: float,
                                 seed: int) -> None:
    rng = np.random.default_rng(seed)
    p0s = rng.uniform(-8.0, 8.0, (48, 3))
    reaches = np.concatenate([[reach], rng.uniform(0.0, 3.0, 47)])
    check_culling(Cylinder.barrier(cs, r), "cylinder", p0s, reaches, c_h, c_g, margin, rng)


def test_native_header_refuses_a_2d_cylinder() -> None:
    from shape_checks import native_eval

    rows = Cylinder.barrier([Cylinder((0.0, 0.0, 0.0), 1.0, 1.0)], 0.1).native_rows()
    flat = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.5, 0.1]])  # Cylinder<2>'s row size, D + D^2 + 3
    with pytest.raises(ValueError, match="3-D"):
        native_eval("cylinder", 2, flat, np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1), np.zeros(1))
    assert rows.shape == (1, 15) and isinstance(Cylinder.barrier([], 0.1), CylinderBarrier)
