"""The numpy lockstep reference steering in time, against moving obstacles.

Every trajectory of a moving-scene run is checked at its own times (state
``k`` of lane ``i`` at ``t0[i]`` plus its first ``k`` durations, summed in
order) by the exact timed math (:mod:`cbf_ompl.geometry.timed`) and by brute
force: the independent verifier (:func:`cbf_ompl.app.verify.verify_path`,
exact distances of the translated bare shapes) on the chords, and the
robot's actual motion (each step re-integrated at fine sub-steps with its
held input) at the matching times. The CBF rows' time terms are checked by
finite differences of :math:`h` along the motion.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from cbf_ompl.app.verify import verify_path
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.geometry import timed
from cbf_ompl.geometry.barriers.timed_set import TimedBarrierSet
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.robots import make_robot
from cbf_ompl.steering import ClassKGains, ExactSteering, ExploratorySteering, SteerStatus
from cbf_ompl.steering.cbf_qp import barrier_constraints

ROBOTS = ["single-integrator", "unicycle", "double-integrator"]

DATA = {
    "bounds": [[0, 8], [0, 4]],
    "start": [0.5, 2.0],
    "goal": [7.5, 2.0],
    "goal_radius": 0.4,
    "robot_radius": 0.2,
    "obstacles": [
        {"kind": "circle", "center": [2.5, 0.3], "radius": 0.45, "velocity": [0.0, 0.5]},
        {"kind": "circle", "radius": 0.4, "path": [[0, 4.5, 3.7], [3, 4.5, 0.5], [6, 4.5, 3.5], [9, 4.0, 0.8]]},
        {"kind": "ellipse", "center": [6.5, 0.6], "semi_axes": [0.6, 0.3], "angle_deg": 25, "velocity": [-0.2, 0.35]},
        {"kind": "box", "center": [6.0, 3.3], "size": [0.5, 0.5], "angle_deg": 10},
    ],
}


def moving_scene() -> Scene:
    return Scene.from_dict(copy.deepcopy(DATA))


def lanes(n: int, robot_name: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Free starts on the left, targets on the right, start times in [0, 4)."""
    scene = moving_scene()
    robot = make_robot(robot_name)
    t0 = rng.uniform(0.0, 4.0, n)
    starts, targets = [], []
    while len(starts) < n:
        p = np.array([rng.uniform(0.4, 1.6), rng.uniform(0.4, 3.6)])
        if not timed.point_free_at(scene, p, t0[len(starts)])[0]:
            continue
        q = np.zeros(robot.state_dim)
        q[:2] = p
        g = np.zeros(robot.state_dim)
        g[:2] = [rng.uniform(6.4, 7.6), rng.uniform(0.4, 3.6)]
        starts.append(q)
        targets.append(g)
    return np.array(starts), np.array(targets), t0


def check_trajectories(scene: Scene, robot, res, t0: np.ndarray, substeps: int = 8) -> int:
    """Every trajectory safe at its times: states, chords (exact and verifier), the actual motion. Returns steps checked."""
    checked = 0
    for i in range(len(t0)):
        n = int(res.num_states[i])
        st, w, d = res.states[i, :n], res.inputs[i, : n - 1], res.durations[i, : n - 1]
        times = np.concatenate([[t0[i]], d]).cumsum()
        pos = robot.position(st)
        assert timed.point_free_at(scene, pos, times).all()
        if n < 2:
            continue
        assert timed.segment_free_at(scene, pos[:-1], times[:-1], pos[1:], times[1:]).all()
        report = verify_path(st, scene, robot, times=times)
        assert report.safe, report
        # The motion driven, not only its chords: re-integrate every step at fine sub-steps.
        fr = np.arange(1, substeps) / substeps
        q_sub = np.concatenate([robot.integrate(st[:-1], w, f * d) for f in fr])
        t_sub = np.concatenate([times[:-1] + f * d for f in fr])
        assert timed.point_free_at(scene, robot.position(q_sub), t_sub).all()
        # The recorded min_barrier is the values' minimum at the states' times.
        assert res.min_barrier[i] == pytest.approx(timed.min_clearance_at(scene, pos, times).min(), abs=1e-12)
        checked += n - 1
    return checked


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_exploratory_run_is_safe_at_its_times(robot_name: str) -> None:
    scene = moving_scene()
    robot = make_robot(robot_name)
    starts, targets, t0 = lanes(12, robot_name, np.random.default_rng(1))
    steer = ExploratorySteering(robot, timed.timed_barriers(scene), max_steps=300)
    assert steer.core is None and steer.timed is not None
    res = steer.steer(starts, targets, t0=t0)
    assert check_trajectories(scene, robot, res, t0) > 500
    # Some lanes really were steered around moving obstacles.
    assert (res.qp_solves > 0).sum() >= 3


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_exact_run_is_safe_at_its_times(robot_name: str) -> None:
    scene = moving_scene()
    robot = make_robot(robot_name)
    starts, targets, t0 = lanes(8, robot_name, np.random.default_rng(2))
    steer = ExactSteering(robot, timed.timed_barriers(scene), max_steps=400)
    res = steer.steer(starts, targets, t0=t0)
    check_trajectories(scene, robot, res, t0)
    assert (res.status == SteerStatus.REACHED).any()


def test_planning_against_the_snapshot_is_not_the_same() -> None:
    """Steering against the obstacles where they are differs from steering against their t = 0 places."""
    scene = moving_scene()
    robot = make_robot("single-integrator")
    starts, targets, t0 = lanes(12, "single-integrator", np.random.default_rng(1))
    moving = ExploratorySteering(robot, timed.timed_barriers(scene), max_steps=300).steer(starts, targets, t0=t0)
    still = ExploratorySteering(robot, scene.snapshot(0.0).barriers(), max_steps=300, native=False).steer(starts, targets)
    assert not np.array_equal(moving.states, still.states)


def test_timed_set_without_motion_is_the_static_steering_bit_for_bit() -> None:
    scene = moving_scene().snapshot(0.0)
    robot = make_robot("unicycle")
    starts, targets, _ = lanes(6, "unicycle", np.random.default_rng(3))
    t0 = np.linspace(0.0, 5.0, 6)
    for native in (False, True):
        a = ExploratorySteering(robot, scene.barriers(), max_steps=200, native=native).steer(starts, targets)
        steer = ExploratorySteering(robot, TimedBarrierSet(scene.barriers()), max_steps=200, native=native)
        assert steer.timed is None and (steer.core is not None) == native
        b = steer.steer(starts, targets, t0=t0)
        for name in ("states", "inputs", "durations", "num_states", "status", "min_barrier"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_start_times_are_checked() -> None:
    scene = moving_scene()
    robot = make_robot("single-integrator")
    steer = ExploratorySteering(robot, timed.timed_barriers(scene), max_steps=10)
    starts, targets, _ = lanes(2, "single-integrator", np.random.default_rng(4))
    for bad in ([0.0, 1.0, 2.0], np.nan, "soon"):
        with pytest.raises(ParameterError) as info:
            steer.steer(starts, targets, t0=bad)
        assert info.value.field == "t0"


# ------------------------------------------------------------------ the rows' time terms


def _h_along(tb: TimedBarrierSet, robot, q: np.ndarray, u: np.ndarray, t: float, taus: np.ndarray) -> np.ndarray:
    """h at the robot's position after holding u for each tau, at time t + tau, ``(len(taus), K)``."""
    w = robot.control_to_input(q[None, :], u[None, :])
    qs = np.concatenate([robot.integrate(q[None, :], w, float(s)) if s > 0 else q[None, :] for s in taus])
    return tb.compute_barrier_at(robot.position(qs), t + taus)


@pytest.mark.parametrize("robot_name", ["single-integrator", "double-integrator"])
def test_rows_match_finite_differences_of_h_in_time(robot_name: str) -> None:
    scene = moving_scene()
    tb = timed.timed_barriers(scene)
    robot = make_robot(robot_name)
    gains = ClassKGains(1.3, 0.7)
    rng = np.random.default_rng(5)
    moving_cols = tb.moving_columns
    for _ in range(20):
        q = np.zeros(robot.state_dim)
        q[:2] = [rng.uniform(0.5, 7.5), rng.uniform(0.5, 3.5)]
        if robot.state_dim == 4:
            q[2:] = rng.uniform(-0.5, 0.5, 2)
        u = rng.uniform(-0.5, 0.5, robot.control_dim)
        t = float(rng.uniform(0.2, 2.8))  # inside a piece of every motion
        A, b = barrier_constraints(robot, tb, q[None, :], gains, margin=0.0, t=np.array([t]))
        slack = b[0] - A[0] @ u  # psi_{r}' + alpha_r psi_{r-1} at u (the row holds iff >= 0)
        eps = 1e-4
        hs = _h_along(tb, robot, q, u, t, np.array([0.0, eps, 2 * eps]))
        h0 = hs[0]
        if robot.relative_degree == 1:
            # d/dt h(p + u tau, t + tau) at 0, central: the SI moves linearly both ways.
            back = tb.compute_barrier_at(robot.position(q[None, :]) - eps * u[None, :], np.array([t - eps]))[0]
            dh = (hs[1] - back) / (2 * eps)
            want = dh + gains.alpha1 * h0
        else:
            # One-sided second-order differences along the held acceleration.
            dh = (-3 * h0 + 4 * hs[1] - hs[2]) / (2 * eps)
            ddh = (h0 - 2 * hs[1] + hs[2]) / eps**2
            want = ddh + gains.alpha1 * dh + gains.alpha2 * (dh + gains.alpha1 * h0)
        np.testing.assert_allclose(slack[moving_cols], want[moving_cols], rtol=2e-3, atol=2e-3)


def test_rows_of_static_columns_are_the_static_rows() -> None:
    scene = moving_scene()
    tb = timed.timed_barriers(scene)
    robot = make_robot("double-integrator")
    q = np.array([[3.0, 2.0, 0.3, -0.2], [5.5, 1.0, -0.1, 0.4]])
    A_t, b_t = barrier_constraints(robot, tb, q, ClassKGains(), t=np.array([1.0, 2.0]))
    A_s, b_s = barrier_constraints(robot, scene.barriers(), q, ClassKGains())
    static = [k for k in range(tb.num_barriers) if k not in set(tb.moving_columns.tolist())]
    np.testing.assert_allclose(A_t[:, static], A_s[:, static], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b_t[:, static], b_s[:, static], rtol=0, atol=1e-12)
    with pytest.raises(ParameterError, match="times"):
        barrier_constraints(robot, tb, q, ClassKGains())


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_the_gate_alone_keeps_it_safe(robot_name: str) -> None:
    """Rows blind to time (the static filter, fed the values at the right times): only the gate in time stands between
    the robot and the moving obstacles. It must refuse the steps that meet them (UNSAFE_STEP), and what it accepts is safe."""
    from cbf_ompl.steering.cbf_qp import CbfQpFilter

    scene = moving_scene()
    robot = make_robot(robot_name)
    starts, targets, t0 = lanes(12, robot_name, np.random.default_rng(6))
    steer = ExploratorySteering(robot, timed.timed_barriers(scene), max_steps=300)
    steer.filter = CbfQpFilter(robot, scene.barriers(), steer.settings)
    res = steer.steer(starts, targets, t0=t0)
    check_trajectories(scene, robot, res, t0)
    assert (res.status == SteerStatus.UNSAFE_STEP).sum() >= 1


@pytest.mark.parametrize("dim", [2, 3])
def test_unicycle_time_matched_deviation_bounds_the_same_time_distance(dim: int) -> None:
    robot = make_robot("unicycle", dim)
    rng = np.random.default_rng(8)
    n = 300
    q = np.zeros((n, robot.state_dim))
    q[:, :2] = rng.uniform(-1, 1, (n, 2))
    q[:, robot.yaw_index] = rng.uniform(-np.pi, np.pi, n)
    w = np.zeros((n, robot.control_dim))
    w[:, 0] = rng.uniform(-1.0, 1.0, n)
    w[:, 1] = rng.choice([0.0, 1.0], n) * rng.uniform(-8.0, 8.0, n)
    if robot.control_dim > 2:
        w[:, 2] = rng.uniform(-0.3, 0.3, n)
    dt = rng.uniform(0.01, 2.0, n)
    bound = robot.timed_chord_deviation(q, w, dt)
    assert np.all(bound >= robot.chord_deviation(q, w, dt) - 1e-15)
    p0, p1 = robot.position(q), robot.position(robot.integrate(q, w, dt))
    for f in np.linspace(0.0, 1.0, 41):
        x = robot.position(robot.integrate(q, w, f * dt))
        c = p0 + f * (p1 - p0)
        assert np.all(np.linalg.norm(x - c, axis=1) <= bound * (1 + 1e-9) + 1e-12)


DATA3 = {
    "bounds": [[0, 6], [0, 4], [0, 3]],
    "start": [0.5, 2.0, 1.5],
    "goal": [5.5, 2.0, 1.5],
    "goal_radius": 0.3,
    "robot_radius": 0.15,
    "obstacles": [
        {"kind": "sphere", "center": [2.0, 0.5, 1.5], "radius": 0.5, "velocity": [0.0, 0.5, 0.0]},
        {"kind": "ellipsoid", "center": [3.5, 2.0, 2.6], "semi_axes": [0.5, 0.7, 0.3], "rpy_deg": [0, 20, 30],
         "path": [[0, 3.5, 2.0, 2.6], [2, 3.5, 2.0, 0.5], [5, 3.2, 2.5, 2.4]]},
        {"kind": "box", "center": [4.5, 3.5, 1.5], "size": [0.4, 0.4, 0.8], "velocity": [0.0, -0.4, 0.0]},
        {"kind": "cylinder", "center": [1.2, 3.0, 1.5], "radius": 0.25, "length": 1.0, "velocity": [0.1, -0.3, 0.0]},
    ],
}


@pytest.mark.parametrize("robot_name", ["single-integrator", "double-integrator", "unicycle"])
def test_exploratory_run_in_3d_is_safe_at_its_times(robot_name: str) -> None:
    scene = Scene.from_dict(copy.deepcopy(DATA3))
    robot = make_robot(robot_name, 3)
    rng = np.random.default_rng(9)
    n = 8
    t0 = rng.uniform(0.0, 3.0, n)
    starts = np.zeros((n, robot.state_dim))
    targets = np.zeros((n, robot.state_dim))
    for i in range(n):
        while True:
            p = np.array([rng.uniform(0.3, 1.0), rng.uniform(0.3, 3.7), rng.uniform(0.3, 2.7)])
            if timed.point_free_at(scene, p, t0[i])[0]:
                break
        starts[i, :3] = p
        targets[i, :3] = [rng.uniform(5.0, 5.7), rng.uniform(0.3, 3.7), rng.uniform(0.3, 2.7)]
    steer = ExploratorySteering(robot, timed.timed_barriers(scene), max_steps=250)
    res = steer.steer(starts, targets, t0=t0)
    assert check_trajectories(scene, robot, res, t0) > 300
