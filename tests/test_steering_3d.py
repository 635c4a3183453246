"""The numpy lockstep steering in 3-D: every robot's 3-D form among ellipsoids stays admissible.

The reference path (``native=False``) steers the 3-D single integrator,
double integrator and unicycle with both steerings in a 3-D scene of
spheres and rotated ellipsoids (the scene's own barriers: the ellipse
family's 3-D contain inflation and the box's six half-spaces). Freedom is
judged by the library's strict test and, independently, by each bare
shape's exact distance (``Shape.distance > robot_radius``; the contain rule
makes the barrier's safe set a subset of that):

- every state is free, and inside the bounds;
- the straight segment between consecutive states is free: exactly by the
  scene's segment test, and at 41 samples by the independent distance;
- the motion actually driven between them (the recorded input held for the
  recorded duration from the previous state) is free at 41 samples, and
  the recorded state is where that motion ends;
- the double integrator keeps its velocity box; inputs stay in the input box.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from cbf_ompl.geometry.scene import Scene
from cbf_ompl.geometry.shapes.ellipse import Ellipse
from cbf_ompl.robots import DoubleIntegrator, Robot, make_robot
from cbf_ompl.steering import ClassKGains, ExactSteering, ExploratorySteering, SteerStatus, barrier_constraints

FloatArray = NDArray[np.float64]

BOUNDS = ((0.0, 6.0), (0.0, 6.0), (0.0, 3.0))
RADIUS = 0.15


def _scene() -> Scene:
    return Scene(
        bounds=BOUNDS,
        obstacles=(
            Ellipse.sphere((2.0, 2.0, 1.5), 0.7),
            Ellipse.ellipsoid((4.0, 3.5, 1.0), (0.9, 0.4, 0.6), (20.0, -35.0, 60.0)),
            Ellipse.sphere((3.0, 4.5, 2.2), 0.5),
            Ellipse.ellipsoid((4.5, 1.5, 2.0), (0.3, 0.8, 0.5), (0.0, 45.0, 0.0)),
        ),
        robot_radius=RADIUS,
        start=(0.5, 0.5, 0.5),
        goal=(5.5, 5.5, 2.5),
        goal_radius=0.3,
        name="ellipsoids-3d",
    )


def _independent_free(scene: Scene, points: FloatArray) -> NDArray[np.bool_]:
    """Every bare shape farther than the robot radius, and inside the bounds (inclusive)."""
    box = np.array(scene.bounds)
    ok = ((points >= box[:, 0]) & (points <= box[:, 1])).all(axis=1)
    for shape in scene.obstacles:
        ok &= shape.distance(points) > RADIUS
    return ok


def _random_free_states(scene: Scene, robot: Robot, rng: np.random.Generator, n: int) -> FloatArray:
    box = np.array(scene.bounds)
    out = []
    while len(out) < n:
        p = rng.uniform(box[:, 0] + 0.1, box[:, 1] - 0.1)
        if scene.is_free(p[None])[0] and _independent_free(scene, p[None])[0]:
            q = np.zeros(robot.state_dim)
            q[:3] = p
            if robot.name == "unicycle":
                q[3] = rng.uniform(-np.pi, np.pi)
            out.append(q)
    return np.array(out)


def _check_trajectories(scene: Scene, robot: Robot, res) -> None:  # type: ignore[no-untyped-def]
    samples = []  # every point the independent test judges, in one batch (Shape.distance is per call costly)
    for i in range(len(res.num_states)):
        L = int(res.num_states[i])
        st = res.states[i, :L]
        p = robot.position(st)
        assert scene.is_free(p).all(), f"row {i}: a state is not free"
        samples.append(p)
        if L < 2:
            continue
        assert scene.segment_free(p[:-1], p[1:]).all(), f"row {i}: a segment is not free"
        w, tau = res.inputs[i, : L - 1], res.durations[i, : L - 1]
        assert (tau > 0).all()
        assert (w >= robot.input_low).all() and (w <= robot.input_high).all()
        np.testing.assert_allclose(robot.integrate(st[:-1], w, tau), st[1:], rtol=0, atol=1e-9)
        for frac in np.linspace(0.0, 1.0, 41)[1:-1]:
            samples.append(p[:-1] + frac * (p[1:] - p[:-1]))
            moving = robot.integrate(st[:-1], w, frac * tau)
            samples.append(robot.position(moving))
            assert robot.state_limits_ok(moving).all()
        if isinstance(robot, DoubleIntegrator):
            assert (np.abs(st[:, 3:]) <= robot.v_max).all()
    points = np.vstack(samples)
    free = _independent_free(scene, points)
    assert free.all(), f"{int((~free).sum())} of {len(points)} states, chord or motion samples are within the robot radius"


@pytest.mark.parametrize("name", ["single-integrator", "double-integrator", "unicycle"])
@pytest.mark.parametrize("kind", ["exploratory", "exact"])
def test_numpy_steering_in_3d_returns_only_admissible_motion(name: str, kind: str) -> None:
    scene = _scene()
    robot = make_robot(name, dim=3)
    rng = np.random.default_rng(23)
    starts = _random_free_states(scene, robot, rng, 10)
    # Targets: far ones (past the obstacles) and near ones (reached exactly).
    targets = _random_free_states(scene, robot, rng, 10)
    box = np.array(scene.bounds)
    targets[5:, :3] = np.clip(starts[5:, :3] + rng.uniform(-0.4, 0.4, size=(5, 3)), box[:, 0] + 0.05, box[:, 1] - 0.05)
    if kind == "exploratory":
        steering = ExploratorySteering(robot, scene.barriers(), native=False, max_steps=150)
    else:
        steering = ExactSteering(robot, scene.barriers(), native=False, max_steps=150)
    assert steering.core is None
    res = steering.steer(starts, targets)
    _check_trajectories(scene, robot, res)
    moved = np.linalg.norm(res.end_states[:, :3] - starts[:, :3], axis=1)
    assert (moved > 0.05).sum() >= 7  # the steering does steer
    assert np.any(res.min_barrier < 0.3)  # and some rows come close to an obstacle or a wall
    assert res.qp_solves.sum() > 50  # the CBF-QP acts (measured: 235 to 453 QP steps per case)
    if kind == "exact":
        reached = res.status == SteerStatus.REACHED
        assert reached.sum() >= 3
        # Reached rows end exactly at their targets (the terminal connection).
        np.testing.assert_array_equal(res.end_states[reached], targets[reached])
    else:
        assert np.isin(res.status, [SteerStatus.COMPLETED, SteerStatus.UNSAFE_STEP, SteerStatus.INFEASIBLE]).all()


def test_3d_rows_match_the_lie_derivatives() -> None:
    """The 3-D double integrator's HOCBF rows are -(d psi_1/dt + alpha_2 psi_1) along f + g u (finite differences)."""
    scene = _scene()
    barriers = scene.barriers()
    robot = make_robot("double-integrator", dim=3)
    rng = np.random.default_rng(5)
    q = np.hstack([_random_free_states(scene, robot, rng, 20)[:, :3], rng.uniform(-0.5, 0.5, size=(20, 3))])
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
    lhs = np.einsum("nkm,nm->nk", A, u) - b
    np.testing.assert_allclose(lhs, -(dpsi + gains.alpha2 * psi1(q)), rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name", ["single-integrator", "unicycle"])
def test_3d_first_order_rows_match_the_lie_derivative(name: str) -> None:
    """The 3-D first-order rows are -(L_g h u) <= alpha_1 h: -(dh/dt) for the motion f + g u."""
    scene = _scene()
    barriers = scene.barriers()
    robot = make_robot(name, dim=3)
    rng = np.random.default_rng(6)
    q = _random_free_states(scene, robot, rng, 20)
    gains = ClassKGains(alpha1=2.0)
    A, b = barrier_constraints(robot, barriers, q, gains, margin=0.0)
    u = rng.normal(size=(20, 3))
    qd = robot.f(q) + np.einsum("nij,nj->ni", robot.g(q), u)
    eps = 1e-6
    dh = (barriers.compute_barrier(robot.position(q + eps * qd)) - barriers.compute_barrier(robot.position(q - eps * qd))) / (2 * eps)
    np.testing.assert_allclose(np.einsum("nkm,nm->nk", A, u), -dh, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b, gains.alpha1 * barriers.compute_barrier(robot.position(q)), rtol=1e-15)


class _Drone(Robot):
    """A user's 3-D robot of one layout (class attributes): a point with velocity control and a slower climb."""

    name = "user-drone"
    state_dim = 3
    control_dim = 3
    workspace_dim = 3
    relative_degree = 1
    driftless = True

    def __init__(self) -> None:
        self._input_low = np.array([-1.0, -1.0, -0.3])
        self._input_high = np.array([1.0, 1.0, 0.3])

    def params(self) -> dict[str, float]:
        return {}

    def f(self, q: FloatArray) -> FloatArray:
        return np.zeros_like(q)

    def g(self, q: FloatArray) -> FloatArray:
        return np.broadcast_to(np.eye(3), (len(q), 3, 3)).copy()

    def input_constraints(self, q):  # type: ignore[no-untyped-def]
        n = len(q)
        return np.zeros((n, 0, 3)), np.zeros((n, 0)), np.tile(self._input_low, (n, 1)), np.tile(self._input_high, (n, 1))

    def integrate(self, q, w, dt):  # type: ignore[no-untyped-def]
        return q + w * np.reshape(np.asarray(dt, dtype=float), (-1, 1))

    def open_loop(self, q0, target, dt):  # type: ignore[no-untyped-def]
        from cbf_ompl.robots import OpenLoopPlan

        delta = target - q0
        steps = np.maximum(1, np.ceil((np.abs(delta) / self._input_high).max(axis=1) / dt)).astype(np.int64)
        return OpenLoopPlan(delta / (steps[:, None] * dt), np.zeros_like(delta), steps)

    def clf(self, q, target, q_ref, u_ref):  # type: ignore[no-untyped-def]
        e = q - target
        return (e * e).sum(axis=1), np.zeros(len(q)), 2.0 * e, np.zeros_like(e)

    def target_error(self, q, target):  # type: ignore[no-untyped-def]
        return np.linalg.norm(q - target, axis=1)

    def make_state_space(self, bounds):  # type: ignore[no-untyped-def]
        raise NotImplementedError

    def state_to_ompl(self, q, state):  # type: ignore[no-untyped-def]
        raise NotImplementedError

    def state_from_ompl(self, state):  # type: ignore[no-untyped-def]
        raise NotImplementedError

    def position_ompl(self, state):  # type: ignore[no-untyped-def]
        raise NotImplementedError


def test_a_users_3d_robot_steers_on_the_reference_path() -> None:
    """The reference path serves a user's own 3-D robot: start from the scene, steer, stay admissible."""
    scene = _scene()
    robot = _Drone()
    start = robot.start_state(scene)
    np.testing.assert_array_equal(start, scene.start)
    rng = np.random.default_rng(8)
    starts = np.vstack([start, _random_free_states(scene, robot, rng, 5)])
    targets = _random_free_states(scene, robot, rng, 6)
    res = ExploratorySteering(robot, scene.barriers(), max_steps=150).steer(starts, targets)
    _check_trajectories(scene, robot, res)
    assert (np.linalg.norm(res.end_states - starts, axis=1) > 0.05).sum() >= 4
