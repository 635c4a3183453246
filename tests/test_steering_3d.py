"""The numpy lockstep steering in 3-D: every robot's 3-D form among spheres stays admissible.

The reference path (``native=False``; a 3-D robot has no native core here)
steers the 3-D single integrator, double integrator and unicycle with both
steerings among spheres in a box. The barriers are a small 3-D barrier set
written here (the distance barrier ``h = |p - c| - r`` of each sphere, the
six half-spaces of the box), with the methods the steering calls; freedom
is judged independently of them:

- every state is strictly outside every sphere and inside the box;
- the straight segment between consecutive states is free (closed-form
  distance from each centre to the segment);
- the motion actually driven between them (the recorded input held for the
  recorded duration from the previous state) is free at 41 samples per step,
  and the recorded state is where that motion ends;
- the double integrator keeps its velocity box; inputs stay in the input box.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest
from numpy.typing import NDArray

from cbf_ompl.geometry.barriers import STRICT_FLOOR
from cbf_ompl.robots import DoubleIntegrator, Robot, make_robot
from cbf_ompl.steering import ExactSteering, ExploratorySteering, SteerStatus

FloatArray = NDArray[np.float64]

BOX = np.array([(0.0, 6.0), (0.0, 6.0), (0.0, 3.0)])
CENTERS = np.array([(2.0, 2.0, 1.5), (4.0, 3.5, 1.0), (3.0, 4.5, 2.2), (4.5, 1.5, 2.0)])
RADII = np.array([0.8, 0.7, 0.6, 0.5])


class Gradients(NamedTuple):
    """Stacked gradients ``(N, K, D)`` and their norms ``(N, K)`` (the issue-23 layout)."""

    grad: FloatArray
    norm: FloatArray


def _segment_distance(p0: FloatArray, p1: FloatArray, c: FloatArray) -> FloatArray:
    """Distance from each centre ``c`` ``(K, D)`` to each segment ``p0[i] -> p1[i]``, shape ``(N, K)``."""
    d = (p1 - p0)[:, None, :]
    w = c[None, :, :] - p0[:, None, :]
    dd = np.einsum("nkd,nkd->nk", np.broadcast_to(d, w.shape), np.broadcast_to(d, w.shape))
    t = np.clip(np.divide(np.einsum("nkd,nkd->nk", w, np.broadcast_to(d, w.shape)), dd, out=np.zeros_like(dd), where=dd > 0), 0.0, 1.0)
    return np.linalg.norm(w - t[:, :, None] * d, axis=2)


class SphereBox:
    """Spheres (strict, ``h = |p - c| - r``) and the box's half-spaces (``h >= 0``), 3-D, duck-typing BarrierSet."""

    def __init__(self, centers: FloatArray, radii: FloatArray, box: FloatArray) -> None:
        self.c, self.r, self.box = centers, radii, box
        D = box.shape[0]
        self.normals = np.vstack([np.eye(D), -np.eye(D)])  # x_i - lo_i >= 0, hi_i - x_i >= 0
        self.offsets = np.concatenate([-box[:, 0], box[:, 1]])
        self.num_barriers = len(radii) + 2 * D
        self.strict = np.concatenate([np.ones(len(radii), bool), np.zeros(2 * D, bool)])
        self.barriers = ()

    def compute_barrier(self, p: FloatArray) -> FloatArray:
        p = np.atleast_2d(p)
        spheres = np.linalg.norm(p[:, None, :] - self.c[None], axis=2) - self.r
        return np.hstack([spheres, p @ self.normals.T + self.offsets])

    def gradient_terms(self, p: FloatArray) -> Gradients:
        diff = p[:, None, :] - self.c[None]
        dist = np.linalg.norm(diff, axis=2, keepdims=True)
        g = np.concatenate([diff / dist, np.broadcast_to(self.normals, (len(p), *self.normals.shape))], axis=1)
        return Gradients(g, np.linalg.norm(g, axis=2))

    def compute_hessian(self, p: FloatArray) -> FloatArray:
        diff = p[:, None, :] - self.c[None]
        dist = np.linalg.norm(diff, axis=2)
        n = diff / dist[:, :, None]
        D = p.shape[1]
        H = np.zeros((len(p), self.num_barriers, D, D))
        H[:, : len(self.r)] = (np.eye(D) - n[..., :, None] * n[..., None, :]) / dist[:, :, None, None]
        return H

    def _ok(self, h: FloatArray) -> NDArray[np.bool_]:
        return np.where(self.strict, h > STRICT_FLOOR, h >= 0.0).all(axis=1)

    def is_safe(self, p: FloatArray) -> NDArray[np.bool_]:
        return self._ok(self.compute_barrier(p))

    def min_value(self, p: FloatArray) -> FloatArray:
        return self.compute_barrier(p).min(axis=1)

    def segment_check(self, p0, p1, h0, deviation=None, grad0=None):  # type: ignore[no-untyped-def]
        h1 = self.compute_barrier(p1)
        seg = np.hstack([_segment_distance(p0, p1, self.c) - self.r, np.minimum(h0, h1)[:, len(self.r) :]])
        if deviation is not None:
            seg = seg - deviation[:, None]  # every barrier here is 1-Lipschitz
        return self._ok(seg) & self._ok(h0) & self._ok(h1), h1


def _free(points: FloatArray) -> NDArray[np.bool_]:
    """Independent test: strictly outside every sphere, inside the box (inclusive)."""
    outside = (np.linalg.norm(points[:, None, :] - CENTERS[None], axis=2) > RADII).all(axis=1)
    inside = ((points >= BOX[:, 0]) & (points <= BOX[:, 1])).all(axis=1)
    return outside & inside


def _random_free_states(robot: Robot, rng: np.random.Generator, n: int) -> FloatArray:
    out = []
    while len(out) < n:
        p = rng.uniform(BOX[:, 0] + 0.1, BOX[:, 1] - 0.1)
        if np.linalg.norm(p - CENTERS, axis=1).min() > RADII.max() + 0.1:
            q = np.zeros(robot.state_dim)
            q[:3] = p
            if robot.name == "unicycle":
                q[3] = rng.uniform(-np.pi, np.pi)
            out.append(q)
    return np.array(out)


def _check_trajectories(robot: Robot, res) -> None:  # type: ignore[no-untyped-def]
    for i in range(len(res.num_states)):
        L = int(res.num_states[i])
        st = res.states[i, :L]
        p = robot.position(st)
        assert _free(p).all(), f"row {i}: a state is not free"
        if L < 2:
            continue
        seg = _segment_distance(p[:-1], p[1:], CENTERS)
        assert (seg > RADII).all(), f"row {i}: a segment touches a sphere"
        w, tau = res.inputs[i, : L - 1], res.durations[i, : L - 1]
        assert (tau > 0).all()
        assert (w >= robot.input_low).all() and (w <= robot.input_high).all()
        np.testing.assert_allclose(robot.integrate(st[:-1], w, tau), st[1:], rtol=0, atol=1e-9)
        for frac in np.linspace(0.0, 1.0, 41):
            moving = robot.integrate(st[:-1], w, frac * tau)
            assert _free(robot.position(moving)).all(), f"row {i}: the driven motion leaves free space"
            assert robot.state_limits_ok(moving).all()
        if isinstance(robot, DoubleIntegrator):
            assert (np.abs(st[:, 3:]) <= robot.v_max).all()


@pytest.mark.parametrize("name", ["single-integrator", "double-integrator", "unicycle"])
@pytest.mark.parametrize("kind", ["exploratory", "exact"])
def test_numpy_steering_in_3d_returns_only_admissible_motion(name: str, kind: str) -> None:
    robot = make_robot(name, dim=3)
    barriers = SphereBox(CENTERS, RADII, BOX)
    rng = np.random.default_rng(23)
    starts = _random_free_states(robot, rng, 12)
    # Targets: far ones (through the spheres) and near ones (reached exactly).
    targets = _random_free_states(robot, rng, 12)
    targets[6:, :3] = starts[6:, :3] + rng.uniform(-0.4, 0.4, size=(6, 3))
    targets[6:, :3] = np.clip(targets[6:, :3], BOX[:, 0] + 0.05, BOX[:, 1] - 0.05)
    if kind == "exploratory":
        steering = ExploratorySteering(robot, barriers, native=False, max_steps=200)
    else:
        steering = ExactSteering(robot, barriers, native=False, max_steps=200)
    assert steering.core is None
    res = steering.steer(starts, targets)
    _check_trajectories(robot, res)
    moved = np.linalg.norm(res.end_states[:, :3] - starts[:, :3], axis=1)
    assert (moved > 0.05).sum() >= 8  # the steering does steer
    assert np.any(res.min_barrier < 0.3)  # and some rows come close to a sphere or a wall
    if kind == "exact":
        reached = res.status == SteerStatus.REACHED
        assert reached.sum() >= 4
        # Reached rows end exactly at their targets (the terminal connection).
        np.testing.assert_array_equal(res.end_states[reached], targets[reached])
    else:
        assert np.isin(res.status, [SteerStatus.COMPLETED, SteerStatus.UNSAFE_STEP, SteerStatus.INFEASIBLE]).all()


def test_3d_rows_match_the_lie_derivatives() -> None:
    """The HOCBF rows of the 3-D double integrator are d/dt of psi_1 along f + g u (finite differences)."""
    from cbf_ompl.steering import ClassKGains, barrier_constraints

    robot = make_robot("double-integrator", dim=3)
    barriers = SphereBox(CENTERS, RADII, BOX)
    rng = np.random.default_rng(5)
    q = np.hstack([_random_free_states(robot, rng, 20)[:, :3], rng.uniform(-0.5, 0.5, size=(20, 3))])
    gains = ClassKGains(alpha1=2.0, alpha2=3.0)
    A, b = barrier_constraints(robot, barriers, q, gains, margin=0.0)
    u = rng.normal(size=(20, 3))

    def psi1(x: FloatArray) -> FloatArray:
        p, v = x[:, :3], x[:, 3:]
        grad = barriers.gradient_terms(p).grad
        return np.einsum("nkd,nd->nk", grad, v) + gains.alpha1 * barriers.compute_barrier(p)

    qd = robot.f(q) + np.einsum("nij,nj->ni", robot.g(q), u)
    eps = 1e-6
    dpsi = (psi1(q + eps * qd) - psi1(q - eps * qd)) / (2 * eps)
    # Row: -dpsi1/dt - alpha2 psi1 <= 0 written as A u <= b.
    lhs = np.einsum("nkm,nm->nk", A, u) - b
    np.testing.assert_allclose(lhs, -(dpsi + gains.alpha2 * psi1(q)), rtol=1e-6, atol=1e-6)
