"""Issue 21, items 3, 7 and 13: control paths OMPL replays, the double integrator's space, dense joins.

* Item 3: CBF-RRT*'s ``oc.PathControl`` holds every input for one
  propagation step, ``path.check()`` holds, and replaying each control with
  ``si.propagate`` from its recorded state reproduces the next state.
* Item 13: dense paths contain every integration state at the step size,
  also where the terminal connection turns, drives and turns; a reported
  path does not end turning on the spot inside the goal.
* Item 7: the double integrator's OMPL distance is the position distance,
  so og.RRTstar's objective cost is the arc length we report.
"""

from __future__ import annotations

import math
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from cbf_ompl import load_scene, make_robot
from cbf_ompl.ompl_edge.setups import make_control_setup, make_geometric_setup, seed_ompl
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.steering import ExactSteering

ou.setLogLevel(ou.LOG_WARN)

ROBOTS = ("single-integrator", "unicycle", "double-integrator")
# Replay tolerance on every state component (and on OMPL's distance): what is
# left after the filter returns the input and the gate accepts it is
# rounding (measured: below 1e-14 on these runs).
REPLAY_TOL = 1e-9


def _plan(
    kind: str, robot_name: str, iterations: int, seed: int, scene_name: str = "paper", **params: Any
) -> tuple[Any, Any, Any]:
    seed_ompl(seed)
    scene, robot = load_scene(scene_name), make_robot(robot_name)
    ss = make_control_setup(scene, robot) if kind == "control" else make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, max_iterations=iterations, **params)
    ss.setPlanner(planner)
    ss.setup()
    assert ss.solve(120.0)
    return ss, planner, robot


def _replay(si: Any, robot: Any, path: Any) -> tuple[float, float]:
    """Worst OMPL distance and worst state component of replaying each control (as PathControl::check)."""
    step = si.getPropagationStepSize()
    nxt = si.allocState()
    worst_d = worst_c = 0.0
    for i in range(path.getControlCount()):
        k = int(math.floor(0.5 + path.getControlDuration(i) / step))
        si.propagate(path.getState(i), path.getControl(i), k, nxt)
        worst_d = max(worst_d, si.distance(nxt, path.getState(i + 1)))
        diff = robot.state_from_ompl(nxt) - robot.state_from_ompl(path.getState(i + 1))
        for a in robot.angle_indices:
            diff[a] = (diff[a] + math.pi) % (2.0 * math.pi) - math.pi
        worst_c = max(worst_c, float(np.abs(diff).max()))
    return worst_d, worst_c


# ------------------------------------------------------------------ item 3


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_control_paths_replay_through_the_setups_propagator(robot_name: str) -> None:
    ss, planner, robot = _plan("control", robot_name, 1500, seed=1)
    si = ss.getSpaceInformation()
    path = ss.getSolutionPath()
    dt = si.getPropagationStepSize()
    durations = np.array([path.getControlDuration(i) for i in range(path.getControlCount())])
    # One propagation step each: whole, and within [min, max] = [1, 20] steps.
    assert np.all(durations == dt)
    assert path.check()
    worst_d, worst_c = _replay(si, robot, path)
    assert worst_d <= REPLAY_TOL and worst_c <= REPLAY_TOL
    # The path does go through terminal connections (their pieces are what broke replay).
    assert planner.rewires > 0
    if robot.driftless:
        assert (planner.solution_trajectory()[2] < dt * (1.0 - 1e-9)).any()


def test_fractional_step_is_a_full_step_at_a_scaled_input() -> None:
    from cbf_ompl.ompl_edge.control_path import control_steps

    robot = make_robot("unicycle")
    dt = 0.05
    q0 = np.array([1.0, 2.0, 0.3])
    w_long, w_frac = np.array([0.8, -1.5]), np.array([0.0, 3.0])
    q1 = robot.integrate(q0[None], w_long[None], 3 * dt)[0]  # 3 whole steps held at once
    q2 = robot.integrate(q1[None], w_frac[None], 0.0173)[0]  # a fractional step
    states, controls = control_steps(
        robot, np.array([q0, q1, q2]), np.array([w_long, w_frac]), np.array([3 * dt, 0.0173]), dt
    )
    assert len(controls) == 4 and len(states) == 5
    for j in range(4):
        nxt = robot.integrate(states[j][None], controls[j][None], dt)[0]
        np.testing.assert_allclose(nxt, states[j + 1], rtol=0, atol=1e-14)
    np.testing.assert_allclose(controls[3], w_frac * 0.0173 / dt, rtol=1e-15)
    assert np.all(controls >= robot.input_low) and np.all(controls <= robot.input_high)


def test_fractional_step_of_a_robot_with_drift_is_refused() -> None:
    from cbf_ompl.exceptions import CbfOmplError
    from cbf_ompl.ompl_edge.control_path import control_steps

    robot = make_robot("double-integrator")
    q0 = np.zeros(4)
    q1 = robot.integrate(q0[None], np.array([[0.5, 0.0]]), 0.03)[0]
    with pytest.raises(CbfOmplError, match="has drift"):
        control_steps(robot, np.array([q0, q1]), np.array([[0.5, 0.0]]), np.array([0.03]), 0.05)


def test_control_duration_range_without_one_step_is_a_typed_error() -> None:
    from cbf_ompl.exceptions import ParameterError
    from cbf_ompl.ompl_edge.control_path import build_control_path

    robot = make_robot("unicycle")
    ss = make_control_setup(load_scene("paper"), robot, min_steps=2, max_steps=20)
    q = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]])
    with pytest.raises(ParameterError, match="control duration"):
        build_control_path(ss.getSpaceInformation(), robot, q, np.array([[1.0, 0.0]]), np.array([0.05]))


# ------------------------------------------------------------------ item 13


def test_unicycle_dense_paths_have_every_integration_state() -> None:
    ss, planner, robot = _plan("geometric", "unicycle", 1500, seed=1)
    dt = planner.get_param("time_step")
    states, _, durations = planner.solution_trajectory()
    step = np.linalg.norm(np.diff(states[:, :2], axis=0), axis=1)
    yaw = np.abs((np.diff(states[:, 2]) + np.pi) % (2.0 * np.pi) - np.pi)
    assert durations.max() <= dt * (1.0 + 1e-9)
    assert step.max() <= robot.v_max * dt + 1e-12
    assert yaw.max() <= max(robot.omega_max, -robot.omega_min) * dt + 1e-12


def _connection_pair(robot_name: str) -> tuple[np.ndarray, np.ndarray]:
    """A start the CLF leaves within tolerance and whose connection turns, drives and turns."""
    if robot_name == "unicycle":
        return np.array([2.0, 2.0, 0.0]), np.array([2.05, 2.02, 2.5])
    if robot_name == "double-integrator":
        return np.array([2.0, 2.0, 0.0, 0.0]), np.array([2.03, 2.01, 0.05, -0.04])
    return np.array([2.0, 2.0]), np.array([2.15, 2.1])


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("filtered", [False, True])
def test_terminal_connection_is_integrated_at_the_step_size(
    robot_name: str, filtered: bool, libm_transcendentals: Any
) -> None:
    scene = load_scene("paper")
    robot = make_robot(robot_name)
    start, target = _connection_pair(robot_name)
    dt = 0.05
    out = []
    for native in (True, False):
        steer = ExactSteering(
            robot, scene.barriers(), tolerance=0.2, native=native, filtered_connection=filtered, dt=dt
        )
        res = steer.steer(start[None], target[None])
        assert res.reached[0]
        n = int(res.num_states[0])
        out.append((res.states[0, :n], res.durations[0, : n - 1], res.inputs[0, : n - 1]))
    (s_nat, d_nat, w_nat), (s_ref, d_ref, w_ref) = out
    # The core against the numpy reference (sin/cos from two libraries: 1e-12).
    assert len(s_nat) == len(s_ref)
    np.testing.assert_allclose(s_nat, s_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d_nat, d_ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(w_nat, w_ref, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(s_nat[-1], target)
    assert len(s_nat) > 3  # the connection's pieces are sub-stepped
    assert d_nat.max() <= dt
    if not robot.driftless:
        assert np.all(d_nat == dt)  # whole steps only
    if robot_name == "unicycle":
        yaw = np.abs((np.diff(s_nat[:, 2]) + np.pi) % (2.0 * np.pi) - np.pi)
        assert yaw.max() <= robot.omega_max * dt + 1e-12
        step = np.linalg.norm(np.diff(s_nat[:, :2], axis=0), axis=1)
        assert step.max() <= robot.v_max * dt + 1e-12


def test_filtered_connection_meets_the_cbf_rows(libm_transcendentals: Any) -> None:
    from cbf_ompl.steering.exact import rows_admit

    scene = load_scene("paper")
    robot = make_robot("unicycle")
    rng = np.random.default_rng(5)
    starts, targets = [], []
    while len(starts) < 60:
        p = rng.uniform(-1.0, 16.0, 2)
        d = rng.normal(size=2)
        d *= rng.uniform(0.2, 1.2) / np.linalg.norm(d)
        if scene.is_free(np.array([p, p + d])).all():
            starts.append([*p, rng.uniform(-np.pi, np.pi)])
            targets.append([*(p + d), rng.uniform(-np.pi, np.pi)])
    s, t = np.array(starts), np.array(targets)
    kw: dict[str, Any] = dict(max_steps=100, tolerance=0.1, filtered_connection=True)
    filt = ExactSteering(robot, scene.barriers(), **kw)
    res = filt.steer(s, t)
    ref = ExactSteering(robot, scene.barriers(), native=False, **kw).steer(s, t)
    # The core against the numpy reference, retries included.
    np.testing.assert_array_equal(res.status, ref.status)
    np.testing.assert_array_equal(res.num_states, ref.num_states)
    for i in range(len(s)):
        n = int(res.num_states[i])
        np.testing.assert_allclose(res.states[i, :n], ref.states[i, :n], rtol=0, atol=1e-9)
    slowed = 0
    for i in np.flatnonzero(res.reached):
        n = int(res.num_states[i])
        q, w = res.states[i, : n - 1], res.inputs[i, : n - 1]
        assert rows_admit(filt.filter, q, w).all()
        drive = w[(w[:, 1] == 0.0) & (w[:, 0] > 0.0), 0]
        slowed += bool(len(drive) and drive.min() < robot.v_max / 2 and np.isin(drive, robot.v_max / 2.0 ** np.arange(1, 4)).any())
    assert slowed > 0  # some connections needed a slower drive to meet the rows


def test_reported_path_does_not_turn_on_the_spot_inside_the_goal() -> None:
    from cbf_ompl.planning.path_end import trim_final_turn

    robot = make_robot("unicycle")
    scene = load_scene("paper")
    gx, gy = scene.goal
    # Drive into the goal, then turn on the spot (the connection's last turn).
    states = [np.array([gx - 0.5, gy, 0.0])]
    inputs, durations = [], []
    for _ in range(10):
        states.append(robot.integrate(states[-1][None], np.array([[1.0, 0.0]]), 0.05)[0])
        inputs.append([1.0, 0.0])
        durations.append(0.05)
    for _ in range(7):
        states.append(robot.integrate(states[-1][None], np.array([[0.0, 3.0]]), 0.05)[0])
        inputs.append([0.0, 3.0])
        durations.append(0.05)
    X, W, D = np.array(states), np.array(inputs), np.array(durations)

    def inside(q: np.ndarray) -> bool:
        return bool(np.hypot(q[0] - gx, q[1] - gy) <= scene.goal_radius)

    Y, V, E = trim_final_turn(robot, X, W, D, inside)
    assert len(Y) == 11 and len(V) == len(E) == 10
    np.testing.assert_array_equal(Y, X[:11])
    # Not inside the goal: nothing is dropped.
    assert len(trim_final_turn(robot, X, W, D, lambda q: False)[0]) == len(X)


def test_planner_drops_the_final_turn_inside_the_goal() -> None:
    # 4,000 iterations on paper: in some seeds the best goal leaf was rewired
    # and its edge ends with a turn on the spot inside the goal (seed 8 with
    # the generator drawn at setup; seed 1 before). The first such seed is
    # searched for, so that a change of the random stream does not void the test.
    # With goal_edge_cut (issue 24) the goal leaves sit where the goal
    # extension entered the goal and no seed in 1..16 ended turning on the
    # spot; with whole goal edges (the leaf deep inside the disc) seeds do.
    for seed in range(1, 17):
        ss, planner, robot = _plan("geometric", "unicycle", 4000, seed=seed, goal_edge_cut=False, informed_fraction=0.0)
        full = planner._tree.dense_trajectory(planner._solution_end()[0])[0]  # noqa: SLF001
        if np.linalg.norm(full[-2, :2] - full[-1, :2]) <= 1e-9:
            break  # the tree's edge does end turning on the spot
    else:
        pytest.fail("no seed in 1..16 gives a best edge that ends turning on the spot")
    path = ss.getSolutionPath()
    X = np.array([robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())])
    assert len(X) < len(full)
    np.testing.assert_array_equal(X, full[: len(X)])
    assert np.linalg.norm(X[-2, :2] - X[-1, :2]) > 1e-9  # it ends where it stops moving
    assert ss.getProblemDefinition().getGoal().isSatisfied(path.getState(path.getStateCount() - 1))
    arc = float(np.linalg.norm(np.diff(X[:, :2], axis=0), axis=1).sum())
    assert arc == pytest.approx(planner._tree.best_cost(), abs=1e-9)  # noqa: SLF001
    np.testing.assert_array_equal(planner.solution_states(), X)


# ------------------------------------------------------------------ item 7


def test_double_integrator_distance_is_the_position_distance() -> None:
    robot = make_robot("double-integrator")
    ss = make_geometric_setup(load_scene("paper"), robot)
    si = ss.getSpaceInformation()
    a, b = si.allocState(), si.allocState()
    rng = np.random.default_rng(2)
    for _ in range(20):
        qa, qb = rng.uniform(-1.0, 1.0, 4), rng.uniform(-1.0, 1.0, 4)
        robot.state_to_ompl(qa, a)
        robot.state_to_ompl(qb, b)
        np.testing.assert_array_equal(robot.state_from_ompl(a), qa)
        assert si.distance(a, b) == pytest.approx(float(np.hypot(*(qa[:2] - qb[:2]))), rel=1e-15, abs=1e-15)
    # The goal is then a C++ GoalState: the disc, whatever the velocity.
    assert isinstance(ss.getProblemDefinition().getGoal(), ob.GoalState)


def test_rrtstar_on_double_integrator_optimises_the_arc_length() -> None:
    seed_ompl(4)
    robot = make_robot("double-integrator")
    ss = make_geometric_setup(load_scene("double_integrator"), robot)
    ss.setPlanner(og.RRTstar(ss.getSpaceInformation()))
    ss.setup()
    # og.RRTstar adds its path to the problem definition only when solve ends: a timed run.
    assert ss.solve(1.0)
    assert ss.haveExactSolutionPath()
    path = ss.getSolutionPath()
    obj = ss.getProblemDefinition().getOptimizationObjective()
    X = np.array([robot.state_from_ompl(path.getState(i)) for i in range(path.getStateCount())])
    arc = float(np.linalg.norm(np.diff(X[:, :2], axis=0), axis=1).sum())
    assert path.cost(obj).value() == pytest.approx(arc, rel=1e-12)


_PRM_ON_DOUBLE_INTEGRATOR = """
from ompl import util as ou, geometric as og
ou.setLogLevel(ou.LOG_WARN)
from cbf_ompl import load_scene, make_robot
from cbf_ompl.ompl_edge.setups import make_geometric_setup, seed_ompl
seed_ompl(1)
ss = make_geometric_setup(load_scene("double_integrator"), make_robot("double-integrator"))
ss.setPlanner(og.PRMstar(ss.getSpaceInformation()))
ss.setup()
ss.solve(1.0)
print("exact", ss.haveExactSolutionPath())
"""


def test_prmstar_runs_on_the_double_integrator() -> None:
    # With the Python disc goal, PRM*'s helper thread deadlocked on the GIL;
    # the compound space makes the goal a C++ GoalState.
    out = subprocess.run(
        [sys.executable, "-c", _PRM_ON_DOUBLE_INTEGRATOR], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "exact True" in out.stdout
