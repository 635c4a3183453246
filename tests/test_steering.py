"""Functional tests of cbf_ompl.steering (the safety contract is in test_steering_safety.py).

- Exact steering reaches nearby targets in free space; reached trajectories
  end within tolerance (exactly at the target with the terminal connection).
- Exploratory steering in free space ends at the open-loop target for the
  integrators (whose plans are exact) and near it for the unicycle.
- Statuses and the bookkeeping of :class:`SteeringResult` are consistent.
- Lockstep batching does not change trajectories: a batch equals its rows
  run one by one (and a permuted batch the permuted results).
- Bad inputs and parameters raise :class:`ParameterError`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from cbf_ompl.geometry.barriers import BarrierSet
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.robots import DoubleIntegrator, Robot, Unicycle, make_robot
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.steering import ClassKGains, ExactSteering, ExploratorySteering, SteerStatus, SteeringResult, SteeringSettings

FloatArray = NDArray[np.float64]

ROBOT_NAMES = ["unicycle", "single-integrator", "double-integrator"]
STEERINGS = {"exploratory": ExploratorySteering, "exact": ExactSteering}
EXPLORATORY_STATUSES = {SteerStatus.COMPLETED, SteerStatus.INFEASIBLE, SteerStatus.UNSAFE_STEP}
EXACT_STATUSES = {
    SteerStatus.REACHED,
    SteerStatus.INFEASIBLE,
    SteerStatus.UNSAFE_STEP,
    SteerStatus.BUDGET_EXHAUSTED,
    SteerStatus.STALLED,
    SteerStatus.CONNECTION_FAILED,
}


@pytest.fixture(params=ROBOT_NAMES)
def robot(request: pytest.FixtureRequest) -> Robot:
    return make_robot(request.param)


def free_space() -> BarrierSet:
    """The built-in empty scene: bounds only."""
    return load_scene("empty").barriers()


def nearby_pairs(robot: Robot, rng: np.random.Generator, n: int, reach: float = 1.0) -> tuple[FloatArray, FloatArray]:
    """Starts in the middle of the empty scene, targets within ``reach`` metres, targets at rest."""
    starts = np.zeros((n, robot.state_dim))
    starts[:, :2] = rng.uniform(3.0, 7.0, size=(n, 2))
    targets = np.zeros_like(starts)
    ang = rng.uniform(-np.pi, np.pi, size=n)
    dist = rng.uniform(0.1, reach, size=n)
    targets[:, 0] = starts[:, 0] + dist * np.cos(ang)
    targets[:, 1] = starts[:, 1] + dist * np.sin(ang)
    if isinstance(robot, Unicycle):
        starts[:, 2] = rng.uniform(-np.pi, np.pi, size=n)
        targets[:, 2] = rng.uniform(-np.pi, np.pi, size=n)
    elif isinstance(robot, DoubleIntegrator):
        starts[:, 2:] = rng.uniform(-0.3, 0.3, size=(n, 2))
    return starts, targets


def paper_pairs(robot: Robot, rng: np.random.Generator, n: int) -> tuple[FloatArray, FloatArray]:
    """Random free starts and targets 0.5..3 m away on the paper scene."""
    scene = load_scene("paper")
    starts, targets = [], []
    while len(starts) < n:
        p = rng.uniform(-1.0, 16.0, size=2)
        t = p + rng.uniform(-3.0, 3.0, size=2)
        if not scene.is_free(p[None])[0]:
            continue
        q = np.zeros(robot.state_dim)
        q[:2] = p
        g = np.zeros(robot.state_dim)
        g[:2] = t
        if isinstance(robot, Unicycle):
            q[2], g[2] = rng.uniform(-np.pi, np.pi, size=2)
        elif isinstance(robot, DoubleIntegrator):
            q[2:] = rng.uniform(-0.2, 0.2, size=2)
        starts.append(q)
        targets.append(g)
    return np.array(starts), np.array(targets)


def angle_wrapped(robot: Robot, d: FloatArray) -> FloatArray:
    d = d.copy()
    for i in robot.angle_indices:
        d[..., i] = np.mod(d[..., i] + np.pi, 2.0 * np.pi) - np.pi
    return d


# --------------------------------------------------------------------------- free space


def min_reach_fraction(robot: Robot) -> float:
    """Required share of free-space targets reached.

    The unicycle with the default ``v_min = 0`` cannot reverse, and its
    CLF-CBF-QP stalls when the target's look-ahead point ends up straight
    behind its own (about one pair in ten here; see
    test_unicycle_exact_steering_to_target_straight_behind), so it gets a
    lower bar; a unicycle that may reverse gets the integrators' bar.
    """
    return 0.8 if isinstance(robot, Unicycle) and robot.v_min >= 0.0 else 0.95


def status_counts(res: SteeringResult) -> dict[str, int]:
    return {SteerStatus(int(s)).name: int((res.status == s).sum()) for s in set(res.status.tolist())}


@pytest.mark.parametrize("connect", [True, False])
def test_exact_steering_reaches_nearby_targets_in_free_space(robot: Robot, connect: bool) -> None:
    rng = np.random.default_rng(50)
    starts, targets = nearby_pairs(robot, rng, 40)
    planner = ExactSteering(robot, free_space(), connect=connect)
    res = planner.steer(starts, targets)
    reached = res.status == SteerStatus.REACHED
    assert reached.mean() >= min_reach_fraction(robot), status_counts(res)
    assert np.all(res.error[reached] <= planner.tolerance)
    actual = robot.target_error(res.end_states, targets)
    np.testing.assert_allclose(res.error, actual, atol=1e-12)
    if connect:
        # The terminal connection ends exactly at the target.
        np.testing.assert_array_equal(res.end_states[reached], targets[reached])
        assert np.all(res.error[reached] == 0.0)


def test_exact_steering_with_tight_tolerance(robot: Robot) -> None:
    rng = np.random.default_rng(51)
    starts, targets = nearby_pairs(robot, rng, 20, reach=0.8)
    # Below about 1/sqrt(4 w_delta) the slack dominates the CLF row, so a tight
    # tolerance needs a heavy slack weight (see CbfQpFilter).
    planner = ExactSteering(robot, free_space(), tolerance=2e-3, max_steps=600, connect=False, slack_weight=1e6)
    res = planner.steer(starts, targets)
    reached = res.reached
    assert reached.mean() >= min_reach_fraction(robot), status_counts(res)
    assert np.all(robot.target_error(res.end_states[reached], targets[reached]) <= 2e-3)


def test_reversing_unicycle_reaches_nearby_targets() -> None:
    robot = make_robot("unicycle", v_min=-0.5)
    starts, targets = nearby_pairs(robot, np.random.default_rng(50), 40)
    res = ExactSteering(robot, free_space()).steer(starts, targets)
    assert res.reached.mean() >= min_reach_fraction(robot), status_counts(res)
    np.testing.assert_array_equal(res.end_states[res.reached], targets[res.reached])


def test_unicycle_stall_straight_behind_without_fallback() -> None:
    """The CLF-CBF-QP alone stalls here (u = 0 is its solution); see the fallback test below."""
    robot = make_robot("unicycle")
    res = ExactSteering(robot, free_space(), connect_on_stall=False).steer(
        np.array([[5.0, 5.0, 0.0]]), np.array([[4.5, 5.0, 0.0]])
    )
    assert res.status[0] == SteerStatus.STALLED, status_counts(res)


def test_unicycle_exact_steering_to_target_straight_behind() -> None:
    robot = make_robot("unicycle")
    target = np.array([[4.5, 5.0, 0.0]])
    res = ExactSteering(robot, free_space()).steer(np.array([[5.0, 5.0, 0.0]]), target)
    assert res.status[0] == SteerStatus.REACHED, status_counts(res)
    np.testing.assert_array_equal(res.end_states, target)


def test_exact_steering_start_at_target_takes_no_steps(robot: Robot) -> None:
    rng = np.random.default_rng(52)
    starts, _ = nearby_pairs(robot, rng, 3)
    res = ExactSteering(robot, free_space()).steer(starts, starts.copy())
    assert np.all(res.status == SteerStatus.REACHED)
    assert np.all(res.num_states == 1)
    assert np.all(res.error == 0.0)


@pytest.mark.parametrize("name", ["single-integrator", "double-integrator"])
def test_exploratory_steering_in_free_space_ends_at_open_loop_target(name: str) -> None:
    robot = make_robot(name)
    rng = np.random.default_rng(53)
    starts, targets = nearby_pairs(robot, rng, 30, reach=2.0)
    planner = ExploratorySteering(robot, free_space())
    res = planner.steer(starts, targets)
    assert np.all(res.status == SteerStatus.COMPLETED)
    plan = robot.open_loop(starts, targets, planner.dt)
    np.testing.assert_array_equal(res.num_states - 1, plan.steps)
    np.testing.assert_allclose(res.end_states, targets, atol=1e-9)


def test_exploratory_unicycle_in_free_space_ends_near_target_look_ahead_point() -> None:
    robot = make_robot("unicycle")
    rng = np.random.default_rng(54)
    starts, targets = nearby_pairs(robot, rng, 30, reach=2.0)
    # Targets ahead of the robot, so the plan never asks for reverse speed.
    ahead = rng.uniform(0.5, 2.0, size=30)
    targets[:, 0] = starts[:, 0] + ahead * np.cos(starts[:, 2])
    targets[:, 1] = starts[:, 1] + ahead * np.sin(starts[:, 2])
    targets[:, 2] = starts[:, 2]
    planner = ExploratorySteering(robot, free_space(), dt=0.01)
    res = planner.steer(starts, targets)
    assert np.all(res.status == SteerStatus.COMPLETED)
    err = np.linalg.norm(robot.lookahead_point(res.end_states) - robot.lookahead_point(targets), axis=1)
    assert np.all(err <= 0.05)


def test_exploratory_steering_stops_short_of_an_obstacle_on_the_line() -> None:
    """On the paper scene, aiming through the first circle ends outside it, completed or stopped."""
    scene = load_scene("paper")
    robot = make_robot("single-integrator")
    starts = np.array([[5.0, 2.8]])
    targets = np.array([[13.0, 2.8]])  # the circle at (9.16, 2.8) is in the way
    res = ExploratorySteering(robot, scene.barriers()).steer(starts, targets)
    end = res.end_states[0]
    assert scene.is_free(end[None])[0]
    assert np.linalg.norm(end - targets[0]) > 1.0


# --------------------------------------------------------------------------- bookkeeping


def check_bookkeeping(robot: Robot, res: SteeringResult, targets: FloatArray, barriers: BarrierSet) -> None:
    N, L, n = res.states.shape
    assert res.inputs.shape == (N, L - 1, robot.control_dim)
    assert res.durations.shape == (N, L - 1)
    assert np.all(res.num_states >= 1) and np.all(res.num_states <= L)
    assert res.total_steps == int((res.num_states - 1).sum())
    for i in range(N):
        tr = res.trajectory(i)
        c = int(res.num_states[i])
        assert tr.states.shape == (c, n) and tr.inputs.shape == (c - 1, robot.control_dim)
        np.testing.assert_array_equal(tr.end, res.end_states[i])
        # Padding repeats the last state; inputs and durations are zero past the end.
        np.testing.assert_array_equal(res.states[i, c:], np.broadcast_to(tr.end, (L - c, n)))
        assert np.all(res.inputs[i, c - 1 :] == 0.0) and np.all(res.durations[i, c - 1 :] == 0.0)
        pos = robot.position(tr.states)
        arc = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())
        assert tr.arc_length == pytest.approx(arc, rel=1e-9, abs=1e-12)
        assert tr.duration == pytest.approx(float(tr.durations.sum()))
        assert tr.num_steps == c - 1
        assert tr.min_barrier == pytest.approx(float(barriers.min_value(pos).min()), abs=1e-12)
        assert tr.error == pytest.approx(float(robot.target_error(tr.end[None], targets[i : i + 1])[0]), abs=1e-12)
        # At most one QP per controller call: one per step, plus a last refused one.
        assert 0 <= tr.qp_solves <= tr.num_steps + 1


@pytest.mark.parametrize("kind", list(STEERINGS))
def test_statuses_and_bookkeeping_are_consistent(robot: Robot, kind: str) -> None:
    rng = np.random.default_rng(55)
    scene = load_scene("paper")
    starts, targets = paper_pairs(robot, rng, 24)
    cls = STEERINGS[kind]
    planner = cls(robot, scene.barriers(), max_steps=250)
    res = planner.steer(starts, targets)
    statuses = {SteerStatus(int(s)) for s in res.status}
    allowed = EXPLORATORY_STATUSES if kind == "exploratory" else EXACT_STATUSES
    assert statuses <= allowed
    check_bookkeeping(robot, res, targets, scene.barriers())
    if kind == "exact":
        reached = res.status == SteerStatus.REACHED
        assert reached.any()  # the scene has plenty of easy pairs
        assert np.all(res.error[reached] <= planner.tolerance)
        # Budget exhaustion means the whole budget was used (no connection is appended then).
        budget = res.status == SteerStatus.BUDGET_EXHAUSTED
        assert np.all(res.num_states[budget] - 1 == planner.max_steps)
        # Failures other than a refused connection ended outside the tolerance.
        failed = np.isin(res.status, [SteerStatus.BUDGET_EXHAUSTED, SteerStatus.STALLED])
        assert np.all(res.error[failed] > planner.tolerance)
    else:
        completed = res.status == SteerStatus.COMPLETED
        assert completed.any()
        plan = robot.open_loop(starts, targets, planner.dt)
        horizon = np.minimum(plan.steps, planner.max_steps)
        np.testing.assert_array_equal(res.num_states[completed] - 1, horizon[completed])
        assert np.all(res.num_states[~completed] - 1 < horizon[~completed])


def test_exploratory_horizon_is_capped_by_max_steps(robot: Robot) -> None:
    starts, targets = nearby_pairs(robot, np.random.default_rng(56), 4, reach=3.0)
    res = ExploratorySteering(robot, free_space(), max_steps=5).steer(starts, targets)
    assert np.all(res.status == SteerStatus.COMPLETED)
    assert np.all(res.num_states == 6)


def test_exact_budget_exhaustion_is_reported(robot: Robot) -> None:
    starts, targets = nearby_pairs(robot, np.random.default_rng(57), 4)
    targets[:, :2] = starts[:, :2] + 2.5  # too far for 5 steps
    res = ExactSteering(robot, free_space(), max_steps=5).steer(starts, targets)
    assert np.all(res.status == SteerStatus.BUDGET_EXHAUSTED)
    assert np.all(res.num_states == 6)


# --------------------------------------------------------------------------- determinism


def _assert_same(a: SteeringResult, b: SteeringResult, rows: NDArray[np.int64] | slice = slice(None)) -> None:
    """Trajectory-level equality (bitwise) of ``a[rows]`` and ``b``."""
    np.testing.assert_array_equal(a.status[rows], b.status)
    np.testing.assert_array_equal(a.num_states[rows], b.num_states)
    for j, i in enumerate(np.arange(len(a))[rows]):
        ta, tb = a.trajectory(int(i)), b.trajectory(j)
        np.testing.assert_array_equal(ta.states, tb.states)
        np.testing.assert_array_equal(ta.inputs, tb.inputs)
        np.testing.assert_array_equal(ta.durations, tb.durations)
        assert ta.error == tb.error
        assert ta.min_barrier == tb.min_barrier
        assert ta.qp_solves == tb.qp_solves


@pytest.mark.parametrize("native", [False, True], ids=["numpy", "core"])
@pytest.mark.parametrize(("robot_name", "kind"), [(name, kind) for name in ROBOT_NAMES for kind in STEERINGS])
def test_batch_equals_one_by_one(robot_name: str, kind: str, native: bool) -> None:
    """Batching must not change trajectories, on the numpy path and on the core."""
    robot = make_robot(robot_name)
    rng = np.random.default_rng(58)
    scene = load_scene("paper")
    starts, targets = paper_pairs(robot, rng, 10)
    planner = STEERINGS[kind](robot, scene.barriers(), max_steps=200, native=native)
    assert (planner.core is not None) == native
    batch = planner.steer(starts, targets)
    for i in range(len(starts)):
        single = planner.steer(starts[i : i + 1], targets[i : i + 1])
        _assert_same(batch, single, np.array([i]))


@pytest.mark.parametrize("kind", list(STEERINGS))
def test_permuted_batch_gives_permuted_results(robot: Robot, kind: str) -> None:
    rng = np.random.default_rng(59)
    scene = load_scene("paper")
    starts, targets = paper_pairs(robot, rng, 12)
    planner = STEERINGS[kind](robot, scene.barriers(), max_steps=200)
    batch = planner.steer(starts, targets)
    perm = rng.permutation(12)
    permuted = planner.steer(starts[perm], targets[perm])
    _assert_same(batch, permuted, perm)
    again = planner.steer(starts, targets)
    _assert_same(batch, again)


@pytest.mark.usefixtures("libm_transcendentals")  # core vs numpy path: the same sin on any CPU
@pytest.mark.parametrize("scene_name", ["empty", "paper"])
@pytest.mark.parametrize("kind", list(STEERINGS))
def test_core_agrees_with_numpy_reference(robot: Robot, kind: str, scene_name: str) -> None:
    """The native core gives the numpy reference's trajectories up to rounding.

    Both evaluate the same formulas; they differ in operation order in
    places and in how the QP is solved (the core's closed-form box optima and
    dual active set, DAQP for every QP on the reference path; single QP
    solutions agree to ~1e-13). Statuses and lengths must be equal and states agree to
    1e-9, except where a closed loop keeps pressing against obstacles
    (exact steering on the paper scene) and amplifies those differences:
    there first-order states agree to 1e-7 (measured: up to 6.4e-9 over
    200 steps) and the double integrator's positions to 2e-2, its
    velocities to 0.1 (measured: 1.0e-2 and 5.8e-2, a run that chatters
    along an obstacle boundary, where its accelerations are not compared).
    """
    rng = np.random.default_rng(60)
    scene = load_scene(scene_name)
    if scene_name == "empty":
        starts, targets = nearby_pairs(robot, rng, 10)
    else:
        starts, targets = paper_pairs(robot, rng, 10)
    cls = STEERINGS[kind]
    pressing = scene_name == "paper" and kind == "exact"
    chaotic = pressing and robot.relative_degree == 2
    # The double integrator pressing on the paper scene at the paper's gains:
    # at its own 3, 3 (Robot.default_gains) row 9 of this batch chatters
    # along the x = -1 bound, the rounding differences grow ~10x per step
    # from step 62 and the reference ends UNSAFE_STEP where the core STALLS
    # (seeds 60-69: 4 of 100 rows end differently at 3, 3; 2 of 100 at 1, 1).
    # The empty scene compares the default gains.
    settings = SteeringSettings(gains=ClassKGains(1.0, 1.0)) if chaotic else None
    lockstep = cls(robot, scene.barriers(), settings, max_steps=200, native=False).steer(starts, targets)
    core_planner = cls(robot, scene.barriers(), settings, max_steps=200)
    assert core_planner.core is not None
    kernel = core_planner.steer(starts, targets)
    np.testing.assert_array_equal(kernel.status, lockstep.status)
    np.testing.assert_array_equal(kernel.num_states, lockstep.num_states)
    atol = 0.1 if chaotic else (1e-7 if pressing else 1e-9)
    for i in range(len(starts)):
        tk, tl = kernel.trajectory(i), lockstep.trajectory(i)
        diff = angle_wrapped(robot, tk.states - tl.states)
        np.testing.assert_allclose(diff[:, :2], 0.0, atol=2e-2 if chaotic else atol, err_msg=f"row {i}")
        np.testing.assert_allclose(diff, 0.0, atol=atol, err_msg=f"row {i}")
        if not chaotic:  # a chattering double integrator's accelerations flip between the bounds
            np.testing.assert_allclose(tk.inputs, tl.inputs, atol=10 * atol, err_msg=f"row {i}")
        # The terminal connection's piece durations follow the end state's rounding.
        np.testing.assert_allclose(tk.durations, tl.durations, rtol=0, atol=atol, err_msg=f"row {i}")


# --------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize("kind", list(STEERINGS))
def test_bad_pairs_raise_parameter_error(robot: Robot, kind: str) -> None:
    planner = STEERINGS[kind](robot, free_space())
    n = robot.state_dim
    good = np.full((2, n), 5.0)
    bad_cases: list[tuple[Any, Any]] = [
        (np.full((2, n + 1), 5.0), np.full((2, n + 1), 5.0)),  # wrong state dimension
        (np.full((2, n - 1), 5.0), np.full((2, n - 1), 5.0)),
        (good, np.full((3, n), 5.0)),  # mismatched batch
        (good, np.full((2, n + 1), 5.0)),
        (np.where(np.eye(2, n, dtype=bool), math.nan, 5.0), good),  # NaN start
        (good, np.where(np.eye(2, n, dtype=bool), math.inf, 5.0)),  # inf target
        (np.full((2, 2, n), 5.0), np.full((2, 2, n), 5.0)),  # wrong rank
    ]
    for starts, targets in bad_cases:
        with pytest.raises(ParameterError):
            planner.steer(starts, targets)


def test_single_pair_as_vectors_is_a_batch_of_one(robot: Robot) -> None:
    starts, targets = nearby_pairs(robot, np.random.default_rng(61), 1)
    planner = ExactSteering(robot, free_space())
    res_vec = planner.steer(starts[0], targets[0])
    res_mat = planner.steer(starts, targets)
    assert len(res_vec) == 1
    _assert_same(res_mat, res_vec)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.05}, "dt"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_backtracks": -1}, "max_backtracks"),
        ({"native": 1}, "native"),
        ({"margin": -0.1}, "margin"),
    ],
)
@pytest.mark.parametrize("kind", list(STEERINGS))
def test_bad_steering_parameters_raise(kind: str, kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ParameterError) as info:
        STEERINGS[kind](make_robot("single-integrator"), free_space(), **kwargs)
    assert info.value.field == field


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"tolerance": 0.0}, "tolerance"), ({"tolerance": math.nan}, "tolerance"), ({"stall_steps": 0}, "stall_steps")],
)
def test_bad_exact_parameters_raise(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ParameterError) as info:
        ExactSteering(make_robot("single-integrator"), free_space(), **kwargs)
    assert info.value.field == field


def test_class_k_gain_too_large_for_dt_raises() -> None:
    with pytest.raises(ParameterError) as info:
        ExploratorySteering(make_robot("single-integrator"), free_space(), dt=0.1, gains=ClassKGains(alpha1=20.0))
    assert info.value.field == "alpha1"
    # The double integrator's HOCBF has no such discrete-time condition.
    ExploratorySteering(make_robot("double-integrator"), free_space(), dt=0.1, gains=ClassKGains(alpha1=20.0))


def test_safe_step_rejects_bad_dt() -> None:
    planner = ExploratorySteering(make_robot("single-integrator"), free_space(), dt=0.05)
    with pytest.raises(ParameterError):
        planner.safe_step(np.array([[5.0, 5.0]]), np.zeros((1, 2)), dt=0.1)
    with pytest.raises(ParameterError):
        planner.safe_step(np.array([[5.0, 5.0]]), np.zeros((1, 2)), dt=0.0)
