"""Issue 24 item 6: the double integrator's exact rows pruned by its arc bound, and slow velocity samples.

``DoubleIntegrator.arc_lower_bound`` (numpy, with its proof) and the core's
``arc_lower_bound`` (``robots/double_integrator.hpp``) agree; the bound holds
for every exact edge the core steers (from each recorded state on), so
pruning with it never drops a row that could have won; a row it excludes is
pruned before its first step. ``velocity_sample_fraction`` shrinks the
uniform samples' velocity box (default 0.1, the paper preset 1.0). Every plan
here passes the independent verifier, in 2-D and 3-D.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cbf_ompl.app.plan import plan_once
from cbf_ompl.app.planners import build
from cbf_ompl.app.verify import verify_path
from cbf_ompl.geometry.scene import Scene
from cbf_ompl.native import _core
from cbf_ompl.planning.growth import sample_box
from cbf_ompl.robots import make_robot
from cbf_ompl.steering import ExactSteering, SteerStatus
from budgets import examples
from planner_helpers import ROOM2D, ROOM3D_NO_ELLIPSOID, arc_left

DT = 0.05


def _scene(dim: int) -> Scene:
    return Scene.from_dict(ROOM3D_NO_ELLIPSOID if dim == 3 else ROOM2D)


def _pair(draw: st.DrawFn, dim: int, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """A start and a target up to 1.5 m apart in the bounds, velocities in the box."""
    bounds = np.asarray(scene.bounds, dtype=float)
    fl = st.floats(0.0, 1.0, allow_nan=False)
    vel = st.floats(-1.0, 1.0, allow_nan=False)
    p0 = np.array([lo + 0.1 + draw(fl) * (hi - lo - 0.2) for lo, hi in bounds])
    step = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(dim)])
    p1 = np.clip(p0 + 1.5 * step / max(1.0, float(np.linalg.norm(step))), bounds[:, 0] + 0.1, bounds[:, 1] - 0.1)
    q0 = np.concatenate([p0, [draw(vel) for _ in range(dim)]])
    q1 = np.concatenate([p1, [draw(vel) for _ in range(dim)]])
    assume(bool(np.all(scene.barriers().is_safe(np.stack([p0, p1])))))
    return q0, q1


@settings(max_examples=examples(ci=100, dev=400), deadline=None)
@given(dim=st.sampled_from([2, 3]), data=st.data())
def test_arc_lower_bound_matches_the_core(dim: int, data: st.DataObject) -> None:
    robot = make_robot("double-integrator", dim=dim)
    scene = _scene(dim)
    q0, q1 = _pair(data.draw, dim, scene)
    core = ExactSteering(robot, scene.barriers()).core
    expected = _core.DoubleIntegrator3DSteering if dim == 3 else _core.DoubleIntegratorSteering
    assert isinstance(core, expected)
    ref = robot.arc_lower_bound(q0, q1, DT)
    assert ref >= np.linalg.norm(q1[:dim] - q0[:dim])
    assert _core._testing.arc_lower_bound(core, q0, q1, DT) == pytest.approx(ref, rel=1e-12, abs=1e-12)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dim=st.sampled_from([2, 3]), data=st.data())
def test_arc_lower_bound_holds_for_every_exact_edge(dim: int, data: st.DataObject) -> None:
    """From every recorded state of a reached edge on, the arc left is at least the bound."""
    robot = make_robot("double-integrator", dim=dim)
    scene = _scene(dim)
    q0, q1 = _pair(data.draw, dim, scene)
    ex = ExactSteering(robot, scene.barriers(), max_steps=300, tolerance=0.1)
    res = ex.steer(q0[None], q1[None])
    if res.status[0] != SteerStatus.REACHED:
        return
    n = int(res.num_states[0])
    states = res.states[0, :n]
    left = arc_left(states, dim)
    assert left[0] == pytest.approx(res.arc_length[0], rel=1e-9, abs=1e-12)
    for k in range(n):
        assert left[k] >= robot.arc_lower_bound(states[k], q1, DT) - 1e-12, k


@settings(max_examples=60, deadline=None)
@given(dim=st.sampled_from([2, 3]), data=st.data())
def test_rows_the_bound_excludes_are_pruned_before_any_step(dim: int, data: st.DataObject) -> None:
    robot = make_robot("double-integrator", dim=dim)
    scene = _scene(dim)
    q0, q1 = _pair(data.draw, dim, scene)
    straight = float(np.linalg.norm(q1[:dim] - q0[:dim]))
    bound = robot.arc_lower_bound(q0, q1, DT)
    if bound < straight + 0.05:
        return
    ex = ExactSteering(robot, scene.barriers(), max_steps=300, tolerance=0.1)
    limit = 0.5 * (straight + bound)
    res = ex.steer(q0[None], q1[None], cost_offsets=np.zeros(1), cost_bounds=np.array([limit]))
    assert res.status[0] == SteerStatus.PRUNED
    assert res.num_states[0] == 1


def test_a_start_that_must_turn_back_has_a_longer_bound() -> None:
    robot = make_robot("double-integrator", dim=3)
    q1 = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    back = np.array([0.0, 0.0, 0.0, -1.0, 0.0, 0.0])  # moving away from the target at 1 m/s
    # Along x: 1 + 1^2 / a_max less the A dt^2 / 2 shortfall; no normal velocity.
    assert robot.arc_lower_bound(back, q1, DT) == pytest.approx(2.0 - 0.5 * DT * DT - 1e-5)
    side = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])  # moving sideways: it must come back along y
    assert robot.arc_lower_bound(side, q1, DT) == pytest.approx(math.hypot(1.0, 1.0 - 0.5 * DT * DT) - 1e-5)


def test_velocity_sample_fraction_shrinks_the_velocity_box() -> None:
    robot = make_robot("double-integrator", dim=3)
    scene = _scene(3)
    low, high = sample_box(robot, scene, 0.1)
    assert np.allclose(high[3:], 0.1 * robot.v_max) and np.allclose(low[3:], -0.1 * robot.v_max)
    assert np.allclose(low[:3], np.asarray(scene.bounds)[:, 0])
    _, full_high = sample_box(robot, scene)
    assert np.allclose(full_high[3:], robot.v_max)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_default_grows_slow_vertices_and_the_full_box_does_not(dim: int) -> None:
    scene = _scene(dim)
    robot = make_robot("double-integrator", dim=dim)
    speeds = {}
    for name, params in (("default", {}), ("full", {"velocity_sample_fraction": 1.0})):
        setup, planner = build("cbf-rrtstar", scene, robot, seed=4, params={"max_iterations": 150, **params})
        setup.solve(120.0)
        states = np.asarray(planner._tree.states)[1:]  # the root is the start, at rest
        assert len(states) > 50
        speeds[name] = np.abs(states[:, dim:]).max(axis=1)
    assert np.median(speeds["default"]) < 0.2 < np.median(speeds["full"])


@settings(max_examples=examples(ci=4, dev=24), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dim=st.sampled_from([2, 3]), seed=st.integers(1, 10_000))
def test_default_double_integrator_plans_pass_the_verifier(dim: int, seed: int) -> None:
    scene = _scene(dim)
    robot = make_robot("double-integrator", dim=dim)
    res = plan_once(scene, robot, "cbf-rrtstar", 120.0, seed, params={"max_iterations": 200}, with_tree=False)
    if not res.record["solved"]:
        return
    report = verify_path(res.path, scene, robot)
    assert report.safe and report.states == len(res.path)
    assert res.record["unsafe_states"] == 0 and res.record["unsafe_segments"] == 0

