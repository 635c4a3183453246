"""Exact steering's speed options: the projected-progress stop, ``reference="plan"``, the core's connection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cbf_ompl import ExactSteering, SteerStatus, load_scene, make_robot
from cbf_ompl.exceptions import ParameterError

PLANNER_LIKE = dict(clf_rate=2.0, max_steps=100, tolerance=0.05)
# Core and numpy reference solve the same QPs with different solvers (closed
# forms on both, then the core's dual active set against DAQP), so near an
# obstacle a rounding difference can be amplified into a different ending of
# a creeping run; on these near-obstacle pairs at least this share agrees.
AGREE = 0.9


def _paper_pairs(n: int, seed: int, reach: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Starts near obstacles of the paper scene and targets within ``reach``: many runs creep along a boundary."""
    scene = load_scene("paper")
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = scene.bounds
    starts, targets = [], []
    while len(starts) < n:
        s = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-math.pi, math.pi)])
        ang = rng.uniform(-math.pi, math.pi)
        t = s + np.array([reach * math.cos(ang), reach * math.sin(ang), 0.0])
        t[2] = rng.uniform(-math.pi, math.pi)
        h = scene.min_barrier(np.array([s[:2], t[:2]]))
        if h[0] > 0.0 and h[1] > 0.0 and h[0] < 1.0:
            starts.append(s)
            targets.append(t)
    return np.array(starts), np.array(targets)


def test_progress_window_only_truncates_runs_and_saves_steps() -> None:
    robot = make_robot("unicycle")
    barriers = load_scene("paper").barriers()
    starts, targets = _paper_pairs(150, seed=4)
    off = ExactSteering(robot, barriers, progress_window=0, **PLANNER_LIKE).steer(starts, targets)
    on = ExactSteering(robot, barriers, progress_window=20, **PLANNER_LIKE).steer(starts, targets)
    cut = 0
    for i in range(len(starts)):
        a, b = off.trajectory(i), on.trajectory(i)
        if int(on.status[i]) == int(off.status[i]) and a.num_steps == b.num_steps:
            np.testing.assert_array_equal(a.states, b.states)
            continue
        # The stop ends a run early as STALLED; up to there it is the same run.
        assert int(on.status[i]) in (SteerStatus.STALLED, SteerStatus.REACHED), i
        assert int(off.status[i]) in (SteerStatus.BUDGET_EXHAUSTED, SteerStatus.STALLED, SteerStatus.REACHED), i
        k = b.num_steps if int(on.status[i]) == SteerStatus.STALLED else None
        if k is not None:
            assert k < a.num_steps
            np.testing.assert_array_equal(a.states[: k + 1], b.states)
        cut += 1
    assert cut >= 5, "the scenario must exercise the stop"
    # It stops creeping runs, not converging ones: almost every run that
    # reached the target without the stop still does.
    reached_off = off.status == SteerStatus.REACHED
    assert np.mean(on.status[reached_off] == SteerStatus.REACHED) >= 0.95
    assert on.total_steps < off.total_steps


@pytest.mark.usefixtures("libm_transcendentals")  # core vs numpy path: the same sin on any CPU
def test_progress_window_same_on_both_paths() -> None:
    robot = make_robot("unicycle")
    barriers = load_scene("paper").barriers()
    starts, targets = _paper_pairs(30, seed=9)
    fast = ExactSteering(robot, barriers, **PLANNER_LIKE)
    assert fast.core is not None
    slow = ExactSteering(robot, barriers, native=False, **PLANNER_LIKE)
    a, b = fast.steer(starts, targets), slow.steer(starts, targets)
    same = (a.status == b.status) & (a.num_states == b.num_states)
    assert same.mean() >= AGREE


@pytest.mark.parametrize("native", [False, True])
def test_reference_plan_reaches_straight_targets_in_plan_time(native: bool) -> None:
    robot = make_robot("unicycle")
    barriers = load_scene("empty").barriers()
    start = np.array([[1.0, 1.0, 0.0]])
    target = np.array([[2.5, 1.0, 0.0]])
    kw = {**PLANNER_LIKE, "native": native}
    zero = ExactSteering(robot, barriers, reference="zero", **kw).steer(start, target)
    plan = ExactSteering(robot, barriers, reference="plan", **kw).steer(start, target)
    assert int(zero.status[0]) == int(plan.status[0]) == SteerStatus.REACHED
    np.testing.assert_array_equal(plan.end_states[0], target[0])
    # 1.5 m at v_max = 1 m/s is 30 steps of 0.05 s; u_ref = 0 slows down
    # exponentially over the last metre.
    assert plan.num_states[0] - 1 <= 32
    assert zero.num_states[0] - 1 > 50


@pytest.mark.usefixtures("libm_transcendentals")  # core vs numpy path: the same sin on any CPU
def test_reference_plan_same_on_both_paths() -> None:
    robot = make_robot("unicycle")
    barriers = load_scene("paper").barriers()
    starts, targets = _paper_pairs(30, seed=11)
    fast = ExactSteering(robot, barriers, reference="plan", **PLANNER_LIKE)
    assert fast.core is not None
    slow = ExactSteering(robot, barriers, reference="plan", native=False, **PLANNER_LIKE)
    a, b = fast.steer(starts, targets), slow.steer(starts, targets)
    same = (a.status == b.status) & (a.num_states == b.num_states)
    assert same.mean() >= AGREE
    for i in np.flatnonzero(same):
        n = int(a.num_states[i])
        np.testing.assert_allclose(a.states[i, :n], b.states[i, :n], atol=1e-6)


def test_bad_options_raise_parameter_error() -> None:
    robot = make_robot("unicycle")
    barriers = load_scene("empty").barriers()
    with pytest.raises(ParameterError, match="reference"):
        ExactSteering(robot, barriers, reference="fast")
    with pytest.raises(ParameterError, match="progress_window"):
        ExactSteering(robot, barriers, progress_window=-1)


@pytest.mark.usefixtures("libm_transcendentals")  # core vs numpy path: the same sin on any CPU
@pytest.mark.parametrize("robot_name", ["unicycle", "single-integrator", "double-integrator"])
def test_core_connection_matches_numpy_connection(robot_name: str) -> None:
    robot = make_robot(robot_name)
    scene = load_scene("clutter")
    steer = ExactSteering(robot, scene.barriers())
    # Within this tolerance every start is REACHED at once, so the core's
    # answer is the terminal connection alone.
    connect = ExactSteering(robot, scene.barriers(), tolerance=1e6)
    assert connect.core is not None
    rng = np.random.default_rng(5)
    (x0, x1), (y0, y1) = scene.bounds
    seen = {True: 0, False: 0}
    for _ in range(300):
        q = np.zeros(robot.state_dim)
        q[:2] = rng.uniform([x0, y0], [x1, y1])
        if not scene.is_free(q[None, :2])[0]:
            continue
        t = q.copy()
        t[:2] += rng.normal(size=2) * (0.05 if robot_name == "double-integrator" else 0.6)
        if robot_name == "unicycle":
            q[2], t[2] = rng.uniform(-math.pi, math.pi, 2)
        ref = steer._connection_states(q, t)
        res = connect.steer(q[None, :], t[None, :])
        assert (ref is None) == (int(res.status[0]) == SteerStatus.CONNECTION_FAILED)
        seen[ref is None] += 1
        if ref is not None:
            got = res.trajectory(0)
            np.testing.assert_allclose(got.states[1:], ref[0], atol=1e-9)
            np.testing.assert_array_equal(got.states[-1], t)  # snapped exactly to the target
            np.testing.assert_allclose(got.inputs, ref[1], atol=1e-12)
            np.testing.assert_allclose(got.durations, ref[2], atol=1e-12)
    assert seen[True] > 10 and seen[False] > 10


def test_rows_that_cannot_win_are_pruned_before_any_step() -> None:
    robot = make_robot("unicycle")
    steer = ExactSteering(robot, load_scene("paper").barriers(), **PLANNER_LIKE)
    starts = np.array([[1.2, 2.55, 0.0], [1.2, 2.55, 0.0]])
    targets = np.array([[2.2, 2.55, 0.0], [2.2, 2.55, 0.0]])
    # Bounds below the straight-line distance (1 m), one of them below the offset itself.
    res = steer.steer(starts, targets, cost_offsets=np.array([0.0, 5.0]), cost_bounds=np.array([0.9, 4.0]))
    assert [int(s) for s in res.status] == [SteerStatus.PRUNED, SteerStatus.PRUNED]
    assert res.num_states.tolist() == [1, 1]
    ok = steer.steer(starts[:1], targets[:1], cost_offsets=np.array([0.0]), cost_bounds=np.array([1.5]))
    assert int(ok.status[0]) == SteerStatus.REACHED
