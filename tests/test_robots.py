"""Tests of cbf_ompl.robots: dynamics, integration, input/state boxes, open-loop plans, parameters.

Every robot is checked against its own documented contract:

- ``integrate`` (closed form, zero-order hold on the physical input) agrees
  with the base class's RK4 at many substeps;
- ``f + g u`` with ``u = input_to_control(q, w)`` is the time derivative of
  ``integrate`` at ``dt = 0``;
- ``control_to_input`` and ``input_to_control`` are inverse maps;
- ``input_constraints`` describe exactly the physical input box, and the
  double integrator's ``state_constraints`` exactly its velocity box after
  one step;
- the integrators' open-loop plans reach the target exactly in free space;
- invalid parameters raise :class:`ParameterError` naming the field.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from cbf_ompl.exceptions import ParameterError
from cbf_ompl.robots import DoubleIntegrator, Robot, SingleIntegrator, Unicycle, make_robot, robot_names
from cbf_ompl.robots.double_integrator import _largest_eigenvalue_2x2, _pd_lyapunov

FloatArray = NDArray[np.float64]

ROBOT_NAMES = ["unicycle", "single-integrator", "double-integrator"]
#: Every built-in robot in both workspace dimensions: the contract holds for each.
ROBOT_CASES = [(name, dim) for dim in (2, 3) for name in ROBOT_NAMES]


# --------------------------------------------------------------------------- helpers


def random_states(robot: Robot, rng: np.random.Generator, n: int) -> FloatArray:
    """``n`` random states: positions in [-5, 5]^D, any heading, velocities inside the box."""
    D = robot.workspace_dim
    q = np.empty((n, robot.state_dim))
    q[:, :D] = rng.uniform(-5.0, 5.0, size=(n, D))
    if isinstance(robot, Unicycle):
        q[:, D] = rng.uniform(-np.pi, np.pi, size=n)
    elif isinstance(robot, DoubleIntegrator):
        q[:, D:] = rng.uniform(-robot.v_max, robot.v_max, size=(n, D))
    return q


def random_inputs(robot: Robot, rng: np.random.Generator, n: int) -> FloatArray:
    """``n`` physical inputs uniform in the input box."""
    return rng.uniform(robot.input_low, robot.input_high, size=(n, robot.control_dim))


def state_difference(robot: Robot, a: FloatArray, b: FloatArray) -> FloatArray:
    """``a - b`` with angular components wrapped to [-pi, pi)."""
    d = a - b
    for i in robot.angle_indices:
        d[:, i] = np.mod(d[:, i] + np.pi, 2.0 * np.pi) - np.pi
    return d


def rhs(robot: Robot, q: FloatArray, u: FloatArray) -> FloatArray:
    """``f(q) + g(q) u``."""
    return robot.f(q) + np.einsum("nij,nj->ni", robot.g(q), u)


def rollout(robot: Robot, q0: FloatArray, plan: Any, dt: float) -> FloatArray:
    """Final states after applying each row's open-loop plan for its horizon."""
    out = np.empty_like(q0)
    for i in range(len(q0)):
        x = q0[i : i + 1].copy()
        rows = np.array([i])
        for k in range(int(plan.steps[i])):
            u = plan.control(k, rows)
            x = robot.integrate(x, robot.control_to_input(x, u), dt)
        out[i] = x[0]
    return out


@pytest.fixture(params=ROBOT_CASES, ids=[f"{n}-{d}d" for n, d in ROBOT_CASES])
def robot(request: pytest.FixtureRequest) -> Robot:
    name, dim = request.param
    return make_robot(name, dim=dim)


# --------------------------------------------------------------------------- registry


def test_registry_names() -> None:
    assert robot_names() == sorted(ROBOT_NAMES)
    assert isinstance(make_robot("unicycle"), Unicycle)
    assert isinstance(make_robot("single-integrator"), SingleIntegrator)
    assert isinstance(make_robot("double-integrator"), DoubleIntegrator)


def test_class_attributes_are_consistent(robot: Robot) -> None:
    rng = np.random.default_rng(0)
    q = random_states(robot, rng, 5)
    assert robot.f(q).shape == (5, robot.state_dim)
    assert robot.g(q).shape == (5, robot.state_dim, robot.control_dim)
    assert robot.f_jacobian(q).shape == (5, robot.state_dim, robot.state_dim)
    assert robot.input_low.shape == robot.input_high.shape == (robot.control_dim,)
    assert np.all(robot.input_low <= 0.0) and np.all(robot.input_high > 0.0)
    assert robot.relative_degree == (2 if isinstance(robot, DoubleIntegrator) else 1)
    np.testing.assert_array_equal(robot.position(q), q[:, : robot.workspace_dim])
    D = robot.workspace_dim
    assert robot.control_dim == D
    assert robot.state_dim == {"unicycle": D + 1, "single-integrator": D, "double-integrator": 2 * D}[robot.name]


def test_params_round_trip(robot: Robot) -> None:
    again = make_robot(robot.name, dim=robot.workspace_dim, **robot.params())
    assert again.params() == robot.params()
    assert robot.name in repr(robot) or type(robot).__name__ in repr(robot)


# --------------------------------------------------------------------------- dynamics


@pytest.mark.parametrize("dt", [0.01, 0.1, 0.7])
def test_exact_integration_matches_rk4(robot: Robot, dt: float) -> None:
    rng = np.random.default_rng(1)
    q = random_states(robot, rng, 60)
    w = random_inputs(robot, rng, 60)
    exact = robot.integrate(q, w, dt)
    rk4 = robot.integrate_rk4(q, w, dt, substeps=400)
    np.testing.assert_allclose(state_difference(robot, exact, rk4), 0.0, atol=1e-9)


def test_integration_accepts_per_row_durations(robot: Robot) -> None:
    rng = np.random.default_rng(2)
    q = random_states(robot, rng, 10)
    w = random_inputs(robot, rng, 10)
    dts = rng.uniform(0.01, 0.3, size=10)
    batched = robot.integrate(q, w, dts)
    one_by_one = np.vstack([robot.integrate(q[i : i + 1], w[i : i + 1], float(dts[i])) for i in range(10)])
    np.testing.assert_allclose(batched, one_by_one, rtol=0, atol=1e-15)


def test_zero_duration_is_identity(robot: Robot) -> None:
    rng = np.random.default_rng(3)
    q = random_states(robot, rng, 10)
    w = random_inputs(robot, rng, 10)
    np.testing.assert_allclose(state_difference(robot, robot.integrate(q, w, 0.0), q), 0.0, atol=1e-15)


def test_vector_field_is_derivative_of_integration(robot: Robot) -> None:
    """f(q) + g(q) u with u = input_to_control(q, w) is d/dt integrate(q, w, t) at t = 0."""
    rng = np.random.default_rng(4)
    q = random_states(robot, rng, 80)
    w = random_inputs(robot, rng, 80)
    u = robot.input_to_control(q, w)
    eps = 1e-6
    fd = state_difference(robot, robot.integrate(q, w, eps), robot.integrate(q, w, -eps)) / (2.0 * eps)
    np.testing.assert_allclose(rhs(robot, q, u), fd, rtol=1e-6, atol=1e-7)


def test_drift_jacobian_matches_finite_differences(robot: Robot) -> None:
    rng = np.random.default_rng(5)
    q = random_states(robot, rng, 30)
    eps = 1e-6
    fd = np.empty((30, robot.state_dim, robot.state_dim))
    for j in range(robot.state_dim):
        e = np.zeros(robot.state_dim)
        e[j] = eps
        fd[:, :, j] = (robot.f(q + e) - robot.f(q - e)) / (2.0 * eps)
    np.testing.assert_allclose(robot.f_jacobian(q), fd, atol=1e-8)


def test_unicycle_angle_is_wrapped() -> None:
    robot = make_robot("unicycle")
    q = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, -3.0]])
    w = np.array([[0.5, 3.0], [0.5, -3.0]])
    out = robot.integrate(q, w, 0.5)
    assert np.all(out[:, 2] >= -np.pi) and np.all(out[:, 2] < np.pi)


def test_unicycle_straight_line_is_exact() -> None:
    robot = make_robot("unicycle")
    q = np.array([[1.0, 2.0, 0.3]])
    out = robot.integrate(q, np.array([[0.8, 0.0]]), 2.0)
    np.testing.assert_allclose(out, [[1.0 + 1.6 * math.cos(0.3), 2.0 + 1.6 * math.sin(0.3), 0.3]], atol=1e-15)


# --------------------------------------------------------------------------- input maps


def test_control_input_maps_are_inverses(robot: Robot) -> None:
    rng = np.random.default_rng(6)
    q = random_states(robot, rng, 100)
    w = rng.normal(scale=2.0, size=(100, robot.control_dim))
    np.testing.assert_allclose(robot.control_to_input(q, robot.input_to_control(q, w)), w, atol=1e-12)
    u = rng.normal(scale=2.0, size=(100, robot.control_dim))
    np.testing.assert_allclose(robot.input_to_control(q, robot.control_to_input(q, u)), u, atol=1e-12)


def _rows_hold(robot: Robot, q: FloatArray, u: FloatArray, tol: float = 0.0) -> NDArray[np.bool_]:
    A, b, lb, ub = robot.input_constraints(q)
    assert A.shape[0] == len(q) and A.shape[2] == robot.control_dim and b.shape == A.shape[:2]
    ok = np.all(np.einsum("nkm,nm->nk", A, u) <= b + tol, axis=1)
    if lb is not None:
        ok &= np.all(u >= lb - tol, axis=1)
    if ub is not None:
        ok &= np.all(u <= ub + tol, axis=1)
    return ok


def test_input_constraints_are_exactly_the_input_box(robot: Robot) -> None:
    rng = np.random.default_rng(7)
    n = 4000
    q = random_states(robot, rng, n)
    # Sample u widely enough that many map outside the box.
    span = 2.0 * np.abs(robot.input_to_control(q, np.tile(robot.input_high, (n, 1)))).max()
    if robot.control_dim == 3:
        # The climb rate's own span: with the horizontal one, few samples would be inside.
        span = np.array([span, span, 2.0 * robot.input_high[2]])
    u = rng.uniform(-span, span, size=(n, robot.control_dim))
    w = robot.control_to_input(q, u)
    in_box = np.all((w >= robot.input_low) & (w <= robot.input_high), axis=1)
    # Both sides are exercised (three inputs: the box is a smaller part of the samples).
    assert (0.05 if robot.control_dim == 2 else 0.01) < in_box.mean() < 0.95
    # Away from the box boundary the two descriptions must agree exactly.
    width = robot.input_high - robot.input_low
    margin = np.minimum(w - robot.input_low, robot.input_high - w) / width
    clear = np.abs(margin).min(axis=1) > 1e-9
    rows = _rows_hold(robot, q, u)
    np.testing.assert_array_equal(rows[clear], in_box[clear])


def test_input_box_corners_satisfy_rows(robot: Robot) -> None:
    """Every corner of the physical box is admissible (up to rounding of the maps)."""
    rng = np.random.default_rng(8)
    q = random_states(robot, rng, 20)
    import itertools

    lo, hi = robot.input_low, robot.input_high
    corners = np.array(list(itertools.product(*zip(lo, hi))))
    for c in corners:
        u = robot.input_to_control(q, np.tile(c, (20, 1)))
        assert np.all(_rows_hold(robot, q, u, tol=1e-12))


def test_double_integrator_state_rows_are_the_velocity_box_after_one_step() -> None:
    robot = make_robot("double-integrator", a_max=2.0, v_max=1.5)
    rng = np.random.default_rng(9)
    dt = 0.1
    q = random_states(robot, rng, 3000)
    u = rng.uniform(-2.0, 2.0, size=(3000, 2))
    A, b = robot.state_constraints(q, dt)
    rows = np.all(np.einsum("nkm,nm->nk", A, u) <= b, axis=1)
    v_next = robot.integrate(q, u, dt)[:, 2:]
    box = np.all(np.abs(v_next) <= robot.v_max, axis=1)
    assert 0.05 < box.mean() < 0.95
    clear = np.abs(np.abs(v_next) - robot.v_max).min(axis=1) > 1e-9
    np.testing.assert_array_equal(rows[clear], box[clear])
    np.testing.assert_array_equal(robot.state_limits_ok(q), np.ones(len(q), dtype=bool))
    assert not robot.state_limits_ok(np.array([[0.0, 0.0, 1.6, 0.0]]))[0]
    assert robot.state_limits_ok(np.array([[0.0, 0.0, 1.5, -1.5]]))[0]


@pytest.mark.parametrize("kp,kd", [(1.0, 2.0), (0.3, 1.7), (4.0, 0.5), (2.5, 3.0)])
def test_double_integrator_clf_matrix_solves_the_lyapunov_equation(kp: float, kd: float) -> None:
    """The closed form (no LAPACK solve, so the same on every machine) solves A^T P + P A = -I."""
    a = np.array([[0.0, 1.0], [-kp, -kd]])
    p = _pd_lyapunov(kp, kd)
    np.testing.assert_allclose(a.T @ p + p @ a, -np.eye(2), atol=1e-14)
    assert np.all(np.linalg.eigvalsh(p) > 0.0)
    assert _largest_eigenvalue_2x2(p) == pytest.approx(np.linalg.eigvalsh(p).max(), rel=1e-14)


def test_double_integrator_clf_is_exact_for_its_gains() -> None:
    """kp = 1, kd = 2: P = [[3/2, 1/2], [1/2, 1/2]] and c3 <= 1 / (1 + sqrt(1/2)), both exact in floats."""
    robot = DoubleIntegrator()
    np.testing.assert_array_equal(robot.clf_matrix, [[1.5, 0.5], [0.5, 0.5]])
    assert robot.max_clf_rate == 1.0 / (1.0 + math.sqrt(2.0) / 2.0)


def test_integrators_have_no_internal_state_rows() -> None:
    for name in ("unicycle", "single-integrator"):
        robot = make_robot(name)
        q = random_states(robot, np.random.default_rng(10), 4)
        A, b = robot.state_constraints(q, 0.05)
        assert A.shape == (4, 0, 2) and b.shape == (4, 0)
        assert np.all(robot.state_limits_ok(q))


# --------------------------------------------------------------------------- open loop


@pytest.mark.parametrize("dt", [0.05, 0.1])
def test_double_integrator_plan_reaches_target_exactly(dt: float) -> None:
    robot = make_robot("double-integrator")
    rng = np.random.default_rng(11)
    q0 = random_states(robot, rng, 25)
    target = random_states(robot, rng, 25)
    target[:5, 2:] = 0.0  # rest targets, as exact steering uses
    q0[5:10] = target[5:10]  # already there
    plan = robot.open_loop(q0, target, dt)
    assert np.all(plan.steps >= 1)
    np.testing.assert_allclose(rollout(robot, q0, plan, dt), target, atol=1e-9)


def test_double_integrator_plan_respects_boxes() -> None:
    robot = make_robot("double-integrator")
    rng = np.random.default_rng(12)
    dt = 0.05
    q0 = random_states(robot, rng, 20)
    q0[:, :2] = rng.uniform(-1.0, 1.0, size=(20, 2))
    target = np.zeros_like(q0)
    target[:, :2] = rng.uniform(-1.0, 1.0, size=(20, 2))
    plan = robot.open_loop(q0, target, dt)
    for i in range(20):
        rows = np.array([i])
        x = q0[i : i + 1].copy()
        for k in range(int(plan.steps[i])):
            u = plan.control(k, rows)
            assert np.all(np.abs(u) <= robot.a_max * (1 + 1e-9))
            x = robot.integrate(x, u, dt)
            assert np.all(np.abs(x[:, 2:]) <= robot.v_max * (1 + 1e-9))


def test_single_integrator_plan_reaches_target_exactly_within_the_box() -> None:
    robot = make_robot("single-integrator", v_max=0.7)
    rng = np.random.default_rng(13)
    dt = 0.05
    q0 = random_states(robot, rng, 30)
    target = random_states(robot, rng, 30)
    plan = robot.open_loop(q0, target, dt)
    np.testing.assert_allclose(rollout(robot, q0, plan, dt), target, atol=1e-12)
    assert np.all(np.abs(plan.coef0) <= robot.v_max * (1 + 1e-12))
    assert np.all(plan.coef1 == 0.0)


def test_unicycle_plan_converges_to_target_look_ahead_point() -> None:
    """Under zero-order hold the look-ahead point follows the plan up to O(dt)."""
    robot = make_robot("unicycle")
    rng = np.random.default_rng(14)
    q0 = random_states(robot, rng, 10)
    target = q0.copy()
    target[:, :2] += rng.uniform(-1.0, 1.0, size=(10, 2))
    target[:, 2] = rng.uniform(-np.pi, np.pi, size=10)
    errors = []
    for dt in (0.01, 0.001):
        plan = robot.open_loop(q0, target, dt)
        # The plan's look-ahead speed never exceeds v_max.
        assert np.all(np.linalg.norm(plan.coef0, axis=1) <= robot.v_max * (1 + 1e-12))
        end = rollout(robot, q0, plan, dt)
        errors.append(np.linalg.norm(robot.lookahead_point(end) - robot.lookahead_point(target), axis=1).max())
    assert errors[1] <= 0.01
    assert errors[1] < errors[0]


# --------------------------------------------------------------------------- CLF


def test_clf_derivative_matches_finite_differences(robot: Robot) -> None:
    """LfV + LgV u is dV/dt when q moves along f + g u and q_ref along the reference control."""
    rng = np.random.default_rng(15)
    n = 40
    q = random_states(robot, rng, n)
    target = random_states(robot, rng, n)
    q_ref = random_states(robot, rng, n)
    u_ref = rng.uniform(-0.5, 0.5, size=(n, robot.control_dim))
    u = rng.normal(size=(n, robot.control_dim))
    V, lf_v, lg_v, u_nom = robot.clf(q, target, q_ref, u_ref)
    assert V.shape == lf_v.shape == (n,)
    assert lg_v.shape == u_nom.shape == (n, robot.control_dim)
    assert np.all(V >= 0.0)
    qd = rhs(robot, q, u)
    qrd = rhs(robot, q_ref, u_ref)
    eps = 1e-6
    v_plus = robot.clf(q + eps * qd, target, q_ref + eps * qrd, u_ref)[0]
    v_minus = robot.clf(q - eps * qd, target, q_ref - eps * qrd, u_ref)[0]
    fd = (v_plus - v_minus) / (2.0 * eps)
    np.testing.assert_allclose(lf_v + np.einsum("nm,nm->n", lg_v, u), fd, rtol=1e-5, atol=1e-6)


def test_target_error_vanishes_at_target(robot: Robot) -> None:
    rng = np.random.default_rng(16)
    q = random_states(robot, rng, 10)
    np.testing.assert_array_equal(robot.target_error(q, q), np.zeros(10))
    other = q.copy()
    other[:, 0] += 0.3
    np.testing.assert_allclose(robot.target_error(other, q), 0.3, rtol=1e-12)


# --------------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    ("name", "params", "field"),
    [
        ("unicycle", {"v_max": 0.0}, "v_max"),
        ("single-integrator", {"v_max": 0.0}, "v_max"),
        ("double-integrator", {"v_max": 0.0}, "v_max"),
        ("single-integrator", {"v_max": -1.0}, "v_max"),
        ("single-integrator", {"v_max": math.nan}, "v_max"),
        ("single-integrator", {"v_max": math.inf}, "v_max"),
        ("single-integrator", {"v_max": True}, "v_max"),
        ("single-integrator", {"v_max": "1.0"}, "v_max"),
        ("unicycle", {"lookahead": 0.0}, "lookahead"),
        ("unicycle", {"lookahead": -0.2}, "lookahead"),
        ("unicycle", {"v_min": 0.1}, "v_min"),
        ("unicycle", {"omega_min": 0.0}, "omega_min"),
        ("unicycle", {"omega_max": 0.0}, "omega_max"),
        ("double-integrator", {"a_max": -1.0}, "a_max"),
        ("double-integrator", {"a_max": 0.0}, "a_max"),
        ("unicycle", {"clf": "bogus"}, "clf"),
        ("unicycle", {"vz_max": 1.0}, "vz_max"),  # 2-D: no climb rate
        ("unicycle", {"dim": 3, "vz_max": 0.0}, "vz_max"),
        ("unicycle", {"dim": 3, "vz_max": -1.0}, "vz_max"),
        ("unicycle", {"dim": 3, "vz_max": math.nan}, "vz_max"),
        ("single-integrator", {"dim": 1}, "dim"),
        ("double-integrator", {"dim": 4}, "dim"),
        ("unicycle", {"dim": 2.0}, "dim"),
        ("unicycle", {"dim": True}, "dim"),
        ("single-integrator", {"dim": "3"}, "dim"),
    ],
)
def test_invalid_parameter_raises_naming_field(name: str, params: dict[str, Any], field: str) -> None:
    with pytest.raises(ParameterError) as info:
        make_robot(name, **params)
    assert info.value.field.split(".")[-1] == field
    assert field in str(info.value)


def test_unknown_robot_name_raises() -> None:
    with pytest.raises(ParameterError) as info:
        make_robot("hovercraft")
    assert info.value.field == "robot"
    assert "hovercraft" in str(info.value)
    for name in ROBOT_NAMES:
        assert name in str(info.value)


def test_unknown_parameter_raises_naming_it() -> None:
    with pytest.raises(ParameterError) as info:
        make_robot("single-integrator", wheel_base=0.3)
    assert "wheel_base" in info.value.field
    assert "wheel_base" in str(info.value)
    assert "v_max" in str(info.value)  # lists the known ones


# --------------------------------------------------------------------------- terminal connection


def test_terminal_connection_closes_small_gaps_exactly(robot: Robot) -> None:
    """The pieces are admissible inputs with positive durations and end at the target."""
    rng = np.random.default_rng(17)
    for _ in range(40):
        D = robot.workspace_dim
        target = random_states(robot, rng, 1)[0]
        if isinstance(robot, DoubleIntegrator):
            target[D:] = rng.uniform(-0.5, 0.5, size=D)
        q = target.copy()
        q[:D] += rng.uniform(-0.015, 0.015, size=D)
        if isinstance(robot, Unicycle):
            q[D] = rng.uniform(-np.pi, np.pi)
        elif isinstance(robot, DoubleIntegrator):
            q[D:] += rng.uniform(-0.01, 0.01, size=D)
        pieces = robot.terminal_connection(q, target)
        assert pieces is not None
        x = q[None, :].copy()
        for w, tau in pieces:
            assert tau > 0.0
            assert np.all(w >= robot.input_low) and np.all(w <= robot.input_high)
            x = robot.integrate(x, w[None, :], tau)
            assert np.all(robot.state_limits_ok(x))
        np.testing.assert_allclose(state_difference(robot, x, target[None, :]), 0.0, atol=1e-9)


def test_terminal_connection_at_target_is_empty(robot: Robot) -> None:
    q = random_states(robot, np.random.default_rng(18), 1)[0]
    assert robot.terminal_connection(q, q.copy()) == []


def test_unicycle_connection_moves_reference_point_on_a_straight_segment() -> None:
    robot = make_robot("unicycle")
    q = np.array([0.0, 0.0, 2.0])
    target = np.array([0.3, -0.1, -1.0])
    pieces = robot.terminal_connection(q, target)
    assert pieces is not None
    x = q[None, :].copy()
    direction = (target[:2] - q[:2]) / np.linalg.norm(target[:2] - q[:2])
    for w, tau in pieces:
        # Sample the piece: the reference point stays on the chord q -> target.
        for s in np.linspace(0.0, tau, 11):
            p = robot.integrate(x, w[None, :], s)[0, :2] - q[:2]
            assert abs(p[0] * direction[1] - p[1] * direction[0]) <= 1e-12
        x = robot.integrate(x, w[None, :], tau)


# --------------------------------------------------------------------------- chord deviation


@pytest.mark.parametrize("dt", [0.05, 0.2])
def test_chord_deviation_bounds_the_driven_path(robot: Robot, dt: float) -> None:
    """Holding w for dt, the reference point stays within chord_deviation of the chord, and the bound is tight."""
    rng = np.random.default_rng(19)
    n = 200
    q = random_states(robot, rng, n)
    w = random_inputs(robot, rng, n)
    w[:10] = 0.0  # standing still
    if isinstance(robot, Unicycle):
        w[10:20, 1] = 0.0  # straight lines
    dev = robot.chord_deviation(q, w, dt)
    assert dev.shape == (n,) and np.all(dev >= 0.0)
    s = np.linspace(0.0, 1.0, 1001)
    p0 = robot.position(q)
    p1 = robot.position(robot.integrate(q, w, dt))
    d = p1 - p0
    dd = np.einsum("ni,ni->n", d, d)
    worst = np.zeros(n)
    for frac in s:
        p = robot.position(robot.integrate(q, w, frac * dt))
        # Distance to the segment p0 -> p1.
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip(np.where(dd > 0, np.einsum("ni,ni->n", p - p0, d) / dd, 0.0), 0.0, 1.0)
        worst = np.maximum(worst, np.linalg.norm(p - (p0 + t[:, None] * d), axis=1))
    assert np.all(worst <= dev + 1e-12)
    # Tight enough to be useful: not more than the largest distance from the
    # same-fraction chord point (which |a| dt^2 / 8 is, for the double integrator).
    same_fraction = np.zeros(n)
    for frac in s:
        p = robot.position(robot.integrate(q, w, frac * dt))
        same_fraction = np.maximum(same_fraction, np.linalg.norm(p - (p0 + frac * d), axis=1))
    slack = np.ones(n)
    if isinstance(robot, Unicycle) and robot.workspace_dim == 3:
        # The 3-D bound |v omega| dt^2 / 8 exceeds the sagitta R (1 - cos x)
        # (x = omega dt / 2), which the same-fraction distance reaches at
        # mid-step, by the factor (x^2 / 2) / (1 - cos x).
        x = np.abs(0.5 * w[:, 1] * dt)
        slack = np.divide(0.5 * x * x, 1.0 - np.cos(x), out=np.ones(n), where=x > 1e-4)
    assert np.all(dev <= same_fraction * slack * (1 + 1e-6) + 1e-12)
    if not isinstance(robot, (Unicycle, DoubleIntegrator)):
        assert np.all(dev == 0.0)


def test_batched_input_frame_is_the_rows(robot: Robot) -> None:
    """``input_frame``'s box is exactly the robot's rows."""
    rng = np.random.default_rng(21)
    dt = 0.05
    n = 40 if robot.control_dim == 2 else 400  # three inputs: fewer samples inside the box
    q = random_states(robot, rng, n)
    frame = robot.input_frame(q, dt)
    assert frame is not None
    cols = [np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in frame]
    assert len(cols) == 2 + 2 * robot.control_dim
    c, s = cols[:2]
    np.testing.assert_allclose(c * c + s * s, 1.0, rtol=1e-15)
    # Away from the box's faces, "inside the rotated box" and "meets every row" agree.
    u = rng.normal(scale=2.0, size=(n, robot.control_dim))
    z = [c * u[:, 0] + s * u[:, 1], -s * u[:, 0] + c * u[:, 1]] + [u[:, i] for i in range(2, robot.control_dim)]
    inside = np.ones(n, dtype=bool)
    gaps = []
    for i, zi in enumerate(z):
        lo, hi = cols[2 + 2 * i], cols[3 + 2 * i]
        inside &= (zi >= lo) & (zi <= hi)
        gaps += [zi - lo, hi - zi]
    margin = np.minimum.reduce(gaps)
    A_st, b_st = robot.state_constraints(q, dt)
    A_in, b_in, lb, ub = robot.input_constraints(q)
    A, b = np.concatenate([A_st, A_in], axis=1), np.concatenate([b_st, b_in], axis=1)
    meets = np.all(np.einsum("nkm,nm->nk", A, u) <= b, axis=1)
    if lb is not None:
        meets &= np.all(u >= lb, axis=1)
    if ub is not None:
        meets &= np.all(u <= ub, axis=1)
    clear = np.abs(margin) > 1e-9
    assert clear.sum() > 0.75 * n and 0 < inside.sum() < n
    np.testing.assert_array_equal(inside[clear], meets[clear])


def test_batched_models_accept_float_and_per_row_steps(robot: Robot) -> None:
    """The batched methods give the same for a float step and for that step per row."""
    rng = np.random.default_rng(22)
    q = random_states(robot, rng, 20)
    w = random_inputs(robot, rng, 20)
    w[:3, -1] = 0.0  # straight motion (the unicycle's sin(x)/x at 0)
    per_row = np.full(20, 0.05)
    np.testing.assert_array_equal(robot.integrate(q, w, 0.05), robot.integrate(q, w, per_row))
    np.testing.assert_array_equal(robot.chord_deviation(q, w, 0.05), robot.chord_deviation(q, w, per_row))


def test_make_robot_does_not_hide_constructor_bugs_as_unknown_parameters(monkeypatch: pytest.MonkeyPatch) -> None:
    """A TypeError raised inside a constructor is a bug, not an unknown parameter."""
    from cbf_ompl.robots import ROBOTS

    class Broken(ROBOTS["unicycle"]):  # type: ignore[misc, valid-type]
        def __init__(self, v_max: float = 1.0) -> None:
            raise TypeError("internal bug")

    monkeypatch.setitem(ROBOTS, "broken", Broken)
    with pytest.raises(TypeError, match="internal bug"):
        make_robot("broken", v_max=2.0)
    with pytest.raises(ParameterError, match="broken.vmax"):
        make_robot("broken", vmax=2.0)
