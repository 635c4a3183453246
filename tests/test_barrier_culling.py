"""The native core drops a barrier for a run only where it provably plays no part.

A barrier dropped for a run from ``p0`` with reach ``R`` must satisfy, at every
point of the disc ``B(p0, R)``, ``h > 0`` (so nothing the run does can
violate it) and ``c_h (h - margin) > c_g |grad h|`` (so its row is inactive
for every admissible input): ``c_h = alpha1``, ``c_g = S`` (the reference
point's speed bound) for the first-order robots, ``c_h = alpha1 alpha2``,
``c_g = sqrt(2) a_max + (alpha1 + alpha2) sqrt(2) v_max`` for the double
integrator's HOCBF row. Checked by dense sampling of the disc over random
scenes, independently of the core's closed-form test.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl import ExactSteering, make_robot
from cbf_ompl.geometry.barriers import BarrierSet, HalfPlaneBarrier
from cbf_ompl.geometry.shapes.ellipse import EllipseBarrier
from cbf_ompl.native._core import _testing
from cbf_ompl.steering import ClassKGains


def _expected_constants(robot_name: str, alpha1: float, alpha2: float) -> tuple[float, float]:
    robot = make_robot(robot_name)
    if robot_name == "unicycle":
        return alpha1, max(robot.v_max, -robot.v_min)
    if robot_name == "single-integrator":
        return alpha1, math.sqrt(2.0) * robot.v_max
    return alpha1 * alpha2, math.sqrt(2.0) * robot.a_max + (alpha1 + alpha2) * math.sqrt(2.0) * robot.v_max


def _disc_points(x: float, y: float, R: float, n: int = 4000) -> np.ndarray:
    rng = np.random.default_rng(0)
    r = R * np.sqrt(rng.random(n))
    a = rng.uniform(-math.pi, math.pi, n)
    ring = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    pts = np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])
    edge = np.column_stack([x + R * np.cos(ring), y + R * np.sin(ring)])
    return np.vstack([pts, edge, [[x, y]]])


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-8, 8), st.floats(-8, 8), st.floats(0.2, 2.5), st.floats(0.2, 2.5), st.floats(-math.pi, math.pi)
        ),
        min_size=1,
        max_size=6,
    ),
    st.floats(-6, 6),
    st.floats(-6, 6),
    st.floats(0.05, 4.0),
    st.floats(0.2, 1.0),
    st.floats(0.2, 2.0),
    st.floats(0.0, 0.3),
    st.sampled_from(["unicycle", "single-integrator", "double-integrator"]),
)
def test_culled_barriers_are_positive_and_inactive_on_the_whole_disc(
    ellipses: list[tuple[float, float, float, float, float]],
    x: float,
    y: float,
    R: float,
    alpha1: float,
    alpha2: float,
    margin: float,
    robot_name: str,
) -> None:
    robot = make_robot(robot_name)
    centers = [(e[0], e[1]) for e in ellipses]
    axes = [(e[2], e[3]) for e in ellipses]
    angles = [e[4] for e in ellipses]
    ell = EllipseBarrier(centers, axes, angles)
    planes = HalfPlaneBarrier.from_box([[-10.0, 10.0], [-10.0, 10.0]])
    barriers = BarrierSet([ell, planes])
    core = ExactSteering(robot, barriers, gains=ClassKGains(alpha1, alpha2), margin=margin).core
    assert core is not None
    on, c_h, c_g = core.cull_constants
    want_h, want_g = _expected_constants(robot_name, alpha1, alpha2)
    assert on and math.isclose(c_h, want_h, rel_tol=1e-12) and math.isclose(c_g, want_g, rel_tol=1e-12)
    kept_by_slot = _testing.kept_barriers(core, (x, y), R)
    kept, kept_planes = kept_by_slot["ellipse"], kept_by_slot["half_plane"]
    pts = _disc_points(x, y, R)
    h = ell.compute_barrier(pts)
    g = np.linalg.norm(ell.compute_gradient(pts), axis=2)
    for k in range(len(ellipses)):
        if k in kept:
            continue
        assert np.all(h[:, k] > 0.0)
        assert np.all(c_h * (h[:, k] - margin) > g[:, k] * c_g)
    hp = planes.compute_barrier(pts)
    for j in range(4):
        if j in kept_planes:
            continue
        norm = float(np.linalg.norm(planes.normals[j]))
        assert np.all(hp[:, j] > 0.0)
        assert np.all(c_h * (hp[:, j] - margin) > norm * c_g)


def test_culling_drops_far_barriers_and_keeps_near_ones() -> None:
    """The test is not vacuous: far obstacles go, the one in reach stays."""
    robot = make_robot("unicycle")
    ell = EllipseBarrier([[0.0, 0.0], [30.0, 0.0]], [[1.0, 1.0], [1.0, 1.0]], [0.0, 0.0])
    barriers = BarrierSet([ell, HalfPlaneBarrier.from_box([[-50.0, 50.0], [-50.0, 50.0]])])
    core = ExactSteering(robot, barriers).core
    assert core is not None
    def kept(reach: float) -> tuple[list[int], list[int]]:
        by_slot = _testing.kept_barriers(core, (2.0, 0.0), reach)
        return by_slot["ellipse"], by_slot["half_plane"]

    assert kept(1.5) == ([0], [])
    assert kept(math.inf) == ([0, 1], [0, 1, 2, 3])
    assert kept(-1.0) == ([0, 1], [0, 1, 2, 3])  # no disc: nothing is dropped


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(["unicycle", "single-integrator", "double-integrator"]), st.integers(0, 2**31 - 1))
def test_far_obstacles_change_no_trajectory(robot_name: str, seed: int) -> None:
    """Culled barriers play no part: adding 400 far obstacles leaves every core trajectory bit for bit the same."""
    robot = make_robot(robot_name)
    rng = np.random.default_rng(seed)
    near = EllipseBarrier([[1.5, 0.3]], [[0.6, 0.4]], [0.3])
    far_c = rng.uniform(40.0, 90.0, (400, 2)) * rng.choice([-1.0, 1.0], (400, 2))
    far = EllipseBarrier(far_c, np.full((400, 2), 0.5), np.zeros(400))
    box = HalfPlaneBarrier.from_box([[-100.0, 100.0], [-100.0, 100.0]])
    n = robot.state_dim
    starts = np.zeros((6, n))
    targets = np.zeros((6, n))
    targets[:, :2] = rng.uniform([2.5, -1.5], [3.5, 1.5], (6, 2))
    for barriers_pair in [(BarrierSet([near, box]), BarrierSet([near, far, box]))]:
        a = ExactSteering(robot, barriers_pair[0], max_steps=150).steer(starts, targets)
        b = ExactSteering(robot, barriers_pair[1], max_steps=150).steer(starts, targets)
        np.testing.assert_array_equal(a.status, b.status)
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.inputs, b.inputs)


def _random_scene(rng: np.random.Generator, n: int) -> BarrierSet:
    """Ellipses of sizes over four decades (some spanning the field, a cluster of equal ones) and random half-planes."""
    centers = np.vstack([rng.uniform(-50.0, 50.0, (n, 2)), rng.normal(10.0, 0.5, (n // 4 + 1, 2))])
    m = len(centers)
    axes = 10.0 ** rng.uniform(-2.0, 1.5, (m, 2))
    axes[: max(1, m // 50)] *= 30.0  # a few huge ones: levels of their own
    axes[n:] = 0.3  # the cluster: many shapes in the same cells
    ell = EllipseBarrier(centers, axes, rng.uniform(-math.pi, math.pi, m))
    a = rng.uniform(-math.pi, math.pi, 6)
    normals = np.column_stack([np.cos(a), np.sin(a)]) * rng.uniform(0.5, 2.0, (6, 1))
    planes = HalfPlaneBarrier(normals, rng.uniform(20.0, 80.0, 6))
    return BarrierSet([ell, planes])


_REACHES = (0.0, 1e-12, 0.05, 0.5, 2.0, 7.0, 30.0, 1e3, 1e300, math.inf, -1.0, math.nan)


@settings(max_examples=30, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.integers(1, 400),
    st.sampled_from(["unicycle", "single-integrator", "double-integrator"]),
    st.floats(0.0, 0.3),
)
def test_grid_culling_keeps_exactly_what_the_linear_scan_keeps(seed: int, n: int, robot_name: str, margin: float) -> None:
    """The shape grid only pre-filters: same kept ellipses and half-planes, in the same ascending order."""
    rng = np.random.default_rng(seed)
    barriers = _random_scene(rng, n)
    core = ExactSteering(make_robot(robot_name), barriers, margin=margin).core
    assert core is not None
    cells, always = _testing.cull_grid_cells(core)
    assert cells >= 1 and always == []  # every ellipse has a finite culling radius
    queries = np.vstack([rng.uniform(-70.0, 70.0, (40, 2)), barriers.barriers[0].centers[rng.integers(0, n, 10)],
                         [[1e6, -1e6], [0.0, 0.0]]])
    for x, y in queries:
        for reach in (*_REACHES, float(rng.exponential(5.0))):
            grid = _testing.kept_barriers(core, (float(x), float(y)), reach)
            brute = _testing.kept_barriers(core, (float(x), float(y)), reach, brute_force=True)
            assert grid == brute, (x, y, reach)
            assert all(ids == sorted(ids) for ids in grid.values())


def test_grid_culling_is_not_vacuous() -> None:
    """In a 5,000-circle field a short run keeps a few circles, not none and not all, and the far ones are gone."""
    rng = np.random.default_rng(3)
    c = rng.uniform(0.0, 100.0, (5000, 2))
    ell = EllipseBarrier(c, np.full((5000, 2), 0.4), np.zeros(5000))
    core = ExactSteering(make_robot("unicycle"), BarrierSet([ell])).core
    assert core is not None
    cells, always = _testing.cull_grid_cells(core)
    assert cells > 100 and always == []
    kept = _testing.kept_barriers(core, (50.0, 50.0), 1.0)["ellipse"]
    near = np.flatnonzero(np.linalg.norm(c - [50.0, 50.0], axis=1) < 1.0)
    far = np.flatnonzero(np.linalg.norm(c - [50.0, 50.0], axis=1) > 20.0)
    assert 0 < len(kept) < 200 and set(near) <= set(kept) and not set(far) & set(kept)
    assert kept == _testing.kept_barriers(core, (50.0, 50.0), 1.0, brute_force=True)["ellipse"]
    assert _testing.kept_barriers(core, (50.0, 50.0), math.inf)["ellipse"] == list(range(5000))
