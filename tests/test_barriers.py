"""Tests of cbf_ompl.geometry.barriers: values, derivatives, exact segment minima, stacking, strictness.

Derivatives are checked against central finite differences of the values;
values against an independent implementation of the ellipse geometry
(rotate into the ellipse frame, ``(x/a)^2 + (y/b)^2 - 1``); segment minima
against dense sampling of the segment.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from cbf_ompl.geometry.barriers import STRICT_FLOOR, BarrierSet, HalfPlaneBarrier
from cbf_ompl.geometry.shapes.ellipse import EllipseBarrier

FloatArray = NDArray[np.float64]

#: Central-difference step. The barriers are at most quadratic, so central
#: differences are exact up to rounding; the step only trades rounding error.
FD_STEP = 1e-5


# --------------------------------------------------------------------------- helpers


def random_ellipses(rng: np.random.Generator, k: int, *, circles: bool = False) -> EllipseBarrier:
    """``k`` random ellipses (or circles) with centres in [-5, 5]^2 and semi-axes in [0.1, 3]."""
    centers = rng.uniform(-5.0, 5.0, size=(k, 2))
    if circles:
        r = rng.uniform(0.1, 3.0, size=k)
        semi = np.stack([r, r], axis=1)
    else:
        semi = rng.uniform(0.1, 3.0, size=(k, 2))
    angles = rng.uniform(-np.pi, np.pi, size=k)
    return EllipseBarrier(centers, semi, angles)


def random_half_planes(rng: np.random.Generator, k: int) -> HalfPlaneBarrier:
    """``k`` random half-planes with unit (and some non-unit) normals."""
    theta = rng.uniform(-np.pi, np.pi, size=k)
    scale = rng.uniform(0.5, 2.0, size=k)
    normals = scale[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    return HalfPlaneBarrier(normals, rng.uniform(-3.0, 3.0, size=k))


def independent_ellipse_value(
    p: FloatArray, centers: FloatArray, semi: FloatArray, angles: FloatArray
) -> FloatArray:
    """``(x/a)^2 + (y/b)^2 - 1`` in each ellipse's own frame, shape ``(N, K)``."""
    d = p[:, None, :] - centers[None, :, :]
    c, s = np.cos(angles), np.sin(angles)
    # Rotate by -phi: local x along the first semi-axis.
    lx = c * d[..., 0] + s * d[..., 1]
    ly = -s * d[..., 0] + c * d[..., 1]
    return (lx / semi[:, 0]) ** 2 + (ly / semi[:, 1]) ** 2 - 1.0


def fd_gradient(barrier: EllipseBarrier | HalfPlaneBarrier, p: FloatArray) -> FloatArray:
    """Central-difference gradient of every barrier at every point, shape ``(N, K, 2)``."""
    out = np.empty((len(p), barrier.num_barriers, 2))
    for i in range(2):
        e = np.zeros(2)
        e[i] = FD_STEP
        out[:, :, i] = (barrier.compute_barrier(p + e) - barrier.compute_barrier(p - e)) / (2.0 * FD_STEP)
    return out


def fd_hessian(barrier: EllipseBarrier | HalfPlaneBarrier, p: FloatArray) -> FloatArray:
    """Central-difference Jacobian of the gradient, shape ``(N, K, 2, 2)``."""
    out = np.empty((len(p), barrier.num_barriers, 2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = FD_STEP
        out[:, :, :, j] = (barrier.compute_gradient(p + e) - barrier.compute_gradient(p - e)) / (2.0 * FD_STEP)
    return out


# --------------------------------------------------------------------------- values


@pytest.mark.parametrize("circles", [False, True], ids=["ellipses", "circles"])
def test_ellipse_value_matches_independent_geometry(circles: bool) -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        bar = random_ellipses(rng, 6, circles=circles)
        p = rng.uniform(-8.0, 8.0, size=(50, 2))
        expected = independent_ellipse_value(p, bar.centers, bar.semi_axes, bar.angles)
        got = bar.compute_barrier(p)
        assert got.shape == (50, 6)
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)


def test_ellipse_value_at_is_bit_identical_to_batched_minimum() -> None:
    rng = np.random.default_rng(2)
    bar = random_ellipses(rng, 7)
    p = rng.uniform(-8.0, 8.0, size=(200, 2))
    batched = bar.compute_barrier(p).min(axis=1)
    scalar = np.array([bar.value_at(float(x), float(y)) for x, y in p])
    assert np.array_equal(batched, scalar)


def test_half_plane_value_and_box() -> None:
    bar = HalfPlaneBarrier.from_box([[-1.0, 2.0], [0.5, 3.0]])
    p = np.array([[0.0, 1.0], [2.0, 3.0], [-1.0, 0.5], [3.0, 0.0]])
    expected = np.stack([p[:, 0] + 1.0, 2.0 - p[:, 0], p[:, 1] - 0.5, 3.0 - p[:, 1]], axis=1)
    np.testing.assert_array_equal(bar.compute_barrier(p), expected)


def test_single_point_is_accepted_as_a_batch_of_one() -> None:
    bar = EllipseBarrier([[0.0, 0.0]], [[1.0, 1.0]], [0.0])
    assert bar.compute_barrier([2.0, 0.0]).shape == (1, 1)
    assert bar.compute_gradient([2.0, 0.0]).shape == (1, 1, 2)
    assert bar.compute_hessian([2.0, 0.0]).shape == (1, 1, 2, 2)


# --------------------------------------------------------------------------- derivatives


@pytest.mark.parametrize("circles", [False, True], ids=["ellipses", "circles"])
def test_ellipse_gradient_matches_central_differences(circles: bool) -> None:
    rng = np.random.default_rng(3)
    for _ in range(30):
        bar = random_ellipses(rng, 5, circles=circles)
        p = rng.uniform(-8.0, 8.0, size=(40, 2))
        grad = bar.compute_gradient(p)
        assert grad.shape == (40, 5, 2)
        fd = fd_gradient(bar, p)
        scale = 1.0 + np.abs(fd).max()
        np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * scale)


def test_half_plane_gradient_matches_central_differences() -> None:
    rng = np.random.default_rng(4)
    for _ in range(30):
        bar = random_half_planes(rng, 6)
        p = rng.uniform(-8.0, 8.0, size=(40, 2))
        np.testing.assert_allclose(bar.compute_gradient(p), fd_gradient(bar, p), rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("circles", [False, True], ids=["ellipses", "circles"])
def test_ellipse_hessian_matches_finite_differences_of_gradient(circles: bool) -> None:
    rng = np.random.default_rng(5)
    for _ in range(30):
        bar = random_ellipses(rng, 5, circles=circles)
        p = rng.uniform(-8.0, 8.0, size=(20, 2))
        hess = bar.compute_hessian(p)
        assert hess.shape == (20, 5, 2, 2)
        np.testing.assert_allclose(hess, np.swapaxes(hess, -1, -2), rtol=0, atol=0)
        fd = fd_hessian(bar, p)
        scale = 1.0 + np.abs(fd).max()
        np.testing.assert_allclose(hess, fd, rtol=1e-6, atol=1e-6 * scale)


@pytest.mark.parametrize("circles", [False, True], ids=["ellipses", "circles"])
def test_ellipse_curvature_term_matches_second_directional_difference(circles: bool) -> None:
    """The relative-degree-2 term v^T H v equals d^2/ds^2 h(p + s v)."""
    rng = np.random.default_rng(6)
    step = 1e-3  # second differences need a larger step than first ones
    for _ in range(30):
        bar = random_ellipses(rng, 4, circles=circles)
        p = rng.uniform(-8.0, 8.0, size=(20, 2))
        v = rng.normal(size=(20, 2))
        vhv = np.einsum("ni,nkij,nj->nk", v, bar.compute_hessian(p), v)
        fd = (
            bar.compute_barrier(p + step * v) - 2.0 * bar.compute_barrier(p) + bar.compute_barrier(p - step * v)
        ) / step**2
        scale = 1.0 + np.abs(bar.compute_barrier(p)).max()
        np.testing.assert_allclose(vhv, fd, rtol=1e-4, atol=1e-4 * scale)
        # h is convex: the curvature term is never negative.
        assert np.all(vhv >= 0.0)


def test_half_plane_hessian_is_zero_and_matches_fd() -> None:
    rng = np.random.default_rng(7)
    bar = random_half_planes(rng, 5)
    p = rng.uniform(-8.0, 8.0, size=(30, 2))
    hess = bar.compute_hessian(p)
    assert hess.shape == (30, 5, 2, 2)
    assert np.all(hess == 0.0)
    np.testing.assert_allclose(hess, fd_hessian(bar, p), atol=1e-8)


# --------------------------------------------------------------------------- segment minimum


def dense_segment_values(
    barrier: EllipseBarrier | HalfPlaneBarrier, p0: FloatArray, p1: FloatArray, samples: int
) -> FloatArray:
    """Barrier values at ``samples`` evenly spaced points of each segment, shape ``(N, samples, K)``."""
    s = np.linspace(0.0, 1.0, samples)
    pts = p0[:, None, :] + s[None, :, None] * (p1 - p0)[:, None, :]
    vals = barrier.compute_barrier(pts.reshape(-1, 2))
    return vals.reshape(len(p0), samples, barrier.num_barriers)


def _rounding_slack(values: FloatArray) -> FloatArray:
    """A few ulps of the terms of h: what evaluating h at a rounded point may differ by."""
    return 1e-12 * (1.0 + np.abs(values))


@pytest.mark.parametrize("circles", [False, True], ids=["ellipses", "circles"])
def test_ellipse_segment_minimum_matches_dense_sampling(circles: bool) -> None:
    rng = np.random.default_rng(8)
    samples = 4001
    for _ in range(15):
        bar = random_ellipses(rng, 4, circles=circles)
        p0 = rng.uniform(-6.0, 6.0, size=(25, 2))
        # Mix long segments, short ones and segments aimed through a centre.
        p1 = p0 + rng.normal(scale=rng.choice([0.05, 1.0, 5.0]), size=(25, 2))
        p1[:5] = 2.0 * bar.centers[0] - p0[:5]
        seg = bar.segment_minimum(p0, p1)
        assert seg.shape == (25, 4)
        vals = dense_segment_values(bar, p0, p1, samples)
        sampled_min = vals.min(axis=1)
        # Never larger than any sampled value (up to rounding of h itself) ...
        assert np.all(seg <= sampled_min + _rounding_slack(sampled_min))
        # ... and the sampled minimum converges to it: for a quadratic q(s)
        # with curvature c the sampling error is at most c * (ds/2)^2.
        d = p1 - p0
        curvature = np.einsum("ni,kij,nj->nk", d, bar.E, d)
        bound = curvature * (0.5 / (samples - 1)) ** 2 + _rounding_slack(sampled_min)
        assert np.all(sampled_min - seg <= bound)


def test_ellipse_segment_minimum_includes_end_points_exactly() -> None:
    rng = np.random.default_rng(9)
    bar = random_ellipses(rng, 5)
    p0 = rng.uniform(-6.0, 6.0, size=(100, 2))
    p1 = rng.uniform(-6.0, 6.0, size=(100, 2))
    seg = bar.segment_minimum(p0, p1)
    # Bit-exact: the gate relies on a safe segment having safe end points.
    assert np.all(seg <= bar.compute_barrier(p0))
    assert np.all(seg <= bar.compute_barrier(p1))


def test_ellipse_segment_minimum_of_degenerate_segment_is_point_value() -> None:
    rng = np.random.default_rng(10)
    bar = random_ellipses(rng, 3)
    p = rng.uniform(-6.0, 6.0, size=(20, 2))
    np.testing.assert_array_equal(bar.segment_minimum(p, p), bar.compute_barrier(p))


def test_ellipse_segment_minimum_through_centre_is_minus_one() -> None:
    bar = EllipseBarrier([[1.0, 2.0]], [[2.0, 0.5]], [0.7])
    p0 = np.array([[-5.0, -3.0]])
    p1 = 2.0 * bar.centers - p0  # the centre is the midpoint
    np.testing.assert_allclose(bar.segment_minimum(p0, p1), [[-1.0]], atol=1e-12)


def test_ellipse_segment_minimum_of_tangent_segment_is_zero() -> None:
    # Unit circle, vertical segment x = 1 touching it at (1, 0): the end
    # points are safe but the segment is not.
    bar = EllipseBarrier([[0.0, 0.0]], [[1.0, 1.0]], [0.0])
    p0, p1 = np.array([[1.0, -1.0]]), np.array([[1.0, 1.0]])
    assert np.all(bar.compute_barrier(np.vstack([p0, p1])) > 0.0)
    np.testing.assert_allclose(bar.segment_minimum(p0, p1), [[0.0]], atol=1e-15)
    assert not BarrierSet([bar]).segment_is_safe(p0, p1)[0]


def test_half_plane_segment_minimum_matches_dense_sampling() -> None:
    rng = np.random.default_rng(11)
    for _ in range(10):
        bar = random_half_planes(rng, 4)
        p0 = rng.uniform(-6.0, 6.0, size=(20, 2))
        p1 = rng.uniform(-6.0, 6.0, size=(20, 2))
        seg = bar.segment_minimum(p0, p1)
        sampled = dense_segment_values(bar, p0, p1, 501).min(axis=1)
        assert np.all(seg <= sampled + _rounding_slack(sampled))
        np.testing.assert_allclose(seg, sampled, atol=1e-9)


# --------------------------------------------------------------------------- stacking


def test_barrier_set_stacks_in_order() -> None:
    rng = np.random.default_rng(12)
    ell = random_ellipses(rng, 3)
    hp = random_half_planes(rng, 4)
    ell2 = random_ellipses(rng, 2)
    empty = EllipseBarrier(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
    bs = BarrierSet([ell, empty, hp, ell2])
    assert bs.num_barriers == 9
    assert len(bs.barriers) == 3  # the empty batch is dropped
    np.testing.assert_array_equal(bs.strict_mask, [True] * 3 + [False] * 4 + [True] * 2)
    p0 = rng.uniform(-6.0, 6.0, size=(10, 2))
    p1 = rng.uniform(-6.0, 6.0, size=(10, 2))
    parts = (ell, hp, ell2)
    np.testing.assert_array_equal(bs.compute_barrier(p0), np.concatenate([b.compute_barrier(p0) for b in parts], 1))
    np.testing.assert_array_equal(bs.compute_gradient(p0), np.concatenate([b.compute_gradient(p0) for b in parts], 1))
    np.testing.assert_array_equal(bs.compute_hessian(p0), np.concatenate([b.compute_hessian(p0) for b in parts], 1))
    np.testing.assert_array_equal(
        bs.segment_minimum(p0, p1), np.concatenate([b.segment_minimum(p0, p1) for b in parts], 1)
    )
    np.testing.assert_array_equal(bs.min_value(p0), bs.compute_barrier(p0).min(axis=1))


def test_empty_barrier_set() -> None:
    bs = BarrierSet([])
    p = np.zeros((3, 2))
    assert bs.num_barriers == 0
    assert bs.compute_barrier(p).shape == (3, 0)
    assert bs.compute_gradient(p).shape == (3, 0, 2)
    assert bs.compute_hessian(p).shape == (3, 0, 2, 2)
    assert np.all(bs.is_safe(p))
    assert np.all(bs.segment_is_safe(p, p + 1.0))
    assert np.all(np.isinf(bs.min_value(p)))


def test_point_exactly_on_ellipse_is_unsafe() -> None:
    # Semi-axes 2 and 0.5 at angle 0: boundary points are exact in binary.
    bar = EllipseBarrier([[0.0, 0.0]], [[2.0, 0.5]], [0.0])
    bs = BarrierSet([bar])
    on = np.array([[2.0, 0.0], [-2.0, 0.0], [0.0, 0.5], [0.0, -0.5]])
    assert np.all(bar.compute_barrier(on) == 0.0)
    assert not np.any(bs.is_safe(on))
    # Degenerate segments at a boundary point are unsafe too.
    assert not np.any(bs.segment_is_safe(on, on))
    # One ulp outside along the axis is outside (h > 0) but within the strict
    # floor, where another evaluation could put it on the boundary: unsafe.
    ulp_out = np.array([[np.nextafter(2.0, 3.0), 0.0], [0.0, np.nextafter(0.5, 1.0)]])
    assert np.all(bar.compute_barrier(ulp_out) > 0.0)
    assert np.all(bar.compute_barrier(ulp_out) <= STRICT_FLOOR)
    assert not np.any(bs.is_safe(ulp_out))
    assert not np.any(bs.segment_is_safe(ulp_out, ulp_out))
    # Just beyond the floor is safe: h = (x / 2)^2 - 1 > 1e-9 at x = 2 (1 + 1e-9).
    out = np.array([[2.0 * (1.0 + 1e-9), 0.0], [0.0, -0.5 * (1.0 + 1e-9)]])
    assert np.all(bar.compute_barrier(out) > STRICT_FLOOR)
    assert np.all(bs.is_safe(out))
    assert np.all(bs.segment_is_safe(out, out))


def test_point_exactly_on_bound_is_safe() -> None:
    box = HalfPlaneBarrier.from_box([[0.0, 1.0], [0.0, 2.0]])
    bs = BarrierSet([box])
    on = np.array([[1.0, 0.5], [0.0, 0.5], [0.5, 0.0], [0.5, 2.0], [0.0, 0.0], [1.0, 2.0]])
    assert np.all(box.compute_barrier(on).min(axis=1) == 0.0)
    assert np.all(bs.is_safe(on))
    # A segment along an edge is safe; one ulp beyond is not.
    assert bs.segment_is_safe(on[[0]], on[[5]])[0]
    beyond = np.array([[np.nextafter(1.0, 2.0), 0.5], [0.5, np.nextafter(0.0, -1.0)]])
    assert not np.any(bs.is_safe(beyond))
    assert not bs.segment_is_safe(on[[0]], beyond[[0]])[0]


def test_strictness_per_barrier_in_a_mixed_set() -> None:
    # A point on the box edge and on the circle at once is unsafe (the
    # circle is strict), a point only on the box edge is safe.
    circle = EllipseBarrier([[0.0, 0.0]], [[1.0, 1.0]], [0.0])
    box = HalfPlaneBarrier.from_box([[-1.0, 4.0], [-4.0, 4.0]])
    bs = BarrierSet([circle, box])
    assert not bs.is_safe([[-1.0, 0.0]])[0]
    assert bs.is_safe([[-1.0, 3.0]])[0]


@pytest.mark.parametrize(
    ("centers", "semi", "angles"),
    [
        ([[0.0, 0.0]], [[0.0, 1.0]], [0.0]),
        ([[0.0, 0.0]], [[-1.0, 1.0]], [0.0]),
        ([[0.0, 0.0]], [[np.inf, 1.0]], [0.0]),
        ([[0.0, 0.0], [1.0, 1.0]], [[1.0, 1.0]], [0.0]),
    ],
)
def test_ellipse_rejects_bad_parameters(centers: list, semi: list, angles: list) -> None:
    with pytest.raises(ValueError):
        EllipseBarrier(centers, semi, angles)


def test_points_of_wrong_shape_are_rejected() -> None:
    bar = EllipseBarrier([[0.0, 0.0]], [[1.0, 1.0]], [0.0])
    with pytest.raises(ValueError):
        bar.compute_barrier(np.zeros((3, 3)))


# --------------------------------------------------------------------------- gate fast path


def _near_tangent_segments(bar: EllipseBarrier, rng: np.random.Generator, n: int) -> tuple[FloatArray, FloatArray]:
    """Segments tangent to random ellipses, shifted by -1e-9 .. 1e-9 relative (both sides of the boundary)."""
    k = rng.integers(bar.num_barriers, size=n)
    phi = rng.uniform(-np.pi, np.pi, size=n)
    a, b = bar.semi_axes[k, 0], bar.semi_axes[k, 1]
    # Tangent point and tangent direction in the ellipse frame, pushed along the normal.
    scale = 1.0 + rng.choice([-1.0, 1.0], size=n) * 10.0 ** rng.uniform(-15.0, -9.0, size=n)
    tx, ty = a * np.cos(phi) * scale, b * np.sin(phi) * scale
    dx, dy = -a * np.sin(phi), b * np.cos(phi)
    half = rng.uniform(0.01, 2.0, size=n)
    c, s = np.cos(bar.angles[k]), np.sin(bar.angles[k])

    def world(x: FloatArray, y: FloatArray) -> FloatArray:
        return bar.centers[k] + np.stack([c * x - s * y, s * x + c * y], axis=1)

    return world(tx - half * dx, ty - half * dy), world(tx + half * dx, ty + half * dy)


def test_segment_check_agrees_with_segment_is_safe() -> None:
    rng = np.random.default_rng(13)
    for _ in range(10):
        ell = random_ellipses(rng, 5)
        bs = BarrierSet([ell, HalfPlaneBarrier.from_box([[-6.0, 6.0], [-6.0, 6.0]])])
        p0 = rng.uniform(-7.0, 7.0, size=(300, 2))
        p1 = p0 + rng.normal(scale=rng.choice([0.05, 1.0, 4.0]), size=(300, 2))
        t0, t1 = _near_tangent_segments(ell, rng, 300)
        p0, p1 = np.vstack([p0, t0, t1]), np.vstack([p1, t1, t1])  # also degenerate segments
        ok, h1 = bs.segment_check(p0, p1, bs.compute_barrier(p0))
        np.testing.assert_array_equal(h1, bs.compute_barrier(p1))
        np.testing.assert_array_equal(ok, bs.segment_is_safe(p0, p1))
        assert 0.05 < ok.mean() < 0.95


def test_segment_interior_minimum_completes_end_point_values() -> None:
    rng = np.random.default_rng(14)
    bar = random_ellipses(rng, 4)
    p0 = rng.uniform(-6.0, 6.0, size=(200, 2))
    p1 = rng.uniform(-6.0, 6.0, size=(200, 2))
    inner = bar.segment_interior_minimum(p0, p1)
    combined = np.minimum(np.minimum(bar.compute_barrier(p0), bar.compute_barrier(p1)), inner)
    np.testing.assert_allclose(combined, bar.segment_minimum(p0, p1), rtol=0, atol=1e-12)
    hp = random_half_planes(rng, 3)
    inner_hp = hp.segment_interior_minimum(p0, p1)
    combined_hp = np.minimum(np.minimum(hp.compute_barrier(p0), hp.compute_barrier(p1)), inner_hp)
    np.testing.assert_array_equal(combined_hp, hp.segment_minimum(p0, p1))


# --------------------------------------------------------------------------- tube around a chord


@pytest.mark.parametrize("kind", ["ellipses", "circles", "half-planes"])
def test_tube_lower_bound_holds_on_every_point_of_the_tube(kind: str) -> None:
    """h at any point within ``deviation`` of the segment is at least the bound."""
    rng = np.random.default_rng(15)
    for _ in range(10):
        bar = random_half_planes(rng, 4) if kind == "half-planes" else random_ellipses(rng, 4, circles=kind == "circles")
        n = 60
        p0 = rng.uniform(-6.0, 6.0, size=(n, 2))
        p1 = p0 + rng.normal(scale=rng.choice([0.05, 0.5, 3.0]), size=(n, 2))
        dev = 10.0 ** rng.uniform(-6.0, -1.0, size=n)
        seg = bar.segment_minimum(p0, p1)
        bound = bar.tube_lower_bound(p0, p1, seg, dev)
        assert bound.shape == seg.shape
        assert np.all(bound <= seg)
        # Dense samples of each tube: along the segment, then offset by up to dev.
        m = 400
        s = rng.uniform(0.0, 1.0, size=(n, m))
        r = dev[:, None] * np.sqrt(rng.uniform(0.0, 1.0, size=(n, m)))
        r[:, :50] = dev[:, None]  # the tube's rim too
        phi = rng.uniform(-np.pi, np.pi, size=(n, m))
        pts = p0[:, None, :] + s[..., None] * (p1 - p0)[:, None, :]
        pts = pts + r[..., None] * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        vals = bar.compute_barrier(pts.reshape(-1, 2)).reshape(n, m, -1).min(axis=1)
        assert np.all(vals >= bound - _rounding_slack(bound))
        # Zero deviation is the chord alone.
        np.testing.assert_array_equal(bar.tube_lower_bound(p0, p1, seg, np.zeros(n)), seg)


def test_ellipse_lambda_max_is_largest_eigenvalue() -> None:
    rng = np.random.default_rng(16)
    bar = random_ellipses(rng, 6)
    expected = np.linalg.eigvalsh(bar.E).max(axis=1)
    np.testing.assert_allclose(bar.lambda_max, expected, rtol=1e-12)
    np.testing.assert_allclose(bar.lambda_max, 1.0 / bar.semi_axes.min(axis=1) ** 2, rtol=1e-12)


def test_segment_check_with_tube_is_stricter_and_sound() -> None:
    rng = np.random.default_rng(17)
    ell = random_ellipses(rng, 5)
    bs = BarrierSet([ell, HalfPlaneBarrier.from_box([[-6.0, 6.0], [-6.0, 6.0]])])
    t0, t1 = _near_tangent_segments(ell, rng, 300)
    p0 = np.vstack([t0, rng.uniform(-6.0, 6.0, size=(300, 2))])
    p1 = np.vstack([t1, p0[300:] + rng.normal(scale=0.3, size=(300, 2))])
    h0 = bs.compute_barrier(p0)
    dev = 10.0 ** rng.uniform(-6.0, -2.0, size=600)
    chord_ok, _ = bs.segment_check(p0, p1, h0)
    tube_ok, h1 = bs.segment_check(p0, p1, h0, dev)
    np.testing.assert_array_equal(h1, bs.compute_barrier(p1))
    assert np.all(chord_ok[tube_ok])  # the tube test implies the chord test
    assert (chord_ok & ~tube_ok).any()  # and is strictly stronger somewhere
    assert tube_ok.any()
    # Sound: points of an accepted tube are safe.
    rows = np.flatnonzero(tube_ok)
    s = rng.uniform(0.0, 1.0, size=(len(rows), 100))
    phi = rng.uniform(-np.pi, np.pi, size=(len(rows), 100))
    pts = p0[rows, None, :] + s[..., None] * (p1 - p0)[rows, None, :]
    pts = pts + dev[rows, None, None] * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    assert np.all(bs.is_safe(pts.reshape(-1, 2)))


# --------------------------------------------------------------------------- stacked terms


def test_gradient_terms_are_the_stacked_gradients_and_their_norms() -> None:
    rng = np.random.default_rng(18)
    bs = BarrierSet([random_ellipses(rng, 5), HalfPlaneBarrier.from_box([[-6.0, 6.0], [-6.0, 6.0]]),
                     random_ellipses(rng, 2, circles=True)])
    p = rng.uniform(-7.0, 7.0, size=(50, 2))
    g = bs.compute_gradient(p)
    terms = bs.gradient_terms(p)
    np.testing.assert_array_equal(terms.grad, g)
    np.testing.assert_array_equal(terms.norm, np.sqrt(g[:, :, 0] ** 2 + g[:, :, 1] ** 2))
    np.testing.assert_array_equal(bs.hessian_terms(p), bs.compute_hessian(p))


def test_segment_check_without_a_tube_is_segment_is_safe() -> None:
    rng = np.random.default_rng(19)
    for _ in range(5):
        ell = random_ellipses(rng, 5)
        bs = BarrierSet([ell, HalfPlaneBarrier.from_box([[-6.0, 6.0], [-6.0, 6.0]])])
        t0, t1 = _near_tangent_segments(ell, rng, 200)
        p0 = np.vstack([t0, rng.uniform(-7.0, 7.0, size=(200, 2))])
        p1 = np.vstack([t1, p0[200:] + rng.normal(scale=0.3, size=(200, 2))])
        ok, h1 = bs.segment_check(p0, p1, bs.compute_barrier(p0))
        np.testing.assert_array_equal(h1, bs.compute_barrier(p1))
        np.testing.assert_array_equal(ok, bs.segment_is_safe(p0, p1))
        assert 0 < ok.sum() < 400
