"""The numpy math in time (geometry/timed.py, geometry/barriers/timed_set.py) against the static code and brute force."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl.geometry import timed
from cbf_ompl.geometry.barriers import STRICT_FLOOR
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.geometry.scene import Scene

from moving_helpers import PACING_CIRCLE, RISING_CIRCLE, STATIC_CIRCLE, corridor

BASE2 = corridor(
    RISING_CIRCLE,
    PACING_CIRCLE,
    STATIC_CIRCLE,
    {"kind": "ellipse", "center": [6, 4], "semi_axes": [0.8, 0.3], "angle_deg": 30, "velocity": [-0.4, -0.2]},
    {"kind": "box", "center": [8, 1], "size": [0.6, 1.0], "angle_deg": 20, "path": [[1, 8, 1], [3, 7, 2], [6, 8.5, 3]]},
)

BASE3 = {
    "bounds": [[0, 8], [0, 6], [0, 4]],
    "start": [0.5, 3, 2],
    "goal": [7.5, 3, 2],
    "goal_radius": 0.4,
    "robot_radius": 0.15,
    "obstacles": [
        {"kind": "sphere", "center": [4, 1, 2], "radius": 0.6, "velocity": [0, 0.6, 0]},
        {"kind": "ellipsoid", "center": [2.5, 4.5, 2], "semi_axes": [0.7, 0.4, 0.5], "rpy_deg": [10, 20, 30],
         "path": [[0, 2.5, 4.5, 2], [2, 3, 3, 1.5], [5, 2, 4, 3]]},
        {"kind": "box", "center": [6, 3, 1], "size": [0.5, 0.8, 0.6], "velocity": [-0.3, 0.1, 0.2]},
        {"kind": "cylinder", "center": [5, 4.5, 2], "radius": 0.3, "length": 1.5, "velocity": [0, -0.4, 0]},
        {"kind": "sphere", "center": [1.5, 1.5, 1], "radius": 0.4},
    ],
}


def moving(dim: int = 2) -> Scene:
    return Scene.from_dict(copy.deepcopy(BASE2 if dim == 2 else BASE3))


def standing(data: dict) -> dict:
    """The same obstacles at rest (velocity and path dropped, the path's place at t = 0 kept)."""
    out = copy.deepcopy(data)
    scene = Scene.from_dict(copy.deepcopy(data))
    for entry, ob in zip(out["obstacles"], scene.obstacles, strict=True):
        entry.pop("velocity", None)
        entry.pop("path", None)
        entry["center"] = list(ob.center)
    return out


def rng_points(scene: Scene, n: int, rng: np.random.Generator) -> np.ndarray:
    b = np.asarray(scene.bounds)
    return rng.uniform(b[:, 0] - 0.2, b[:, 1] + 0.2, size=(n, scene.dim))


# ------------------------------------------------------------ static agreement


@pytest.mark.parametrize("name", ["clutter", "ellipses", "maze", "columns3d", "shelves3d"])
def test_static_scene_agrees_with_is_free_and_segment_free(name: str) -> None:
    scene = load_scene(name)
    rng = np.random.default_rng(3)
    p0 = rng_points(scene, 400, rng)
    p1 = p0 + rng.normal(scale=0.8, size=p0.shape)
    t0 = rng.uniform(0, 20, 400)
    np.testing.assert_array_equal(timed.point_free_at(scene, p0, t0), scene.is_free(p0))
    np.testing.assert_array_equal(timed.segment_free_at(scene, p0, t0, p1, t0 + 1.0), scene.segment_free(p0, p1))
    np.testing.assert_array_equal(timed.min_clearance_at(scene, p0, t0), scene.barriers().min_value(p0))
    assert not timed.timed_barriers(scene).is_moving


@pytest.mark.parametrize("dim", [2, 3])
def test_standing_motion_is_the_static_scene(dim: int) -> None:
    data = copy.deepcopy(BASE2 if dim == 2 else BASE3)
    for entry in data["obstacles"]:
        if "velocity" in entry:
            entry["velocity"] = [0.0] * dim
    scene = Scene.from_dict(data)
    assert scene.is_moving
    still = Scene.from_dict(standing(data))
    rng = np.random.default_rng(5)
    p0 = rng_points(scene, 500, rng)
    p1 = p0 + rng.normal(scale=0.6, size=p0.shape)
    t0 = np.zeros(500)  # paths hold their first place before their first knot: t = 0 here
    np.testing.assert_array_equal(timed.point_free_at(scene, p0, t0), still.is_free(p0))
    np.testing.assert_array_equal(timed.segment_free_at(scene, p0, t0, p1, t0), still.segment_free(p0, p1))


@pytest.mark.parametrize("dim", [2, 3])
def test_values_match_the_snapshot_at_the_time(dim: int) -> None:
    scene = moving(dim)
    rng = np.random.default_rng(7)
    for t in (0.0, 0.7, 2.0, 4.5, 9.0):
        p = rng_points(scene, 300, rng)
        snap = scene.snapshot(t)
        np.testing.assert_allclose(timed.barrier_values_at(scene, p, t), snap.barriers().compute_barrier(p),
                                   rtol=1e-9, atol=1e-9)
        h = snap.barriers().compute_barrier(p)
        clear = (np.abs(h[:, snap.barriers().strict_mask] - STRICT_FLOOR) > 1e-7).all(axis=1)
        np.testing.assert_array_equal(timed.point_free_at(scene, p, t)[clear], snap.is_free(p)[clear])


def test_column_motions_follow_the_scene_columns() -> None:
    scene = moving(2)
    motions = timed.column_motions(scene)
    assert len(motions) == scene.barriers().num_barriers
    # Ellipse family first (file obstacles 0, 1, 2, 3), then the box (4), then the bounds.
    assert [m is not None for m in motions] == [True, True, False, True, True, False, False, False, False]


def test_time_going_back_is_refused() -> None:
    scene = moving(2)
    with pytest.raises(ValueError, match="back in time"):
        timed.segment_free_at(scene, [1.0, 1.0], 2.0, [1.5, 1.0], 1.0)


def test_time_derivative_by_finite_differences() -> None:
    scene = moving(3)
    tb = timed.timed_barriers(scene)
    rng = np.random.default_rng(11)
    p = rng_points(scene, 200, rng)
    # Inside motion pieces (not at a knot): central differences of the value in time.
    t = rng.uniform(0.1, 1.9, 200)
    eps = 1e-6
    fd = (tb.compute_barrier_at(p, t + eps) - tb.compute_barrier_at(p, t - eps)) / (2 * eps)
    dhdt = tb.time_derivative_at(p, t)
    # Outside the obstacles (inside, the distance barriers are flat but keep a face normal for the rows).
    outside = tb.compute_barrier_at(p, t) > 0.0
    np.testing.assert_allclose(dhdt[outside], fd[outside], rtol=1e-5, atol=1e-5)
    static = [k for k, m in enumerate(timed.column_motions(scene)) if m is None]
    assert not dhdt[:, static].any()


# ------------------------------------------------------------ brute force


def brute_min(
    scene: Scene, p0: np.ndarray, t0: float, p1: np.ndarray, t1: float, m: int = 4001, m_dist: int = 301
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Dense samples of the step, linear in time as in space, with every knot time.

    Returns the barrier values, the exact distances to the bare shapes of
    ``scene.obstacles_at(tau)`` at ``m_dist`` of the samples, the largest
    spacing of the samples relative to any obstacle, and the gradient norms
    (per column, largest over the samples).
    """
    s = np.linspace(0.0, 1.0, m)
    if t1 > t0:
        knots = [k for mo in scene.motions if mo is not None for k in mo.knots_between(t0, t1)]
        s = np.unique(np.concatenate([s, (np.asarray(knots) - t0) / (t1 - t0)]))
    taus = t0 + s * (t1 - t0)
    pts = p0 + s[:, None] * (p1 - p0)
    h = timed.barrier_values_at(scene, pts, taus)
    pick = np.unique(np.linspace(0, len(s) - 1, m_dist).astype(int))
    # Each obstacle's exact distance where it is at each sample's time: its t = 0 shape from the translated points ...
    dist = np.full(len(pick), np.inf)
    for i, ob in enumerate(scene.obstacles):
        mo = scene.motion(i)
        q = pts[pick] - (0.0 if mo is None else mo.offset(taus[pick]))
        dist = np.minimum(dist, ob.distance(q))
    # ... which is the distance to scene.obstacles_at(tau) (spot-checked: one point at a time is slow).
    for j in (0, len(pick) // 2, len(pick) - 1):
        i = pick[j]
        at = min(float(ob.distance(pts[i : i + 1])[0]) for ob in scene.obstacles_at(float(taus[i])))
        assert at == pytest.approx(dist[j], abs=1e-9)
    speed = max(mo.max_speed() for mo in scene.motions if mo is not None)
    rel = (np.linalg.norm(p1 - p0) + speed * (t1 - t0)) / (m - 1)
    gnorm = timed.timed_barriers(scene).gradient_terms_at(pts, taus).norm.max(axis=0)
    return h, dist, rel, gnorm


@settings(max_examples=40, deadline=None)
@given(
    dim=st.sampled_from([2, 3]),
    seed=st.integers(0, 2**31 - 1),
    t0=st.floats(0.0, 7.0),
    dur=st.floats(0.0, 4.0),
)
def test_segment_minimum_against_dense_sampling(dim: int, seed: int, t0: float, dur: float) -> None:
    scene = moving(dim)
    rng = np.random.default_rng(seed)
    p0 = rng_points(scene, 1, rng)[0]
    p1 = p0 + rng.normal(scale=1.5, size=dim)
    t1 = t0 + dur
    exact = timed.segment_minimum_at(scene, p0, t0, p1, t1)[0]
    h, dist, spacing, gnorm = brute_min(scene, p0, t0, p1, t1)
    sampled = h.min(axis=0)
    # Every sample lies on the step: the exact minimum is not above any of them.
    assert np.all(exact <= sampled + 1e-9 * (1 + np.abs(sampled)))
    # And not far below the densest samples (h is Lipschitz in the relative point).
    tb = timed.timed_barriers(scene)
    assert np.all(exact >= sampled - 2.0 * gnorm * spacing - 1e-9)
    free = bool(timed.segment_free_at(scene, p0, t0, p1, t1)[0])
    if free:
        # The contain rule: a free step keeps the robot off every bare shape at every sampled time.
        assert dist.min() > scene.robot_radius
    if not (h[:, tb.strict_mask] > STRICT_FLOOR).all() or not (h[:, ~tb.strict_mask] >= 0).all():
        assert not free


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), t=st.floats(0.0, 12.0), dim=st.sampled_from([2, 3]))
def test_points_against_exact_distance(seed: int, t: float, dim: int) -> None:
    scene = moving(dim)
    rng = np.random.default_rng(seed)
    p = rng_points(scene, 64, rng)
    free = timed.point_free_at(scene, p, t)
    obs = scene.obstacles_at(t)
    dist = np.min([ob.distance(p) for ob in obs], axis=0)
    b = np.asarray(scene.bounds)
    inside = ((p >= b[:, 0]) & (p <= b[:, 1])).all(axis=1)
    # Free implies clear of every bare shape by more than the robot radius, and inside the bounds.
    assert np.all(dist[free] > scene.robot_radius)
    assert np.all(inside[free])


@settings(max_examples=30, deadline=None)
@given(
    dim=st.sampled_from([2, 3]),
    seed=st.integers(0, 2**31 - 1),
    t0=st.floats(0.0, 7.0),
    dur=st.floats(0.0, 3.0),
    dev=st.floats(0.0, 0.3),
)
def test_gate_in_time_against_the_tube(dim: int, seed: int, t0: float, dur: float, dev: float) -> None:
    """segment_check_at: without a deviation it is segment_is_safe_at; with one, every point within the deviation of
    the chord point at the same time is safe when the step is admitted."""
    scene = moving(dim)
    tb = timed.timed_barriers(scene)
    rng = np.random.default_rng(seed)
    p0 = rng_points(scene, 4, rng)
    p1 = p0 + rng.normal(scale=0.7, size=p0.shape)
    s0, s1 = np.full(4, t0), np.full(4, t0 + dur)
    h0 = tb.compute_barrier_at(p0, s0)
    ok, h1 = tb.segment_check_at(p0, s0, p1, s1, h0)
    np.testing.assert_array_equal(ok, tb.segment_is_safe_at(p0, s0, p1, s1))
    np.testing.assert_array_equal(h1, tb.compute_barrier_at(p1, s1))
    deviation = np.full(4, dev)
    ok_tube, _ = tb.segment_check_at(p0, s0, p1, s1, h0, deviation)
    assert not np.any(ok_tube & ~ok)
    for i in np.flatnonzero(ok_tube):
        s = rng.uniform(0.0, 1.0, 400)
        e = rng.normal(size=(400, dim))
        e *= (dev * rng.uniform(0.0, 1.0, 400) ** (1.0 / dim) / np.linalg.norm(e, axis=1))[:, None]
        pts = p0[i] + s[:, None] * (p1[i] - p0[i]) + e
        assert tb.is_safe_at(pts, t0 + s * dur).all()
