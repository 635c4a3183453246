"""The work after planning scales: clearance, verifier and barrier minimum with culling (issue 22 bad #2).

Each culled computation is compared with the plain all-pairs computation
it replaces (copied here as the oracle), and the culling itself is shown
to skip far obstacles.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cbf_ompl.app import clearance as clr
from cbf_ompl.app import metrics, verify
from cbf_ompl.app.plan import dense_polyline
from cbf_ompl.geometry.shapes.ellipse import Ellipse
from cbf_ompl.geometry.scene import Scene


def _oracle_point_distance(q: np.ndarray, ob: Ellipse) -> np.ndarray:
    return metrics.ellipse_distance(q, ob.center, ob.semi_axes, float(ob.angle_deg))


def _ternary(p0: np.ndarray, p1: np.ndarray, ob: Ellipse) -> float:
    lo, hi = 0.0, 1.0
    for _ in range(60):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        d1, d2 = _oracle_point_distance(np.stack([p0 + m1 * (p1 - p0), p0 + m2 * (p1 - p0)]), ob)
        hi, lo = (m2, lo) if d1 <= d2 else (hi, m1)
    return float(_oracle_point_distance((p0 + 0.5 * (lo + hi) * (p1 - p0))[None], ob)[0])


def _oracle_clearance(xy: np.ndarray, obstacles: list[Ellipse]) -> float:
    """Every obstacle: 2 mm samples, then a ternary search on the segments around the closest sample."""
    best = math.inf
    dense = dense_polyline(xy, 0.002)
    s_dense = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(dense, axis=0).T))])
    s_vert = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    for ob in obstacles:
        d = _oracle_point_distance(dense, ob)
        i = int(np.argmin(d))
        best = min(best, float(d[i]))
        if len(xy) >= 2:
            k = int(np.clip(np.searchsorted(s_vert, s_dense[i], side="right") - 1, 0, len(xy) - 2))
            for j in {max(k - 1, 0), k, min(k + 1, len(xy) - 2)}:
                best = min(best, _ternary(xy[j], xy[j + 1], ob))
    return best


def _random_obstacles(rng: np.random.Generator, k: int, extent: float = 10.0) -> list[Ellipse]:
    obs = []
    for _ in range(k):
        a = float(rng.uniform(0.05, 1.2))
        b = a if rng.random() < 0.4 else float(rng.uniform(0.05, 1.2))
        kind = "circle" if a == b else "ellipse"
        c = (float(rng.uniform(0, extent)), float(rng.uniform(0, extent)))
        if kind == "circle":
            obs.append(Ellipse(kind="circle", center=c, semi_axes=(a, a), angle_deg=0.0))
        else:
            obs.append(Ellipse(kind="ellipse", center=c, semi_axes=(a, b), angle_deg=float(rng.uniform(-180, 180))))
    return obs


@pytest.mark.parametrize("seed", range(10))
def test_clearance_is_the_all_pairs_minimum(seed: int) -> None:
    rng = np.random.default_rng(seed)
    obs = _random_obstacles(rng, int(rng.integers(1, 12)))
    n = int(rng.integers(2, 40))
    step = 0.6 if seed % 2 else 0.05
    xy = np.cumsum(rng.normal(0.0, step, (n, 2)), axis=0) + rng.uniform(2, 8, 2)
    got = clr.polyline_clearance(xy, clr.ObstacleArrays(obs))
    want = _oracle_clearance(xy, obs)
    assert got == pytest.approx(want, abs=1e-9)


def test_clearance_of_one_point_and_of_a_segment_through_an_obstacle() -> None:
    obs = [Ellipse(kind="ellipse", center=(0.0, 0.0), semi_axes=(2.0, 1.0), angle_deg=30.0)]
    arrays = clr.ObstacleArrays(obs)
    assert clr.polyline_clearance(np.array([[5.0, 0.0]]), arrays) == pytest.approx(
        float(_oracle_point_distance(np.array([[5.0, 0.0]]), obs[0])[0]), abs=1e-12
    )
    assert clr.polyline_clearance(np.array([[-5.0, 0.0], [5.0, 0.0]]), arrays) == pytest.approx(0.0, abs=1e-12)
    # The minimum lies inside a long segment, far from both ends.
    got = clr.polyline_clearance(np.array([[-5.0, 3.0], [5.0, 3.0]]), arrays)
    assert got == pytest.approx(_oracle_clearance(np.array([[-5.0, 3.0], [5.0, 3.0]]), obs), abs=1e-9)
    assert got < 2.0


def _big_scene(k: int, seed: int = 3) -> Scene:
    rng = np.random.default_rng(seed)
    obs = []
    while len(obs) < k:
        c = rng.uniform(0.0, 60.0, 2)
        if np.hypot(*(c - 1.0)) < 2.0 or np.hypot(*(c - 59.0)) < 2.0:
            continue
        kind = "circle" if rng.random() < 0.7 else "ellipse"
        a = float(rng.uniform(0.05, 0.3))
        b = a if kind == "circle" else float(rng.uniform(0.05, 0.3))
        obs.append(Ellipse(kind=kind, center=(float(c[0]), float(c[1])), semi_axes=(a, b),
                            angle_deg=0.0 if kind == "circle" else float(rng.uniform(0, 180))))
    return Scene(bounds=((0.0, 60.0), (0.0, 60.0)), obstacles=tuple(obs), robot_radius=0.1,
                 start=(1.0, 1.0), goal=(59.0, 59.0), goal_radius=1.0)


def _path(n: int = 400) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    return np.stack([1.0 + 58.0 * t, 1.0 + 58.0 * t + 6.0 * np.sin(9.0 * t)], axis=1)


def test_min_barrier_equals_the_plain_minimum_bit_for_bit() -> None:
    scene = _big_scene(3000)
    pts = dense_polyline(_path(), 0.01)
    pts = np.vstack([pts, [[np.nan, 1.0]], np.random.default_rng(1).uniform(-5, 65, (500, 2))])
    got = scene.min_barrier(pts)
    want = scene.barriers().min_value(pts)
    assert np.array_equal(got, want, equal_nan=True)


def _oracle_verify_clearance(points: np.ndarray, scene: Scene) -> np.ndarray:
    """The verifier's per-point value over every obstacle, without culling: exact distance minus the robot radius."""
    (x_lo, x_hi), (y_lo, y_hi) = scene.bounds
    x, y = points[:, 0], points[:, 1]
    out = np.minimum.reduce([x - x_lo, x_hi - x, y - y_lo, y_hi - y]) + 1e-12
    # The shape's own distance, as the verifier asks it: this checks the culling, not the distance.
    for ob in scene.obstacles:
        out = np.minimum(out, ob.distance(points) - scene.robot_radius)
    return out


def test_verifier_culling_keeps_signs_and_minimum() -> None:
    scene = _big_scene(2000)
    rng = np.random.default_rng(5)
    # Path points, and points scattered over the scene (many inside obstacles). 8 chunks of the
    # path at 3 mm (tight chunks, where the culling cuts most) and 4 scattered ones: the oracle
    # below asks every obstacle about every point, so the points are its cost (was the whole
    # path, 37,000 points; seen failing with the chunk radius left out of the culling bound).
    pts = np.vstack([dense_polyline(_path(), 0.003)[: 8 * verify._CHUNK], rng.uniform(0.0, 60.0, (4 * verify._CHUNK, 2))])
    got = verify._clearance(pts, scene)
    want = _oracle_verify_clearance(pts, scene)
    assert np.array_equal(got > 0.0, want > 0.0)
    assert float(got.min()) == float(want.min())
    assert np.all(got >= want)


def test_the_culling_skips_far_obstacles() -> None:
    scene = _big_scene(5000)
    pts = dense_polyline(_path(), 0.001)[:256]
    cand = verify._chunk_candidates(pts, tuple(scene.obstacles), scene.robot_radius)
    assert cand.shape == (5000, 1)
    assert 0 < int(cand.sum()) < 50  # of 5000
    arrays = clr.ObstacleArrays(scene.obstacles)
    ci, _ = clr._chunk_pairs(_path(), arrays)
    assert len(ci) < 0.05 * len(arrays) * (len(_path()) // clr.CHUNK + 1)


def test_metrics_clearance_agrees_with_the_oracle_on_a_culled_scene() -> None:
    # Enough obstacles that most chunk pairs are culled, few enough for the slow oracle.
    scene = _big_scene(120)
    xy = _path(60)
    got = metrics.clearance(xy, scene)
    assert got == pytest.approx(_oracle_clearance(xy, list(scene.obstacles)) - 0.1, abs=1e-9)
