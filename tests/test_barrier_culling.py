"""The kernel drops a barrier for a run only where it provably plays no part.

A barrier dropped for a run from ``p0`` with reach ``R`` must satisfy, at every
point of the disc ``B(p0, R)``, ``h > 0`` (so nothing the run does can
violate it) and ``alpha1 (h - margin) > |grad h| S`` (so its row is inactive
for every admissible input). Checked by dense sampling of the disc over
random scenes, independently of the kernel's closed-form test.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl import ExactSteering, make_robot
from cbf_ompl.barriers import BarrierSet, EllipseBarrier, HalfPlaneBarrier
from cbf_ompl.scalar_kernel import ScalarKernel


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
    st.floats(0.0, 0.3),
    st.sampled_from(["unicycle", "single-integrator"]),
)
def test_culled_barriers_are_positive_and_inactive_on_the_whole_disc(
    ellipses: list[tuple[float, float, float, float, float]],
    x: float,
    y: float,
    R: float,
    alpha1: float,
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
    kernel = ScalarKernel(
        robot, barriers, dt=0.05, alpha1=alpha1, alpha2=1.0, margin=margin,
        clf_rate=2.0, slack_weight=1e3, max_backtracks=4,
    )
    S = robot.ref_speed_bound()
    assert S is not None and kernel.ref_speed == S
    local = kernel._local(x, y, R)
    kept = set(local.ellipses)
    kept_planes = set(local.planes)
    pts = _disc_points(x, y, R)
    h = ell.compute_barrier(pts)
    g = np.linalg.norm(ell.compute_gradient(pts), axis=2)
    for k, coeffs in enumerate(kernel.ellipses):
        if coeffs in kept:
            continue
        assert np.all(h[:, k] > 0.0)
        assert np.all(alpha1 * (h[:, k] - margin) > g[:, k] * S)
    hp = planes.compute_barrier(pts)
    for j, plane in enumerate(kernel.planes):
        if plane in kept_planes:
            continue
        norm = math.hypot(plane[0], plane[1])
        assert np.all(hp[:, j] > 0.0)
        assert np.all(alpha1 * (hp[:, j] - margin) > norm * S)


def test_culling_drops_far_barriers_and_keeps_near_ones() -> None:
    """The test is not vacuous: far obstacles go, the one in reach stays."""
    robot = make_robot("unicycle")
    ell = EllipseBarrier([[0.0, 0.0], [30.0, 0.0]], [[1.0, 1.0], [1.0, 1.0]], [0.0, 0.0])
    barriers = BarrierSet([ell, HalfPlaneBarrier.from_box([[-50.0, 50.0], [-50.0, 50.0]])])
    kernel = ExactSteering(robot, barriers).kernel
    assert kernel is not None
    local = kernel._local(2.0, 0.0, 1.5)
    assert local.ellipses == [kernel.ellipses[0]]
    assert local.planes == []
    assert kernel._local(2.0, 0.0, math.inf) is kernel
    assert kernel._local(2.0, 0.0, -1.0) is kernel  # no disc: nothing is dropped


def test_no_culling_without_a_speed_bound() -> None:
    robot = make_robot("double-integrator")
    ell = EllipseBarrier([[30.0, 0.0]], [[1.0, 1.0]], [0.0])
    kernel = ExactSteering(robot, BarrierSet([ell])).kernel
    assert kernel is not None
    assert kernel.ref_speed is None
    assert kernel._local(0.0, 0.0, 1.0) is kernel
