"""The shape units: the registry, the ellipse family's barrier in 2-D and 3-D, its distance and inflation."""

from __future__ import annotations

import math
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl.geometry import shapes as registry
from cbf_ompl.geometry.shapes import SHAPE_SLOTS, Shape, shape_for_kind, shapes
from cbf_ompl.geometry.shapes._ellipse_geometry import inflated_semi_axes_3d
from cbf_ompl.geometry.shapes.ellipse import Ellipse, EllipseBarrier, rotation_matrix
from cbf_ompl.native import _core

# ----------------------------------------------------------------- registry


def test_registry_lists_the_shapes_in_the_core_slot_order() -> None:
    assert SHAPE_SLOTS == tuple(_core.SHAPE_SLOTS)
    assert SHAPE_SLOTS[-1] == "half_plane"
    found = shapes()
    assert Ellipse in found
    native = [c.native_name for c in found if c.native_name in SHAPE_SLOTS]
    assert native == sorted(native, key=SHAPE_SLOTS.index)
    for kind in ("circle", "ellipse", "sphere", "ellipsoid"):
        assert shape_for_kind(kind) is Ellipse
    with pytest.raises(KeyError):
        shape_for_kind("torus")


def test_registry_discovers_a_new_module_by_its_shape_global(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A module dropped into the package with ``SHAPE = ...`` is found without touching the registry."""
    (tmp_path / "blob.py").write_text(
        textwrap.dedent(
            """
            from cbf_ompl.geometry.shapes.ellipse import Ellipse

            class Blob(Ellipse):
                native_name = "blob"
                kinds = ("blob",)

            SHAPE = Blob
            """
        )
    )
    (tmp_path / "_helper.py").write_text("SHAPE = object\n")  # helpers (leading _) are skipped
    monkeypatch.setattr(registry, "__path__", [*registry.__path__, str(tmp_path)])
    registry.shapes.cache_clear()
    registry._by_kind.cache_clear()
    try:
        found = registry.shapes()
        assert [c.__name__ for c in found][-1] == "Blob"  # no core slot: after the slotted shapes
        assert registry.shape_for_kind("blob").__name__ == "Blob"
        assert Ellipse in found
    finally:
        monkeypatch.undo()
        registry.shapes.cache_clear()
        registry._by_kind.cache_clear()
        sys.modules.pop("cbf_ompl.geometry.shapes.blob", None)
    assert "blob" not in registry.kinds()


def test_ellipse_is_a_shape_with_native_rows() -> None:
    assert issubclass(Ellipse, Shape)
    bar = Ellipse.barrier([Ellipse.ellipsoid((1.0, 2.0, 3.0), (1.0, 0.5, 0.25), (10.0, 20.0, 30.0))], 0.1, "contain")
    rows = bar.native_rows()
    assert rows.shape == (1, 3 + 9 + 2)
    np.testing.assert_array_equal(rows[0, :3], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(rows[0, 3:12].reshape(3, 3), bar.E[0])


# ----------------------------------------------------------------- rotations


def test_rpy_is_rz_ry_rx_about_fixed_axes() -> None:
    roll, pitch, yaw = 0.3, -0.7, 1.9
    R = rotation_matrix([[roll, pitch, yaw]])[0]
    cx, sx, cy, sy, cz, sz = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw),
                              math.sin(yaw))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    np.testing.assert_allclose(R, rz @ ry @ rx, atol=1e-15)
    # Yaw alone turns x towards y, as the 2-D angle does.
    np.testing.assert_allclose(rotation_matrix([[0.0, 0.0, 0.5]])[0][:2, :2], rotation_matrix([0.5])[0], atol=1e-16)


# ------------------------------------------------------- barrier derivatives


def _random_ellipsoids(rng: np.random.Generator, k: int) -> EllipseBarrier:
    return EllipseBarrier(rng.uniform(-3, 3, (k, 3)), rng.uniform(0.3, 2.0, (k, 3)), rng.uniform(-3, 3, (k, 3)))


def test_ellipsoid_gradient_and_hessian_match_finite_differences() -> None:
    rng = np.random.default_rng(3)
    bar = _random_ellipsoids(rng, 6)
    p = rng.uniform(-4, 4, (20, 3))
    eps = 1e-6
    g = bar.compute_gradient(p)
    H = bar.compute_hessian(p)
    for i in range(3):
        e = np.zeros(3)
        e[i] = eps
        fd = (bar.compute_barrier(p + e) - bar.compute_barrier(p - e)) / (2 * eps)
        np.testing.assert_allclose(g[:, :, i], fd, rtol=1e-6, atol=1e-6)
        fd_g = (bar.compute_gradient(p + e) - bar.compute_gradient(p - e)) / (2 * eps)
        np.testing.assert_allclose(H[:, :, :, i], fd_g, rtol=1e-6, atol=1e-6)
    # E is R diag(1/a^2) R^T: the value at c + a_i R e_i is 0.
    R = rotation_matrix(bar.angles)
    for i in range(3):
        on = bar.centers + bar.semi_axes[:, i : i + 1] * R[:, :, i]
        np.testing.assert_allclose(np.diagonal(bar.compute_barrier(on)), 0.0, atol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_segment_minimum_is_exact_against_dense_sampling(dim: int) -> None:
    """Never above any sampled value; the true minimum never below it by more than rounding."""
    rng = np.random.default_rng(10 + dim)
    k = 5
    angles = rng.uniform(-3, 3, (k, 3)) if dim == 3 else rng.uniform(-3, 3, k)
    bar = EllipseBarrier(rng.uniform(-2, 2, (k, dim)), rng.uniform(0.3, 1.5, (k, dim)), angles)
    p0 = rng.uniform(-4, 4, (60, dim))
    p1 = rng.uniform(-4, 4, (60, dim))
    m = bar.segment_minimum(p0, p1)
    s = np.linspace(0.0, 1.0, 4001)
    pts = p0[:, None, :] + s[None, :, None] * (p1 - p0)[:, None, :]
    sampled = bar.compute_barrier(pts.reshape(-1, dim)).reshape(60, len(s), k).min(axis=1)
    scale = 1.0 + np.abs(sampled)
    assert np.all(m <= sampled + 1e-12 * scale)
    # The dense grid is within (ds)^2 * |d^T E d| of the continuous minimum.
    quad = np.einsum("ni,kij,nj->nk", p1 - p0, bar.E, p1 - p0)
    assert np.all(m >= sampled - quad * (s[1] - s[0]) ** 2 - 1e-12 * scale)


def test_tube_lower_bound_is_sound_in_3d() -> None:
    rng = np.random.default_rng(5)
    bar = _random_ellipsoids(rng, 4)
    p0 = rng.uniform(-4, 4, (40, 3))
    p1 = p0 + rng.normal(scale=0.5, size=(40, 3))
    dev = rng.uniform(0.0, 0.2, 40)
    low = bar.tube_lower_bound(p0, p1, bar.segment_minimum(p0, p1), dev)
    s = rng.uniform(0, 1, (40, 200))
    u = rng.normal(size=(40, 200, 3))
    u *= (dev[:, None] * rng.uniform(0, 1, (40, 200)) ** (1 / 3))[:, :, None] / np.linalg.norm(u, axis=2, keepdims=True)
    pts = p0[:, None, :] + s[..., None] * (p1 - p0)[:, None, :] + u
    h = bar.compute_barrier(pts.reshape(-1, 3)).reshape(40, 200, 4).min(axis=1)
    assert np.all(low <= h + 1e-12)


# ------------------------------------------------------------------ distance


@pytest.mark.parametrize("dim", [2, 3])
def test_distance_matches_dense_sampling_of_the_surface(dim: int) -> None:
    rng = np.random.default_rng(20 + dim)
    if dim == 2:
        shape = Ellipse.ellipse((0.5, -1.0), (2.0, 0.4), 35.0)
        t = np.linspace(0.0, 2 * math.pi, 20001)
        surf = np.stack([2.0 * np.cos(t), 0.4 * np.sin(t)], -1) @ shape.rotation().T + shape.center
    else:
        shape = Ellipse.ellipsoid((0.5, -1.0, 2.0), (2.0, 0.4, 1.0), (20.0, -40.0, 75.0))
        u, v = np.meshgrid(np.linspace(0, 2 * math.pi, 721), np.linspace(0, math.pi, 361))
        local = np.stack([2.0 * np.cos(u) * np.sin(v), 0.4 * np.sin(u) * np.sin(v), 1.0 * np.cos(v)], -1)
        surf = local.reshape(-1, 3) @ shape.rotation().T + shape.center
    pts = np.asarray(shape.center) + rng.uniform(-4, 4, (150, dim))
    d = shape.distance(pts)
    sampled = np.array([np.sqrt(((surf - p) ** 2).sum(axis=1)).min() for p in pts])
    outside = d > 0
    assert outside.sum() > 50
    # The exact distance is at most any sampled surface point's, and close to the nearest sample.
    assert np.all(d[outside] <= sampled[outside] + 1e-9)
    assert np.all(sampled[outside] - d[outside] <= (0.01 if dim == 2 else 0.03))
    # Inside: distance 0, and the barrier of the bare shape (r = 0) agrees.
    h = Ellipse.barrier([shape], 0.0, "contain").compute_barrier(pts)[:, 0]
    np.testing.assert_array_equal(d == 0.0, h <= 0.0)


def test_distance_of_degenerate_shapes() -> None:
    point = Ellipse.sphere((1.0, 1.0, 1.0), 0.0)
    np.testing.assert_allclose(point.distance([[1.0, 1.0, 4.0], [1.0, 1.0, 1.0]]), [3.0, 0.0])
    disc = Ellipse.ellipsoid((0.0, 0.0, 0.0), (1.0, 1.0, 0.0))
    np.testing.assert_allclose(disc.distance([[0.5, 0.0, 2.0], [3.0, 0.0, 0.0]]), [2.0, 2.0], rtol=1e-12)


# ----------------------------------------------------------------- inflation


def _normal_offsets(a: np.ndarray, rng: np.random.Generator, n: int, r: float) -> np.ndarray:
    """Points at distance exactly t <= r from the bare ellipsoid (along its outward normals), local frame."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    x = u * a  # on the surface
    normal = np.where(a > 0, x / np.where(a > 0, a * a, 1.0), u)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    t = r * rng.uniform(0.0, 1.0, n) ** 0.25
    t[: n // 4] = r  # the boundary of the parallel body itself
    return x + t[:, None] * normal


@settings(max_examples=150, deadline=None)
@given(
    a=st.one_of(st.just(0.0), st.floats(1e-3, 5.0)), b=st.floats(0.05, 5.0), c=st.floats(0.05, 5.0), r=st.floats(0.01, 2.0),
    seed=st.integers(0, 2**31),
)
def test_contain_3d_holds_every_point_whose_ball_touches(a: float, b: float, c: float, r: float, seed: int) -> None:
    """shape.distance(p) <= r implies h(p) <= 0 for the 3-D contain inflation."""
    rng = np.random.default_rng(seed)
    semi = np.array([a, b, c])
    shape = Ellipse.ellipsoid((0.3, -0.2, 0.1), semi, tuple(rng.uniform(-180, 180, 3)))
    bar = Ellipse.barrier([shape], r, "contain")
    local = _normal_offsets(semi, rng, 400, r)
    world = local @ shape.rotation().T + np.asarray(shape.center)
    d = shape.distance(world)
    # Rounding puts some of the points at distance exactly r a hair beyond it.
    near = d <= r * (1.0 + 1e-12)
    assert near.mean() > 0.9
    h = bar.compute_barrier(world[near])[:, 0]
    assert np.all(h <= 1e-10)
    # Never smaller than the exact reach along the axes.
    assert np.all(bar.semi_axes[0] >= semi + r - 1e-12)


def test_spheres_are_inflated_exactly_and_the_overshoot_is_small() -> None:
    np.testing.assert_array_equal(inflated_semi_axes_3d([[1.5, 1.5, 1.5]], 0.4), [[1.9, 1.9, 1.9]])
    np.testing.assert_array_equal(inflated_semi_axes_3d([[1.8, 0.4, 1.0]], 0.4, "paper"), [[2.2, 0.8, 1.4]])
    A = inflated_semi_axes_3d([[1.8, 0.4, 1.0]], 0.4)[0]
    over = A - np.array([2.2, 0.8, 1.4])
    assert np.all(over >= -1e-12) and over.max() < 0.35


# ------------------------------------------------------------- native scene


def _boundary_points(bar: EllipseBarrier, rng: np.random.Generator, n: int) -> np.ndarray:
    """Points on and within rounding of the barriers' zero sets (where a disagreement would show)."""
    dim = bar.dim
    R = rotation_matrix(bar.angles)
    k = rng.integers(0, bar.num_barriers, n)
    u = rng.normal(size=(n, dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    local = u * bar.semi_axes[k] * (1.0 + rng.choice([-1e-15, 0.0, 1e-15, 1e-9 / 2], n))[:, None]
    return bar.centers[k] + np.einsum("nij,nj->ni", R[k], local)


@pytest.mark.parametrize("dim", [2, 3])
def test_native_scene_points_agree_with_the_numpy_barriers_bit_for_bit(dim: int) -> None:
    from cbf_ompl.geometry.barriers import BarrierSet, HalfPlaneBarrier
    from cbf_ompl.geometry.native_scene import native_scene

    rng = np.random.default_rng(40 + dim)
    k = 12
    angles = rng.uniform(-3, 3, (k, 3)) if dim == 3 else rng.uniform(-3, 3, k)
    bar = EllipseBarrier(rng.uniform(-4, 4, (k, dim)), rng.uniform(0.2, 2.0, (k, dim)), angles)
    bs = BarrierSet([bar, HalfPlaneBarrier.from_box([[-5.0, 5.0]] * dim)])
    core = native_scene(bs)
    assert core is not None and core.dim == dim
    pts = np.vstack([_boundary_points(bar, rng, 3000), rng.uniform(-6, 6, (1000, dim))])
    pts[:3] = [[np.nan] * dim, [5.0] * dim, [-5.0 - 1e-16] + [0.0] * (dim - 1)]
    np.testing.assert_array_equal(core.is_free(pts), bs.is_safe(pts))
    assert 0 < core.is_free(pts).sum() < len(pts)
    assert core.point_free(tuple(pts[5])) == bool(bs.is_safe(pts[5:6])[0])
    # Segments: the same decision wherever the numpy minimum is not within rounding of the floor.
    p0, p1 = pts[:2000], np.roll(pts[:2000], 1, axis=0) + rng.normal(scale=0.2, size=(2000, dim))
    got = core.segment_free(np.ascontiguousarray(p0), np.ascontiguousarray(p1))
    want = bs.segment_is_safe(p0, p1)
    seg = bs.segment_minimum(p0, p1)
    margin = np.min(np.abs(seg - np.where(bs.strict_mask, 1e-9, 0.0)), axis=1)
    clear = margin > 1e-12
    np.testing.assert_array_equal(got[clear], want[clear])
    assert (got != want).sum() <= 2


def test_native_scene_rows_are_checked() -> None:
    from cbf_ompl.native import _core

    with pytest.raises(ValueError, match="columns"):
        _core.NativeScene2D({"ellipse": np.zeros((1, 5))})
    with pytest.raises(ValueError, match="not a shape slot"):
        _core.NativeScene2D({"torus": np.zeros((0, 3))})
    with pytest.raises(ValueError, match="lambda_min"):
        _core.NativeScene3D({"ellipse": np.zeros((1, 14))})
    empty = _core.NativeScene3D({})
    assert empty.is_free(np.zeros((2, 3))).all()
